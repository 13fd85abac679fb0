//! Fitted Q-iteration (Ernst, Geurts & Wehenkel 2005; Riedmiller 2005) — the lecture's
//! "fitted Q-iteration algorithm" (function approximator 2).
//!
//! ```text
//! collect a dataset {(s_i, a_i, r_i, s'_i, terminated_i)} with some policy (or load one)
//! repeat K times:
//!     y_i ← r_i + γ (1 − terminated_i) max_a' Q_φ(s'_i, a')          (truncation bootstraps)
//!     φ ← argmin_φ ½ Σ_i ‖Q_φ(s_i, a_i) − y_i‖²                     (several epochs of regression)
//! ```
//! The regression is the shared supervised [`Regressor`](crate::approx::regressor::Regressor) with
//! `Targets::Selected`: only output `a_i` of row `i` is fit. With one-hot states and a linear model
//! each iteration is an exact Bellman backup over the (s, a) pairs in the data, so FQI reproduces
//! value iteration's Q* on a deterministic tabular problem.

use serde::{Deserialize, Serialize};

use super::dqn::{apply_overrides, q_network_for, td_target, DqnError};
use crate::approx::nn::{Activation, AnyModel, Loss, Model, OptimizerConfig, QNet, Targets};
use crate::approx::regressor::{FitConfig, FitReport};
use crate::data::replay::ReplayBatch;
use crate::env::{Env, EnvSpec};
use crate::policy::Policy;
use crate::rng::Rng;

fn d_fit() -> FitConfig {
    FitConfig { epochs: 10, batch_size: 64, learning_rate: 1e-3, ..FitConfig::default() }
}

/// Fitted Q-iteration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FqiConfig {
    /// Outer iterations K (default 50).
    pub iterations: usize,
    /// Discount γ (default 0.99).
    pub gamma: f32,
    /// The regression each iteration runs (default: 10 epochs, batch 64, lr 1e-3).
    pub fit: FitConfig,
    /// Hidden widths of an MLP Q-function; `null` = a linear model starting at zero (default [64, 64]).
    pub net_arch: Option<Vec<usize>>,
    /// Hidden activation (default ReLU).
    pub activation: Activation,
    /// Regression loss: `mse` (default, the ½Σ‖·‖² of the algorithm up to a constant) or `huber`.
    pub loss: Loss,
    /// Optimizer (default Adam).
    pub optimizer: OptimizerConfig,
    /// Transitions to collect with a uniformly random policy when no dataset is given (default 10,000).
    pub dataset_steps: usize,
    /// Seed of the network, the shuffling and the collection.
    pub seed: u64,
}

impl Default for FqiConfig {
    fn default() -> Self {
        Self {
            iterations: 50,
            gamma: 0.99,
            fit: d_fit(),
            net_arch: Some(vec![64, 64]),
            activation: Activation::Relu,
            loss: Loss::Mse,
            optimizer: OptimizerConfig::adam(),
            dataset_steps: 10_000,
            seed: 0,
        }
    }
}

impl FqiConfig {
    /// This config with `key=value` overrides applied (unknown keys are errors listing valid ones).
    pub fn with_overrides(&self, overrides: &[(String, String)]) -> Result<Self, DqnError> {
        apply_overrides(self, overrides)
    }
    /// A fresh Q-network for `spec` as this config describes.
    pub fn q_network(&self, spec: &EnvSpec, rng: &mut Rng) -> Result<QNet<AnyModel>, DqnError> {
        q_network_for(
            "fitted Q-iteration",
            spec,
            self.net_arch.as_deref(),
            self.activation,
            self.loss,
            self.optimizer.clone(),
            self.fit.learning_rate,
            rng,
        )
    }
}

/// One outer iteration's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FqiIteration {
    /// Iteration, from 1.
    pub iteration: usize,
    /// Mean target `y`.
    pub mean_target: f32,
    /// Largest change of a target since the previous iteration (0 at the first): the Bellman
    /// residual's sup-norm over the data; it tends to 0 as FQI converges.
    pub max_target_change: f32,
    /// The regression's report.
    pub fit: FitReport,
}

