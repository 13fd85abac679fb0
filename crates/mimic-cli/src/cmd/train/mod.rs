//! `mimic train ALGO ...`: train an agent into a run folder.
//!
//! One subcommand per algorithm family. The classical value-based ones (Sarsa, Q-learning,
//! Expected Sarsa, with a tabular or linear approximator) live in [`value`]. Every run folder
//! holds `run.toml` (what made it, read by `mimic eval`), `config.toml` (the resolved library
//! config, reusable as `--config`), `metrics.csv`, the learned weights and a learning curve.
//!
//! Configs are the library's own structs (e.g. `mimic::algos::common::ControlConfig`): a base
//! (a named preset), then the keys of `--config FILE.toml`, then `--set key=value` pairs, then
//! deserialised with unknown fields denied. [`resolve_config`] does that layering.

pub mod dqn;
pub mod value;

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Arguments of `mimic train`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    /// Continue the DQN run in this folder from its last checkpoint.
    #[arg(long)]
    resume: Option<std::path::PathBuf>,
    /// With --resume: print one JSON object at the end.
    #[arg(long, requires = "resume")]
    json: bool,
    #[command(subcommand)]
    algo: Option<Algo>,
}

/// The algorithms `mimic train` runs.
#[derive(clap::Subcommand)]
enum Algo {
    /// Sarsa: on-policy TD control, Q(S,A) += α[R + γQ(S',A') − Q(S,A)] (S&B §6.4, §10.1).
    Sarsa(value::Args),
    /// Q-learning: off-policy TD control, Q(S,A) += α[R + γ max_a Q(S',a) − Q(S,A)] (S&B §6.5).
    #[command(name = "q-learning")]
    QLearning(value::Args),
    /// Expected Sarsa: Q(S,A) += α[R + γ Σ_a π(a|S')Q(S',a) − Q(S,A)] (S&B §6.6).
    #[command(name = "expected-sarsa")]
    ExpectedSarsa(value::Args),
    /// DQN (Mnih et al. 2015): replay, target network, ε-greedy; SB3's config names and presets.
    Dqn(dqn::Args),
    /// Fitted Q-iteration: y ← r + γ max Q(s', ·), then regress Q(s, a) on y, K times.
    Fqi(dqn::Args),
    /// Online Q-iteration: one gradient step on (Q(s,a) − y)² per transition.
    #[command(name = "online-q")]
    OnlineQ(dqn::Args),
}

pub fn run(args: Args) -> Result<()> {
    if let Some(dir) = &args.resume {
        return dqn::resume(dir, args.json);
    }
    let Some(algo) = args.algo else {
        bail!("name an algorithm (mimic train dqn|fqi|online-q|sarsa|q-learning|expected-sarsa ...) or pass --resume DIR");
    };
    match algo {
        Algo::Dqn(a) => dqn::dqn(a),
        Algo::Fqi(a) => dqn::fqi(a),
        Algo::OnlineQ(a) => dqn::online_q(a),
        Algo::Sarsa(a) => value::run(value::Method::Sarsa, a),
        Algo::QLearning(a) => value::run(value::Method::QLearning, a),
        Algo::ExpectedSarsa(a) => value::run(value::Method::ExpectedSarsa, a),
    }
}

