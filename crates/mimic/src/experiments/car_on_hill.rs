//! Ernst, Geurts & Wehenkel (2005)'s car-on-the-hill protocol for fitted Q-iteration.
//!
//! For each seed of batch generation: draw a batch of one-step transitions `(x, u, r, x')` from
//! initial states uniform on `[−1, 1] × [−3, 3]` with actions uniform on `{−4, 4}` (the
//! dynamics of [`crate::envs::car_on_hill`]), run FQI for `N` iterations with each regressor on
//! that same batch, and score the greedy policy `μ̂_N(x) = argmax_u Q̂_N(x, u)` by the paper's
//! criterion: the discounted return (γ = 0.95) averaged over the grid of initial states
//!
//! ```text
//! X^i = {(p, s) = (0.125 i, 0.375 j) : i, j ∈ ℤ, |p| ≤ 1, |s| ≤ 3}   (17 × 17 = 289 states)
//! ```
//!
//! The dynamics are deterministic, so one rollout per state gives the exact return (cut after
//! `horizon` steps, where γ^horizon is negligible: 0.95^400 < 10⁻⁸). A policy that never reaches
//! a terminal state scores 0 from that state; the optimal policy's score is positive.
//! The uniformly random policy's score ([`random_score`]) is the baseline a learning test must
//! clear.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::ExperimentError;
use crate::algos::fqi::{fitted_q_iteration, fitted_q_iteration_fitted, FqiConfig};
use crate::value::fitted_q::RegressorKind;
use crate::nn::QNetwork;
use crate::data::replay::ReplayBatch;
use crate::envs::car_on_hill::{dynamics, FORCES, GAMMA, ID};
use crate::rng::Rng;

/// The paper's grid `X^i` of initial states (see the module docs), `p`-major.
pub fn grid() -> Vec<[f64; 2]> {
    let mut g = Vec::with_capacity(289);
    for i in -8..=8 {
        for j in -8..=8 {
            g.push([0.125 * i as f64, 0.375 * j as f64]);
        }
    }
    g
}

/// `n` one-step transitions from uniform random states and uniform random actions.
pub fn random_batch(n: usize, rng: &mut Rng) -> ReplayBatch {
    let mut b = ReplayBatch::default();
    for _ in 0..n {
        let p = rng.random_range(-1.0..=1.0);
        let s = rng.random_range(-3.0..=3.0);
        let a = rng.random_range(0..2usize);
        let (next, r, t) = dynamics(p, s, FORCES[a]);
        b.obs.extend([p as f32, s as f32]);
        b.next_obs.extend([next[0] as f32, next[1] as f32]);
        b.actions.push(a);
        b.rewards.push(r as f32);
        b.terminated.push(t);
        b.truncated.push(false);
    }
    b
}

/// The discounted return of following `act` from `(p, s)` for at most `horizon` steps.
fn discounted_return(mut state: [f64; 2], horizon: usize, act: &mut impl FnMut(&[f32; 2]) -> usize) -> f64 {
    let mut disc = 1.0;
    for _ in 0..horizon {
        let a = act(&[state[0] as f32, state[1] as f32]);
        let (next, r, t) = dynamics(state[0], state[1], FORCES[a]);
        if t {
            return disc * r;
        }
        disc *= GAMMA;
        state = next;
    }
    0.0
}

/// The paper's score of the greedy policy in `q`: the mean over [`grid`] of the discounted return.
pub fn score(q: &dyn QNetwork, horizon: usize) -> f64 {
    let g = grid();
    g.iter().map(|&x| discounted_return(x, horizon, &mut |o| q.greedy_action(o))).sum::<f64>()
        / g.len() as f64
}

/// The uniformly random policy's score, estimated with `rollouts` rollouts per grid state.
pub fn random_score(rollouts: usize, horizon: usize, rng: &mut Rng) -> f64 {
    let g = grid();
    let mut total = 0.0;
    for &x in &g {
        for _ in 0..rollouts {
            total += discounted_return(x, horizon, &mut |_| rng.random_range(0..2usize));
        }
    }
    total / (g.len() * rollouts.max(1)) as f64
}

