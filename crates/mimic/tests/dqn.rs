//! DQN family: known answers on a small chain MDP, TD-target semantics, determinism, resume, and
//! bad input.
//!
//! The chain: states 0..N−1 (a `Discrete(N)` observation, one-hot encoded by the networks), actions
//! left/right; moving right from N−2 enters the terminal state N−1 with reward 1, every other reward
//! is 0; left at 0 stays. A time limit truncates episodes after `limit` steps. Its optimal values
//! are known in closed form: `Q*(s, right) = γ^(N−2−s)`, `Q*(s, left) = γ · V*(max(s−1, 0))` with
//! `V*(s) = γ^(N−2−s)`. Truncation must not change them (the MDP has no time limit; a learner that
//! stopped bootstrapping at truncation would learn smaller values near the start).

use mimic::algos::dqn::{td_target, Dqn, DqnConfig, DqnError, DqnEvent};
use mimic::algos::fqi::{collect_transitions, fitted_q_iteration, FqiConfig};
use mimic::algos::online_q::{online_q_iteration, OnlineQConfig};
use mimic::nn::{load_net, Loss, OptimizerConfig, QNetwork};
use mimic::nn::FitConfig;
use mimic::env::{Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Space, Step};
use mimic::policy::RandomPolicy;

const N: usize = 5;
const GAMMA: f32 = 0.9;

#[derive(Clone)]
struct Chain {
    spec: EnvSpec,
    pos: usize,
    t: usize,
    limit: usize,
    nan_after: Option<usize>,
    total: usize,
    state: [f64; 1],
    /// The seed argument of every reset.
    resets: Vec<Option<u64>>,
}

impl Chain {
    fn new(limit: usize) -> Self {
        let spec = EnvSpec {
            id: "Chain-v0".into(),
            observation_space: Space::discrete(N),
            action_space: Space::discrete(2),
            max_episode_steps: Some(limit),
            reward_threshold: None,
        };
        Self { spec, pos: 0, t: 0, limit, nan_after: None, total: 0, state: [0.0], resets: Vec::new() }
    }
}

impl Env for Chain {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.resets.push(seed);
        self.pos = 0;
        self.t = 0;
        obs[0] = 0.0;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        mimic::env::check_action(&self.spec, action)?;
        let right = action.as_discrete() == Some(1);
        self.pos = if right { self.pos + 1 } else { self.pos.saturating_sub(1) };
        self.t += 1;
        self.total += 1;
        self.state[0] = self.pos as f64;
        obs[0] = self.pos as f32;
        let terminated = self.pos == N - 1;
        let mut reward = if terminated { 1.0 } else { 0.0 };
        if self.nan_after.is_some_and(|k| self.total > k) {
            reward = f64::NAN;
        }
        Ok(Step { reward, terminated, truncated: !terminated && self.t >= self.limit })
    }
}

impl Simulator for Chain {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            env_id: self.spec.id.clone(),
            state: vec![self.pos as f64],
            extra: vec![self.total as f64],
            rng: None,
            elapsed_steps: self.t,
            started: true,
        }
    }
    fn restore(&mut self, s: &Snapshot) -> Result<(), EnvError> {
        self.pos = s.state[0] as usize;
        self.total = s.extra[0] as usize;
        self.t = s.elapsed_steps;
        Ok(())
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }
}

fn q_star(s: usize, a: usize) -> f32 {
    let v = |s: usize| GAMMA.powi((N - 2 - s) as i32);
    if a == 1 {
        v(s)
    } else {
        GAMMA * v(s.saturating_sub(1))
    }
}

fn q_table(q: &dyn QNetwork) -> Vec<[f32; 2]> {
    (0..N - 1)
        .map(|s| {
            let mut o = [0.0; 2];
            q.q_values(&[s as f32], &mut o);
            o
        })
        .collect()
}

fn assert_q_star(q: &dyn QNetwork, tol: f32, what: &str) {
    for (s, row) in q_table(q).iter().enumerate() {
        for a in 0..2 {
            assert!(
                (row[a] - q_star(s, a)).abs() < tol,
                "{what}: Q({s},{a}) = {} but Q* = {}; table {:?}",
                row[a],
                q_star(s, a),
                q_table(q)
            );
        }
    }
}

