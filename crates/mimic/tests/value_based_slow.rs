//! Learning results of the classical value-based algorithms, 5 seeds each. The MountainCar
//! tile-coding claim (S&B §10.1) runs in the README's test command; the Fourier sweep runs only
//! with `cargo test --release -- --ignored` (`#[ignore]`d in the default suite). `cargo run --release -p mimic --example
//! value_seeds` prints the same numbers as a table (docs/value-based.md).


use mimic::algos::common::{ControlConfig, TrainLog, ValueEpisode};
use mimic::algos::{q_learning, sarsa};
use mimic::value::{build_q, BoundsSpec, FeatureSpec};
use mimic::schedule::ScheduleConfig;

/// Train with the generators `mimic train` uses (reset seed = seed, exploration
/// `split(seed, "train:ALGO")`), so each seed is reproducible from the CLI.
fn train(
    env: &str,
    algo: &str,
    approx: &str,
    bounds: Option<&str>,
    cfg: &ControlConfig,
    seed: u64,
) -> TrainLog {
    let mut env = mimic::envs::make(env).unwrap();
    let spec: FeatureSpec = approx.parse().unwrap();
    let bounds: Option<BoundsSpec> = bounds.map(|b| b.parse().unwrap());
    let n = env.spec().action_space.n().unwrap();
    let mut q = build_q(&spec, &env.spec().observation_space, n, bounds.as_ref()).unwrap();
    let cfg = ControlConfig { seed, ..cfg.clone() };
    let mut rng = mimic::rng::split(seed, &format!("train:{algo}"));
    let ignore = |_: &ValueEpisode| {};
    match algo {
        "sarsa" => sarsa::train(&cfg, &mut env, &mut *q, &mut rng, ignore).unwrap(),
        _ => q_learning::train(&cfg, &mut env, &mut *q, &mut rng, ignore).unwrap(),
    }
}

/// Mean episode length of the last 100 episodes, per seed 0..5.
fn last_100_lengths(
    env: &str,
    algo: &str,
    approx: &str,
    bounds: Option<&str>,
    cfg: &ControlConfig,
) -> Vec<f64> {
    (0..5)
        .map(|seed| {
            let log = train(env, algo, approx, bounds, cfg, seed);
            let tail = &log.lengths[log.lengths.len() - 100..];
            tail.iter().sum::<usize>() as f64 / 100.0
        })
        .collect()
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[test]
fn mountain_car_tile_coded_sarsa_over_five_seeds() {
    // S&B §10.1: semi-gradient Sarsa, 8 tilings of 8x8 tiles, α = 0.1/8 (0.1 spread over the 8
    // active tiles), ε = 0, γ = 1, 500 episodes of MountainCar-v0 (200-step time limit). The goal:
    // the mean episode length of the last 100 episodes under 200 steps (every episode of an
    // untrained agent times out at 200), on each of seeds 0-4. Measured: 144.0 ± 1.6 (per seed
    // 144.9, 146.2, 142.7, 141.9, 144.5); the bound 170 is far above that and far below 200.
    let cfg =
        ControlConfig { alpha: ScheduleConfig::constant(0.1 / 8.0), ..ControlConfig::mountain_car_tiles() };
    let lengths = last_100_lengths("MountainCar-v0", "sarsa", "tiles:8x8x8", None, &cfg);
    eprintln!("tile-coded Sarsa, α = 0.1/8: {lengths:?}");
    assert!(lengths.iter().all(|&l| l < 170.0), "{lengths:?}");
    assert!(mean(&lengths) < 200.0);
    // S&B's α = 0.5/8 learns faster: measured 120.5 ± 5.3.
    let lengths = last_100_lengths(
        "MountainCar-v0",
        "sarsa",
        "tiles:8x8x8",
        None,
        &ControlConfig::mountain_car_tiles(),
    );
    eprintln!("tile-coded Sarsa, α = 0.5/8: {lengths:?}");
    assert!(lengths.iter().all(|&l| l < 150.0), "{lengths:?}");
}

#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn fourier_q_learning_on_mountain_car_and_cartpole_over_five_seeds() {
    // Q-learning with the order-5 Fourier basis (36 features per action) on MountainCar-v0,
    // α = 0.003, ε = 0 (optimistic zero values), γ = 1, 500 episodes. Measured: 133.3 ± 8.4
    // (per seed 129.4, 129.6, 127.4, 150.1, 130.0); bound 175 per seed.
    let cfg = ControlConfig { alpha: ScheduleConfig::constant(0.003), ..ControlConfig::mountain_car_tiles() };
    let lengths = last_100_lengths("MountainCar-v0", "q-learning", "fourier:5", None, &cfg);
    eprintln!("Fourier Q-learning on MountainCar: {lengths:?}");
    assert!(lengths.iter().all(|&l| l < 175.0), "{lengths:?}");
    // CartPole-v1, order-2 Fourier basis over bounds x ∈ the space's, ẋ ∈ [−3, 3], θ ∈ the
    // space's, θ̇ ∈ [−3.5, 3.5]; α = 0.003, ε = 0.1, γ = 0.99, 500 episodes. Measured: every
    // one of the last 100 episodes of every seed reaches the 500-step limit, even while
    // exploring; bound 450 per seed.
    let cfg = ControlConfig {
        gamma: 0.99,
        alpha: ScheduleConfig::constant(0.003),
        epsilon: ScheduleConfig::constant(0.1),
        ..ControlConfig::default()
    };
    let lengths = last_100_lengths("CartPole-v1", "q-learning", "fourier:2", Some("_,-3:3,_,-3.5:3.5"), &cfg);
    eprintln!("Fourier Q-learning on CartPole: {lengths:?}");
    assert!(lengths.iter().all(|&l| l > 450.0), "{lengths:?}");
}
