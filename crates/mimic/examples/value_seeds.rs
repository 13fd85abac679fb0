//! The slow-tier learning results of the classical value-based algorithms, over 5 seeds:
//! mean ± std (population, over seeds) of the mean episode length and return of the last 100
//! of 500 episodes.
//!
//! 1. MountainCar-v0, semi-gradient Sarsa with `tiles:8x8x8` (8 tilings of 8x8 tiles), α = 0.1/8,
//!    ε = 0, γ = 1 (S&B §10.1; zero initial values are optimistic for −1 rewards);
//! 2. the same with S&B's α = 0.5/8 (`ControlConfig::mountain_car_tiles`);
//! 3. MountainCar-v0, Q-learning with the order-5 Fourier basis, α = 0.003, ε = 0, γ = 1;
//! 4. CartPole-v1, Q-learning with the order-2 Fourier basis over bounds `_,-3:3,_,-3.5:3.5`,
//!    α = 0.003, ε = 0.1, γ = 0.99.
//!
//! Each run uses the generators `mimic train` uses (episode k reset with the run's training seed
//! seed·10⁶ + k, exploration `split(seed, "train:ALGO")`), so `mimic train sarsa --env MountainCar-v0 --approx tiles:8x8x8
//! --set alpha=const:0.0125 --episodes 500 --seed K` reproduces seed K of row 1 exactly.
//!
//! `cargo run --release -p mimic --example value_seeds` (prints one line per setting, then JSON).

use mimic::algos::common::{ControlConfig, TrainLog, ValueEpisode};
use mimic::algos::{q_learning, sarsa};
use mimic::value::{build_q, BoundsSpec, FeatureSpec};
use mimic::schedule::ScheduleConfig;

struct Setting {
    name: &'static str,
    env: &'static str,
    algo: &'static str,
    approx: &'static str,
    bounds: Option<&'static str>,
    cfg: ControlConfig,
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    (m, (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt())
}

fn run(s: &Setting, seed: u64) -> Result<TrainLog, Box<dyn std::error::Error>> {
    let mut env = mimic::envs::make(s.env)?;
    let spec: FeatureSpec = s.approx.parse()?;
    let bounds: Option<BoundsSpec> = s.bounds.map(str::parse).transpose()?;
    let n_actions = env.spec().action_space.n().ok_or("value-based control needs Discrete actions")?;
    let mut q = build_q(&spec, &env.spec().observation_space, n_actions, bounds.as_ref())?;
    let cfg = ControlConfig { seed, ..s.cfg.clone() };
    let mut rng = mimic::rng::split(seed, &format!("train:{}", s.algo));
    let ignore = |_: &ValueEpisode| {};
    Ok(match s.algo {
        "sarsa" => sarsa::train(&cfg, &mut env, &mut *q, &mut rng, ignore)?,
        _ => q_learning::train(&cfg, &mut env, &mut *q, &mut rng, ignore)?,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mc = ControlConfig::mountain_car_tiles();
    let settings = [
        Setting {
            name: "MountainCar-v0 sarsa tiles:8x8x8 alpha=0.1/8",
            env: "MountainCar-v0",
            algo: "sarsa",
            approx: "tiles:8x8x8",
            bounds: None,
            cfg: ControlConfig { alpha: ScheduleConfig::constant(0.1 / 8.0), ..mc.clone() },
        },
        Setting {
            name: "MountainCar-v0 sarsa tiles:8x8x8 alpha=0.5/8",
            env: "MountainCar-v0",
            algo: "sarsa",
            approx: "tiles:8x8x8",
            bounds: None,
            cfg: mc.clone(),
        },
        Setting {
            name: "MountainCar-v0 q-learning fourier:5 alpha=0.003",
            env: "MountainCar-v0",
            algo: "q-learning",
            approx: "fourier:5",
            bounds: None,
            cfg: ControlConfig { alpha: ScheduleConfig::constant(0.003), ..mc.clone() },
        },
        Setting {
            name: "CartPole-v1 q-learning fourier:2 alpha=0.003 eps=0.1",
            env: "CartPole-v1",
            algo: "q-learning",
            approx: "fourier:2",
            bounds: Some("_,-3:3,_,-3.5:3.5"),
            cfg: ControlConfig {
                gamma: 0.99,
                alpha: ScheduleConfig::constant(0.003),
                epsilon: ScheduleConfig::constant(0.1),
                ..ControlConfig::default()
            },
        },
    ];
    let mut rows = Vec::new();
    for s in &settings {
        let (mut lengths, mut returns) = (Vec::new(), Vec::new());
        let t = std::time::Instant::now();
        let mut steps = 0;
        for seed in 0..5 {
            let log = run(s, seed)?;
            steps += log.steps;
            let tail = log.lengths.len() - 100;
            lengths.push(log.lengths[tail..].iter().sum::<usize>() as f64 / 100.0);
            returns.push(log.returns[tail..].iter().sum::<f64>() / 100.0);
        }
        let secs = t.elapsed().as_secs_f64();
        let (lm, ls) = mean_std(&lengths);
        let (rm, rs) = mean_std(&returns);
        println!(
            "{:<55} last-100 length {lm:7.1} ± {ls:5.1}   return {rm:8.1} ± {rs:5.1}   per seed {lengths:?}   ({steps} steps, {secs:.2} s)",
            s.name
        );
        rows.push(serde_json::json!({
            "setting": s.name, "env": s.env, "algo": s.algo, "approx": s.approx, "bounds": s.bounds,
            "seeds": 5, "episodes": s.cfg.episodes,
            "mean_length_last_100": lm, "std_length_last_100": ls,
            "mean_return_last_100": rm, "std_return_last_100": rs,
            "per_seed_length_last_100": lengths, "steps": steps, "seconds": secs,
        }));
    }
    println!("{}", serde_json::json!({ "results": rows }));
    Ok(())
}