/// A small DQN config on the chain: linear Q on one-hot states, plain SGD (so that the fixed point
/// is reached, not circled as Adam's constant step would), steady exploration.
fn chain_cfg() -> DqnConfig {
    DqnConfig {
        total_timesteps: 6000,
        learning_rate: 0.2,
        buffer_size: 10_000,
        learning_starts: 200,
        batch_size: 32,
        gamma: GAMMA,
        train_freq: 1,
        gradient_steps: 1,
        target_update_interval: 100,
        exploration_fraction: 0.2,
        exploration_final_eps: 0.3,
        net_arch: vec![],
        loss: Loss::Mse,
        optimizer: OptimizerConfig::Sgd {},
        max_grad_norm: None,
        log_interval: 500,
        eval_freq: 0,
        seed: 3,
        ..DqnConfig::default()
    }
}

fn one_thread<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(f)
}

#[test]
fn td_target_bootstraps_through_truncation_but_not_termination() {
    // Ongoing or truncated (terminated = false): r + γ·max Q(s').
    assert_eq!(td_target(0.5, 0.9, false, 2.0), 0.5 + 0.9 * 2.0);
    // Terminated: r only.
    assert_eq!(td_target(0.5, 0.9, true, 2.0), 0.5);
}

#[test]
fn fqi_with_a_linear_head_reaches_q_star_exactly() {
    // A 6-step limit truncates most random episodes: FQI must still reach the untruncated Q*.
    let mut env = Chain::new(6);
    let mut rng = mimic::rng::split(0, "collect");
    let data =
        collect_transitions(&mut env, &mut RandomPolicy::new(Space::discrete(2)), 2000, 0, &mut rng).unwrap();
    assert!(data.truncated.iter().filter(|&&t| t).count() > 50, "the data should hold truncations");
    let cfg = FqiConfig {
        iterations: 12,
        gamma: GAMMA,
        net_arch: None,
        optimizer: OptimizerConfig::Sgd {},
        // Full-batch gradient descent to the exact least-squares fit each iteration.
        fit: FitConfig {
            epochs: 300,
            batch_size: 2000,
            learning_rate: 0.5,
            shuffle: false,
            ..FitConfig::default()
        },
        ..FqiConfig::default()
    };
    let mut q = cfg.q_network(&env.spec().clone(), &mut rng).unwrap();
    let its = fitted_q_iteration(&mut q, &data, &cfg, &mut rng, |_| {}).unwrap();
    assert_eq!(its.len(), 12);
    // Values are exact after N + 1 backups on this deterministic chain; the residual then vanishes.
    assert!(its.last().unwrap().max_target_change < 1e-4, "{:?}", its.last());
    assert_q_star(&q, 1e-4, "FQI");
}

#[test]
fn dqn_with_a_linear_head_learns_q_star() {
    let mut dqn = Dqn::new(chain_cfg(), vec![Chain::new(6)]).unwrap();
    let mut truncations = 0;
    dqn.train(|e| {
        if let DqnEvent::Episode(ep) = e {
            truncations += (!ep.terminated) as usize;
        }
    })
    .unwrap();
    assert!(truncations > 20, "episodes should be truncated often ({truncations})");
    assert_eq!(dqn.timesteps(), 6000); // train_freq 1: no rollout passes the end
                                       // Tolerance: SGD on sampled minibatches settles within a few 1e-3 of the fixed point.
    assert_q_star(dqn.q_network(), 0.02, "DQN");
    let eval = dqn.evaluate(&mut Chain::new(6), 3, mimic::seeds::Purpose::Report).unwrap();
    assert_eq!(eval.returns, vec![1.0; 3]);
    assert_eq!(eval.lengths, vec![(N - 1) as u64; 3]);
}

#[test]
fn double_dqn_and_vector_envs_also_learn_q_star() {
    let cfg = DqnConfig {
        double_dqn: true,
        n_envs: 3,
        total_timesteps: 9000,
        target_update_interval: 300,
        ..chain_cfg()
    };
    let mut dqn = Dqn::new(cfg, vec![Chain::new(6), Chain::new(6), Chain::new(6)]).unwrap();
    dqn.train(|_| {}).unwrap();
    assert_q_star(dqn.q_network(), 0.03, "double DQN, 3 envs");
}

