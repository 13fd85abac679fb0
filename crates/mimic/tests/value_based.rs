//! Known-answer and learning tests for the classical value-based algorithms (TD(0), Monte-Carlo,
//! LSTD(0), Sarsa, Q-learning, Expected Sarsa), on tiny MDPs defined here: a deterministic chain
//! (S&B's random walk when driven by a uniform policy), a two-step MDP for exact targets, the
//! cliff-walking grid of S&B Example 6.6 and a 1-d continuous corridor for linear approximation.

use crate::support;

use mimic::algos::common::{Clock, ControlConfig, ValueEpisode};
use mimic::algos::lstd::{LstdAccumulator, LstdConfig};
use mimic::algos::mc::McConfig;
use mimic::algos::td::TdConfig;
use mimic::algos::{expected_sarsa, lstd, mc, q_learning, sarsa, td, AlgoError};
use mimic::value::{
    build_q, FeatureBuf, FeatureVec, Features, LinearV, OneHot, QFunction, TabularQ, TabularV, ValueFunction,
};
use mimic::env::{Action, Env, EnvError, EnvSpec, Space, Step, TimeLimit};
use mimic::policy::{FnPolicy, RandomPolicy};
use mimic::schedule::ScheduleConfig;

// ------------------------------------------------------------------------------------ test MDPs

fn spec(id: &str, obs: Space, act: Space) -> EnvSpec {
    EnvSpec {
        id: id.into(),
        observation_space: obs,
        action_space: act,
        max_episode_steps: None,
        reward_threshold: None,
    }
}

/// States 0..n in a row, actions 0 = left, 1 = right. Left of 0: terminate with reward 0; right
/// of n−1: terminate with reward 1; other steps reward 0. Deterministic.
struct Chain {
    spec: EnvSpec,
    n: usize,
    start: usize,
    s: usize,
}

impl Chain {
    fn new(n: usize, start: usize) -> Self {
        Self { spec: spec("Chain", Space::discrete(n), Space::discrete(2)), n, start, s: start }
    }
}

impl Env for Chain {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.s = self.start;
        obs[0] = self.s as f32;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        let right = action.as_discrete() == Some(1);
        let (reward, terminated) = match (right, self.s) {
            (false, 0) => (0.0, true),
            (true, s) if s + 1 == self.n => (1.0, true),
            (false, s) => {
                self.s = s - 1;
                (0.0, false)
            }
            (true, s) => {
                self.s = s + 1;
                (0.0, false)
            }
        };
        obs[0] = self.s as f32;
        Ok(Step { reward, terminated, truncated: false })
    }
}

/// S0 --(any action, reward 1)--> S1 --(any action, reward 0)--> terminal.
struct TwoStep {
    spec: EnvSpec,
    s: usize,
}

impl TwoStep {
    fn new() -> Self {
        Self { spec: spec("TwoStep", Space::discrete(2), Space::discrete(2)), s: 0 }
    }
}

impl Env for TwoStep {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.s = 0;
        obs[0] = 0.0;
        Ok(())
    }
    fn step(&mut self, _action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        let step = if self.s == 0 {
            Step { reward: 1.0, terminated: false, truncated: false }
        } else {
            Step { reward: 0.0, terminated: true, truncated: false }
        };
        self.s = 1;
        obs[0] = 1.0;
        Ok(step)
    }
}

/// Sutton & Barto Example 6.6 (Gymnasium CliffWalking-v0 layout): 4x12 grid, start (3,0), goal
/// (3,11), cliff (3,1..=10). Actions 0 up, 1 right, 2 down, 3 left. Reward −1 per step, −100 for
/// stepping into the cliff (back to start, not terminal). Reaching the goal terminates.
struct Cliff {
    spec: EnvSpec,
    pos: (usize, usize),
}

impl Cliff {
    fn new() -> Self {
        Self { spec: spec("Cliff", Space::discrete(48), Space::discrete(4)), pos: (3, 0) }
    }
}

impl Env for Cliff {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.pos = (3, 0);
        obs[0] = 36.0;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        let (r, c) = self.pos;
        self.pos = match action.as_discrete() {
            Some(0) => (r.saturating_sub(1), c),
            Some(1) => (r, (c + 1).min(11)),
            Some(2) => ((r + 1).min(3), c),
            _ => (r, c.saturating_sub(1)),
        };
        let mut reward = -1.0;
        if self.pos.0 == 3 && (1..=10).contains(&self.pos.1) {
            reward = -100.0;
            self.pos = (3, 0);
        }
        obs[0] = (self.pos.0 * 12 + self.pos.1) as f32;
        Ok(Step { reward, terminated: self.pos == (3, 11), truncated: false })
    }
}

