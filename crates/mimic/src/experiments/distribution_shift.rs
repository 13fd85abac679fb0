//! Distribution shift on the lecture's three-state MDP: a supervised error of `ε` under the
//! expert's distribution costs `εγ/(1−γ)²` in value (Ross & Bagnell 2010; the lecture's slide
//! "Distribution Shift: Example").
//!
//! On [`DistributionShift`] (s0 → s1 with a1, s0 → s2 with a2; s1 pays 1 per step, s2 nothing;
//! both absorbing) the expert is `π*(s0) = a1`, `π*(s1) = π*(s2) = a2` (at s1 and s2 both actions
//! are optimal; the lecture's π̂ takes a2 there, and so does the expert here, so that a2 at s1 is
//! no mistake). The lecture's cloned policy takes a1 at s0 with probability `1 − ε/(1−γ)`.
//!
//! For every `(ε, γ)` of a grid this module computes
//! 1. exactly, the supervised error under the expert's normalised discounted state distribution
//!    `d^{π*}_{s0} = (1−γ) μᵀ (I − γ P_{π*})⁻¹` (solved as a linear system):
//!    `E_{s∼d} E_{a∼π̂(·|s)} 1(a ≠ π*(s))`, which must equal `ε`;
//! 2. exactly, `V^{π̂}(s0)` by policy evaluation (`(I − γ P_π̂) V = r_π̂`), which must equal
//!    `γ/(1−γ) − εγ/(1−γ)²`;
//! 3. both by Monte-Carlo in the environment: the error from states drawn from `d^{π*}_{s0}` by
//!    geometric stopping (stop before step `t` with probability `1−γ`, so `P(stop at t) = (1−γ)γᵗ`),
//!    with a Wilson interval; the value from discounted returns of rollouts truncated after `H`
//!    steps with `γ^H/(1−γ) ≤ truncation_tol`, with a normal interval;
//!
//! and fits real behavior cloning ([`TabularErm`]) on expert demonstrations, to show that its
//! data never contain s2: whatever a learner does there is never corrected by the data.
//!
//! Episode seeds ([`crate::seeds`], run seed = the config's `seed`): the Monte-Carlo estimates
//! are reported numbers, so cell `i` (in [`DistributionShiftConfig::cells`] order) resets its
//! error samples with report episodes `2i·n, …, (2i+1)·n − 1` and its value rollouts with
//! `(2i+1)·n, …, (2i+2)·n − 1` (`n` = `episodes`, [`Purpose::Report`]); BC's expert episodes
//! are training episodes `0..bc_episodes` ([`Purpose::Train`]). The environment's start is
//! deterministic, so the seeds fix the episodes for replay; the draws come from generators
//! split from the seed per cell and estimate.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::{mean_std, solve_dense, wilson_interval, ExperimentError, TabularErm};
use crate::env::dp::{evaluate_deterministic, policy_evaluation, value_iteration, DpConfig};
use crate::env::{Action, Env};
use crate::envs::toytext::DistributionShift;
use crate::rng::split;
use crate::seeds::{EpisodeSeeds, Purpose};

/// Settings of the distribution-shift experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistributionShiftConfig {
    /// Grid of supervised errors `ε` (each in `(0, 1)`). Cells with `ε > 1 − γ` are skipped: the
    /// lecture's π̂ is a distribution only for `ε ≤ 1 − γ`. Default: 0.001 to 0.1.
    pub epsilons: Vec<f64>,
    /// Grid of discount factors `γ` (each in `(0, 1)`). Default: 0.5 to 0.99.
    pub gammas: Vec<f64>,
    /// Monte-Carlo samples per cell, for each of the two estimates. Default 2000.
    pub episodes: usize,
    /// Normal quantile of the confidence intervals. Default 2.576 (two-sided 99%).
    pub z: f64,
    /// Value rollouts run `H` steps with `γ^H / (1−γ) ≤ truncation_tol` (the largest return
    /// ignored). Default 1e-9.
    pub truncation_tol: f64,
    /// Expert episodes for the real BC fit. Default 20.
    pub bc_episodes: usize,
    /// Steps per expert episode for BC. Default 100 (`DistributionShift-v0`'s time limit).
    pub bc_horizon: usize,
    /// Run seed (below 10¹²) of all generators (split per purpose and cell) and episodes (module
    /// docs). Default 0.
    pub seed: u64,
}