/// The experiment's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CarOnHillConfig {
    /// Transitions per batch; each size is a row of the score-against-batch-size plot (default
    /// 1,000, 5,000, 20,000, 50,000).
    pub batch_sizes: Vec<usize>,
    /// FQI iterations N (default 50, the paper's horizon of the Q_N sequence in its figures).
    pub iterations: usize,
    /// Iterations at which the greedy policy is scored for the score-against-N plot (tree and
    /// distance regressors; the MLP is scored at N only). Default 1, 2, 5, 10, 20, 30, 40, 50.
    pub score_at: Vec<usize>,
    /// Seeds of batch generation (default 0..5).
    pub seeds: Vec<u64>,
    /// Regressors, each run on the same batches (default extra-trees, knn, kernel, mlp).
    pub regressors: Vec<RegressorKind>,
    /// The FQI settings shared by all regressors (γ forced to the paper's 0.95). The default's
    /// MLP fit is 2 epochs of batch 256 per iteration (mimic's choice, to keep the sweep in
    /// minutes); its trees, k and bandwidth are [`FqiConfig`]'s defaults.
    pub fqi: FqiConfig,
    /// Steps per scoring rollout (default 400: 0.95⁴⁰⁰ < 10⁻⁸).
    pub horizon: usize,
    /// Rollouts per grid state for the random policy's score (default 20).
    pub random_rollouts: usize,
}

impl Default for CarOnHillConfig {
    fn default() -> Self {
        let mut fqi = FqiConfig { gamma: GAMMA as f32, ..FqiConfig::default() };
        fqi.fit.epochs = 2;
        fqi.fit.batch_size = 256;
        Self {
            batch_sizes: vec![1_000, 5_000, 20_000, 50_000],
            iterations: 50,
            score_at: vec![1, 2, 5, 10, 20, 30, 40, 50],
            seeds: (0..5).collect(),
            regressors: vec![
                RegressorKind::ExtraTrees,
                RegressorKind::Knn,
                RegressorKind::Kernel,
                RegressorKind::Mlp,
            ],
            fqi,
            horizon: 400,
            random_rollouts: 20,
        }
    }
}

impl CarOnHillConfig {
    /// A small preset for tests: one batch of 2,000, 20 iterations, 10 trees, one seed,
    /// extra-trees only.
    pub fn quick() -> Self {
        let mut c = Self {
            batch_sizes: vec![2_000],
            iterations: 20,
            score_at: vec![20],
            seeds: vec![0],
            regressors: vec![RegressorKind::ExtraTrees],
            ..Self::default()
        };
        c.fqi.extra_trees.n_trees = 10;
        c
    }
}

/// One score.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarOnHillRow {
    /// The regressor.
    pub regressor: RegressorKind,
    /// Transitions in the batch.
    pub batch_size: usize,
    /// Seed of batch generation.
    pub seed: u64,
    /// FQI iteration N whose greedy policy was scored.
    pub iteration: usize,
    /// The paper's score.
    pub score: f64,
    /// Seconds FQI took up to this iteration (scoring excluded).
    pub fit_seconds: f64,
}

/// The experiment's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarOnHillResult {
    /// Every score.
    pub rows: Vec<CarOnHillRow>,
    /// The uniformly random policy's score.
    pub random_score: f64,
}

