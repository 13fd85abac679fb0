//! Behavior Cloning: imitation as supervised learning (empirical risk minimisation) on the
//! expert's state-action pairs.
//!
//! Given demonstrations `D = {(s_i*, a_i*)}_{i=1}^M` with `s* ~ d^{π*}` and `a* = π*(s*)`, BC
//! returns
//!
//! `π̂ = argmin_{π ∈ Π} Σ_i ℓ(π(s_i*), a_i*)`  (the lecture's ERM, "Recap: the Behavior Cloning
//! algorithm")
//!
//! with `ℓ` the cross-entropy for discrete actions and the squared error or the Gaussian negative
//! log-likelihood for continuous ones ([`Loss`]), `Π` linear or an MLP ([`PolicyClass`]). The
//! minimisation is minibatch Adam over `epochs` passes, with an L2 penalty `λ‖θ‖²`, an optional
//! held-out validation split and early stopping on the validation loss (the parameters of the best
//! validation epoch are kept). Each epoch reports the training and validation loss and the action
//! disagreement rate with the expert, the lecture's `ε = E_{s~d^{π*}} 1[π̂(s) ≠ π*(s)]`.
//!
//! BC's weakness is distribution shift: `ε` is measured on the expert's states, and one mistake
//! can lead to states the data never contains, so the value loss can grow as `ε/(1−γ)²`
//! (see [`crate::algos::dagger`] for the fix).
//!
//! Semantics follow `imitation`'s `bc.py` where they overlap (Adam, batch 32, maximum likelihood
//! for discrete actions); differences: the continuous default is MSE (imitation: Gaussian NLL,
//! available as [`Loss::GaussianNll`]) and there is no entropy bonus.

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::env::{Action, EnvSpec, Space};
use crate::nn::{non_finite, run_epochs, EpochPlan, Minibatches, Optimizer, OptimizerConfig, Shuffle};
use crate::policy::{Labels, LearnedPolicy, Loss, PolicyClass, PolicyError, PolicyInit};
use crate::rng::Rng;

/// State-action pairs `(s, a*)` labelled by an expert, with the spaces they belong to.
///
/// Invariant (checked on every insertion): each observation has the observation space's flat
/// length and each label lies in the action space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Demos {
    observation_space: Space,
    action_space: Space,
    obs: Vec<f32>,
    labels: Labels,
}

impl Demos {
    /// No pairs yet.
    pub fn new(observation_space: &Space, action_space: &Space) -> Self {
        Self {
            observation_space: observation_space.clone(),
            action_space: action_space.clone(),
            obs: Vec::new(),
            labels: Labels::for_space(action_space),
        }
    }

    /// Empty demonstrations for an environment's spaces.
    pub fn for_spec(spec: &EnvSpec) -> Self {
        Self::new(&spec.observation_space, &spec.action_space)
    }

    /// From flat arrays: `obs` row-major (`len · obs_dim` numbers) and one label per row.
    pub fn from_arrays(
        observation_space: &Space,
        action_space: &Space,
        obs: Vec<f32>,
        labels: Labels,
    ) -> Result<Self, BcError> {
        let mut d = Self::new(observation_space, action_space);
        let od = observation_space.flat_dim();
        if obs.len() % od != 0 || obs.len() / od != labels.len() {
            return Err(BcError::Demos(format!(
                "{} observation numbers (dimension {od}) do not match {} labels",
                obs.len(),
                labels.len()
            )));
        }
        for i in 0..labels.len() {
            d.push(&obs[i * od..(i + 1) * od], &labels.get(i))?;
        }
        Ok(d)
    }

    /// Append one pair, checking it against the spaces.
    pub fn push(&mut self, obs: &[f32], action: &Action) -> Result<(), BcError> {
        if obs.len() != self.observation_space.flat_dim() {
            return Err(BcError::Demos(format!(
                "observation of length {} for observation space {}",
                obs.len(),
                self.observation_space
            )));
        }
        if !self.action_space.contains(action) || !self.labels.push(action) {
            return Err(BcError::Demos(format!(
                "label {action:?} is not in the action space {}",
                self.action_space
            )));
        }
        self.obs.extend_from_slice(obs);
        Ok(())
    }

