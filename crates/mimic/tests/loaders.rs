//! Every loader returns `Ok` or `Err` on corrupted input, never panics (issue 10 §2.4).
//!
//! A deterministic mutation test: for each file format mimic reads, a valid file is written, then
//! mutated a few hundred times with a fixed seed (one-bit flips anywhere in the file, and
//! truncations to a random length), and each mutant is loaded inside `catch_unwind`. A panic fails
//! the test with the mutation that caused it. The counts (mutations, errors) are printed; run with
//! `--nocapture` to see them. `fuzz/` has cargo-fuzz targets for the same loaders (open-ended
//! search); this test is the part that runs in the normal suite.
//!
//! Before the fix, 5 of 150 one-bit flips of a Parquet file panicked inside the parquet crate
//! (`rle.rs: index out of bounds`); `parquet_single_file` catches that.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use mimic::algos::dqn::{Dqn, DqnConfig};
use mimic::nn::{load_net, save_net, Loss, NetHeader, NetKind, ObsEncoder, OptimizerConfig};
use mimic::policy::{LearnedPolicy, PolicyClass};
use mimic::value::weights::{load_weights, weights_bytes};
use mimic::value::{build_q, FeatureSpec};
use mimic::data::{read_dataset, write_dataset, Dataset, DatasetMeta};
use mimic::env::Env;
use mimic::eval::rollouts;
use mimic::policy::RandomPolicy;
use mimic::rng::{split, Rng};
use rand::Rng as _;

/// Mutations per loader: `FLIPS` one-bit flips and `CUTS` truncations.
const FLIPS: usize = 250;
const CUTS: usize = 50;

/// The mutants of `bytes`: bit flips at uniform positions, then truncations to uniform lengths.
fn mutants(bytes: &[u8], rng: &mut Rng) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::with_capacity(FLIPS + CUTS);
    for _ in 0..FLIPS {
        let (i, bit) = (rng.random_range(0..bytes.len()), rng.random_range(0..8u32));
        let mut m = bytes.to_vec();
        m[i] ^= 1 << bit;
        out.push((format!("flip byte {i} bit {bit}"), m));
    }
    for _ in 0..CUTS {
        let n = rng.random_range(0..bytes.len());
        out.push((format!("cut to {n} bytes"), bytes[..n].to_vec()));
    }
    out
}

/// Load every mutant of `file`'s bytes at `file` with `load`; assert no panic and that every error
/// names `file`'s folder or one above it (a Minari dataset names its `data/` folder); return
/// (mutations, errors).
fn check_loader(
    name: &str,
    file: &Path,
    load: impl Fn(&Path) -> Result<(), String>,
) -> (usize, usize, usize) {
    check_loader_naming(name, file, file.parent().unwrap(), load)
}

fn check_loader_naming(
    name: &str,
    file: &Path,
    named: &Path,
    load: impl Fn(&Path) -> Result<(), String>,
) -> (usize, usize, usize) {
    let good = std::fs::read(file).unwrap();
    assert_eq!(load(file), Ok(()), "{name}: the unmutated file must load");
    let mut rng = split(10, name);
    // `caught`: mutants whose decoder panicked and were turned into errors at the loader boundary;
    // each of these panicked before the fix.
    let (mut total, mut errors, mut caught) = (0, 0, 0);
    for (what, bytes) in mutants(&good, &mut rng) {
        std::fs::write(file, &bytes).unwrap();
        match catch_unwind(AssertUnwindSafe(|| load(file))) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                errors += 1;
                // The error names the file (or the folder that holds it).
                let named = named.display().to_string();
                assert!(e.contains(&named), "{name}, {what}: the error does not name the file: {e}");
                if e.contains("the decoder failed") {
                    caught += 1;
                }
            }
            Err(_) => panic!("{name}: loading a mutant ({what}) panicked"),
        }
        total += 1;
    }
    std::fs::write(file, &good).unwrap();
    println!(
        "{name}: {total} mutations, {errors} errors ({caught} of them decoder panics caught), {} loaded",
        total - errors
    );
    (total, errors, caught)
}

fn cartpole_dataset(episodes: usize) -> Dataset {
    let mut env = mimic::envs::make("CartPole-v1").unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let trajs = rollouts(&mut *env, &mut policy, episodes, 0, &mut split(0, "policy")).unwrap();
    Dataset::new(DatasetMeta::new("cartpole/random-v0", env.spec()).with_algorithm("random"), trajs).unwrap()
}