/// 1-d corridor x ∈ [0, 1], start 0; action 0 moves −0.1, action 1 moves +0.1 (clipped at 0);
/// reward −1 per step; reaching x ≥ 1 terminates. Optimal: 10 steps right.
struct Corridor {
    spec: EnvSpec,
    x: f64,
}

impl Corridor {
    fn new() -> Self {
        Self { spec: spec("Corridor", Space::flat_box(vec![0.0], vec![1.0]), Space::discrete(2)), x: 0.0 }
    }
}

impl Env for Corridor {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.x = 0.0;
        obs[0] = 0.0;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        let dx = if action.as_discrete() == Some(1) { 0.1 } else { -0.1 };
        self.x = (self.x + dx).clamp(0.0, 1.0);
        // count steps exactly: 10 steps of 0.1 reach 1 up to rounding
        let terminated = self.x >= 1.0 - 1e-9;
        obs[0] = self.x as f32;
        Ok(Step { reward: -1.0, terminated, truncated: false })
    }
}

fn always(a: usize) -> FnPolicy<impl FnMut(&[f32]) -> Action + Send> {
    FnPolicy::new("fixed", move |_: &[f32]| Action::Discrete(a))
}

fn scripted(actions: Vec<usize>) -> FnPolicy<impl FnMut(&[f32]) -> Action + Send> {
    let mut t = 0;
    FnPolicy::new("scripted", move |_: &[f32]| {
        let a = actions[t % actions.len()];
        t += 1;
        Action::Discrete(a)
    })
}

fn rng(seed: u64) -> mimic::rng::Rng {
    mimic::rng::split(seed, "test")
}

fn ignore(_: &ValueEpisode) {}

// ------------------------------------------------------------------------------------ TD(0)

#[test]
fn td0_known_answer_on_deterministic_chain() {
    // Chain 0-1-2, always right, α = 0.5, γ = 1, V = 0.
    // Episode 1: V(0) += .5(0 + V(1) − V(0)) = 0; V(1) = 0; V(2) += .5(1 − 0) = .5.
    // Episode 2: V(0) = 0; V(1) += .5(0 + .5 − 0) = .25; V(2) += .5(1 − .5) = .75.
    let cfg = TdConfig { episodes: 2, alpha: ScheduleConfig::constant(0.5), ..TdConfig::default() };
    let mut v = TabularV::new(3, 0.0).unwrap();
    let log = td::predict(&cfg, &mut Chain::new(3, 0), &mut always(1), &mut v, &mut rng(0), ignore).unwrap();
    assert_eq!(v.values(), &[0.0, 0.25, 0.75]);
    assert_eq!(log.returns, vec![1.0, 1.0]);
    assert_eq!(log.lengths, vec![3, 3]);
    assert_eq!(log.steps, 6);
}

#[test]
fn td0_bootstraps_through_truncation_not_termination() {
    // Two-step MDP cut after one step: the truncated transition S0 -> S1 must bootstrap V(S1).
    let cfg =
        TdConfig { episodes: 1, alpha: ScheduleConfig::constant(0.5), gamma: 0.9, ..TdConfig::default() };
    let mut v = TabularV::new(2, 0.0).unwrap();
    v.params_mut()[1] = 10.0;
    let mut env = TimeLimit::new(TwoStep::new(), 1);
    td::predict(&cfg, &mut env, &mut always(0), &mut v, &mut rng(0), ignore).unwrap();
    assert!((v.values()[0] - 0.5 * (1.0 + 0.9 * 10.0)).abs() < 1e-12);
    // Not truncated: the terminal transition S1 -> end uses target R = 0, no bootstrap.
    let mut v = TabularV::new(2, 0.0).unwrap();
    v.params_mut()[1] = 10.0;
    td::predict(&cfg, &mut TwoStep::new(), &mut always(0), &mut v, &mut rng(0), ignore).unwrap();
    assert!((v.values()[1] - (10.0 + 0.5 * (0.0 - 10.0))).abs() < 1e-12);
}