impl Default for DistributionShiftConfig {
    fn default() -> Self {
        Self {
            epsilons: vec![0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1],
            gammas: vec![0.5, 0.8, 0.9, 0.95, 0.99],
            episodes: 2000,
            z: 2.576,
            truncation_tol: 1e-9,
            bc_episodes: 20,
            bc_horizon: DistributionShift::TIME_LIMIT,
            seed: 0,
        }
    }
}

impl DistributionShiftConfig {
    /// A small grid for tests: 2 × 2 cells, 500 samples each.
    pub fn quick() -> Self {
        Self {
            epsilons: vec![0.01, 0.05],
            gammas: vec![0.5, 0.9],
            episodes: 500,
            bc_episodes: 5,
            bc_horizon: 20,
            ..Self::default()
        }
    }

    fn check(&self) -> Result<(), ExperimentError> {
        let bad = |m: String| Err(ExperimentError::Config(m));
        if let Some(e) = self.epsilons.iter().find(|e| !(**e > 0.0 && **e < 1.0)) {
            return bad(format!("epsilon {e} is not in (0, 1)"));
        }
        if let Some(g) = self.gammas.iter().find(|g| !(**g > 0.0 && **g < 1.0)) {
            return bad(format!("gamma {g} is not in (0, 1)"));
        }
        if self.episodes < 2 {
            return bad(format!("episodes {} must be at least 2", self.episodes));
        }
        if !(self.z > 0.0 && self.z.is_finite()) {
            return bad(format!("z {} must be positive", self.z));
        }
        if !(self.truncation_tol > 0.0 && self.truncation_tol < 1.0) {
            return bad(format!("truncation_tol {} is not in (0, 1)", self.truncation_tol));
        }
        if self.bc_episodes == 0 || self.bc_horizon == 0 {
            return bad(format!(
                "bc_episodes {} and bc_horizon {} must be positive",
                self.bc_episodes, self.bc_horizon
            ));
        }
        Ok(())
    }

    /// The `(ε, γ)` cells that are run, in order (γ outer, ε inner).
    pub fn cells(&self) -> Vec<(f64, f64)> {
        self.gammas
            .iter()
            .flat_map(|&g| self.epsilons.iter().filter(move |&&e| e <= 1.0 - g).map(move |&e| (e, g)))
            .collect()
    }
}

/// The numbers of one `(ε, γ)` cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Supervised error `ε` the lecture's π̂ is built with.
    pub epsilon: f64,
    /// Discount factor γ.
    pub gamma: f64,
    /// Exact supervised error of π̂ under `d^{π*}_{s0}` (should be `ε`).
    pub error_exact: f64,
    /// Monte-Carlo estimate of the supervised error.
    pub error_mc: f64,
    /// Wilson interval of the Monte-Carlo error, `[low, high]`.
    pub error_ci: [f64; 2],
    /// Whether `error_exact` lies in `error_ci`.
    pub error_in_ci: bool,
    /// `V*(s0) = γ/(1−γ)`, by policy evaluation of the expert.
    pub v_star: f64,
    /// Exact `V^{π̂}(s0)`, by policy evaluation.
    pub value_exact: f64,
    /// The lecture's `γ/(1−γ) − εγ/(1−γ)²`.
    pub value_lecture: f64,
    /// Monte-Carlo estimate of `V^{π̂}(s0)` (mean discounted return).
    pub value_mc: f64,
    /// Sample standard deviation of the discounted returns.
    pub value_mc_std: f64,
    /// Normal interval of the Monte-Carlo value, `[low, high]`.
    pub value_ci: [f64; 2],
    /// Whether `value_exact` lies in `value_ci`, widened by `truncation_tol` (the truncation bias).
    pub value_in_ci: bool,
    /// Exact value gap `V*(s0) − V^{π̂}(s0)`.
    pub gap_exact: f64,
    /// The lecture's gap `εγ/(1−γ)²`.
    pub gap_lecture: f64,
    /// Monte-Carlo gap `V*(s0) − value_mc`.
    pub gap_mc: f64,
    /// Steps per value rollout, `H`.
    pub rollout_steps: usize,
}

/// Real behavior cloning on expert demonstrations of `DistributionShift-v0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BcFit {
    /// Labelled samples per state `[s0, s1, s2]` in BC's training data.
    pub state_counts: Vec<usize>,
    /// The learned policy, one action per state (a1 = 0, a2 = 1); its action at an unseen state is
    /// the ERM class's fallback (the data's majority label).
    pub policy: Vec<usize>,
    /// The expert `π*`, one action per state.
    pub expert: Vec<usize>,
    /// Training 0-1 loss of the learned policy.
    pub train_error: f64,
}