/// Build a config: `base` serialised to a TOML table, overlaid with the keys of `file` (a TOML
/// file of the same struct), then with `overrides` (`(key, TOML value text)` pairs from flags
/// such as `--episodes`), then with `sets` (`key=value`; the value is read as TOML and, if that
/// fails, as a string, so `alpha=const:0.5` needs no quotes). `fields` are the struct's keys: any
/// other key is an error naming it and listing them.
pub fn resolve_config<T: Serialize + DeserializeOwned>(
    base: &T,
    fields: &[&str],
    file: Option<&Path>,
    overrides: &[(&str, String)],
    sets: &[String],
) -> Result<T> {
    let mut table = toml::Table::try_from(base).context("cannot encode the base config")?;
    let check = |key: &str, from: &str| -> Result<()> {
        if !fields.contains(&key) {
            bail!("unknown config key '{key}' ({from}); valid keys: {}", fields.join(", "));
        }
        Ok(())
    };
    if let Some(path) = file {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        let t: toml::Table =
            toml::from_str(&text).with_context(|| format!("{} is not a TOML table", path.display()))?;
        for (k, v) in t {
            check(&k, &format!("in {}", path.display()))?;
            table.insert(k, v);
        }
    }
    let parse_value = |text: &str| -> toml::Value {
        match toml::from_str::<toml::Table>(&format!("v = {text}")) {
            Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(text.to_string())),
            Err(_) => toml::Value::String(text.to_string()),
        }
    };
    for (k, v) in overrides {
        check(k, "flag")?;
        table.insert(k.to_string(), parse_value(v));
    }
    for s in sets {
        let Some((k, v)) = s.split_once('=') else {
            bail!("--set '{s}' is not key=value; valid keys: {}", fields.join(", "));
        };
        let k = k.trim();
        check(k, &format!("--set {s}"))?;
        table.insert(k.to_string(), parse_value(v.trim()));
    }
    table.try_into().map_err(|e: toml::de::Error| anyhow::anyhow!("bad config: {}", e.message()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimic::algos::common::ControlConfig;
    use mimic::schedule::ScheduleConfig;

    #[test]
    fn layering_file_flags_and_sets() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, "gamma = 0.5\nepisodes = 7\n").unwrap();
        let base = ControlConfig::cliff_walking();
        let cfg = resolve_config(
            &base,
            value::CONTROL_FIELDS,
            Some(&f),
            &[("episodes", "9".into())],
            &["alpha=const:0.25".into(), "clock=episodes".into(), "gamma=1".into()],
        )
        .unwrap();
        assert_eq!(cfg.episodes, 9);
        assert_eq!(cfg.gamma, 1.0);
        assert_eq!(cfg.alpha, ScheduleConfig::constant(0.25));
        assert_eq!(cfg.epsilon, base.epsilon);
        assert_eq!(cfg.clock, mimic::algos::common::Clock::Episodes);
        // The resolved config round-trips through config.toml.
        let text = toml::to_string_pretty(&cfg).unwrap();
        assert_eq!(toml::from_str::<ControlConfig>(&text).unwrap(), cfg);
    }

    #[test]
    fn unknown_keys_name_the_key_and_the_valid_ones() {
        let base = ControlConfig::default();
        let e = resolve_config(&base, value::CONTROL_FIELDS, None, &[], &["gamme=0.9".into()]).unwrap_err();
        let e = e.to_string();
        assert!(e.contains("'gamme'") && e.contains("gamma, alpha, epsilon"), "{e}");
        let e = resolve_config(&base, value::CONTROL_FIELDS, None, &[], &["gamma".into()]).unwrap_err();
        assert!(e.to_string().contains("key=value"), "{e}");
        let e = resolve_config(&base, value::CONTROL_FIELDS, None, &[], &["alpha=fast".into()]).unwrap_err();
        assert!(e.to_string().contains("const:VALUE"), "{e}");
    }

    #[test]
    fn field_lists_match_the_library_structs() {
        // Every serialised key is listed, so `--set` accepts all of them (Options set to Some so
        // they are serialised too).
        fn keys<T: Serialize>(v: &T) -> Vec<String> {
            toml::Table::try_from(v).unwrap().keys().cloned().collect()
        }
        let mut k = keys(&ControlConfig::default());
        let mut f: Vec<String> = value::CONTROL_FIELDS.iter().map(|s| s.to_string()).collect();
        k.sort();
        f.sort();
        assert_eq!(k, f);
        let mc =
            mimic::algos::mc::McConfig { alpha: Some(ScheduleConfig::constant(0.1)), ..Default::default() };
        for (k, f) in [
            (keys(&mc), crate::cmd::predict::MC_FIELDS),
            (keys(&mimic::algos::td::TdConfig::default()), crate::cmd::predict::TD_FIELDS),
            (keys(&mimic::algos::lstd::LstdConfig::default()), crate::cmd::predict::LSTD_FIELDS),
        ] {
            let mut k = k;
            let mut f: Vec<String> = f.iter().map(|s| s.to_string()).collect();
            k.sort();
            f.sort();
            assert_eq!(k, f);
        }
    }
}
