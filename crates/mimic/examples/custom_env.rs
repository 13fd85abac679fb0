//! Your own environment through the library: BC, DAgger, DQN and fitted Q-iteration on an env
//! that is not in mimic's registry.
//!
//! `Corridor` is a user's `impl Env + Simulator`: a point on `[-1, 1]` that moves left, stays or
//! moves right by 0.1 each step (actions 0, 1, 2), starts at a seeded position in `[-0.5, 0.5]`,
//! is paid its progress (the change of position) each step and +1 on reaching the right end
//! (terminated). `TimeLimit` cuts an episode
//! at 50 steps (truncated). Its expert reads the true state through the `Simulator` (the
//! privileged-expert pattern) and always moves right.
//!
//! ```sh
//! cargo run --release -p mimic --example custom_env
//! ```
//!
//! prints each learner's mean return over 20 report episodes; `crates/mimic/tests/custom_env.rs`
//! runs this file's `run` and checks that every learner reaches the end on every episode.

use mimic::algos::bc::{self, BcConfig};
use mimic::algos::dagger::{collect_demos, DaggerConfig, DaggerTrainer};
use mimic::algos::dqn::{Dqn, DqnConfig};
use mimic::algos::fqi::{collect_transitions, fitted_q_iteration_fitted, FqiConfig};
use mimic::env::{
    check_action, Action, Env, EnvError, EnvSpec, Policy, Simulator, Snapshot, Space, Step, TimeLimit,
};
use mimic::eval::{evaluate, evaluate_q_network, EpisodeEnd, EvalEpisodes, Evaluation};
use mimic::experts::{Expert, ExpertError};
use mimic::rng::Rng;
use mimic::seeds::{EpisodeSeeds, Purpose};
use mimic::value::fitted_q::RegressorKind;
use rand::Rng as _;

/// The user's environment (see the module docs).
#[derive(Clone, Debug)]
pub struct Corridor {
    spec: EnvSpec,
    state: [f64; 1],
}

impl Corridor {
    /// Steps before `TimeLimit` truncates an episode.
    pub const LIMIT: usize = 50;

    /// A corridor wrapped in its time limit.
    pub fn make() -> TimeLimit<Corridor> {
        let spec = EnvSpec {
            id: "Corridor-v0".into(),
            observation_space: Space::flat_box(vec![-1.0], vec![1.0]),
            action_space: Space::discrete(3),
            max_episode_steps: Some(Self::LIMIT),
            reward_threshold: None,
        };
        TimeLimit::new(Corridor { spec, state: [0.0] }, Self::LIMIT)
    }
}

impl Env for Corridor {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        // The start is a function of the reset seed (mimic's seed scheme passes one per episode).
        let mut rng = mimic::rng::split(seed.unwrap_or(0), "corridor/start");
        self.state[0] = rng.random_range(-0.5..=0.5);
        obs[0] = self.state[0] as f32;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        check_action(&self.spec, action)?;
        let a = action.as_discrete().expect("checked: a Discrete(3) action");
        let before = self.state[0];
        self.state[0] = (before + 0.1 * (a as f64 - 1.0)).clamp(-1.0, 1.0);
        obs[0] = self.state[0] as f32;
        let terminated = self.state[0] >= 1.0 - 1e-9;
        // Progress along the corridor, plus 1 at its end.
        let reward = self.state[0] - before + if terminated { 1.0 } else { 0.0 };
        Ok(Step { reward, terminated, truncated: false })
    }
}

impl Simulator for Corridor {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            env_id: self.spec.id.clone(),
            state: self.state.to_vec(),
            extra: Vec::new(),
            rng: None,
            elapsed_steps: 0,
            started: true,
        }
    }
    fn restore(&mut self, s: &Snapshot) -> Result<(), EnvError> {
        self.state[0] = s.state[0];
        Ok(())
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }
}

/// The privileged expert: it reads the true position from the simulator and moves right.
pub struct GoRight;

impl Expert for GoRight {
    fn label(&mut self, sim: &dyn Simulator, _obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        Ok(Action::Discrete(if sim.state()[0] < 1.0 { 2 } else { 1 }))
    }
    fn name(&self) -> String {
        "go-right".into()
    }
}

/// A behaviour policy for offline data: right with probability 1/2, stay or left with 1/4 each.
pub struct Drift;

