//! `mimic demo`: the main job on built-in defaults.

use anyhow::{Context, Result};

/// Arguments of `mimic demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment (must have a heuristic expert).
    #[arg(long, default_value = "CartPole-v1")]
    env: String,
    /// Evaluation episodes per policy.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(args: Args) -> Result<()> {
    let mut env = super::make_env(&args.env)?;
    let space = env.spec().action_space.clone();
    println!("{:<12} {:>10} {:>10} {:>10}", "policy", "episodes", "return", "± std");
    for name in ["random", "heuristic"] {
        let mut policy = super::rollout::build_policy(name, &args.env, &space)?;
        let mut rng = mimic::rng::split(args.seed, "policy");
        let trajs = mimic::eval::rollouts(&mut *env, &mut *policy, args.episodes, args.seed, &mut rng)?;
        let s = mimic::eval::ReturnStats::from_trajectories(&trajs).context("no episodes")?;
        println!("{:<12} {:>10} {:>10.1} {:>10.1}", name, s.episodes, s.mean_return, s.std_return);
    }
    Ok(())
}
