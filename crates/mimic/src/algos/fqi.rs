//! Fitted Q-iteration (Ernst, Geurts & Wehenkel 2005; Riedmiller 2005) — the lecture's
//! "fitted Q-iteration algorithm" (function approximator 2).
//!
//! ```text
//! collect a dataset {(s_i, a_i, r_i, s'_i, terminated_i)} with some policy (or load one)
//! repeat K times:
//!     y_i ← r_i + γ (1 − terminated_i) max_a' Q_φ(s'_i, a')          (truncation bootstraps)
//!     φ ← argmin_φ ½ Σ_i ‖Q_φ(s_i, a_i) − y_i‖²                     (several epochs of regression)
//! ```
//! Both variants start from **Q₀ = 0**, as the algorithm does: the first iteration's targets are
//! the rewards `y_i = r_i` whatever the regressor's initial state (a network's random
//! initialisation never enters a target).
//!
//! Two families of regressors fit Q ([`FqiConfig::regressor`]):
//! - `mlp` ([`fitted_q_iteration`]): the shared supervised
//!   [`Regressor`](crate::nn::Regressor) on a Q-network with one output per action,
//!   with `Targets::Selected` (only output `a_i` of row `i` is fit), continuing from the previous
//!   iteration's parameters. With one-hot states and a linear model each iteration is an exact
//!   Bellman backup over the (s, a) pairs in the data, so FQI reproduces value iteration's Q* on a
//!   deterministic tabular problem.
//! - `extra-trees`, `forest`, `knn`, `kernel` ([`fitted_q_iteration_fitted`]): a
//!   [`FittedQ`] of [`BatchRegressor`](crate::value::regressor::BatchRegressor)s refit from
//!   scratch on each iteration's targets, as Ernst et al. (2005) do (trees on `(s, a)`,
//!   distance-based models one per action; see [`crate::value::fitted_q`]). The rows and the
//!   `(s', a')` rows whose maximum forms the targets are built once; each iteration is one batched
//!   prediction and one fit.

use serde::{Deserialize, Serialize};

use super::q_family::{bad, q_network_for, td_target, DqnError};
use crate::value::fitted_q::{ActionLayout, FittedQ, FittedSettings, RegressorKind};
use crate::nn::{Activation, AnyModel, ComputeDevice, Loss, Model, OptimizerConfig, QNet, Targets};
use crate::nn::{FitConfig, FitReport};
use crate::value::trees::ForestConfig;
use crate::data::replay::ReplayBatch;
use crate::env::{Env, EnvSpec};
use crate::env::Policy;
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
    /// The regressor: `mlp` (default: the Q-network above), `extra-trees`, `forest`, `knn` or
    /// `kernel` (see the module docs).
    pub regressor: RegressorKind,
    /// Extra-trees settings (default Ernst et al. 2005's M = 50, K = all inputs, n_min = 2).
    pub extra_trees: ForestConfig,
    /// Random-forest settings (default M = 50, bootstrap, best split among all inputs, n_min = 2).
    pub forest: ForestConfig,
    /// Neighbours of `knn` (default 5: mimic's choice; `--approx knn:K` sets it).
    pub knn_k: usize,
    /// Bandwidth h of `kernel`, in standard deviations of each input over the batch (default
    /// 0.05: mimic's choice, about the spacing of 50,000 points in two dimensions).
    pub kernel_bandwidth: f32,
    /// Where the `mlp` Q-network trains and predicts over the batch: `flex` (the CPU's host passes,
    /// the default), `cuda` or `wgpu` (mimic built with that cargo feature; parameters and
    /// optimizer state stay on the device between steps: docs/nn.md).
    pub device: ComputeDevice,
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
            regressor: RegressorKind::Mlp,
            extra_trees: ForestConfig::extra_trees(),
            forest: ForestConfig::random_forest(),
            knn_k: 5,
            kernel_bandwidth: 0.05,
            device: ComputeDevice::Flex,
        }
    }
}