#[test]
fn online_q_iteration_learns_q_star_on_the_chain() {
    let cfg = OnlineQConfig {
        total_timesteps: 20_000,
        learning_rate: 0.1,
        gamma: GAMMA,
        net_arch: None,
        exploration_final_eps: 0.5,
        exploration_fraction: 0.1,
        ..OnlineQConfig::default()
    };
    let q = online_q_iteration(&mut Chain::new(6), &cfg, |_| {}).unwrap();
    // Tolerance: single-sample SGD with a constant step jitters around Q* by about α·|TD error|.
    assert_q_star(&q, 0.05, "online Q-iteration");
}

/// Online Q-iteration's first reset is the run's training episode 0 (`mimic::seeds`), later ones
/// continue the env's generator; before, it was reset with the run seed itself (seed 7 → 7, which
/// is run seed 0's training episode 7).
#[test]
fn online_q_iteration_resets_with_the_run_s_first_training_seed() {
    use mimic::seeds::{EpisodeSeeds, Purpose};
    let cfg = OnlineQConfig { total_timesteps: 40, seed: 7, net_arch: None, ..OnlineQConfig::default() };
    let mut env = Chain::new(6);
    online_q_iteration(&mut env, &cfg, |_| {}).unwrap();
    assert_eq!(env.resets[0], Some(EpisodeSeeds::new(7).unwrap().seed(Purpose::Train, 0).unwrap()));
    assert!(env.resets.len() > 1 && env.resets[1..].iter().all(|s| s.is_none()), "{:?}", env.resets);
    let bad = OnlineQConfig { seed: mimic::seeds::MAX_RUN_SEED, ..cfg };
    let e = online_q_iteration(&mut Chain::new(6), &bad, |_| {}).err().unwrap().to_string();
    assert!(e.contains("seed"), "{e}");
}

fn run_mlp(seed: u64, steps: u64) -> (Vec<f32>, Vec<f32>, Vec<(u64, f64)>) {
    let cfg = DqnConfig {
        net_arch: vec![16],
        optimizer: OptimizerConfig::adam(),
        learning_rate: 1e-3,
        loss: Loss::Huber,
        max_grad_norm: Some(10.0),
        seed,
        total_timesteps: steps,
        ..chain_cfg()
    };
    let mut dqn = Dqn::new(cfg, vec![Chain::new(6)]).unwrap();
    let mut eps = Vec::new();
    dqn.train(|e| {
        if let DqnEvent::Episode(ep) = e {
            eps.push((ep.timestep, ep.ret));
        }
    })
    .unwrap();
    use mimic::nn::Model;
    (dqn.q_network().model().params().to_vec(), dqn.target_model().params().to_vec(), eps)
}