fn frozen_lake_dataset() -> Dataset {
    let mut env = mimic::envs::make("FrozenLake-v1").unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let trajs = rollouts(&mut *env, &mut policy, 4, 0, &mut split(0, "policy")).unwrap();
    Dataset::new(DatasetMeta::new("frozenlake/random-v0", env.spec()), trajs).unwrap()
}

fn read(p: &Path) -> Result<(), String> {
    read_dataset(p).map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn parquet_single_file() {
    let dir = tempfile::tempdir().unwrap();
    let (mut total, mut errors, mut caught) = (0, 0, 0);
    for (name, ds) in
        [("parquet (CartPole)", cartpole_dataset(3)), ("parquet (FrozenLake)", frozen_lake_dataset())]
    {
        let file = dir.path().join("d.parquet");
        write_dataset(&file, &ds, true).unwrap();
        let (t, e, c) = check_loader(name, &file, read);
        total += t;
        errors += e;
        caught += c;
    }
    // Many mutants load (a flip inside a float is not corruption the format can detect); a test
    // where nothing fails to load would not be exercising the reader.
    assert!(errors > total / 4, "{errors} of {total}");
    // Some flips make the parquet crate's decoder panic (it did on 5 of 150 flips in the issue):
    // this test would have failed on them before the loader caught them.
    assert!(caught > 0, "no decoder panic was provoked in {total} mutations");
}

#[test]
fn minari_folder() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    write_dataset(&root, &cartpole_dataset(2), false).unwrap();
    let read_root = |_: &Path| read(&root);
    let data = root.join("data");
    let (t1, e1, _) =
        check_loader_naming("minari part-0.parquet", &data.join("1/part-0.parquet"), &data, read_root);
    let (t2, e2, _) =
        check_loader_naming("minari metadata.json", &data.join("metadata.json"), &data, read_root);
    let (t3, e3, _) =
        check_loader_naming("minari episode metadata.json", &data.join("0/metadata.json"), &data, read_root);
    assert!(e1 > 0 && e2 > 0 && e3 > 0, "{t1}/{e1} {t2}/{e2} {t3}/{e3}");
}

fn cartpole_policy() -> LearnedPolicy {
    let env = mimic::envs::make("CartPole-v1").unwrap();
    let s = env.spec();
    let mut p = LearnedPolicy::new(
        PolicyClass::Mlp { hidden: vec![4] },
        mimic::policy::Loss::CrossEntropy,
        &s.observation_space,
        &s.action_space,
        &mut split(0, "init"),
    )
    .unwrap();
    p.fit_features(&[0.0, 0.1, 0.2, 0.3, 1.0, -1.0, 0.5, 0.0]);
    p
}

/// Load a policy and act once, so that a policy that loads but would panic when used also fails.
fn use_policy(mut p: LearnedPolicy) {
    let obs = vec![0.01f32; p.obs_dim()];
    let _ = mimic::policy::Policy::act(&mut p, &obs, &mut split(0, "act"));
}

#[test]
fn policy_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = cartpole_policy();
    let st = dir.path().join("policy.safetensors");
    std::fs::write(&st, p.to_safetensors().unwrap()).unwrap();
    let (t1, e1, _) = check_loader("policy.safetensors", &st, |f| {
        let bytes = std::fs::read(f).unwrap();
        LearnedPolicy::from_safetensors(&bytes).map(use_policy).map_err(|e| format!("{}: {e}", f.display()))
    });
    let js = dir.path().join("policy.json");
    std::fs::write(&js, p.to_json()).unwrap();
    let (t2, e2, _) = check_loader("policy.json", &js, |f| {
        let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
        LearnedPolicy::from_json(&text).map(use_policy).map_err(|e| format!("{}: {e}", f.display()))
    });
    assert!(e1 > t1 / 10 && e2 > t2 / 10, "{t1}/{e1} {t2}/{e2}");
}