/// Collect `steps` transitions by running `policy` on `env` (first reset with `seed`).
pub fn collect_transitions<E: Env + ?Sized>(
    env: &mut E,
    policy: &mut dyn Policy,
    steps: usize,
    seed: u64,
    rng: &mut Rng,
) -> Result<ReplayBatch, DqnError> {
    let d = env.spec().observation_space.flat_dim();
    let mut obs = vec![0.0; d];
    let mut next = vec![0.0; d];
    env.reset(Some(seed), &mut obs)?;
    policy.reset();
    let mut b = ReplayBatch::default();
    for _ in 0..steps {
        let a = policy.act(&obs, rng);
        let s = env.step(&a, &mut next)?;
        let ai = a.as_discrete().ok_or_else(|| DqnError::ActionSpace {
            algo: "fitted Q-iteration",
            env: env.spec().id.clone(),
            space: env.spec().action_space.clone(),
        })?;
        b.obs.extend_from_slice(&obs);
        b.next_obs.extend_from_slice(&next);
        b.actions.push(ai);
        b.rewards.push(s.reward as f32);
        b.terminated.push(s.terminated);
        b.truncated.push(s.truncated);
        if s.done() {
            env.reset(None, &mut obs)?;
            policy.reset();
        } else {
            obs.copy_from_slice(&next);
        }
    }
    Ok(b)
}

/// FQI's transition batch from a [`Dataset`](crate::data::Dataset) (e.g. read from Parquet with
/// [`read_dataset`](crate::data::read_dataset)); the dataset must have a discrete action space.
pub fn transitions_from_dataset(ds: &crate::data::Dataset) -> Result<ReplayBatch, DqnError> {
    let t = ds.to_transitions();
    let actions = match t.actions() {
        crate::data::Actions::Discrete(a) => a
            .iter()
            .map(|&i| usize::try_from(i).map_err(|_| DqnError::BadValue { key: "dataset".into(), why: format!("negative action {i}") }))
            .collect::<Result<Vec<_>, _>>()?,
        crate::data::Actions::Continuous { dim, .. } => {
            return Err(DqnError::BadValue {
                key: "dataset".into(),
                why: format!("fitted Q-iteration needs discrete actions, but the dataset has {dim}-dimensional continuous ones; use bc for those"),
            })
        }
    };
    Ok(ReplayBatch {
        obs: t.obs_flat().to_vec(),
        next_obs: t.next_obs_flat().to_vec(),
        actions,
        rewards: t.rewards().iter().map(|&r| r as f32).collect(),
        terminated: t.terminated().to_vec(),
        truncated: t.truncated().to_vec(),
    })
}

/// Run K iterations of fitted Q-iteration on `data`, fitting `q` in place.
pub fn fitted_q_iteration<M: Model>(
    q: &mut QNet<M>,
    data: &ReplayBatch,
    cfg: &FqiConfig,
    rng: &mut Rng,
    mut on_iteration: impl FnMut(&FqiIteration),
) -> Result<Vec<FqiIteration>, DqnError> {
    let n = data.len();
    let na = q.model().output_dim();
    let enc = q.encoder().clone();
    // Features of s and s' once (the data does not change between iterations).
    let (mut x, mut xn) = (Vec::new(), Vec::new());
    enc.encode_batch(&data.obs, n, &mut x)?;
    enc.encode_batch(&data.next_obs, n, &mut xn)?;
    let mut qn = Vec::new();
    let mut y = vec![0.0f32; n];
    let mut prev: Option<Vec<f32>> = None;
    let mut out = Vec::with_capacity(cfg.iterations);
    for iteration in 1..=cfg.iterations {
        // y_i ← r_i + γ (1 − terminated_i) max_a' Q_φ(s'_i, a')
        q.model().predict(&xn, n, &mut qn)?;
        for i in 0..n {
            let m = qn[i * na..(i + 1) * na].iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            y[i] = td_target(data.rewards[i], cfg.gamma, data.terminated[i], m);
        }
        let max_target_change =
            prev.as_ref().map_or(0.0, |p| p.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max));
        // φ ← argmin ½ Σ (Q_φ(s_i, a_i) − y_i)²
        let fit = q.regressor_mut().fit(
            &x,
            n,
            &Targets::Selected { index: &data.actions, value: &y },
            &cfg.fit,
            rng,
            |_| {},
        )?;
        let it = FqiIteration {
            iteration,
            mean_target: y.iter().sum::<f32>() / n.max(1) as f32,
            max_target_change,
            fit,
        };
        on_iteration(&it);
        out.push(it);
        prev = Some(y.clone());
    }
    Ok(out)
}