/// S&B Example 6.2's random walk: Chain of 5 from the middle under a uniform policy; the true
/// values are 1/6, ..., 5/6.
fn random_walk_error(v: &[f64]) -> f64 {
    let rms: f64 = v.iter().enumerate().map(|(i, x)| (x - (i + 1) as f64 / 6.0).powi(2)).sum();
    (rms / 5.0).sqrt()
}

#[test]
fn td0_learns_random_walk_values() {
    // Learning test, seed 1: α = 0.05 over 1000 episodes; S&B Figure 6.2 shows the RMS error
    // of TD with α = 0.05 under 0.1 after 100 episodes and falling; 0.08 leaves room for noise.
    let cfg = TdConfig { episodes: 1000, alpha: ScheduleConfig::constant(0.05), ..TdConfig::default() };
    let mut v = TabularV::new(5, 0.5).unwrap();
    let mut policy = RandomPolicy::new(Space::discrete(2));
    td::predict(&cfg, &mut Chain::new(5, 2), &mut policy, &mut v, &mut rng(1), ignore).unwrap();
    let err = random_walk_error(v.values());
    assert!(err < 0.08, "RMS error {err}: {:?}", v.values());
}

// ------------------------------------------------------------------------------------ Monte-Carlo

#[test]
fn mc_first_and_every_visit_known_answer() {
    // Chain 0-1-2 from 1, actions L R R R: states 1, 0, 1, 2; rewards 0, 0, 0, 1; γ = 0.9.
    // Returns: G_3 = 1, G_2 = 0.9, G_1 = 0.81, G_0 = 0.729.
    // First visit: V(1) = G_0, V(0) = G_1, V(2) = G_3. Every visit: V(1) = (G_0 + G_2) / 2.
    let run = |first_visit: bool| {
        let cfg = McConfig { episodes: 1, gamma: 0.9, first_visit, ..McConfig::default() };
        let mut v = TabularV::new(3, 0.0).unwrap();
        let mut policy = scripted(vec![0, 1, 1, 1]);
        mc::predict(&cfg, &mut Chain::new(3, 1), &mut policy, &mut v, &mut rng(0), ignore).unwrap();
        v.values().to_vec()
    };
    let first = run(true);
    assert!((first[1] - 0.729).abs() < 1e-12 && (first[0] - 0.81).abs() < 1e-12);
    assert_eq!(first[2], 1.0);
    let every = run(false);
    assert!((every[1] - (0.729 + 0.9) / 2.0).abs() < 1e-12, "{every:?}");
    assert!((every[0] - 0.81).abs() < 1e-12 && every[2] == 1.0);
}

#[test]
fn mc_constant_alpha_and_truncated_episodes() {
    // Constant α = 0.5: V(2) moves halfway to its return 1 each episode.
    let cfg = McConfig { episodes: 2, alpha: Some(ScheduleConfig::constant(0.5)), ..McConfig::default() };
    let mut v = TabularV::new(3, 0.0).unwrap();
    mc::predict(&cfg, &mut Chain::new(3, 0), &mut always(1), &mut v, &mut rng(0), ignore).unwrap();
    assert_eq!(v.values(), &[0.75, 0.75, 0.75]);
    // Truncated episodes have no complete return: nothing is learned, and they are reported.
    let mut v = TabularV::new(3, 0.0).unwrap();
    let mut env = TimeLimit::new(Chain::new(3, 0), 2);
    let mut seen = Vec::new();
    mc::predict(&cfg, &mut env, &mut always(1), &mut v, &mut rng(0), |s| seen.push(*s)).unwrap();
    assert_eq!(v.values(), &[0.0, 0.0, 0.0]);
    assert!(seen.iter().all(|s| !s.terminated && s.length == 2));
    // Sample averages need a Discrete observation space.
    let err = mc::predict(
        &McConfig::default(),
        &mut Corridor::new(),
        &mut always(1),
        &mut TabularV::new(1, 0.0).unwrap(),
        &mut rng(0),
        ignore,
    )
    .unwrap_err();
    assert!(err.to_string().contains("needs a Discrete observation space"), "{err}");
}