    /// Append all pairs of `other` (same spaces required).
    pub fn extend(&mut self, other: &Demos) -> Result<(), BcError> {
        if other.observation_space != self.observation_space || other.action_space != self.action_space {
            return Err(BcError::SpaceMismatch(format!(
                "cannot merge demonstrations of spaces {} → {} into {} → {}",
                other.observation_space, other.action_space, self.observation_space, self.action_space
            )));
        }
        self.obs.extend_from_slice(&other.obs);
        self.labels.extend(&other.labels);
        Ok(())
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.labels.len()
    }
    /// No pairs.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Observations, flat, row-major.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
    /// Observation `i`.
    pub fn obs_at(&self, i: usize) -> &[f32] {
        let d = self.observation_space.flat_dim();
        &self.obs[i * d..(i + 1) * d]
    }
    /// The expert's labels.
    pub fn labels(&self) -> &Labels {
        &self.labels
    }
    /// The observation space.
    pub fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    /// The action space.
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }

    /// The `(s_t, a_t)` pairs of every step of a dataset's trajectories (the final observation of
    /// each episode has no action and is left out), with the dataset's spaces.
    pub fn from_dataset(dataset: &crate::data::Dataset) -> Result<Self, BcError> {
        let meta = dataset.meta();
        let mut d = Self::new(&meta.observation_space, &meta.action_space);
        for traj in dataset.trajectories() {
            for t in 0..traj.len() {
                d.push(traj.obs(t), &traj.action(t))?;
            }
        }
        Ok(d)
    }

    /// [`from_dataset`](Self::from_dataset), checked against the env the learner will act in:
    /// an error naming both when the spaces differ.
    pub fn from_dataset_for(dataset: &crate::data::Dataset, spec: &EnvSpec) -> Result<Self, BcError> {
        let d = Self::from_dataset(dataset)?;
        d.check_spec(spec).map_err(|e| match e {
            BcError::SpaceMismatch(why) => BcError::SpaceMismatch(format!(
                "dataset '{}' (env {}): {why}",
                dataset.meta().dataset_id,
                dataset.meta().env_id
            )),
            other => other,
        })?;
        Ok(d)
    }

    /// An error naming both when the demonstrations' spaces are not the environment's.
    pub fn check_spec(&self, spec: &EnvSpec) -> Result<(), BcError> {
        if self.observation_space != spec.observation_space || self.action_space != spec.action_space {
            return Err(BcError::SpaceMismatch(format!(
                "demonstrations have observation space {} and action space {}, but {} has {} and {}",
                self.observation_space, self.action_space, spec.id, spec.observation_space, spec.action_space
            )));
        }
        Ok(())
    }
}

/// Settings of behavior cloning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcConfig {
    /// Policy class. Default: MLP with two hidden layers of 32 (imitation's `FeedForward32Policy`).
    pub policy: PolicyClass,
    /// Supervised loss. Default (`None`): cross-entropy for discrete actions, MSE for continuous.
    pub loss: Option<Loss>,
    /// Passes over the training data. Default 50 (early stopping usually ends sooner).
    pub epochs: usize,
    /// Minibatch size. Default 32 (imitation's `batch_size`).
    pub batch_size: usize,
    /// Adam step size. Default 1e-3 (imitation / PyTorch Adam default).
    pub lr: f64,
    /// L2 weight λ on ‖θ‖². Default 0 (imitation's `l2_weight`).
    pub l2: f64,
    /// Fraction of the pairs held out for validation (0 = none). Default 0.1.
    pub validation_fraction: f64,
    /// Stop after this many epochs without a lower validation loss (`None`: never). Default 10.
    pub patience: Option<usize>,
    /// Continuous actions disagree when a coordinate differs by more than this (action units).
    /// Default 0.1.
    pub disagreement_tol: f32,
    /// Initialisation of a fresh policy (a warm start keeps its parameters). Default
    /// [`PolicyInit::default`]: orthogonal, gain √2 on the hidden layers and 0.01 on the output
    /// layer, zero biases, as Stable-Baselines3's `ActorCriticPolicy` (`ortho_init=True`), the
    /// policy `imitation`'s BC trains. `{type = "torch"}` is PyTorch's `nn.Linear` default, whose
    /// larger, state-dependent initial outputs BC on a few hundred labels does not wash out
    /// (docs/failure-modes.md, docs/racing.md).
    pub init: PolicyInit,
}

