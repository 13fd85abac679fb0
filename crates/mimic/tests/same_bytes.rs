//! Same seed, same bytes (issue 10 §2.11): every safetensors file mimic writes is a function of the
//! run's seed and inputs alone.
//!
//! The safetensors crate takes its metadata as a `HashMap`, whose iteration order differs from one
//! map to the next even inside one process (std's `RandomState` changes its keys per map); before
//! the fix, two BC runs with one seed wrote `policy.safetensors` files whose metadata keys came in
//! a different order. Each writer here runs several times: with two or more metadata keys in hash
//! order, eight identical outputs in a row would happen by chance with probability ≤ 2⁻⁷.

use mimic::algos::bc::{self, BcConfig, Demos};
use mimic::algos::dqn::{Dqn, DqnConfig};
use mimic::nn::{Loss, OptimizerConfig};
use mimic::value::weights::weights_bytes;
use mimic::value::{build_q, FeatureSpec};
use mimic::env::{Action, Env};
use mimic::rng::split;

const RUNS: usize = 8;

fn all_equal(name: &str, outputs: &[Vec<u8>]) {
    for (k, o) in outputs.iter().enumerate().skip(1) {
        assert!(o == &outputs[0], "{name}: run {k} wrote different bytes than run 0 with the same seed");
    }
}

#[test]
fn bc_policies_are_byte_identical_for_one_seed() {
    let env = mimic::envs::make("CartPole-v1").unwrap();
    let mut demos = Demos::for_spec(env.spec());
    for i in 0..40 {
        let x = i as f32 / 40.0 - 0.5;
        demos.push(&[x, 0.0, -x, 0.1], &Action::Discrete(usize::from(x > 0.0))).unwrap();
    }
    let cfg = BcConfig { epochs: 3, ..BcConfig::cartpole() };
    let outputs: Vec<Vec<u8>> = (0..RUNS)
        .map(|_| {
            let (p, _) = bc::train(&cfg, &demos, None, &mut split(4, "bc"), |_| {}).unwrap();
            p.to_safetensors().unwrap()
        })
        .collect();
    all_equal("policy.safetensors", &outputs);
}

#[test]
fn dqn_model_best_and_checkpoint_are_byte_identical_for_one_seed() {
    let cfg = DqnConfig {
        total_timesteps: 300,
        learning_starts: 50,
        buffer_size: 200,
        batch_size: 8,
        net_arch: vec![8],
        loss: Loss::Mse,
        optimizer: OptimizerConfig::Sgd {},
        eval_freq: 100,
        n_eval_episodes: 1,
        log_interval: 1000,
        seed: 2,
        ..DqnConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let mut files: Vec<[Vec<u8>; 3]> = Vec::new();
    for k in 0..3 {
        let mut dqn = Dqn::new(cfg.clone(), vec![mimic::envs::make("CartPole-v1").unwrap()]).unwrap();
        dqn.set_eval_env(Box::new(mimic::envs::make("CartPole-v1").unwrap()));
        dqn.train(|_| {}).unwrap();
        let (model, best) = (dir.path().join(format!("model{k}")), dir.path().join(format!("best{k}")));
        dqn.save_network(&model).unwrap();
        assert!(dqn.save_best_network(&best).unwrap(), "the run evaluated at least once");
        files.push([
            std::fs::read(&model).unwrap(),
            std::fs::read(&best).unwrap(),
            dqn.checkpoint().unwrap(),
        ]);
    }
    for (i, name) in ["model.safetensors", "best.safetensors", "checkpoint.safetensors"].iter().enumerate() {
        all_equal(name, &files.iter().map(|f| f[i].clone()).collect::<Vec<_>>());
    }
}

#[test]
fn value_weights_are_byte_identical() {
    let env = mimic::envs::make("FrozenLake-v1").unwrap();
    let outputs: Vec<Vec<u8>> = (0..RUNS)
        .map(|_| {
            let mut q = build_q(&FeatureSpec::Tabular, &env.spec().observation_space, 4, None).unwrap();
            q.update(&[3.0], 2, 1.0, 0.5).unwrap();
            weights_bytes(&*q, &FeatureSpec::Tabular, None, env.spec(), "q-learning").unwrap()
        })
        .collect();
    all_equal("weights.safetensors", &outputs);
}