/// Run the experiment; `progress(done, total)` counts (batch, seed, regressor) runs.
pub fn run(
    cfg: &CarOnHillConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<CarOnHillResult, ExperimentError> {
    if cfg.iterations == 0
        || cfg.seeds.is_empty()
        || cfg.batch_sizes.contains(&0)
        || cfg.regressors.is_empty()
    {
        return Err(ExperimentError::Config(
            "car-on-hill needs iterations ≥ 1, at least one seed and regressor, and batch sizes ≥ 1".into(),
        ));
    }
    let spec = crate::envs::make(ID)?.spec().clone();
    let fqi = FqiConfig { iterations: cfg.iterations, gamma: GAMMA as f32, ..cfg.fqi.clone() };
    let total = cfg.batch_sizes.len() * cfg.seeds.len() * cfg.regressors.len();
    let mut done = 0;
    let mut rows = Vec::new();
    let e = |e: crate::algos::dqn::DqnError| ExperimentError::Config(format!("FQI: {e}"));
    for &size in &cfg.batch_sizes {
        for &seed in &cfg.seeds {
            let data = random_batch(size, &mut crate::rng::split(seed, &format!("car-on-hill batch {size}")));
            for &regressor in &cfg.regressors {
                let mut rng = crate::rng::split(seed, &format!("car-on-hill fqi {}", regressor.name()));
                let cfg_r = FqiConfig { regressor, ..fqi.clone() };
                let started = std::time::Instant::now();
                if regressor == RegressorKind::Mlp {
                    let mut q = cfg_r.q_network(&spec, &mut rng).map_err(e)?;
                    fitted_q_iteration(&mut q, &data, &cfg_r, &mut rng, |_| {}).map_err(e)?;
                    let fit_seconds = started.elapsed().as_secs_f64();
                    rows.push(CarOnHillRow {
                        regressor,
                        batch_size: size,
                        seed,
                        iteration: cfg.iterations,
                        score: score(&q, cfg.horizon),
                        fit_seconds,
                    });
                } else {
                    let mut q = cfg_r.fitted_q(&spec).map_err(e)?;
                    let mut scoring = 0.0;
                    fitted_q_iteration_fitted(&mut q, &data, &cfg_r, &mut rng, |it, q| {
                        if cfg.score_at.contains(&it.iteration) || it.iteration == cfg.iterations {
                            let t = std::time::Instant::now();
                            let sc = score(q, cfg.horizon);
                            let fit_seconds = started.elapsed().as_secs_f64() - scoring;
                            scoring += t.elapsed().as_secs_f64();
                            rows.push(CarOnHillRow {
                                regressor,
                                batch_size: size,
                                seed,
                                iteration: it.iteration,
                                score: sc,
                                fit_seconds,
                            });
                        }
                    })
                    .map_err(e)?;
                }
                done += 1;
                progress(done, total);
            }
        }
    }
    let random = random_score(
        cfg.random_rollouts,
        cfg.horizon,
        &mut crate::rng::split(0, "car-on-hill random policy"),
    );
    Ok(CarOnHillResult { rows, random_score: random })
}

/// Mean and (population) standard deviation of the scores of `regressor` at `batch_size` and
/// `iteration` over seeds, and the number of seeds.
pub fn summary(
    res: &CarOnHillResult,
    regressor: RegressorKind,
    batch_size: usize,
    iteration: usize,
) -> Option<(f64, f64, usize)> {
    let v: Vec<f64> = res
        .rows
        .iter()
        .filter(|r| r.regressor == regressor && r.batch_size == batch_size && r.iteration == iteration)
        .map(|r| r.score)
        .collect();
    if v.is_empty() {
        return None;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
    Some((m, var.sqrt(), v.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_the_papers() {
        let g = grid();
        assert_eq!(g.len(), 289);
        assert_eq!(g[0], [-1.0, -3.0]);
        assert_eq!(g[288], [1.0, 3.0]);
        assert!(g.contains(&[0.0, 0.0]) && g.contains(&[-0.5, 0.375]));
    }

    #[test]
    fn extra_trees_fqi_scores_clearly_above_random() {
        // Seed 0, the quick preset (2,000 transitions, 20 iterations, 10 trees). The random
        // policy scores about −0.39 (docs/value-based.md); 0.15 is far above it and below the
        // paper's ≈ 0.29 for the full protocol.
        let res = run(&CarOnHillConfig::quick(), |_, _| {}).unwrap();
        let (m, _, _) = summary(&res, RegressorKind::ExtraTrees, 2_000, 20).unwrap();
        assert!(res.random_score < 0.0, "random {}", res.random_score);
        assert!(m > 0.15, "extra-trees scored {m}, random {}", res.random_score);
    }

    #[test]
    fn a_policy_that_always_pushes_left_scores_below_random() {
        // Known answer for a fixed policy: pushing left from the grid loses (−γ^t) from most
        // states, so its score is negative and below the random policy's.
        let g = grid();
        let left = g.iter().map(|&x| discounted_return(x, 400, &mut |_| 0)).sum::<f64>() / g.len() as f64;
        let random = random_score(5, 400, &mut crate::rng::split(0, "t"));
        assert!(left < 0.0 && left < random, "left {left}, random {random}");
    }
}