impl Default for BcConfig {
    fn default() -> Self {
        Self {
            policy: PolicyClass::mlp32(),
            loss: None,
            epochs: 50,
            batch_size: 32,
            lr: 1e-3,
            l2: 0.0,
            validation_fraction: 0.1,
            patience: Some(10),
            disagreement_tol: 0.1,
            init: PolicyInit::default(),
        }
    }
}

impl BcConfig {
    /// A linear policy (softmax regression / linear regression), larger step size.
    pub fn linear() -> Self {
        Self { policy: PolicyClass::Linear, lr: 1e-2, ..Self::default() }
    }

    /// Tuned for CartPole-v1 with a 32×32 MLP.
    pub fn cartpole() -> Self {
        Self { epochs: 30, lr: 3e-3, batch_size: 64, ..Self::default() }
    }

    /// The loss this config uses on an action space.
    pub fn loss_for(&self, action_space: &Space) -> Loss {
        self.loss.unwrap_or(match action_space {
            Space::Discrete(_) => Loss::CrossEntropy,
            Space::Box(_) => Loss::Mse,
        })
    }

    /// Reject nonsensical settings.
    pub fn validate(&self) -> Result<(), BcError> {
        let bad = |w: String| Err(BcError::Config(w));
        if self.epochs == 0 {
            return bad("epochs must be at least 1".into());
        }
        if self.batch_size == 0 {
            return bad("batch_size must be at least 1".into());
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad(format!("lr must be positive, got {}", self.lr));
        }
        if !(self.l2 >= 0.0 && self.l2.is_finite()) {
            return bad(format!("l2 must be non-negative, got {}", self.l2));
        }
        if !(0.0..1.0).contains(&self.validation_fraction) {
            return bad(format!("validation_fraction must be in [0, 1), got {}", self.validation_fraction));
        }
        if self.disagreement_tol.is_nan() || self.disagreement_tol < 0.0 {
            return bad(format!("disagreement_tol must be non-negative, got {}", self.disagreement_tol));
        }
        self.init.validate().map_err(BcError::Config)?;
        Ok(())
    }
}

/// What one epoch of BC measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochReport {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean minibatch loss over the epoch (without the L2 term).
    pub train_loss: f64,
    /// Mean loss on the validation split, if there is one.
    pub val_loss: Option<f64>,
    /// Disagreement rate with the expert on the training split after the epoch.
    pub train_disagreement: f64,
    /// Disagreement rate on the validation split, if there is one.
    pub val_disagreement: Option<f64>,
}

/// What a BC run measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BcReport {
    /// One entry per epoch run.
    pub epochs: Vec<EpochReport>,
    /// The epoch whose parameters were returned (best validation loss, or the last).
    pub best_epoch: usize,
    /// Whether early stopping ended the run before `epochs`.
    pub stopped_early: bool,
    /// Pairs used for training.
    pub n_train: usize,
    /// Pairs held out for validation.
    pub n_val: usize,
}

/// Errors of behavior cloning.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BcError {
    /// No pairs to learn from.
    #[error("behavior cloning needs at least one demonstration pair")]
    Empty,
    /// Malformed demonstrations.
    #[error("bad demonstrations: {0}")]
    Demos(String),
    /// Spaces that do not match.
    #[error("space mismatch: {0}")]
    SpaceMismatch(String),
    /// A bad config value.
    #[error("bad BC config: {0}")]
    Config(String),
    /// The policy could not be built.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// A minibatch's loss or gradient was NaN or infinite (a step size too large, or labels the
    /// loss cannot take): training stops before that step, so no parameter becomes NaN.
    #[error(
        "the loss became {loss} in epoch {epoch} (minibatch {batch}): training diverged; \
         lower lr (now {lr}) or check the demonstrations"
    )]
    NonFinite {
        /// the epoch (from 1)
        epoch: usize,
        /// the minibatch in that epoch (from 1)
        batch: usize,
        /// the loss, or the gradient norm where the loss was finite
        loss: f64,
        /// the configured step size
        lr: f64,
    },
}

