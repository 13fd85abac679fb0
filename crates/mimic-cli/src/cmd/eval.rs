//! `mimic eval --run DIR`: evaluate the policy a run folder holds, whatever made it.
//!
//! The run's `run.toml` names the algorithm (`RunInfo.algo`); each kind of run has its own loader
//! and evaluator. Value-based runs (`sarsa`, `q-learning`, `expected-sarsa`) act greedily in their
//! learned Q function. Other kinds (dqn, bc, dagger, ...) are added here as arms of the match.

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::output::RunDir;

/// Arguments of `mimic eval`.
#[derive(clap::Args)]
pub struct Args {
    /// The run folder (made by `mimic train ... --out DIR`).
    #[arg(long)]
    run: PathBuf,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of the first episode's reset; episode k resets with seed + k. Default: the run's seed
    /// + 1000000 (episodes not seen in training).
    #[arg(long)]
    seed: Option<u64>,
    /// Expert demonstrations: also report the mean log-likelihood log π̂(a*|s) of their actions
    /// (the imitation reward) and the disagreement (BC and DAgger runs).
    #[arg(long)]
    demos: Option<PathBuf>,
    /// dqn/fqi/online-q runs: which network, `final` (model.safetensors) or `best` (DQN's best
    /// periodic evaluation, best.safetensors).
    #[arg(long, default_value = "final", value_parser = ["final", "best"])]
    model: String,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// The run kinds `mimic eval` knows.
const KNOWN: &str = "sarsa, q-learning, expected-sarsa, bc, dagger, dqn, fqi, online-q";

pub fn run(args: Args) -> Result<()> {
    let dir = RunDir::open(&args.run)?;
    let info = dir.info()?;
    let seed = args.seed.unwrap_or(info.seed.wrapping_add(1_000_000));
    match info.algo.as_str() {
        a if super::train::value::Method::from_name(a).is_some() => {
            let r = super::train::value::evaluate(
                &info,
                &super::train::value::EvalArgs { run: &dir, episodes: args.episodes, seed },
            )?;
            if args.json {
                return super::print_json(&r);
            }
            r.print();
            Ok(())
        }
        "dqn" | "fqi" | "online-q" => {
            let file = if args.model == "best" { "best.safetensors" } else { "model.safetensors" };
            let r = super::train::dqn::eval_run(dir.root(), &info.env, file, args.episodes, seed)?;
            if args.json {
                return super::print_json(&r);
            }
            println!(
                "{} run on {} ({} network): greedy return {:.2} ± {:.2} over {} episodes",
                info.algo, info.env, args.model, r.mean_return, r.std_return, r.episodes
            );
            Ok(())
        }
        "bc" | "dagger" => {
            let r = super::imitate::eval_run(dir.root(), &info.env, args.episodes, seed, args.demos.as_deref())?;
            if args.json {
                return super::print_json(&r);
            }
            println!(
                "{} run on {}: return {:.2} ± {:.2} over {} episodes",
                info.algo, info.env, r.mean_return, r.std_return, args.episodes
            );
            if let (Some(ll), Some(d)) = (r.mean_log_likelihood, r.disagreement) {
                println!("on the demonstrations: mean log π̂(a*|s) = {ll:.4}, disagreement {d:.4}");
            }
            Ok(())
        }
        other => bail!(
            "run {} was made by '{other}', which `mimic eval` cannot evaluate; it evaluates runs of: {KNOWN}",
            args.run.display()
        ),
    }
}
