//! `mimic experiment racing`: BC against DAgger on the racing simulator (docs/racing.md).

use anyhow::{bail, Result};

use super::*;
use crate::output::RunDir;

/// One `--conv` layer, `CHANNELSxKERNELsSTRIDE` (e.g. `16x3s2`), no padding or pooling.
pub(super) fn parse_conv_layer(text: &str) -> Result<mimic::nn::ConvLayerSpec> {
    let bad = || {
        anyhow::anyhow!(
            "--conv layer {text:?}: expected CHANNELSxKERNELsSTRIDE with each at least 1, e.g. 16x3s2"
        )
    };
    let (c, rest) = text.trim().split_once('x').ok_or_else(bad)?;
    let (k, st) = rest.split_once('s').ok_or_else(bad)?;
    let num = |v: &str| v.parse::<usize>().ok().filter(|&n| n >= 1).ok_or_else(bad);
    Ok(mimic::nn::ConvLayerSpec { channels: num(c)?, kernel: num(k)?, stride: num(st)?, padding: 0, pool: 0 })
}

/// The racing experiment's config from the command line (checked before any folder is made).
pub(super) fn racing_config(args: &Args) -> Result<mimic::experiments::racing::RacingConfig> {
    use mimic::experiments::racing::RacingConfig;
    let mut cfg = RacingConfig { seeds: args.seeds.unwrap_or(5), seed: args.seed, ..RacingConfig::default() };
    if let Some(r) = args.rounds {
        cfg.rounds = r;
    }
    if let Some(l) = args.labels_per_round {
        cfg.labels_per_round = l;
    }
    if let Some(k) = &args.env_kwargs {
        // Checked alone first (errors name --env-kwargs); obs=camera brings the camera CNN
        // (RacingConfig::with_env_kwargs, which merges them with the experiment's own).
        crate::cmd::make_env_with("Racing-v0", k)?;
        cfg = cfg.with_env_kwargs(k)?;
    }
    if let Some(layers) = &args.conv {
        let mimic::policy::PolicyClass::Cnn { conv, .. } = &mut cfg.bc.policy else {
            bail!("--conv sets the camera CNN's layers: give --env-kwargs with obs=camera");
        };
        *conv = layers.iter().map(|l| parse_conv_layer(l)).collect::<Result<_>>()?;
    }
    if let Some(h) = &args.hidden {
        if matches!(cfg.bc.policy, mimic::policy::PolicyClass::Cnn { .. }) {
            bail!("--hidden sets an MLP learner; obs=camera uses the camera CNN");
        }
        cfg.bc.policy = mimic::policy::PolicyClass::Mlp { hidden: h.clone() };
    }
    // Everything (kwargs, the learner's size) is checked before the run folder exists.
    cfg.validate()?;
    Ok(cfg)
}

/// `mimic experiment racing`: [`mimic::experiments::racing`] over `--seeds` (default 5).
pub(super) fn racing_cmd(
    cfg: mimic::experiments::racing::RacingConfig,
    args: &Args,
    dir: &RunDir,
) -> Result<()> {
    use mimic::experiments::racing;
    let pb = progress_bar(cfg.seeds * cfg.rounds, "racing");
    let res = racing::run(&cfg, |seed, b, d| {
        pb.inc(1);
        pb.println(crate::cmd::racing::round_line(seed, b, d));
    })?;
    pb.finish_and_clear();
    let (md, summary) = crate::cmd::racing::write_results(dir, &res, &command_line())?;
    if args.json {
        crate::cmd::print_json(&summary)?;
    } else {
        println!("{md}");
        eprintln!(
            "wrote {}/results.md, results.csv, paths.png/svg and crashes_per_lap.png/svg",
            dir.root().display()
        );
    }
    Ok(())
}