/// Behavior cloning on `demos`: minibatch Adam on the loss of `cfg`, starting from `init`
/// (warm start) or from a fresh policy drawn with `rng`. `on_epoch` sees each epoch's report.
///
/// Returns the policy of the best validation epoch (the last one without validation).
///
/// ```
/// use mimic::algos::bc::{train, BcConfig, Demos};
/// use mimic::policy::Labels;
/// use mimic::env::Space;
/// // The expert plays action 1 exactly when x > 0.
/// let xs: Vec<f32> = (0..200).map(|i| i as f32 / 100.0 - 1.0 + 0.005).collect();
/// let ys: Vec<usize> = xs.iter().map(|&x| (x > 0.0) as usize).collect();
/// let space = Space::flat_box(vec![-1.0], vec![1.0]);
/// let demos = Demos::from_arrays(&space, &Space::discrete(2), xs, Labels::Discrete(ys)).unwrap();
/// let cfg = BcConfig { epochs: 200, patience: None, validation_fraction: 0.0, ..BcConfig::linear() };
/// let (mut pi, report) = train(&cfg, &demos, None, &mut mimic::rng::split(0, "bc"), |_| {}).unwrap();
/// assert_eq!(report.epochs.last().unwrap().train_disagreement, 0.0);
/// assert_eq!(pi.act_mode(&[0.3]), mimic::env::Action::Discrete(1));
/// ```
pub fn train(
    cfg: &BcConfig,
    demos: &Demos,
    init: Option<LearnedPolicy>,
    rng: &mut Rng,
    on_epoch: impl FnMut(&EpochReport),
) -> Result<(LearnedPolicy, BcReport), BcError> {
    train_weighted(cfg, demos, None, init, rng, on_epoch)
}