impl FqiConfig {
    /// This config with `key=value` overrides applied (unknown keys are errors listing valid ones).
    pub fn with_overrides(&self, overrides: &[(String, String)]) -> Result<Self, DqnError> {
        Ok(crate::config::apply_overrides(self, overrides)?)
    }
    /// The settings of a non-parametric [`FittedQ`] (for every regressor but `mlp`).
    pub fn fitted_settings(&self) -> FittedSettings {
        FittedSettings {
            regressor: self.regressor,
            forest: if self.regressor == RegressorKind::Forest {
                self.forest.clone()
            } else {
                self.extra_trees.clone()
            },
            k: self.knn_k,
            bandwidth: self.kernel_bandwidth,
        }
    }
    /// A fresh, unfitted [`FittedQ`] for `spec` (errors for `mlp` or continuous actions).
    pub fn fitted_q(&self, spec: &EnvSpec) -> Result<FittedQ, DqnError> {
        Ok(FittedQ::new(self.fitted_settings(), spec)?)
    }
    /// A fresh Q-network for `spec` as this config describes.
    pub fn q_network(&self, spec: &EnvSpec, rng: &mut Rng) -> Result<QNet<AnyModel>, DqnError> {
        let mut q = q_network_for(
            "fitted Q-iteration",
            spec,
            self.net_arch.as_deref(),
            self.activation,
            self.loss,
            self.optimizer.clone(),
            self.fit.learning_rate,
            rng,
        )?;
        q.regressor_mut().model_mut().set_device(self.device).map_err(|e| bad("device", e.to_string()))?;
        Ok(q)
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
    if actions.is_empty() {
        return Err(DqnError::BadValue {
            key: "dataset".into(),
            why: "it holds no transitions (fitted Q-iteration needs at least one)".into(),
        });
    }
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
        // y_i ← r_i + γ (1 − terminated_i) max_a' Q_{k−1}(s'_i, a'), with Q₀ = 0: the first
        // targets are the rewards, not the network's random initialisation.
        if iteration == 1 {
            y.copy_from_slice(&data.rewards);
        } else {
            q.regressor().predict(&xn, n, &mut qn)?;
            for i in 0..n {
                let m = super::q_family::max_q(&qn[i * na..(i + 1) * na]);
                y[i] = td_target(data.rewards[i], cfg.gamma, data.terminated[i], m);
            }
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

/// Run K iterations of fitted Q-iteration on `data` with a non-parametric [`FittedQ`] (made by
/// [`FqiConfig::fitted_q`]), refitting its models from scratch on each iteration's targets.
/// Q₀ = 0: the first targets are the rewards. `on_iteration` sees each iteration's numbers and
/// the Q-function fitted in it (e.g. to score its greedy policy).
pub fn fitted_q_iteration_fitted(
    q: &mut FittedQ,
    data: &ReplayBatch,
    cfg: &FqiConfig,
    rng: &mut Rng,
    mut on_iteration: impl FnMut(&FqiIteration, &FittedQ),
) -> Result<Vec<FqiIteration>, DqnError> {
    use crate::nn::QNetwork;
    let n = data.len();
    let (d, na) = (q.obs_dim(), q.n_actions());
    if n == 0 {
        return Err(DqnError::BadValue {
            key: "dataset".into(),
            why: "fitted Q-iteration needs at least one transition".into(),
        });
    }
    if data.obs.len() != n * d || data.next_obs.len() != n * d {
        return Err(DqnError::BadValue {
            key: "dataset".into(),
            why: format!("observations have {} numbers for {n} transitions of width {d}", data.obs.len()),
        });
    }
    if let Some(&a) = data.actions.iter().find(|&&a| a >= na) {
        return Err(DqnError::BadValue {
            key: "dataset".into(),
            why: format!("action {a} outside the {na} actions"),
        });
    }
    // Rows (s_i, a_i) once: one matrix for the action as input, else one per action.
    let groups: Vec<Vec<usize>> = match q.layout() {
        ActionLayout::Input => vec![(0..n).collect()],
        ActionLayout::PerAction => {
            (0..na).map(|a| (0..n).filter(|&i| data.actions[i] == a).collect()).collect()
        }
    };
    let xs: Vec<Vec<f32>> = match q.layout() {
        ActionLayout::Input => vec![data
            .obs
            .chunks_exact(d.max(1))
            .zip(&data.actions)
            .flat_map(|(s, &a)| s.iter().copied().chain(std::iter::once(a as f32)))
            .collect()],
        ActionLayout::PerAction => groups
            .iter()
            .map(|g| g.iter().flat_map(|&i| data.obs[i * d..(i + 1) * d].iter().copied()).collect())
            .collect(),
    };
    let mut next_rows = Vec::new();
    q.prepare_rows(&data.next_obs, n, &mut next_rows);
    let (mut qn, mut scratch, mut yg) = (Vec::new(), Vec::new(), Vec::with_capacity(n));
    let mut y = data.rewards.clone();
    let mut prev: Option<Vec<f32>> = None;
    let mut out = Vec::with_capacity(cfg.iterations);
    for iteration in 1..=cfg.iterations {
        if iteration > 1 {
            q.predict_prepared(&next_rows, n, &mut qn, &mut scratch)?;
            for i in 0..n {
                let m = super::q_family::max_q(&qn[i * na..(i + 1) * na]);
                y[i] = td_target(data.rewards[i], cfg.gamma, data.terminated[i], m);
            }
        }
        let max_target_change =
            prev.as_ref().map_or(0.0, |p| p.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max));
        for ((model, g), x) in q.models_mut().iter_mut().zip(&groups).zip(&xs) {
            if g.is_empty() {
                continue;
            }
            yg.clear();
            yg.extend(g.iter().map(|&i| y[i]));
            model.regressor_mut().fit_rows(x, g.len(), &yg, rng)?;
        }
        let it = FqiIteration {
            iteration,
            mean_target: y.iter().sum::<f32>() / n as f32,
            max_target_change,
            fit: FitReport { epochs: vec![], stopped_early: false, gradient_steps: 0 },
        };
        on_iteration(&it, q);
        out.push(it);
        match &mut prev {
            Some(p) => p.copy_from_slice(&y),
            None => prev = Some(y.clone()),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-state chain: s = 0 --a1--> s = 1 (reward 0), s = 1 --a1--> terminal (reward 1);
    /// action 0 stays (reward 0). Q*(0, 1) = γ, Q*(1, 1) = 1.
    fn chain() -> ReplayBatch {
        let mut b = ReplayBatch::default();
        for _ in 0..3 {
            for (s, a, r, s2, t) in [
                (0.0, 1, 0.0, 1.0, false),
                (1.0, 1, 1.0, 1.0, true),
                (0.0, 0, 0.0, 0.0, false),
                (1.0, 0, 0.0, 1.0, false),
            ] {
                b.obs.push(s);
                b.next_obs.push(s2);
                b.actions.push(a);
                b.rewards.push(r);
                b.terminated.push(t);
                b.truncated.push(false);
            }
        }
        b
    }

    fn spec() -> EnvSpec {
        EnvSpec {
            id: "chain".into(),
            observation_space: crate::env::Space::flat_box(vec![0.0], vec![1.0]),
            action_space: crate::env::Space::discrete(2),
            max_episode_steps: None,
            reward_threshold: None,
        }
    }

    #[test]
    fn the_first_targets_are_the_rewards_for_every_regressor() {
        // Q₀ = 0: iteration 1's mean target is the mean reward (3 of 12 rows have reward 1),
        // even for an MLP whose random initialisation predicts something else at s'.
        let data = chain();
        let spec = spec();
        let cfg = FqiConfig { iterations: 1, gamma: 0.9, ..FqiConfig::default() };
        let mut rng = crate::rng::split(0, "t");
        let mut q = cfg.q_network(&spec, &mut rng).unwrap();
        let mut before = Vec::new();
        q.model().predict(&data.next_obs, data.len(), &mut before).unwrap();
        assert!(before.iter().any(|v| v.abs() > 1e-3), "the initial network is not zero: {before:?}");
        let it = fitted_q_iteration(&mut q, &data, &cfg, &mut rng, |_| {}).unwrap();
        assert_eq!(it[0].mean_target, 0.25);
        for regressor in
            [RegressorKind::ExtraTrees, RegressorKind::Forest, RegressorKind::Knn, RegressorKind::Kernel]
        {
            let cfg = FqiConfig { regressor, ..cfg.clone() };
            let mut q = cfg.fitted_q(&spec).unwrap();
            let it = fitted_q_iteration_fitted(&mut q, &data, &cfg, &mut rng, |_, _| {}).unwrap();
            assert_eq!(it[0].mean_target, 0.25, "{regressor:?}");
        }
    }

    #[test]
    fn fitted_regressors_reach_q_star_on_a_deterministic_chain() {
        use crate::nn::QNetwork;
        let data = chain();
        let spec = spec();
        for regressor in
            [RegressorKind::ExtraTrees, RegressorKind::Forest, RegressorKind::Knn, RegressorKind::Kernel]
        {
            // k = 3 (each state has 3 copies of each row) and a narrow kernel: each state's rows
            // are its own neighbours. The forest without bootstrap: a bootstrap draw may miss a
            // state's rows, and trees regrown each iteration then never settle exactly.
            let mut cfg = FqiConfig {
                iterations: 5,
                gamma: 0.9,
                regressor,
                knn_k: 3,
                kernel_bandwidth: 0.1,
                ..FqiConfig::default()
            };
            cfg.forest.bootstrap = false;
            let mut q = cfg.fitted_q(&spec).unwrap();
            let it =
                fitted_q_iteration_fitted(&mut q, &data, &cfg, &mut crate::rng::split(1, "t"), |_, _| {})
                    .unwrap();
            assert_eq!(it.last().unwrap().max_target_change, 0.0, "{regressor:?} converged");
            let mut v = [0.0f32; 2];
            q.q_values(&[0.0], &mut v);
            assert!(
                (v[1] - 0.9).abs() < 1e-6 && (v[0] - 0.81).abs() < 1e-6,
                "{regressor:?}: Q(0, ·) = {v:?}"
            );
            q.q_values(&[1.0], &mut v);
            assert!((v[1] - 1.0).abs() < 1e-6 && (v[0] - 0.9).abs() < 1e-6, "{regressor:?}: Q(1, ·) = {v:?}");
        }
    }
}