/// Everything the experiment computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistributionShiftResult {
    /// The configuration it ran with.
    pub config: DistributionShiftConfig,
    /// One entry per `(ε, γ)` cell.
    pub cells: Vec<Cell>,
    /// The real BC fit.
    pub bc: BcFit,
}

/// The expert `π*`: a1 at s0, a2 at s1 and s2.
pub const EXPERT: [usize; 3] = [DistributionShift::A1, DistributionShift::A2, DistributionShift::A2];

/// `d^{π}_{μ}(s) = (1−γ) Σ_t γ^t P(s_t = s)`: solves `(I − γ P_πᵀ) d = (1−γ) μ`.
pub fn discounted_state_distribution(
    mdp: &crate::env::tabular::TabularMdp,
    policy: &[usize],
    gamma: f64,
) -> Result<Vec<f64>, ExperimentError> {
    let n = mdp.n_states();
    if policy.len() != n {
        return Err(ExperimentError::Config(format!("policy has {} actions for {n} states", policy.len())));
    }
    // A = I − γ P_πᵀ, with P_π(s'|s) = Σ_{outcomes of (s, π(s))} p (terminal outcomes end the chain).
    let mut a = vec![0.0; n * n];
    for s in 0..n {
        a[s * n + s] += 1.0;
        for o in mdp.outcomes(s, policy[s]) {
            if !o.terminated {
                a[o.next_state * n + s] -= gamma * o.prob;
            }
        }
    }
    let b: Vec<f64> = mdp.initial_distribution().iter().map(|m| (1.0 - gamma) * m).collect();
    solve_dense(a, b, n).ok_or_else(|| ExperimentError::Config(format!("I − γP is singular at γ = {gamma}")))
}

/// Draw an action from a row of `π(a|s)`.
fn sample_action(row: &[f64], rng: &mut crate::rng::Rng) -> usize {
    let u: f64 = rng.random();
    let mut c = 0.0;
    for (a, p) in row.iter().enumerate() {
        c += p;
        if u < c {
            return a;
        }
    }
    row.len() - 1
}