#[test]
fn mc_sample_average_learns_random_walk_values() {
    // Learning test, seed 2: sample averages of 2000 episodes; each state is visited in most
    // episodes, so the standard error of each mean is about 0.01; 0.03 is a safe bound.
    let cfg = McConfig { episodes: 2000, ..McConfig::default() };
    let mut v = TabularV::new(5, 0.0).unwrap();
    let mut policy = RandomPolicy::new(Space::discrete(2));
    mc::predict(&cfg, &mut Chain::new(5, 2), &mut policy, &mut v, &mut rng(2), ignore).unwrap();
    let err = random_walk_error(v.values());
    assert!(err < 0.03, "RMS error {err}: {:?}", v.values());
}

// ------------------------------------------------------------------------------------ LSTD(0)

#[test]
fn lstd_accumulator_known_answer_and_truncation() {
    // S0 -> S1 (reward 0, truncated: keeps γφ'), S1 -> end (reward 1, terminated).
    // A = [[1, −γ], [0, 1]], b = [0, 1] -> w = [γ, 1].
    let gamma = 0.9;
    let f = OneHot::new(2).unwrap();
    let (mut b0, mut b1) = (FeatureBuf::new(), FeatureBuf::new());
    let mut acc = LstdAccumulator::new(2, gamma).unwrap();
    acc.add(f.eval(&[0.0], &mut b0).unwrap(), 0.0, f.eval(&[1.0], &mut b1).unwrap(), false);
    acc.add(f.eval(&[1.0], &mut b0).unwrap(), 1.0, f.eval(&[0.0], &mut b1).unwrap(), true);
    let w = acc.solve(0.0).unwrap();
    assert!((w[0] - gamma).abs() < 1e-12 && (w[1] - 1.0).abs() < 1e-12, "{w:?}");
    // Had the first transition been terminal, S0 would be worth 0.
    let mut acc = LstdAccumulator::new(2, gamma).unwrap();
    acc.add(f.eval(&[0.0], &mut b0).unwrap(), 0.0, f.eval(&[1.0], &mut b1).unwrap(), true);
    acc.add(f.eval(&[1.0], &mut b0).unwrap(), 1.0, f.eval(&[0.0], &mut b1).unwrap(), true);
    assert_eq!(acc.solve(0.0).unwrap()[0], 0.0);
    // Dense features give the same answer as sparse ones.
    let mut acc = LstdAccumulator::new(2, gamma).unwrap();
    acc.add(FeatureVec::Dense(&[1.0, 0.0]), 0.0, FeatureVec::Dense(&[0.0, 1.0]), false);
    acc.add(FeatureVec::Dense(&[0.0, 1.0]), 1.0, FeatureVec::Dense(&[1.0, 0.0]), true);
    assert_eq!(acc.solve(0.0).unwrap(), w);
    // A never-seen feature makes A singular.
    let acc = LstdAccumulator::new(3, gamma).unwrap();
    assert!(matches!(acc.solve(0.0), Err(AlgoError::Singular(_))));
    assert_eq!(acc.solve(1.0).unwrap(), vec![0.0; 3]);
}

#[test]
fn lstd_known_answer_on_chain_and_random_walk() {
    // Deterministic chain 0-1-2, always right, γ = 0.9: V = (0.81, 0.9, 1) exactly.
    let cfg = LstdConfig { episodes: 3, gamma: 0.9, ridge: 0.0, ..LstdConfig::default() };
    let f = OneHot::new(3).unwrap();
    let (w, log) =
        lstd::predict(&cfg, &mut Chain::new(3, 0), &mut always(1), &f, &mut rng(0), ignore).unwrap();
    for (got, want) in w.iter().zip([0.81, 0.9, 1.0]) {
        assert!((got - want).abs() < 1e-12, "{w:?}");
    }
    assert_eq!(log.steps, 9);
    // Learning test, seed 3: tabular LSTD is the certainty-equivalence estimate; with 1000
    // random-walk episodes it is within 0.03 RMS of the true values.
    let cfg = LstdConfig { episodes: 1000, ..LstdConfig::default() };
    let f = OneHot::new(5).unwrap();
    let mut policy = RandomPolicy::new(Space::discrete(2));
    let (w, _) = lstd::predict(&cfg, &mut Chain::new(5, 2), &mut policy, &f, &mut rng(3), ignore).unwrap();
    assert!(random_walk_error(&w) < 0.03, "{w:?}");
    // The weights plug into a LinearV.
    let mut v = LinearV::new(Box::new(f));
    v.params_mut().copy_from_slice(&w);
    assert_eq!(v.value(&[4.0]).unwrap(), w[4]);
}

