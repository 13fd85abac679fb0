//! Speed of the classical value-based algorithms: tabular Q-learning updates/s on
//! FrozenLake8x8-v1 and tile-coded semi-gradient Sarsa steps/s on MountainCar-v0 (one update per
//! environment step, so steps/s = updates/s). Each iteration trains from zero weights with fixed
//! seeds, so every iteration takes the same steps; the throughput counts them (measured once
//! before timing). `cargo bench -p mimic --bench value`; `bench/tile_sarsa.py` compares the tile
//! coded Sarsa with the same algorithm in NumPy.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mimic::algos::common::{ControlConfig, ValueEpisode};
use mimic::algos::{q_learning, sarsa};
use mimic::value::{build_q, TabularQ};
use mimic::envs::make;

fn ignore(_: &ValueEpisode) {}

fn tabular_q_learning(c: &mut Criterion) {
    // ControlConfig::default(): α = 0.1, ε = 0.1, γ = 0.99; 200 episodes of at most 200 steps.
    let cfg = ControlConfig { episodes: 200, ..ControlConfig::default() };
    let mut env = make("FrozenLake8x8-v1").unwrap();
    let run = |env: &mut Box<dyn mimic::env::Simulator>| {
        let mut q = TabularQ::new(64, 4, 0.0).unwrap();
        q_learning::train(&cfg, env, &mut q, &mut mimic::rng::split(0, "bench"), ignore).unwrap().steps
    };
    let steps = run(&mut env);
    let mut g = c.benchmark_group("value");
    g.throughput(Throughput::Elements(steps));
    g.bench_function("q_learning_tabular/FrozenLake8x8-v1", |b| b.iter(|| run(&mut env)));
    g.finish();
}

fn tile_sarsa(c: &mut Criterion) {
    // S&B §10.1: tiles:8x8x8, α = 0.5/8, ε = 0, γ = 1; 50 episodes from zero weights.
    let cfg = ControlConfig { episodes: 50, ..ControlConfig::mountain_car_tiles() };
    let mut env = make("MountainCar-v0").unwrap();
    let space = env.spec().observation_space.clone();
    let spec = "tiles:8x8x8".parse().unwrap();
    let run = |env: &mut Box<dyn mimic::env::Simulator>| {
        let mut q = build_q(&spec, &space, 3, None).unwrap();
        sarsa::train(&cfg, env, &mut *q, &mut mimic::rng::split(0, "bench"), ignore).unwrap().steps
    };
    let steps = run(&mut env);
    let mut g = c.benchmark_group("value");
    g.throughput(Throughput::Elements(steps));
    g.bench_function("sarsa_tiles8x8x8/MountainCar-v0", |b| b.iter(|| run(&mut env)));
    g.finish();
}

criterion_group!(benches, tabular_q_learning, tile_sarsa);
criterion_main!(benches);