/// Weighted behavior cloning: [`train`] on the weighted risk `Σ_k w_k ℓ(π(s_k), a_k) / Σ_k w_k`,
/// one weight per pair of `demos` (`None`: all 1, exactly [`train`]).
///
/// The weights are rescaled to mean 1 over the pairs, so that a minibatch drawn uniformly gives
/// an unbiased gradient of the weighted risk with the same step sizes as unweighted BC. The
/// reported training and validation losses and disagreements are weighted the same way (so early
/// stopping watches the weighted risk). DAgger's best policy in hindsight uses it with every
/// pair of round i weighted `1/|D_i|` ([`crate::algos::dagger::hindsight_regret`]).
///
/// ```
/// use mimic::algos::bc::{train_weighted, BcConfig, Demos};
/// use mimic::policy::Labels;
/// use mimic::env::Space;
/// // Two contradicting pairs at the same observation: the heavier label wins.
/// let space = Space::flat_box(vec![-1.0], vec![1.0]);
/// let demos =
///     Demos::from_arrays(&space, &Space::discrete(2), vec![0.5, 0.5], Labels::Discrete(vec![0, 1])).unwrap();
/// let cfg = BcConfig { epochs: 300, patience: None, validation_fraction: 0.0, ..BcConfig::linear() };
/// let rng = &mut mimic::rng::split(0, "bc");
/// let (mut pi, _) = train_weighted(&cfg, &demos, Some(&[1.0, 3.0]), None, rng, |_| {}).unwrap();
/// assert_eq!(pi.act_mode(&[0.5]), mimic::env::Action::Discrete(1));
/// // The cross-entropy minimiser puts probability 3/4 on the heavier label.
/// assert!((pi.log_prob(&[0.5], &mimic::env::Action::Discrete(1)).exp() - 0.75).abs() < 0.02);
/// assert!(train_weighted(&cfg, &demos, Some(&[1.0]), None, rng, |_| {}).is_err());
/// ```
pub fn train_weighted(
    cfg: &BcConfig,
    demos: &Demos,
    weights: Option<&[f64]>,
    init: Option<LearnedPolicy>,
    rng: &mut Rng,
    on_epoch: impl FnMut(&EpochReport),
) -> Result<(LearnedPolicy, BcReport), BcError> {
    cfg.validate()?;
    if demos.is_empty() {
        return Err(BcError::Empty);
    }
    // Weights of mean 1 (f32, as the gradients are).
    let weights: Option<Vec<f32>> = match weights {
        None => None,
        Some(w) => {
            if w.len() != demos.len() {
                return Err(BcError::Demos(format!(
                    "{} sample weights for {} demonstration pairs",
                    w.len(),
                    demos.len()
                )));
            }
            if let Some(bad) = w.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                return Err(BcError::Demos(format!(
                    "sample weight {bad} is not a finite non-negative number"
                )));
            }
            let sum: f64 = w.iter().sum();
            if sum <= 0.0 {
                return Err(BcError::Demos("sample weights sum to 0".into()));
            }
            let scale = w.len() as f64 / sum;
            Some(w.iter().map(|x| (x * scale) as f32).collect())
        }
    };
    let weights = weights.as_deref();
    let loss = cfg.loss_for(demos.action_space());
    let warm = init.is_some();
    let mut policy = match init {
        Some(p) => {
            if p.observation_space() != demos.observation_space() || p.action_space() != demos.action_space()
            {
                return Err(BcError::SpaceMismatch(
                    "warm-start policy and demonstrations have different spaces".into(),
                ));
            }
            p
        }
        None => LearnedPolicy::new_with_init(
            cfg.policy.clone(),
            loss,
            demos.observation_space(),
            demos.action_space(),
            cfg.init,
            rng,
        )?,
    };
    let n = policy.check_batch(demos.obs(), demos.labels())?;

    // Held-out validation split: a random `validation_fraction` of the pairs.
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(rng);
    let n_val = ((n as f64) * cfg.validation_fraction).floor() as usize;
    let n_val = if n - n_val == 0 { 0 } else { n_val };
    let (val_idx, train_idx) = order.split_at(n_val);
    let (val_idx, mut train_idx) = (val_idx.to_vec(), train_idx.to_vec());

    // The normaliser always holds the statistics of all of `demos` (DAgger: the aggregate D of
    // this round, not of round 1). A warm start keeps the function it starts from: the first
    // layer is re-expressed in the new coordinates (`LearnedPolicy::refit_features`).
    if warm {
        policy.refit_features(demos.obs());
    } else {
        policy.fit_features(demos.obs());
    }

    // The shared optimizer (`nn`): PyTorch's Adam with its default constants.
    let adam = Optimizer::new(OptimizerConfig::adam(), policy.params().len())
        .expect("Adam's default constants are valid");
    let grad = vec![0.0f32; policy.params().len()];
    let report =
        BcReport { epochs: Vec::new(), best_epoch: 0, stopped_early: false, n_train: train_idx.len(), n_val };
    // The crate's one minibatch loop (`nn::run_epochs`): a fresh permutation each epoch,
    // early stopping on the held-out loss, θ of the best epoch kept.
    let plan = EpochPlan {
        epochs: cfg.epochs,
        batch_size: cfg.batch_size,
        patience: cfg.patience,
        shuffle: Shuffle::EveryEpoch,
    };
    let mut t = BcEpochs { cfg, policy, demos, weights, val_idx, adam, grad, report, on_epoch };
    let run = run_epochs(&mut t, &plan, &mut train_idx, rng)?;
    let BcEpochs { policy, mut report, .. } = t;
    report.stopped_early = run.stopped_early;
    report.best_epoch = run.best_epoch.unwrap_or(report.epochs.len());
    Ok((policy, report))
}

/// Behavior cloning's epochs as a [`Minibatches`] trainer of [`run_epochs`].
struct BcEpochs<'a, F: FnMut(&EpochReport)> {
    cfg: &'a BcConfig,
    policy: LearnedPolicy,
    demos: &'a Demos,
    weights: Option<&'a [f32]>,
    val_idx: Vec<usize>,
    adam: Optimizer,
    grad: Vec<f32>,
    report: BcReport,
    on_epoch: F,
}

