//! Tile-coded semi-gradient Sarsa on MountainCar-v0, timed, for `bench/tile_sarsa.py`:
//! `tiles:8x8x8` (8 tilings of 8x8 tiles over the scaled 2-d box), α = 0.5/8, ε = 0, γ = 1
//! (`ControlConfig::mountain_car_tiles`, S&B §10.1). Prints one JSON object:
//! `{"episodes", "steps", "seconds", "steps_per_second", "mean_length_last_100"}`.
//!
//! `cargo run --release -p mimic --example tile_sarsa -- [EPISODES [SEED]]` (default 500, 0).

use mimic::algos::common::{ControlConfig, ValueEpisode};
use mimic::algos::sarsa;
use mimic::value::build_q;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let episodes: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(500);
    let seed: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(0);
    let mut env = mimic::envs::make("MountainCar-v0")?;
    let space = env.spec().observation_space.clone();
    let mut q = build_q(&"tiles:8x8x8".parse()?, &space, 3, None)?;
    let cfg = ControlConfig { episodes, seed, ..ControlConfig::mountain_car_tiles() };
    let mut rng = mimic::rng::split(seed, "train:sarsa");
    let t = std::time::Instant::now();
    let log = sarsa::train(&cfg, &mut env, &mut *q, &mut rng, |_: &ValueEpisode| {})?;
    let seconds = t.elapsed().as_secs_f64();
    let tail = &log.lengths[log.lengths.len().saturating_sub(100)..];
    let mean_len = tail.iter().sum::<usize>() as f64 / tail.len().max(1) as f64;
    println!(
        "{}",
        serde_json::json!({
            "impl": "mimic", "episodes": episodes, "steps": log.steps, "seconds": seconds,
            "steps_per_second": log.steps as f64 / seconds, "mean_length_last_100": mean_len,
        })
    );
    Ok(())
}
