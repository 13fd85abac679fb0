//! Ablations of the racing comparison (`mimic::experiments::racing`), one line per run seed
//! (crashes per lap BC/DAgger and completion BC/DAgger for each round) and the last round's mean
//! over the seeds; the report episodes only (no expert row). Each setting is an environment
//! variable over [`RacingConfig::default`]: `PROBE_SEEDS` (default 5), `PROBE_FIRST` (first
//! run seed, 0), `PROBE_ROUNDS`, `PROBE_LABELS` (per round), `PROBE_EVAL` (report episodes),
//! `PROBE_BETA`, `PROBE_EPOCHS`, `PROBE_LR`, `PROBE_L2`, `PROBE_BATCH`, `PROBE_VAL` (held-out
//! fraction; 0 = no early stopping), `PROBE_PATIENCE`, `PROBE_WARM` (true/false),
//! `PROBE_SMOOTH` (the expert's smoothing, true/false), `PROBE_HIDDEN` (e.g. `64,64`),
//! `PROBE_KWARGS` (Racing-v0 kwargs). docs/racing.md's ablation table is made with it:
//!
//! ```sh
//! PROBE_SEEDS=10 PROBE_WARM=false cargo run --release -p mimic --example racing_probe
//! ```
use mimic::policy::PolicyClass;
use mimic::experiments::racing::{run_seed, RacingConfig};

fn var<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d)
}

fn main() {
    let mut cfg = RacingConfig::default();
    if let Ok(kw) = std::env::var("PROBE_KWARGS") {
        cfg = cfg.with_env_kwargs(&kw).unwrap();
    }
    cfg.bc.epochs = var("PROBE_EPOCHS", cfg.bc.epochs);
    cfg.bc.lr = var("PROBE_LR", cfg.bc.lr);
    cfg.bc.l2 = var("PROBE_L2", cfg.bc.l2);
    cfg.bc.batch_size = var("PROBE_BATCH", cfg.bc.batch_size);
    let val: f64 = var("PROBE_VAL", cfg.bc.validation_fraction);
    cfg.bc.validation_fraction = val;
    cfg.bc.patience = (val > 0.0).then(|| var("PROBE_PATIENCE", 10));
    cfg.expert_smooth = var("PROBE_SMOOTH", cfg.expert_smooth);
    cfg.warm_start = var("PROBE_WARM", cfg.warm_start);
    cfg.rounds = var("PROBE_ROUNDS", cfg.rounds);
    cfg.labels_per_round = var("PROBE_LABELS", cfg.labels_per_round);
    cfg.eval_episodes = var("PROBE_EVAL", cfg.eval_episodes);
    cfg.beta0 = var("PROBE_BETA", cfg.beta0);
    cfg.expert_row = false;
    if let Ok(h) = std::env::var("PROBE_HIDDEN") {
        cfg.bc.policy = PolicyClass::Mlp { hidden: h.split(',').map(|x| x.parse().unwrap()).collect() };
    }
    let seeds: u64 = var("PROBE_SEEDS", 5);
    let first: u64 = var("PROBE_FIRST", 0);
    let (mut b, mut d, mut bcomp, mut dcomp) = (0.0, 0.0, 0.0, 0.0);
    for s in first..first + seeds {
        let r = run_seed(&cfg, s, |_, _, _| {}).unwrap();
        let line: Vec<String> = (0..cfg.rounds)
            .map(|k| {
                format!(
                    "{:.2}/{:.2} ({:.2}/{:.2})",
                    r.bc[k].drive.crashes_per_lap,
                    r.dagger[k].drive.crashes_per_lap,
                    r.bc[k].drive.completion,
                    r.dagger[k].drive.completion
                )
            })
            .collect();
        println!("seed {s}: {}", line.join("  "));
        let l = cfg.rounds - 1;
        b += r.bc[l].drive.crashes_per_lap;
        d += r.dagger[l].drive.crashes_per_lap;
        bcomp += r.bc[l].drive.completion;
        dcomp += r.dagger[l].drive.completion;
    }
    let n = seeds as f64;
    println!("last round mean: BC {:.2} ({:.2})  DAgger {:.2} ({:.2})", b / n, bcomp / n, d / n, dcomp / n);
}