/// One cell (the `index`-th): exact numbers and Monte-Carlo estimates on `env` (a
/// `DistributionShift-v0`).
fn run_cell(
    cfg: &DistributionShiftConfig,
    seeds: &EpisodeSeeds,
    index: usize,
    epsilon: f64,
    gamma: f64,
    env: &mut dyn Env,
) -> Result<Cell, ExperimentError> {
    let env0 = DistributionShift::new();
    let mdp = env0.mdp().clone();
    let na = mdp.n_actions();
    let pi_hat = DistributionShift::bc_policy(epsilon, gamma).ok_or_else(|| {
        ExperimentError::Config(format!("no lecture policy for ε = {epsilon}, γ = {gamma}"))
    })?;
    let dp = DpConfig::default();

    // (a) E_{s∼d^{π*}_{s0}} E_{a∼π̂(·|s)} 1(a ≠ π*(s)), exactly.
    let d = discounted_state_distribution(&mdp, &EXPERT, gamma)?;
    let error_exact: f64 = (0..mdp.n_states())
        .map(|s| d[s] * (0..na).filter(|&a| a != EXPERT[s]).map(|a| pi_hat[s * na + a]).sum::<f64>())
        .sum();
    // (b) V^{π̂}(s0) and V^{π*}(s0), exactly.
    let value_exact = policy_evaluation(&mdp, &pi_hat, gamma, &dp)?[DistributionShift::S0];
    let v_star = evaluate_deterministic(&mdp, &EXPERT, gamma, &dp)?[DistributionShift::S0];
    let value_lecture = gamma / (1.0 - gamma) - epsilon * gamma / (1.0 - gamma).powi(2);

    let n = cfg.episodes;
    let mut obs = [0.0f32];
    // Report episodes 2·index·n.. for the error, (2·index + 1)·n.. for the value.
    let first = (2 * index * n) as u64;
    // Monte-Carlo error: s ∼ d^{π*}_{s0} by geometric stopping under the expert, then a ∼ π̂(·|s).
    let mut rng = split(cfg.seed, &format!("distribution-shift/error/cell-{index}"));
    let mut mistakes = 0usize;
    for k in 0..n as u64 {
        env.reset(Some(seeds.seed(Purpose::Report, first + k)?), &mut obs)?;
        let mut s = obs[0] as usize;
        // P(stop before step t) = 1 − γ at every t: the stopping time is Geometric, P(t) = (1−γ)γ^t.
        while rng.random::<f64>() >= 1.0 - gamma {
            env.step(&Action::Discrete(EXPERT[s]), &mut obs)?;
            s = obs[0] as usize;
        }
        let a = sample_action(&pi_hat[s * na..(s + 1) * na], &mut rng);
        mistakes += (a != EXPERT[s]) as usize;
    }
    let error_mc = mistakes as f64 / n as f64;
    let (lo, hi) = wilson_interval(mistakes, n, cfg.z);

    // Monte-Carlo value: discounted returns of π̂, truncated after H steps.
    let horizon = ((cfg.truncation_tol * (1.0 - gamma)).ln() / gamma.ln()).ceil().max(1.0) as usize;
    let mut rng = split(cfg.seed, &format!("distribution-shift/value/cell-{index}"));
    let mut returns = Vec::with_capacity(n);
    for k in 0..n as u64 {
        env.reset(Some(seeds.seed(Purpose::Report, first + n as u64 + k)?), &mut obs)?;
        let (mut g, mut discount) = (0.0, 1.0);
        for _ in 0..horizon {
            let s = obs[0] as usize;
            let a = sample_action(&pi_hat[s * na..(s + 1) * na], &mut rng);
            let step = env.step(&Action::Discrete(a), &mut obs)?;
            g += discount * step.reward;
            discount *= gamma;
        }
        returns.push(g);
    }
    let (value_mc, value_mc_std) = mean_std(&returns);
    let half = cfg.z * value_mc_std / (n as f64).sqrt();
    Ok(Cell {
        epsilon,
        gamma,
        error_exact,
        error_mc,
        error_ci: [lo, hi],
        error_in_ci: lo <= error_exact && error_exact <= hi,
        v_star,
        value_exact,
        value_lecture,
        value_mc,
        value_mc_std,
        value_ci: [value_mc - half, value_mc + half],
        // The truncated returns fall short of the infinite sum by at most γ^H/(1−γ) ≤ truncation_tol.
        value_in_ci: (value_exact - value_mc).abs() <= half + cfg.truncation_tol,
        gap_exact: v_star - value_exact,
        gap_lecture: epsilon * gamma / (1.0 - gamma).powi(2),
        gap_mc: v_star - value_mc,
        rollout_steps: horizon,
    })
}

/// Behavior cloning from expert episodes of `env` (a `DistributionShift-v0`, given a time limit
/// of `bc_horizon`), on the run's training episodes `0..bc_episodes`.
fn fit_bc(
    cfg: &DistributionShiftConfig,
    seeds: &EpisodeSeeds,
    env: Box<dyn crate::env::Simulator>,
) -> Result<BcFit, ExperimentError> {
    let mut env = crate::env::TimeLimit::new(env, cfg.bc_horizon);
    let mut data = TabularErm::new(3, 2);
    let mut counts = vec![0usize; 3];
    let mut obs = [0.0f32];
    for k in 0..cfg.bc_episodes as u64 {
        env.reset(Some(seeds.seed(Purpose::Train, k)?), &mut obs)?;
        loop {
            let s = obs[0] as usize;
            // The expert labels the state it is in and acts.
            data.add(s, EXPERT[s], 1.0);
            counts[s] += 1;
            if env.step(&Action::Discrete(EXPERT[s]), &mut obs)?.done() {
                break;
            }
        }
    }
    let policy = data.fit();
    Ok(BcFit { train_error: data.loss(&policy), state_counts: counts, policy, expert: EXPERT.to_vec() })
}