#[test]
fn same_seed_gives_bit_identical_runs_on_one_thread() {
    let (a, b) = one_thread(|| (run_mlp(7, 1500), run_mlp(7, 1500)));
    assert_eq!(
        a.0.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        b.0.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    let c = one_thread(|| run_mlp(8, 1500));
    assert_ne!(a.0, c.0, "another seed gives another run");
}

#[test]
fn resume_equals_uninterrupted() {
    one_thread(|| {
        let full = run_mlp(11, 1500);
        let cfg = DqnConfig {
            net_arch: vec![16],
            optimizer: OptimizerConfig::adam(),
            learning_rate: 1e-3,
            loss: Loss::Huber,
            max_grad_norm: Some(10.0),
            seed: 11,
            total_timesteps: 1500,
            ..chain_cfg()
        };
        let mut eps = Vec::new();
        let mut first = Dqn::new(cfg, vec![Chain::new(6)]).unwrap();
        // Stop at an odd step, mid-episode and mid-training-round.
        first
            .train_until(733, |e| {
                if let DqnEvent::Episode(ep) = e {
                    eps.push((ep.timestep, ep.ret));
                }
            })
            .unwrap();
        let bytes = first.checkpoint().unwrap();
        drop(first);
        let mut second = Dqn::resume(&bytes, vec![Chain::new(6)]).unwrap();
        assert_eq!(second.timesteps(), 733);
        second
            .train(|e| {
                if let DqnEvent::Episode(ep) = e {
                    eps.push((ep.timestep, ep.ret));
                }
            })
            .unwrap();
        use mimic::nn::Model;
        assert_eq!(second.q_network().model().params(), &full.0[..]);
        assert_eq!(second.target_model().params(), &full.1[..]);
        assert_eq!(eps, full.2);
    });
}

#[test]
fn saved_network_is_self_describing_and_loads() {
    let mut dqn = Dqn::new(DqnConfig { total_timesteps: 400, ..chain_cfg() }, vec![Chain::new(6)]).unwrap();
    dqn.train(|_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.safetensors");
    dqn.save_network(&path).unwrap();
    let loaded = load_net(&path).unwrap();
    loaded.check_env(dqn.env_spec()).unwrap();
    assert_eq!(loaded.header.env_id.as_deref(), Some("Chain-v0"));
    assert_eq!(loaded.header.algorithm.as_deref(), Some("dqn"));
    use mimic::nn::Model;
    assert_eq!(loaded.model.params(), dqn.q_network().model().params());
    std::fs::write(&path, b"not a network").unwrap();
    let e = load_net(&path).unwrap_err().to_string();
    assert!(e.contains("safetensors"), "{e}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let e = DqnConfig::preset("zo", "CartPole-v1").unwrap_err().to_string();
    assert!(e.contains("'zo'") && e.contains("zoo, cleanrl, sb3"), "{e}");
    let e = DqnConfig::preset("zoo", "Pendulum-v1").unwrap_err().to_string();
    assert!(e.contains("Pendulum-v1") && e.contains("CartPole-v1"), "{e}");
    let z = DqnConfig::preset("zoo", "CartPole-v1").unwrap();
    assert_eq!(z, DqnConfig::cartpole_zoo());
    let o = z
        .with_overrides(&[
            ("learning_rate".into(), "1e-3".into()),
            ("net_arch".into(), "[32]".into()),
            ("optimizer".into(), "rmsprop".into()),
        ])
        .unwrap();
    assert_eq!((o.learning_rate, o.net_arch.clone(), o.optimizer.name()), (1e-3, vec![32], "rmsprop"));
    let e = z.with_overrides(&[("learning_rat".into(), "1".into())]).unwrap_err().to_string();
    assert!(e.contains("'learning_rat'") && e.contains("learning_rate") && e.contains("buffer_size"), "{e}");
    let e = z.with_overrides(&[("gamma".into(), "2".into())]).unwrap_err().to_string();
    assert!(e.contains("gamma"), "{e}");
    let e = z.with_overrides(&[("batch_size".into(), "many".into())]).unwrap_err().to_string();
    assert!(e.contains("batch_size"), "{e}");

    // A continuous action space says which algorithms fit.
    let mut cont = Chain::new(6);
    cont.spec.action_space = Space::flat_box(vec![-1.0], vec![1.0]);
    let e = Dqn::new(chain_cfg(), vec![cont]).err().unwrap().to_string();
    assert!(e.contains("Discrete") && e.contains("Box") && e.contains("bc"), "{e}");

    // Corrupted and mismatched checkpoints.
    let dqn = Dqn::new(chain_cfg(), vec![Chain::new(6)]).unwrap();
    let bytes = dqn.checkpoint().unwrap();
    let e = Dqn::resume(&bytes[..bytes.len() - 10], vec![Chain::new(6)]).err().unwrap().to_string();
    assert!(e.contains("checkpoint"), "{e}");
    let mut other = Chain::new(6);
    other.spec.id = "Other-v0".into();
    let e = Dqn::resume(&bytes, vec![other]).err().unwrap().to_string();
    assert!(e.contains("Chain-v0") && e.contains("Other-v0"), "{e}");
    let e = Dqn::resume(&bytes, vec![Chain::new(6), Chain::new(6)]).err().unwrap().to_string();
    assert!(e.contains("copies"), "{e}");
}

#[test]
fn nan_loss_stops_the_run_and_keeps_the_last_checkpoint() {
    let mut env = Chain::new(6);
    env.nan_after = Some(1000);
    let mut dqn = Dqn::new(chain_cfg(), vec![env]).unwrap();
    dqn.train_until(900, |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dqn.save_checkpoint(dir.path()).unwrap();
    let saved = std::fs::read(&path).unwrap();
    let err = dqn.train(|_| {}).unwrap_err();
    assert!(matches!(err, DqnError::NonFinite { .. }), "{err}");
    assert!(err.to_string().contains("not finite"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), saved);
    let mut env = Chain::new(6);
    env.nan_after = Some(1000);
    assert_eq!(Dqn::resume(&saved, vec![env]).unwrap().timesteps(), 900);
}

/// The best periodic evaluation (SB3's EvalCallback `best_model`) is the first evaluation with the
/// highest mean return, its network reproduces that return, and a resumed run keeps the same one.
#[test]
fn best_network_is_the_best_evaluation_and_survives_resume() {
    one_thread(|| {
        let cfg = DqnConfig {
            net_arch: vec![16],
            optimizer: OptimizerConfig::adam(),
            learning_rate: 1e-3,
            loss: Loss::Huber,
            seed: 5,
            total_timesteps: 1500,
            eval_freq: 150,
            n_eval_episodes: 3,
            ..chain_cfg()
        };
        let run = |stop: Option<u64>| {
            let mut evals = Vec::new();
            let mut on = |e: DqnEvent| {
                if let DqnEvent::Eval(ev) = e {
                    evals.push((ev.timestep, ev.mean_return, ev.episodes));
                }
            };
            let mut d = Dqn::new(cfg.clone(), vec![Chain::new(6)]).unwrap();
            d.set_eval_env(Box::new(Chain::new(6)));
            if let Some(t) = stop {
                d.train_until(t, &mut on).unwrap();
                let bytes = d.checkpoint().unwrap();
                d = Dqn::resume(&bytes, vec![Chain::new(6)]).unwrap();
                d.set_eval_env(Box::new(Chain::new(6)));
            }
            d.train(&mut on).unwrap();
            (d, evals)
        };
        let (full, evals) = run(None);
        assert_eq!(evals.len(), 10, "{evals:?}");
        let best = full.best_eval().expect("evaluations ran");
        let top = evals.iter().map(|e| e.1).fold(f64::NEG_INFINITY, f64::max);
        let first_top = evals.iter().find(|e| e.1 == top).unwrap();
        assert_eq!((best.timestep, best.mean_return), (first_top.0, first_top.1));
        // Issue 10 §1: every periodic evaluation (which chooses the best network) ran the run's
        // selection episodes; the reported numbers run its report episodes; the two never meet.
        use mimic::seeds::{EpisodeSeeds, Purpose};
        let seeds = EpisodeSeeds::new(cfg.seed).unwrap();
        let select = mimic::eval::EvalEpisodes::of(&seeds, Purpose::Select, 3).unwrap();
        assert!(evals.iter().all(|e| e.2 == select), "{evals:?}");
        let reported = full.evaluate(&mut Chain::new(6), 3, Purpose::Report).unwrap();
        let select_seeds: Vec<u64> = (0..3).map(|k| select.seed(k)).collect();
        let report_seeds: Vec<u64> = (0..3).map(|k| reported.episodes.seed(k)).collect();
        assert!(select_seeds.iter().all(|s| EpisodeSeeds::purpose_of(*s) == Some(Purpose::Select)));
        assert!(report_seeds.iter().all(|s| EpisodeSeeds::purpose_of(*s) == Some(Purpose::Report)));
        assert!(select_seeds.iter().all(|s| !report_seeds.contains(s)));
        // The best network gives the same return on the same selection episodes.
        let q = full.best_q_network().unwrap();
        let again = mimic::algos::dqn::evaluate_greedy(&q, &mut Chain::new(6), select, 0).unwrap();
        assert_eq!(again.mean_return, best.mean_return);
        let (resumed, _) = run(Some(733));
        assert_eq!(resumed.best_eval(), full.best_eval());
        use mimic::nn::Model;
        assert_eq!(resumed.best_model().unwrap().params(), full.best_model().unwrap().params());
    });
}

/// A device this build cannot run is a config error naming the field and the missing feature,
/// before anything is allocated.
#[cfg(not(feature = "cuda"))]
#[test]
fn a_device_without_its_cargo_feature_is_a_config_error() {
    let cfg = DqnConfig { device: mimic::nn::ComputeDevice::Cuda, ..chain_cfg() };
    let e = Dqn::new(cfg, vec![Chain::new(6)]).err().expect("cuda is not built").to_string();
    assert!(e.contains("device") && e.contains("--features cuda"), "{e}");
}

/// The same for fitted Q-iteration's network, and a linear Q-function on a device is an error
/// that says it runs on the CPU only.
#[cfg(not(feature = "cuda"))]
#[test]
fn fqi_on_a_device_this_build_lacks_is_an_error() {
    let spec = Chain::new(6).spec().clone();
    let cfg = FqiConfig { device: mimic::nn::ComputeDevice::Cuda, ..FqiConfig::default() };
    let e =
        cfg.q_network(&spec, &mut mimic::rng::split(0, "t")).err().expect("cuda is not built").to_string();
    assert!(e.contains("device") && e.contains("--features cuda"), "{e}");
    let cfg =
        FqiConfig { net_arch: None, device: mimic::nn::ComputeDevice::Wgpu, ..FqiConfig::default() };
    let e =
        cfg.q_network(&spec, &mut mimic::rng::split(0, "t")).err().expect("linear is CPU only").to_string();
    assert!(e.contains("device") && e.contains("CPU"), "{e}");
}

/// Issue 28 item 8: `exploration_fraction = 0` is a decay over no part of the run: ε is its final
/// value from step 0 (it was 0/0 = NaN, so ε-greedy never explored), in DQN's schedule and the
/// shared one online Q calls.
#[test]
fn a_zero_exploration_fraction_is_the_final_epsilon_from_the_start() {
    let cfg = DqnConfig { exploration_fraction: 0.0, exploration_final_eps: 0.05, ..chain_cfg() };
    cfg.validate().unwrap();
    for t in [0, 1, 10, cfg.total_timesteps] {
        assert_eq!(cfg.epsilon(t), 0.05, "t = {t}");
    }
    assert_eq!(mimic::algos::q_family::linear_epsilon(1.0, 0.1, 0.0, 0, 100), 0.1);
    // The decay itself is unchanged: half way through a 0.5 fraction, half way from 1 to 0.1.
    assert!((mimic::algos::q_family::linear_epsilon(1.0, 0.1, 0.5, 25, 100) - 0.55).abs() < 1e-12);
}

/// Issue 28 item 8: online Q's config is validated before the env is touched (it never was: a
/// γ of 1.5 or a NaN step size trained), each error naming the field.
#[test]
fn online_q_configs_are_validated_before_the_run() {
    let base = OnlineQConfig { total_timesteps: 40, net_arch: None, ..OnlineQConfig::default() };
    for (bad, field) in [
        (OnlineQConfig { gamma: 1.5, ..base.clone() }, "gamma"),
        (OnlineQConfig { learning_rate: f32::NAN, ..base.clone() }, "learning_rate"),
        (OnlineQConfig { learning_rate: 0.0, ..base.clone() }, "learning_rate"),
        (OnlineQConfig { exploration_fraction: -0.1, ..base.clone() }, "exploration_fraction"),
        (OnlineQConfig { exploration_initial_eps: 2.0, ..base.clone() }, "exploration_initial_eps"),
        (OnlineQConfig { total_timesteps: 0, ..base.clone() }, "total_timesteps"),
        (OnlineQConfig { net_arch: Some(vec![8, 0]), ..base.clone() }, "net_arch"),
    ] {
        let mut env = Chain::new(6);
        let e = online_q_iteration(&mut env, &bad, |_| {})
            .err()
            .unwrap_or_else(|| panic!("{field} accepted"))
            .to_string();
        assert!(e.contains(field), "{field}: {e}");
        assert!(env.resets.is_empty(), "{field}: the env was reset before the config was checked");
        let e = base.with_overrides(&[(field.to_string(), "-7".to_string())]);
        if field != "net_arch" {
            assert!(e.is_err(), "{field}=-7 accepted by with_overrides");
        }
    }
}