// ------------------------------------------------------------------------------------ control: exact targets

fn two_step_q() -> TabularQ {
    // Q(S0, ·) = (0, 0), Q(S1, ·) = (1, 3)
    let mut q = TabularQ::new(2, 2, 0.0).unwrap();
    q.params_mut()[2..].copy_from_slice(&[1.0, 3.0]);
    q
}

fn control(episodes: usize, alpha: f64, eps: f64, gamma: f64) -> ControlConfig {
    ControlConfig {
        episodes,
        gamma,
        alpha: ScheduleConfig::constant(alpha),
        epsilon: ScheduleConfig::constant(eps),
        ..ControlConfig::default()
    }
}

#[test]
fn q_learning_target_bootstraps_on_truncation_only() {
    let (alpha, gamma) = (0.5, 0.9);
    // Truncated after S0 -> S1: target 1 + γ max(1, 3).
    let mut q = two_step_q();
    let mut env = TimeLimit::new(TwoStep::new(), 1);
    q_learning::train(&control(1, alpha, 0.0, gamma), &mut env, &mut q, &mut rng(0), ignore).unwrap();
    assert!((q.q(&[0.0], 0).unwrap() - alpha * (1.0 + gamma * 3.0)).abs() < 1e-12);
    // Full episode: S1's greedy action 1 terminates with reward 0: Q(S1,1) = 3 + α(0 − 3).
    let mut q = two_step_q();
    q_learning::train(&control(1, alpha, 0.0, gamma), &mut TwoStep::new(), &mut q, &mut rng(0), ignore)
        .unwrap();
    assert!((q.q(&[0.0], 0).unwrap() - alpha * (1.0 + gamma * 3.0)).abs() < 1e-12);
    assert_eq!(q.q(&[1.0], 1).unwrap(), 1.5);
    assert_eq!(q.q(&[1.0], 0).unwrap(), 1.0);
}

#[test]
fn sarsa_target_uses_next_action() {
    let (alpha, gamma) = (0.5, 0.9);
    // ε = 0: A' is greedy at S1 (action 1): target 1 + γ Q(S1, 1), truncation bootstraps.
    let mut q = two_step_q();
    let mut env = TimeLimit::new(TwoStep::new(), 1);
    sarsa::train(&control(1, alpha, 0.0, gamma), &mut env, &mut q, &mut rng(0), ignore).unwrap();
    assert!((q.q(&[0.0], 0).unwrap() - alpha * (1.0 + gamma * 3.0)).abs() < 1e-12);
    // Terminal transition: target R = 0.
    let mut q = two_step_q();
    sarsa::train(&control(1, alpha, 0.0, gamma), &mut TwoStep::new(), &mut q, &mut rng(0), ignore).unwrap();
    assert_eq!(q.q(&[1.0], 1).unwrap(), 1.5);
    // ε = 1: A' is uniform; the target is 1 + γ Q(S1, A') for whichever A' was drawn, so Q(S0,A)
    // is one of α(1 + γ·1), α(1 + γ·3), and over seeds both occur.
    let mut seen = [false; 2];
    for seed in 0..20 {
        let mut q = two_step_q();
        let mut env = TimeLimit::new(TwoStep::new(), 1);
        sarsa::train(&control(1, alpha, 1.0, gamma), &mut env, &mut q, &mut rng(seed), ignore).unwrap();
        let row: f64 = q.row(0).unwrap().iter().sum();
        let k = [1.0, 3.0].iter().position(|x| (row - alpha * (1.0 + gamma * x)).abs() < 1e-12);
        seen[k.expect("target must use Q(S1, A') of an action")] = true;
    }
    assert_eq!(seen, [true, true]);
}

#[test]
fn expected_sarsa_target_is_the_epsilon_greedy_expectation() {
    // ε = 0.5 over 2 actions at S1 = (1, 3): Σ π Q = 0.5·mean(1,3) + 0.5·3 = 2.5, whatever A was.
    let (alpha, gamma, eps) = (0.5, 0.9, 0.5);
    assert_eq!(expected_sarsa::epsilon_greedy_expectation(&[1.0, 3.0], eps), 2.5);
    for seed in 0..5 {
        let mut q = two_step_q();
        let mut env = TimeLimit::new(TwoStep::new(), 1);
        expected_sarsa::train(&control(1, alpha, eps, gamma), &mut env, &mut q, &mut rng(seed), ignore)
            .unwrap();
        let row: f64 = q.row(0).unwrap().iter().sum();
        assert!((row - alpha * (1.0 + gamma * 2.5)).abs() < 1e-12, "seed {seed}: {row}");
    }
    // Ties: the greedy action is the lowest index, so (2, 2) has expectation 2.
    assert_eq!(
        expected_sarsa::epsilon_greedy_expectation(&[2.0, 2.0, 0.0], 0.3),
        0.3 * 4.0 / 3.0 + 0.7 * 2.0
    );
}