impl Policy for Drift {
    fn act(&mut self, _obs: &[f32], rng: &mut Rng) -> Action {
        Action::Discrete(match rng.random_range(0..4) {
            0 => 0,
            1 => 1,
            _ => 2,
        })
    }
    fn name(&self) -> String {
        "drift".into()
    }
}

/// Each learner's mean return on 20 report episodes, and the fraction of those episodes that
/// reached the end: `(name, mean return, reached)`.
pub fn run(seed: u64) -> Vec<(&'static str, f64, f64)> {
    let seeds = EpisodeSeeds::new(seed).expect("a small run seed");
    let report = EvalEpisodes::of(&seeds, Purpose::Report, 20).expect("20 report episodes");
    // Mean return, and the fraction of episodes that reached the end (terminated, not cut by
    // the time limit).
    let summary = |ev: Evaluation| {
        let n = ev.episodes.len() as f64;
        let mean = ev.returns().iter().sum::<f64>() / n;
        (mean, ev.episodes.iter().filter(|e| e.end == EpisodeEnd::Terminated).count() as f64 / n)
    };
    let mut env = Corridor::make();
    let mut out = Vec::new();

    // Behavior cloning on 5 expert episodes.
    let rng = &mut mimic::rng::split(seed, "custom-env/bc");
    let (demos, _) = collect_demos(&mut env, &mut GoRight, 5, seed, None, rng).expect("expert demos");
    let (mut bc_policy, _) = bc::train(&BcConfig::linear(), &demos, None, rng, |_| {}).expect("BC");
    let ev = evaluate(&mut env, &mut bc_policy, report, rng).expect("evaluation");
    let (m, r) = summary(ev);
    out.push(("bc", m, r));

    // DAgger: 4 rounds with the default β schedule (linear decay from β₁ = 1), the expert
    // labelling every state the learner reaches.
    let rng = &mut mimic::rng::split(seed, "custom-env/dagger");
    let cfg = DaggerConfig { rounds: 4, ..DaggerConfig::default() };
    let mut dagger = DaggerTrainer::new(cfg, env.spec(), None, seeds, rng).expect("DAgger");
    while dagger.run_round(&mut env, &mut GoRight).expect("a DAgger round").is_some() {}
    let mut pi = dagger.policy().clone();
    let ev = evaluate(&mut env, &mut pi, report, rng).expect("evaluation");
    let (m, r) = summary(ev);
    out.push(("dagger", m, r));

    // DQN with SB3's semantics on the user's env: a [32] MLP, 50k steps, Adam at 1e-3 (chosen on
    // the tuning seeds 10-14, where every learner reached the end on all 20 report episodes).
    let cfg = DqnConfig {
        total_timesteps: 50_000,
        learning_rate: 1e-3,
        learning_starts: 1_000,
        exploration_fraction: 0.3,
        target_update_interval: 500,
        net_arch: vec![32],
        eval_freq: 0,
        seed,
        ..DqnConfig::default()
    };
    let mut dqn = Dqn::new(cfg, vec![Corridor::make()]).expect("DQN");
    dqn.train(|_| {}).expect("DQN training");
    let ev = evaluate_q_network(&mut env, dqn.q_network(), report).expect("evaluation");
    let (m, r) = summary(ev);
    out.push(("dqn", m, r));

    // Fitted Q-iteration with extra-trees (Ernst et al. 2005's regressor: FqiConfig's defaults,
    // 50 iterations), offline, on 10,000 transitions of a behaviour policy that drifts right
    // (a uniformly random one rarely gets near the end of the corridor, so its data say nothing
    // about it).
    let rng = &mut mimic::rng::split(seed, "custom-env/fqi");
    let data = collect_transitions(&mut env, &mut Drift, 10_000, seed, rng).expect("data");
    let cfg = FqiConfig { seed, regressor: RegressorKind::ExtraTrees, ..FqiConfig::default() };
    let mut q = cfg.fitted_q(env.spec()).expect("a fitted Q-function");
    fitted_q_iteration_fitted(&mut q, &data, &cfg, rng, |_, _| {}).expect("FQI");
    let ev = evaluate_q_network(&mut env, &q, report).expect("evaluation");
    let (m, r) = summary(ev);
    out.push(("fqi", m, r));
    out
}

#[allow(dead_code)] // the test includes this file and calls `run`
fn main() {
    for (name, mean, reached) in run(0) {
        println!(
            "{name:>6}: mean return {mean:7.3}, reached the end in {:.0}% of 20 report episodes",
            100.0 * reached
        );
    }
}