/// Run the experiment. `progress(done, total)` is called after each unit of work.
pub fn run(
    cfg: &DistributionShiftConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<DistributionShiftResult, ExperimentError> {
    run_in(cfg, progress, &mut |env| env)
}

/// [`run`] with every environment passed through `wrap` (tests record the resets).
pub(crate) fn run_in(
    cfg: &DistributionShiftConfig,
    progress: &mut dyn FnMut(usize, usize),
    wrap: &mut dyn FnMut(Box<dyn crate::env::Simulator>) -> Box<dyn crate::env::Simulator>,
) -> Result<DistributionShiftResult, ExperimentError> {
    cfg.check()?;
    let seeds = EpisodeSeeds::new(cfg.seed)?;
    // The expert is optimal: V^{π*} = V* at every γ (value iteration), so the gaps below are regrets.
    let mdp = DistributionShift::new().mdp().clone();
    for &g in &cfg.gammas {
        let vs = value_iteration(&mdp, g, &DpConfig::default())?.v;
        let ve = evaluate_deterministic(&mdp, &EXPERT, g, &DpConfig::default())?;
        if vs.iter().zip(&ve).any(|(a, b)| (a - b).abs() > 1e-6 * (1.0 + a.abs())) {
            return Err(ExperimentError::Config(format!(
                "the expert is not optimal at γ = {g}: {ve:?} vs {vs:?}"
            )));
        }
    }
    let cells_todo = cfg.cells();
    if cells_todo.is_empty() {
        return Err(ExperimentError::Config("no cell of the grid has ε ≤ 1 − γ".into()));
    }
    seeds.check_count(Purpose::Report, (2 * cells_todo.len() * cfg.episodes) as u64)?;
    seeds.check_count(Purpose::Train, cfg.bc_episodes as u64)?;
    let total = cells_todo.len() + 1;
    let mut cells = Vec::with_capacity(cells_todo.len());
    let mut env = wrap(Box::new(DistributionShift::new()));
    for (i, &(e, g)) in cells_todo.iter().enumerate() {
        cells.push(run_cell(cfg, &seeds, i, e, g, &mut *env)?);
        progress(i + 1, total);
    }
    let bc = fit_bc(cfg, &seeds, wrap(Box::new(DistributionShift::new())))?;
    progress(total, total);
    Ok(DistributionShiftResult { config: cfg.clone(), cells, bc })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[test]
    fn expert_distribution_is_the_lecture_s() {
        // d^{π*}_{s0} = (1−γ, γ, 0)
        let mdp = DistributionShift::new().mdp().clone();
        let d = discounted_state_distribution(&mdp, &EXPERT, 0.9).unwrap();
        assert!((d[0] - 0.1).abs() < 1e-12 && (d[1] - 0.9).abs() < 1e-12 && d[2].abs() < 1e-12, "{d:?}");
    }

    #[test]
    fn estimates_use_distinct_report_episodes_and_bc_training_ones() {
        let cfg =
            DistributionShiftConfig { episodes: 50, bc_episodes: 4, ..DistributionShiftConfig::quick() };
        let log = Arc::new(Mutex::new(Vec::new()));
        let a =
            run_in(&cfg, &mut |_, _| {}, &mut |env| crate::experiments::SeedLog::wrap(env, &log)).unwrap();
        let seeds = log.lock().unwrap().clone();
        let (mc, bc) = seeds.split_at(2 * cfg.cells().len() * cfg.episodes);
        // Every Monte-Carlo sample of every cell and estimate its own report episode; BC's
        // demonstrations training episodes: the two never meet.
        crate::experiments::assert_distinct_in(mc, Purpose::Report, "Monte-Carlo estimates");
        crate::experiments::assert_distinct_in(bc, Purpose::Train, "BC's demonstrations");
        assert_eq!(bc.len(), cfg.bc_episodes);
        assert_eq!(run(&cfg, &mut |_, _| {}).unwrap(), a, "the same config gives the same numbers");
        // Another run seed: other episodes.
        let log2 = Arc::new(Mutex::new(Vec::new()));
        let c2 = DistributionShiftConfig { seed: 1, ..cfg.clone() };
        run_in(&c2, &mut |_, _| {}, &mut |env| crate::experiments::SeedLog::wrap(env, &log2)).unwrap();
        assert!(log2.lock().unwrap().iter().all(|s| !seeds.contains(s)));
    }

    #[test]
    fn bad_config_is_an_error() {
        let cfg = DistributionShiftConfig { gammas: vec![1.0], ..DistributionShiftConfig::quick() };
        assert!(matches!(run(&cfg, &mut |_, _| {}), Err(ExperimentError::Config(_))));
        let cfg = DistributionShiftConfig {
            epsilons: vec![0.6],
            gammas: vec![0.5],
            ..DistributionShiftConfig::quick()
        };
        assert!(run(&cfg, &mut |_, _| {}).is_err());
    }
}