// ------------------------------------------------------------------------------------ control: learning

type Train = fn(
    &ControlConfig,
    &mut dyn Env,
    &mut dyn QFunction,
    &mut mimic::rng::Rng,
    fn(&ValueEpisode),
) -> Result<mimic::algos::common::TrainLog, AlgoError>;

fn run_cliff(train: Train, seed: u64) -> (f64, f64, TabularQ) {
    let cfg = ControlConfig::cliff_walking();
    let mut q = TabularQ::new(48, 4, 0.0).unwrap();
    let log = train(&cfg, &mut Cliff::new(), &mut q, &mut rng(seed), ignore).unwrap();
    assert_eq!(log.returns.len(), 500);
    let online = log.returns[400..].iter().sum::<f64>() / 100.0;
    let mut env = TimeLimit::new(Cliff::new(), 100);
    let (greedy, _, _) = support::greedy(&mut env, &mut q, 0);
    (online, greedy, q)
}

fn q_train(
    c: &ControlConfig,
    e: &mut dyn Env,
    q: &mut dyn QFunction,
    r: &mut mimic::rng::Rng,
    f: fn(&ValueEpisode),
) -> Result<mimic::algos::common::TrainLog, AlgoError> {
    q_learning::train(c, e, q, r, f)
}
fn s_train(
    c: &ControlConfig,
    e: &mut dyn Env,
    q: &mut dyn QFunction,
    r: &mut mimic::rng::Rng,
    f: fn(&ValueEpisode),
) -> Result<mimic::algos::common::TrainLog, AlgoError> {
    sarsa::train(c, e, q, r, f)
}
fn e_train(
    c: &ControlConfig,
    e: &mut dyn Env,
    q: &mut dyn QFunction,
    r: &mut mimic::rng::Rng,
    f: fn(&ValueEpisode),
) -> Result<mimic::algos::common::TrainLog, AlgoError> {
    expected_sarsa::train(c, e, q, r, f)
}

#[test]
fn cliff_walking_example_6_6() {
    // S&B Example 6.6 (α = 0.5, ε = 0.1, 500 episodes), seed 4. Q-learning learns the optimal
    // path along the cliff (greedy return −13) but, exploring, falls off more often, so its online
    // return is worse than Sarsa's, which learns a safer path (greedy return −15 or −17).
    // S&B Figure 6.4: online returns about −25 (Sarsa) and −50 (Q-learning).
    let (q_online, q_greedy, _) = run_cliff(q_train, 4);
    let (s_online, s_greedy, _) = run_cliff(s_train, 4);
    let (e_online, e_greedy, _) = run_cliff(e_train, 4);
    assert_eq!(q_greedy, -13.0, "Q-learning's greedy path is optimal");
    assert!(s_greedy == -15.0 || s_greedy == -17.0, "Sarsa's greedy path is safe: {s_greedy}");
    assert!(e_greedy >= -17.0, "Expected Sarsa reaches the goal: {e_greedy}");
    assert!(s_online > q_online + 10.0, "online: Sarsa {s_online}, Q-learning {q_online}");
    assert!(e_online > q_online + 10.0, "online: Expected Sarsa {e_online}, Q-learning {q_online}");
}

#[test]
fn same_seed_same_run() {
    let (a_online, _, a) = run_cliff(q_train, 5);
    let (b_online, _, b) = run_cliff(q_train, 5);
    let (c_online, _, c) = run_cliff(q_train, 6);
    assert_eq!(a.params(), b.params());
    assert_eq!(a_online, b_online);
    assert!(a.params() != c.params() || a_online != c_online);
}