#[test]
fn network_and_weights_files() {
    let dir = tempfile::tempdir().unwrap();
    let env = mimic::envs::make("CartPole-v1").unwrap();
    let spec = mimic::nn::ModelSpec::Mlp(mimic::nn::MlpSpec {
        input: 4,
        hidden: vec![8],
        output: 2,
        activation: mimic::nn::Activation::Relu,
    });
    let model = mimic::nn::AnyModel::new(&spec, &mut split(0, "init")).unwrap();
    let header =
        NetHeader::new(NetKind::QNetwork, spec, ObsEncoder::Identity { dim: 4 }).with_env(env.spec());
    let net = dir.path().join("model.safetensors");
    save_net(&net, &header, &model).unwrap();
    let (t1, e1, _) = check_loader("model.safetensors", &net, |f| {
        let l = load_net(f).map_err(|e| e.to_string())?;
        l.check_env(env.spec()).map_err(|e| format!("{}: {e}", f.display()))
    });

    let lake = mimic::envs::make("FrozenLake-v1").unwrap();
    let mut q = build_q(&FeatureSpec::Tabular, &lake.spec().observation_space, 4, None).unwrap();
    q.update(&[3.0], 2, 1.0, 0.5).unwrap();
    let w = dir.path().join("weights.safetensors");
    std::fs::write(&w, weights_bytes(&*q, &FeatureSpec::Tabular, None, lake.spec(), "q-learning").unwrap())
        .unwrap();
    let (t2, e2, _) = check_loader("weights.safetensors", &w, |f| {
        let mut s = load_weights(f, lake.spec()).map_err(|e| e.to_string())?;
        s.q.greedy(&[3.0]).map(|_| ()).map_err(|e| format!("{}: {e}", f.display()))
    });
    assert!(e1 > t1 / 10 && e2 > t2 / 10, "{t1}/{e1} {t2}/{e2}");
}

#[test]
fn dqn_checkpoint_with_replay_buffer() {
    let cfg = DqnConfig {
        total_timesteps: 120,
        learning_starts: 50,
        buffer_size: 100,
        batch_size: 8,
        net_arch: vec![8],
        loss: Loss::Mse,
        optimizer: OptimizerConfig::Sgd {},
        eval_freq: 0,
        log_interval: 1000,
        seed: 1,
        ..DqnConfig::default()
    };
    let mut dqn = Dqn::new(cfg, vec![mimic::envs::make("CartPole-v1").unwrap()]).unwrap();
    dqn.train(|_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dqn.save_checkpoint(dir.path()).unwrap();
    let (t, e, _) = check_loader("DQN checkpoint.safetensors", &path, |f| {
        let bytes = std::fs::read(f).unwrap();
        Dqn::resume(&bytes, vec![mimic::envs::make("CartPole-v1").unwrap()])
            .map(|_| ())
            .map_err(|e| format!("{}: {e}", f.display()))
    });
    assert!(e > t / 10, "{t}/{e}");
}

#[test]
fn toml_configs() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("config.toml");
    std::fs::write(&f, toml::to_string_pretty(&DqnConfig::default()).unwrap()).unwrap();
    let (t1, e1, _) = check_loader("DQN config.toml", &f, |f| {
        let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
        toml::from_str::<DqnConfig>(&text).map(|_| ()).map_err(|e| format!("{}: {e}", f.display()))
    });
    let b = dir.path().join("bc.toml");
    std::fs::write(&b, toml::to_string_pretty(&mimic::algos::bc::BcConfig::default()).unwrap()).unwrap();
    let (t2, e2, _) = check_loader("BC config.toml", &b, |f| {
        let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
        toml::from_str::<mimic::algos::bc::BcConfig>(&text)
            .map(|_| ())
            .map_err(|e| format!("{}: {e}", f.display()))
    });
    assert!(e1 > t1 / 10 && e2 > t2 / 10, "{t1}/{e1} {t2}/{e2}");
}

#[test]
fn dagger_state() {
    use mimic::algos::dagger::{DaggerConfig, DaggerTrainer};
    let cfg = DaggerConfig {
        rounds: 1,
        min_episodes: 1,
        min_steps: 50,
        eval_episodes: 1,
        bc: mimic::algos::bc::BcConfig { epochs: 2, ..mimic::algos::bc::BcConfig::linear() },
        ..DaggerConfig::cartpole()
    };
    let mut env = mimic::envs::make("CartPole-v1").unwrap();
    let mut expert = mimic::experts::build_expert(&mimic::experts::ExpertSpec::Heuristic, &*env).unwrap();
    let spec = env.spec().clone();
    let mut t = DaggerTrainer::new(
        cfg,
        &spec,
        None,
        mimic::seeds::EpisodeSeeds::new(5).unwrap(),
        &mut split(5, "run"),
    )
    .unwrap();
    t.run_round(&mut *env, &mut *expert).unwrap();
    let dir = tempfile::tempdir().unwrap();
    t.save(dir.path()).unwrap();
    let state = dir.path().join("state.json");
    let (total, errors, _) = check_loader("DAgger state.json", &state, |f| {
        DaggerTrainer::load(f.parent().unwrap()).map(|_| ()).map_err(|e| e.to_string())
    });
    assert!(errors > total / 10, "{total}/{errors}");
}