impl<F: FnMut(&EpochReport)> Minibatches for BcEpochs<'_, F> {
    type Error = BcError;
    /// θ ← Adam(θ, ∇[mean ℓ + λ‖θ‖²]) on one minibatch.
    fn step(&mut self, epoch: usize, batch: usize, rows: &[usize]) -> Result<(f64, f64), BcError> {
        let (obs, labels) = (self.demos.obs(), self.demos.labels());
        let l = self.policy.weighted_loss_grad(
            obs,
            labels,
            rows,
            self.weights,
            self.cfg.l2 as f32,
            &mut self.grad,
        );
        // The crate's NaN rule (`nn::non_finite`): nothing is applied on a non-finite loss or
        // gradient, and the run stops naming it.
        if let Some(loss) = non_finite(l, crate::nn::grad_norm(&self.grad) as f64) {
            return Err(BcError::NonFinite { epoch, batch, loss, lr: self.cfg.lr });
        }
        self.adam.step(self.cfg.lr as f32, self.policy.params_mut(), &self.grad);
        let mass = match self.weights {
            None => rows.len() as f64,
            Some(w) => rows.iter().map(|&i| w[i] as f64).sum(),
        };
        Ok((l * rows.len() as f64, mass))
    }
    fn end_epoch(&mut self, epoch: usize, train_loss: f64, rows: &[usize]) -> Result<Option<f64>, BcError> {
        let (obs, labels, w, tol) =
            (self.demos.obs(), self.demos.labels(), self.weights, self.cfg.disagreement_tol);
        let train_disagreement = self.policy.weighted_disagreement(obs, labels, Some(rows), w, tol);
        let (val_loss, val_disagreement) = if self.val_idx.is_empty() {
            (None, None)
        } else {
            (
                Some(self.policy.weighted_mean_loss(obs, labels, Some(&self.val_idx), w)),
                Some(self.policy.weighted_disagreement(obs, labels, Some(&self.val_idx), w, tol)),
            )
        };
        let rep = EpochReport { epoch, train_loss, val_loss, train_disagreement, val_disagreement };
        (self.on_epoch)(&rep);
        self.report.epochs.push(rep);
        Ok(val_loss)
    }
    fn params(&self) -> &[f32] {
        self.policy.params()
    }
    fn params_mut(&mut self) -> &mut [f32] {
        self.policy.params_mut()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demos_reject_bad_pairs() {
        let obs = Space::flat_box(vec![-1.0; 2], vec![1.0; 2]);
        let mut d = Demos::new(&obs, &Space::discrete(2));
        assert!(d.push(&[0.0, 0.0], &Action::Discrete(1)).is_ok());
        assert!(d.push(&[0.0], &Action::Discrete(1)).is_err());
        assert!(d.push(&[0.0, 0.0], &Action::Discrete(2)).is_err());
        assert!(d.push(&[0.0, 0.0], &Action::continuous(&[0.1])).is_err());
        assert_eq!(d.len(), 1);
        let other = Demos::new(&obs, &Space::discrete(3));
        assert!(matches!(d.extend(&other), Err(BcError::SpaceMismatch(_))));
    }

    #[test]
    fn config_rejects_unknown_fields_and_bad_values() {
        assert!(serde_json::from_str::<BcConfig>(r#"{"epoch": 3}"#).is_err());
        let c: BcConfig = serde_json::from_str(r#"{"epochs": 3, "policy": {"type": "linear"}}"#).unwrap();
        assert_eq!((c.epochs, c.policy), (3, PolicyClass::Linear));
        assert!(BcConfig { validation_fraction: 1.0, ..BcConfig::default() }.validate().is_err());
        assert!(BcConfig { batch_size: 0, ..BcConfig::default() }.validate().is_err());
    }

    /// Issue 28 item 8: a diverging run (a step size of 1e30 on an MLP) stops with an error that
    /// names the epoch and the step size, instead of returning a policy of NaN parameters.
    #[test]
    fn a_diverging_loss_is_an_error_not_a_nan_policy() {
        let space = Space::flat_box(vec![-1.0], vec![1.0]);
        let actions = Space::flat_box(vec![-4.0], vec![4.0]);
        let xs: Vec<f32> = (0..64).map(|i| i as f32 / 32.0 - 1.0).collect();
        let ys: Vec<f32> = xs.iter().map(|x| 3.0 * x).collect();
        let demos =
            Demos::from_arrays(&space, &actions, xs, Labels::Continuous { dim: 1, values: ys }).unwrap();
        let cfg = BcConfig {
            epochs: 50,
            lr: 1e30,
            patience: None,
            validation_fraction: 0.0,
            ..BcConfig::default()
        };
        let e = train(&cfg, &demos, None, &mut crate::rng::split(0, "bc"), |_| {}).err().expect("diverges");
        assert!(matches!(e, BcError::NonFinite { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("epoch") && msg.contains("lr"), "{msg}");
        // A sane step size on the same data trains.
        let cfg = BcConfig { epochs: 5, ..cfg };
        let cfg = BcConfig { lr: 1e-3, ..cfg };
        assert!(train(&cfg, &demos, None, &mut crate::rng::split(0, "bc"), |_| {}).is_ok());
    }
}