#[test]
fn linear_semi_gradient_sarsa_and_q_learning_on_corridor() {
    // Learning test, seed 7: tile-coded linear Q (4 tilings of 10 tiles) on the corridor, ε = 0.1,
    // α = 0.1/4 per tiling, γ = 1, 200 episodes. The greedy policy must walk right in 10 steps
    // (the optimum; zero initial values are optimistic for −1 rewards, so exploration is ample).
    let space = Space::flat_box(vec![0.0], vec![1.0]);
    for train in [q_train as Train, s_train, e_train] {
        let mut q = build_q(&"tiles:4x10".parse().unwrap(), &space, 2, None).unwrap();
        let cfg = ControlConfig { episodes: 200, gamma: 1.0, ..control(200, 0.1 / 4.0, 0.1, 1.0) };
        let log = train(&cfg, &mut Corridor::new(), &mut *q, &mut rng(7), ignore).unwrap();
        let mut env = TimeLimit::new(Corridor::new(), 100);
        let (ret, len, _) = support::greedy(&mut env, &mut *q, 0);
        assert_eq!((ret, len), (-10.0, 10), "{}: last returns {:?}", q.name(), &log.returns[190..]);
    }
}

#[test]
fn schedules_drive_alpha_and_epsilon() {
    // Linear ε over episodes from 1 to 0 in 10 episodes: the callback sees the rates.
    let cfg = ControlConfig {
        episodes: 12,
        epsilon: "linear:1.0:0.0:10".parse().unwrap(),
        alpha: "exp:0.5:0.5:0.1".parse().unwrap(),
        clock: Clock::Episodes,
        ..ControlConfig::cliff_walking()
    };
    let mut q = TabularQ::new(48, 4, 0.0).unwrap();
    let mut seen = Vec::new();
    let mut env = TimeLimit::new(Cliff::new(), 50);
    q_learning::train(&cfg, &mut env, &mut q, &mut rng(0), |s| seen.push((s.epsilon, s.alpha))).unwrap();
    assert_eq!(seen.len(), 12);
    assert_eq!(seen[0], (1.0, 0.5));
    // episode 1: ε = 1 − 1/10, α = 0.5 · 0.5; episode 5: ε = 0.5, α = max(0.5^6, 0.1) = 0.1
    assert!((seen[1].0 - 0.9).abs() < 1e-12 && seen[1].1 == 0.25);
    assert_eq!(seen[5], (0.5, 0.1));
    assert_eq!(seen[10].0, 0.0);
    assert_eq!(seen[11], (0.0, 0.1));
}

#[test]
fn config_serde_and_errors() {
    let cfg: ControlConfig = serde_json::from_str(
        r#"{"episodes": 10, "gamma": 1.0, "epsilon": "linear:1.0:0.05:1000", "clock": "episodes"}"#,
    )
    .unwrap();
    assert_eq!(cfg.episodes, 10);
    assert_eq!(cfg.alpha, ScheduleConfig::constant(0.1));
    assert_eq!(cfg.clock, Clock::Episodes);
    assert!(serde_json::from_str::<ControlConfig>(r#"{"episode": 10}"#).is_err());
    assert!(serde_json::from_str::<TdConfig>(r#"{"alpha": "const:x"}"#).is_err());
    let back: ControlConfig = serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
    // bad γ, wrong action count, ε out of range
    let mut q = TabularQ::new(48, 4, 0.0).unwrap();
    let bad = ControlConfig { gamma: 1.5, ..ControlConfig::default() };
    let err = q_learning::train(&bad, &mut Cliff::new(), &mut q, &mut rng(0), ignore).unwrap_err();
    assert!(err.to_string().contains("gamma = 1.5"), "{err}");
    let mut q3 = TabularQ::new(48, 3, 0.0).unwrap();
    let err =
        sarsa::train(&ControlConfig::default(), &mut Cliff::new(), &mut q3, &mut rng(0), ignore).unwrap_err();
    assert!(err.to_string().contains("has 4 actions but the Q function has 3"), "{err}");
    let bad = ControlConfig { epsilon: ScheduleConfig::constant(2.0), ..ControlConfig::default() };
    let err = expected_sarsa::train(&bad, &mut Cliff::new(), &mut q, &mut rng(0), ignore).unwrap_err();
    assert!(err.to_string().contains("epsilon schedule gave 2"), "{err}");
    // a Q function built for another observation space
    let mut small = TabularQ::new(5, 4, 0.0).unwrap();
    let err =
        q_learning::train(&ControlConfig::default(), &mut Cliff::new(), &mut small, &mut rng(0), ignore)
            .unwrap_err();
    assert!(err.to_string().contains("not a state index in 0..5"), "{err}");
}

// ------------------------------------------------------------------------------ episode seeds

/// An env that records the seed of every reset (the house rule: training episodes take their
/// seeds from `mimic::seeds`' Train range).
struct SeedRecorder<E> {
    inner: E,
    seeds: Vec<Option<u64>>,
}

impl<E: Env> Env for SeedRecorder<E> {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.seeds.push(seed);
        self.inner.reset(seed, obs)
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        self.inner.step(action, obs)
    }
}

/// Every training episode of Sarsa, Q-learning, Expected Sarsa, TD(0), Monte-Carlo and LSTD(0) is reset
/// with the run's Train seed `k` (`seed · 10⁶ + k`), never with `None` or a Select/Report seed.
/// Before, episode 0 was reset with `cfg.seed` itself and the rest with `None`: the first
/// assertion failed on that code (for LSTD(0) until issue 10's last seed change).
#[test]
fn training_episodes_take_train_seeds() {
    use mimic::seeds::{EpisodeSeeds, Purpose};
    let run = 7;
    let expect: Vec<Option<u64>> =
        (0..4).map(|k| Some(EpisodeSeeds::new(run).unwrap().seed(Purpose::Train, k).unwrap())).collect();
    let check = |name: &str, seeds: &[Option<u64>]| {
        assert_eq!(seeds, &expect[..], "{name}");
        for s in seeds {
            assert_eq!(EpisodeSeeds::purpose_of(s.unwrap()), Some(Purpose::Train), "{name}");
        }
    };
    let cfg = ControlConfig { seed: run, ..control(4, 0.1, 0.1, 1.0) };
    type Control = fn(
        &ControlConfig,
        &mut dyn Env,
        &mut dyn QFunction,
        &mut mimic::rng::Rng,
        fn(&ValueEpisode),
    ) -> Result<mimic::algos::common::TrainLog, AlgoError>;
    let algos: [(&str, Control); 3] = [
        ("sarsa", |c, e, q, r, f| sarsa::train(c, e, q, r, f)),
        ("q_learning", |c, e, q, r, f| q_learning::train(c, e, q, r, f)),
        ("expected_sarsa", |c, e, q, r, f| expected_sarsa::train(c, e, q, r, f)),
    ];
    for (name, train) in algos {
        let mut env = SeedRecorder { inner: Chain::new(3, 1), seeds: Vec::new() };
        let mut q = TabularQ::new(3, 2, 0.0).unwrap();
        train(&cfg, &mut env, &mut q, &mut rng(0), ignore).unwrap();
        check(name, &env.seeds);
    }
    let mut env = SeedRecorder { inner: Chain::new(3, 1), seeds: Vec::new() };
    let td_cfg = TdConfig { episodes: 4, seed: run, ..TdConfig::default() };
    td::predict(&td_cfg, &mut env, &mut always(1), &mut TabularV::new(3, 0.0).unwrap(), &mut rng(0), ignore)
        .unwrap();
    check("td", &env.seeds);
    let mut env = SeedRecorder { inner: Chain::new(3, 1), seeds: Vec::new() };
    let mc_cfg = McConfig { episodes: 4, seed: run, ..McConfig::default() };
    mc::predict(&mc_cfg, &mut env, &mut always(1), &mut TabularV::new(3, 0.0).unwrap(), &mut rng(0), ignore)
        .unwrap();
    check("mc", &env.seeds);
    let mut env = SeedRecorder { inner: Chain::new(3, 1), seeds: Vec::new() };
    let lstd_cfg = LstdConfig { episodes: 4, seed: run, ..LstdConfig::default() };
    lstd::predict(&lstd_cfg, &mut env, &mut always(1), &OneHot::new(3).unwrap(), &mut rng(0), ignore)
        .unwrap();
    check("lstd", &env.seeds);
    // A run seed outside the scheme is a config error naming the field, not a wrapped seed.
    let bad = ControlConfig { seed: 1_000_000_000_000, ..control(1, 0.1, 0.1, 1.0) };
    let mut env = Chain::new(3, 1);
    let e = sarsa::train(&bad, &mut env, &mut TabularQ::new(3, 2, 0.0).unwrap(), &mut rng(0), ignore)
        .unwrap_err()
        .to_string();
    assert!(e.contains("seed"), "{e}");
}
