//! Learnable policy classes for imitation: linear and multilayer-perceptron maps from an
//! observation to an action distribution, with the losses behavior cloning minimises.
//!
//! A [`LearnedPolicy`] is `π_θ(a | s)` built from
//! 1. features `φ(s)`: a one-hot vector for a `Discrete(n)` observation (so a linear policy is a
//!    table), the standardised observation `(s − μ) / σ` for a `Box` (μ, σ from the training data);
//! 2. a network `f_θ(φ)`: [`PolicyClass::Linear`] (`f = Wφ + b`) or [`PolicyClass::Mlp`] (tanh
//!    hidden layers of configurable sizes, then a linear output layer);
//! 3. a head: for `Discrete(n)` actions the logits of a categorical distribution
//!    `π(a|s) = softmax(f(φ(s)))_a`; for `Box` actions the mean `μ(s) = f(φ(s))` of a diagonal
//!    Gaussian with a state-independent `log σ` (as in Stable-Baselines3).
//!
//! The supervised losses of behavior cloning ([`Loss`]), per sample, averaged over a minibatch:
//! - cross-entropy `−log softmax(f)_{a*}` (discrete: maximum likelihood of the expert's action);
//! - mean squared error `(1/d) Σ_j (μ_j − a*_j)²` (continuous);
//! - Gaussian negative log-likelihood `Σ_j [(a*_j − μ_j)² / (2σ_j²) + log σ_j + ½ log 2π]`
//!   (continuous maximum likelihood, what `imitation`'s BC minimises).
//!
//! plus `λ‖θ‖²` (L2) over all parameters. Gradients are computed by hand (backpropagation through
//! tanh layers) into a flat parameter vector, so that one optimizer step
//! ([`crate::approx::nn::Optimizer`]) updates one slice; nothing here
//! allocates per sample.
//!
//! Acting is deterministic by default (the argmax or the mean, clipped to the action bounds), the
//! decision rule of ERM; [`LearnedPolicy::set_stochastic`] makes [`Policy::act`] sample instead.

use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::env::{Action, ActionVec, Space};
use crate::numeric::argmax;
use crate::policy::Policy;
use crate::rng::Rng;

/// Which function class the policy network belongs to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicyClass {
    /// `f(φ) = Wφ + b`: softmax (multinomial logistic) regression or linear regression.
    Linear,
    /// Tanh hidden layers of the given sizes, then a linear output layer.
    Mlp {
        /// Hidden layer widths, input side first (e.g. `[32, 32]`, imitation's FeedForward32).
        hidden: Vec<usize>,
    },
}

impl PolicyClass {
    /// An MLP with two hidden layers of 32 units (imitation's `FeedForward32Policy`).
    pub fn mlp32() -> Self {
        PolicyClass::Mlp { hidden: vec![32, 32] }
    }
}

/// The supervised loss that behavior cloning minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Cross-entropy of the expert's discrete action (discrete actions only).
    CrossEntropy,
    /// Mean squared error of the mean action (continuous actions only).
    Mse,
    /// Negative log-likelihood under a diagonal Gaussian (continuous actions only).
    GaussianNll,
    /// Negative log-likelihood under a mixture of `k` diagonal Gaussians (continuous actions
    /// only): the network outputs mixing logits, means and log-stds
    /// ([`crate::approx::mixture`]); the mode is the most likely component's mean.
    GaussianMixture {
        /// Number of components, at least 1.
        k: usize,
    },
}

impl Loss {
    /// Whether the loss fits an action space.
    pub fn fits(self, space: &Space) -> bool {
        matches!(
            (self, space),
            (Loss::CrossEntropy, Space::Discrete(_)) | (Loss::Mse | Loss::GaussianNll, Space::Box(_))
        ) || matches!((self, space), (Loss::GaussianMixture { k }, Space::Box(_)) if k >= 1)
    }

    /// The network's output width for an action space: the mixture's raw width for
    /// [`Loss::GaussianMixture`], else the number of actions or the action dimension.
    fn output_width(self, space: &Space) -> usize {
        match (self, space) {
            (_, Space::Discrete(d)) => d.n(),
            (Loss::GaussianMixture { k }, Space::Box(b)) => crate::approx::mixture::width(k, b.dim()),
            (_, Space::Box(b)) => b.dim(),
        }
    }
}

/// Expert labels for a batch of states: indices for discrete actions, flat vectors for continuous.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Labels {
    /// One action index per sample.
    Discrete(Vec<usize>),
    /// `dim` numbers per sample, row-major.
    Continuous {
        /// Action dimension.
        dim: usize,
        /// `len · dim` numbers.
        values: Vec<f32>,
    },
}

impl Labels {
    /// Empty labels of the kind an action space needs.
    pub fn for_space(space: &Space) -> Self {
        match space {
            Space::Discrete(_) => Labels::Discrete(Vec::new()),
            Space::Box(b) => Labels::Continuous { dim: b.dim(), values: Vec::new() },
        }
    }
    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            Labels::Discrete(v) => v.len(),
            Labels::Continuous { dim, values } => values.len() / (*dim).max(1),
        }
    }
    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Sample `i` as an [`Action`].
    pub fn get(&self, i: usize) -> Action {
        match self {
            Labels::Discrete(v) => Action::Discrete(v[i]),
            Labels::Continuous { dim, values } => Action::continuous(&values[i * dim..(i + 1) * dim]),
        }
    }
    /// Append an action; `false` (and nothing appended) when it is of the other kind or length.
    pub fn push(&mut self, a: &Action) -> bool {
        match (self, a) {
            (Labels::Discrete(v), Action::Discrete(i)) => {
                v.push(*i);
                true
            }
            (Labels::Continuous { dim, values }, Action::Continuous(x)) if x.len() == *dim => {
                values.extend_from_slice(x);
                true
            }
            _ => false,
        }
    }
    /// Append all samples of `other`; `false` when the kinds differ.
    pub fn extend(&mut self, other: &Labels) -> bool {
        match (self, other) {
            (Labels::Discrete(v), Labels::Discrete(w)) => {
                v.extend_from_slice(w);
                true
            }
            (Labels::Continuous { dim, values }, Labels::Continuous { dim: d2, values: w }) if dim == d2 => {
                values.extend_from_slice(w);
                true
            }
            _ => false,
        }
    }
    /// The samples at `idx`, in that order.
    pub fn select(&self, idx: &[usize]) -> Labels {
        match self {
            Labels::Discrete(v) => Labels::Discrete(idx.iter().map(|&i| v[i]).collect()),
            Labels::Continuous { dim, values } => Labels::Continuous {
                dim: *dim,
                values: idx.iter().flat_map(|&i| values[i * dim..(i + 1) * dim].iter().copied()).collect(),
            },
        }
    }
}

/// Why a policy could not be built or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The loss does not fit the action space (e.g. cross-entropy on a `Box`).
    #[error("loss {loss:?} does not fit the action space {space}")]
    LossSpace {
        /// the loss
        loss: Loss,
        /// the action space
        space: Space,
    },
    /// A hidden layer of width 0.
    #[error("MLP hidden layer {index} has width 0")]
    EmptyLayer {
        /// which layer
        index: usize,
    },
    /// An observation or label batch of the wrong size.
    #[error("{0}")]
    Shape(String),
    /// A saved policy that cannot be read.
    #[error("{0}")]
    Load(String),
}

/// How observations become network inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Features {
    /// `Discrete(n)` observation → one-hot of length n.
    OneHot(usize),
    /// `(s − mean) · inv_std`, per coordinate.
    Standardize { mean: Vec<f32>, inv_std: Vec<f32> },
}

/// A learnable policy `π_θ(a|s)`: features, network and head (see the module docs).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LearnedPolicy {
    class: PolicyClass,
    loss: Loss,
    observation_space: Space,
    action_space: Space,
    /// Env id the policy was trained on, if known (checked when a run is loaded for another env).
    env_id: Option<String>,
    features: Features,
    /// Layer sizes: input, hidden..., output.
    sizes: Vec<usize>,
    /// Flat parameters: per layer `W` (out × in, row-major) then `b` (out); then `log σ`
    /// (Gaussian head only).
    params: Vec<f32>,
    stochastic: bool,
    #[serde(skip)]
    scratch: Scratch,
}

/// Per-layer activations and deltas, reused across samples.
#[derive(Clone, Debug, Default)]
struct Scratch {
    acts: Vec<Vec<f32>>,
    deltas: Vec<Vec<f32>>,
}

impl LearnedPolicy {
    /// A freshly initialised policy: Glorot-uniform weights, zero biases, output layer scaled by
    /// 0.1, `log σ = 0`; features standardise with mean 0 and std 1 until
    /// [`fit_features`](Self::fit_features) is called.
    pub fn new(
        class: PolicyClass,
        loss: Loss,
        observation_space: &Space,
        action_space: &Space,
        rng: &mut Rng,
    ) -> Result<Self, PolicyError> {
        if !loss.fits(action_space) {
            return Err(PolicyError::LossSpace { loss, space: action_space.clone() });
        }
        let features = match observation_space {
            Space::Discrete(d) => Features::OneHot(d.n()),
            Space::Box(b) => Features::Standardize { mean: vec![0.0; b.dim()], inv_std: vec![1.0; b.dim()] },
        };
        let n_in = match &features {
            Features::OneHot(n) => *n,
            Features::Standardize { mean, .. } => mean.len(),
        };
        let n_out = loss.output_width(action_space);
        let mut sizes = vec![n_in];
        if let PolicyClass::Mlp { hidden } = &class {
            if let Some(index) = hidden.iter().position(|&h| h == 0) {
                return Err(PolicyError::EmptyLayer { index });
            }
            sizes.extend_from_slice(hidden);
        }
        sizes.push(n_out);
        let mut params = Vec::new();
        let layers = sizes.len() - 1;
        for l in 0..layers {
            let (i, o) = (sizes[l], sizes[l + 1]);
            let limit = (6.0 / (i + o) as f64).sqrt() * if l + 1 == layers { 0.1 } else { 1.0 };
            for _ in 0..i * o {
                params.push(rng.random_range(-limit..=limit) as f32);
            }
            params.extend(std::iter::repeat_n(0.0, o));
        }
        if loss == Loss::GaussianNll {
            params.extend(std::iter::repeat_n(0.0, n_out));
        }
        if let (Loss::GaussianMixture { k }, Space::Box(b)) = (loss, action_space) {
            // Spread the components' mean biases over the action range so that they differ.
            let bias0 = params.len() - n_out;
            for c in 0..k {
                for (j, (lo, hi)) in b.low().iter().zip(b.high()).enumerate() {
                    let t = (c as f32 + 0.5) / k as f32;
                    let v = if lo.is_finite() && hi.is_finite() { lo + t * (hi - lo) } else { t * 2.0 - 1.0 };
                    params[bias0 + k + c * b.dim() + j] = v;
                }
            }
        }
        Ok(Self {
            class,
            loss,
            observation_space: observation_space.clone(),
            action_space: action_space.clone(),
            env_id: None,
            features,
            sizes,
            params,
            stochastic: false,
            scratch: Scratch::default(),
        })
    }

    /// Set the standardisation of `Box` observations from data (`obs` flat, row-major):
    /// per coordinate mean and `1 / max(std, 1e-6)`. No effect for one-hot features.
    pub fn fit_features(&mut self, obs: &[f32]) {
        if let Features::Standardize { mean, inv_std } = &mut self.features {
            let d = mean.len();
            let n = obs.len() / d.max(1);
            if n == 0 {
                return;
            }
            for j in 0..d {
                let m = (0..n).map(|i| obs[i * d + j] as f64).sum::<f64>() / n as f64;
                let v = (0..n).map(|i| (obs[i * d + j] as f64 - m).powi(2)).sum::<f64>() / n as f64;
                mean[j] = m as f32;
                inv_std[j] = (1.0 / v.sqrt().max(1e-6)) as f32;
            }
        }
    }

    /// Refit the standardisation of `Box` observations to `obs` (as [`fit_features`](Self::fit_features))
    /// **without changing the function**: the first layer is re-expressed in the new coordinates,
    /// `W' = W · diag(inv_std / inv_std')`, `b' = b + W · diag(inv_std) · (mean' − mean)`, so that
    /// `W'·(s − mean')·inv_std' + b' = W·(s − mean)·inv_std + b` for every `s` (up to rounding).
    ///
    /// This is what a warm start under a changed normaliser means: DAgger's `π̂_{i+1}` starts
    /// from `π̂_i`'s function (not from its raw weights read in shifted coordinates) while its
    /// inputs are standardised with the statistics of the aggregate D. No effect for one-hot
    /// features or empty `obs`.
    ///
    /// ```
    /// use mimic::approx::policy::{LearnedPolicy, Loss, PolicyClass};
    /// use mimic::env::Space;
    /// let obs_space = Space::flat_box(vec![-10.0; 2], vec![10.0; 2]);
    /// let rng = &mut mimic::rng::split(0, "doc");
    /// let mut pi = LearnedPolicy::new(PolicyClass::Mlp { hidden: vec![8] }, Loss::Mse, &obs_space,
    ///     &Space::flat_box(vec![-1.0], vec![1.0]), rng).unwrap();
    /// pi.fit_features(&[0.0, 1.0, 2.0, 5.0]);
    /// let (mut before, mut after) = ([0.0f32], [0.0f32]);
    /// pi.output(&[3.0, -4.0], &mut before);
    /// pi.refit_features(&[7.0, 0.0, 9.0, 0.5, 8.0, 1.0]);
    /// assert_eq!(pi.standardization().unwrap().0, &[8.0, 0.5]);
    /// pi.output(&[3.0, -4.0], &mut after);
    /// assert!((before[0] - after[0]).abs() < 1e-5);
    /// ```
    pub fn refit_features(&mut self, obs: &[f32]) {
        let Some((old_mean, old_inv)) = self.standardization().map(|(m, s)| (m.to_vec(), s.to_vec())) else {
            return;
        };
        self.fit_features(obs);
        let (new_mean, new_inv) = match &self.features {
            Features::Standardize { mean, inv_std } => (mean.clone(), inv_std.clone()),
            Features::OneHot(_) => return,
        };
        let (ni, no) = (self.sizes[0], self.sizes[1]);
        let (w, b) = self.params[..ni * no + no].split_at_mut(ni * no);
        for o in 0..no {
            let row = &mut w[o * ni..(o + 1) * ni];
            let mut shift = 0.0f64;
            for j in 0..ni {
                // W·diag(a)·(μ' − μ), accumulated with the old row.
                shift += row[j] as f64 * old_inv[j] as f64 * (new_mean[j] as f64 - old_mean[j] as f64);
                row[j] = (row[j] as f64 * old_inv[j] as f64 / new_inv[j] as f64) as f32;
            }
            b[o] = (b[o] as f64 + shift) as f32;
        }
    }

    /// The standardisation of `Box` observations, `(mean, inv_std)` per coordinate; `None` for
    /// one-hot (`Discrete`) features.
    pub fn standardization(&self) -> Option<(&[f32], &[f32])> {
        match &self.features {
            Features::Standardize { mean, inv_std } => Some((mean, inv_std)),
            Features::OneHot(_) => None,
        }
    }

    /// The function class.
    pub fn class(&self) -> &PolicyClass {
        &self.class
    }
    /// The loss it is trained with.
    pub fn loss(&self) -> Loss {
        self.loss
    }
    /// Its observation space.
    pub fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    /// Its action space.
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }
    /// The env id recorded with it, if any.
    pub fn env_id(&self) -> Option<&str> {
        self.env_id.as_deref()
    }
    /// Record the env id it is trained for.
    pub fn set_env_id(&mut self, id: impl Into<String>) {
        self.env_id = Some(id.into());
    }
    /// Sample from the distribution in [`Policy::act`] instead of taking its mode.
    pub fn set_stochastic(&mut self, stochastic: bool) {
        self.stochastic = stochastic;
    }
    /// The flat parameter vector θ.
    pub fn params(&self) -> &[f32] {
        &self.params
    }
    /// Mutable θ (for optimisers).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    /// Number of network outputs (actions for discrete, action dimension for continuous).
    pub fn n_outputs(&self) -> usize {
        *self.sizes.last().expect("at least two layer sizes")
    }
    /// Flat length of one observation.
    pub fn obs_dim(&self) -> usize {
        self.observation_space.flat_dim()
    }

    fn log_std(&self) -> &[f32] {
        let n = self.n_outputs();
        &self.params[self.params.len() - n..]
    }

    fn ensure_scratch(&mut self) {
        if self.scratch.acts.len() != self.sizes.len() {
            self.scratch.acts = self.sizes.iter().map(|&s| vec![0.0; s]).collect();
            self.scratch.deltas = self.sizes.iter().map(|&s| vec![0.0; s]).collect();
        }
    }

    /// Forward pass for one observation into the scratch activations; returns nothing, the
    /// output is `scratch.acts.last()`.
    fn forward(&mut self, obs: &[f32]) {
        self.ensure_scratch();
        let Scratch { acts, .. } = &mut self.scratch;
        match &self.features {
            Features::OneHot(n) => {
                acts[0].iter_mut().for_each(|v| *v = 0.0);
                let i = (obs[0].max(0.0) as usize).min(n - 1);
                acts[0][i] = 1.0;
            }
            Features::Standardize { mean, inv_std } => {
                for j in 0..mean.len() {
                    acts[0][j] = (obs[j] - mean[j]) * inv_std[j];
                }
            }
        }
        let layers = self.sizes.len() - 1;
        let mut off = 0;
        for l in 0..layers {
            let (ni, no) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = (&self.params[off..off + ni * no], &self.params[off + ni * no..off + ni * no + no]);
            let (lo, hi) = acts.split_at_mut(l + 1);
            let (x, y) = (&lo[l], &mut hi[0]);
            for o in 0..no {
                y[o] = b[o] + dot(&w[o * ni..(o + 1) * ni], x);
            }
            if l + 1 < layers {
                y.iter_mut().for_each(|v| *v = tanh(*v));
            }
            off += ni * no + no;
        }
    }

    /// The network output `f_θ(φ(s))` (logits or mean) for one observation, into `out`.
    pub fn output(&mut self, obs: &[f32], out: &mut [f32]) {
        self.forward(obs);
        out.copy_from_slice(self.scratch.acts.last().expect("output layer"));
    }

    /// The mode of `π(·|s)`: the argmax action (lowest index on ties) or the mean clipped to the
    /// action bounds.
    pub fn act_mode(&mut self, obs: &[f32]) -> Action {
        self.forward(obs);
        let out = self.scratch.acts.last().expect("output layer");
        match &self.action_space {
            Space::Discrete(_) => Action::Discrete(argmax(out)),
            Space::Box(b) if matches!(self.loss, Loss::GaussianMixture { .. }) => {
                let mut v = ActionVec::from_elem(0.0, b.dim());
                crate::approx::mixture::mode(out, &mut v);
                Action::Continuous(b.low().iter().zip(b.high()).zip(v).map(|((lo, hi), x)| x.clamp(*lo, *hi)).collect())
            }
            Space::Box(b) => {
                let v: ActionVec = out
                    .iter()
                    .zip(b.low().iter().zip(b.high()))
                    .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
                    .collect();
                Action::Continuous(v)
            }
        }
    }

    /// A draw from `π(·|s)`: categorical on the softmax, or the Gaussian (σ = 1 for an MSE policy),
    /// clipped to the bounds.
    pub fn act_sample(&mut self, obs: &[f32], rng: &mut Rng) -> Action {
        self.forward(obs);
        let n = self.n_outputs();
        let gaussian = self.loss == Loss::GaussianNll;
        let out = self.scratch.acts.last().expect("output layer");
        match &self.action_space {
            Space::Discrete(_) => {
                let m = out.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
                let z: f64 = out.iter().map(|&x| (x as f64 - m).exp()).sum();
                let mut u = rng.random::<f64>() * z;
                for (i, &x) in out.iter().enumerate() {
                    u -= (x as f64 - m).exp();
                    if u < 0.0 {
                        return Action::Discrete(i);
                    }
                }
                Action::Discrete(n - 1)
            }
            Space::Box(b) if matches!(self.loss, Loss::GaussianMixture { .. }) => {
                let mut v = ActionVec::from_elem(0.0, b.dim());
                crate::approx::mixture::sample(out, rng, &mut v);
                Action::Continuous(b.low().iter().zip(b.high()).zip(v).map(|((lo, hi), x)| x.clamp(*lo, *hi)).collect())
            }
            Space::Box(b) => {
                let ls = &self.params[self.params.len() - n..];
                let v: ActionVec = (0..n)
                    .map(|j| {
                        let sigma = if gaussian { (ls[j] as f64).exp() } else { 1.0 };
                        let e: f64 = StandardNormal.sample(rng);
                        ((out[j] as f64 + sigma * e) as f32).clamp(b.low()[j], b.high()[j])
                    })
                    .collect();
                Action::Continuous(v)
            }
        }
    }

    /// `log π(a|s)`. For an MSE-trained policy the Gaussian has σ = 1 (documented convention).
    /// An action of the wrong kind gives `-∞`.
    pub fn log_prob(&mut self, obs: &[f32], a: &Action) -> f64 {
        self.forward(obs);
        let n = self.n_outputs();
        let out = self.scratch.acts.last().expect("output layer");
        match a {
            Action::Discrete(i) if self.action_space.n().is_some() && *i < n => log_softmax_at(out, *i),
            Action::Continuous(x)
                if matches!(self.loss, Loss::GaussianMixture { .. }) && x.len() == self.action_space.flat_dim() =>
            {
                -crate::approx::mixture::nll(out, x)
            }
            Action::Continuous(x) if self.action_space.n().is_none() && x.len() == n => {
                let ls = &self.params[self.params.len() - n..];
                (0..n)
                    .map(|j| {
                        let log_sigma = if self.loss == Loss::GaussianNll { ls[j] as f64 } else { 0.0 };
                        gaussian_log_density(x[j] as f64, out[j] as f64, log_sigma)
                    })
                    .sum()
            }
            _ => f64::NEG_INFINITY,
        }
    }

    /// The per-sample loss of this policy on one `(s, a*)` pair (no L2 term).
    fn sample_loss(&mut self, obs: &[f32], labels: &Labels, i: usize) -> f64 {
        self.forward(obs);
        let n = self.n_outputs();
        let out = self.scratch.acts.last().expect("output layer");
        match (self.loss, labels) {
            (Loss::CrossEntropy, Labels::Discrete(y)) => -log_softmax_at(out, y[i]),
            (Loss::Mse, Labels::Continuous { dim, values }) => {
                let a = &values[i * dim..(i + 1) * dim];
                (0..n).map(|j| (out[j] as f64 - a[j] as f64).powi(2)).sum::<f64>() / n as f64
            }
            (Loss::GaussianNll, Labels::Continuous { dim, values }) => {
                let a = &values[i * dim..(i + 1) * dim];
                let ls = self.log_std();
                -(0..n).map(|j| gaussian_log_density(a[j] as f64, out[j] as f64, ls[j] as f64)).sum::<f64>()
            }
            (Loss::GaussianMixture { .. }, Labels::Continuous { dim, values }) => {
                crate::approx::mixture::nll(out, &values[i * dim..(i + 1) * dim])
            }
            _ => f64::NAN,
        }
    }

    /// Check that `obs` (flat) and `labels` describe the same number of samples of this policy's
    /// spaces.
    pub fn check_batch(&self, obs: &[f32], labels: &Labels) -> Result<usize, PolicyError> {
        let d = self.obs_dim();
        if obs.len() % d != 0 {
            return Err(PolicyError::Shape(format!(
                "observation buffer of {} numbers is not a multiple of the observation dimension {d}",
                obs.len()
            )));
        }
        let n = obs.len() / d;
        if labels.len() != n {
            return Err(PolicyError::Shape(format!("{n} observations but {} labels", labels.len())));
        }
        let ok = match (&self.action_space, labels) {
            (Space::Discrete(s), Labels::Discrete(y)) => y.iter().all(|&a| a < s.n()),
            (Space::Box(b), Labels::Continuous { dim, .. }) => *dim == b.dim(),
            _ => false,
        };
        if !ok {
            return Err(PolicyError::Shape(format!(
                "labels do not fit the action space {}",
                self.action_space
            )));
        }
        Ok(n)
    }

    /// Mean loss (no L2 term) over the samples `idx` (all when `None`) of a batch.
    pub fn mean_loss(&mut self, obs: &[f32], labels: &Labels, idx: Option<&[usize]>) -> f64 {
        self.weighted_mean_loss(obs, labels, idx, None)
    }

    /// The weighted mean loss `Σ_i w_i ℓ_i / Σ_i w_i` over the samples `idx` (all when `None`);
    /// `weights` has one entry per sample of the batch (`None`: all 1, i.e. [`mean_loss`](Self::mean_loss)).
    /// NaN when the selected weights sum to 0.
    pub fn weighted_mean_loss(
        &mut self,
        obs: &[f32],
        labels: &Labels,
        idx: Option<&[usize]>,
        weights: Option<&[f32]>,
    ) -> f64 {
        let d = self.obs_dim();
        let n = labels.len();
        let mut total = 0.0;
        let mut mass = 0.0f64;
        let mut add = |p: &mut Self, i: usize| {
            let w = weights.map_or(1.0, |w| w[i] as f64);
            total += w * p.sample_loss(&obs[i * d..(i + 1) * d], labels, i);
            mass += w;
        };
        match idx {
            Some(ix) => ix.iter().for_each(|&i| add(self, i)),
            None => (0..n).for_each(|i| add(self, i)),
        }
        if mass == 0.0 {
            f64::NAN
        } else {
            total / mass
        }
    }

    /// The action disagreement rate with the expert (the lecture's ε): the fraction of samples
    /// whose mode action differs from the label. Continuous actions disagree when some coordinate
    /// differs by more than `tol` (absolute).
    pub fn disagreement(&mut self, obs: &[f32], labels: &Labels, idx: Option<&[usize]>, tol: f32) -> f64 {
        self.weighted_disagreement(obs, labels, idx, None, tol)
    }

    /// [`disagreement`](Self::disagreement) with one weight per sample of the batch:
    /// `Σ_i w_i 1[π̂(s_i) ≠ a_i] / Σ_i w_i` (NaN when the selected weights sum to 0).
    pub fn weighted_disagreement(
        &mut self,
        obs: &[f32],
        labels: &Labels,
        idx: Option<&[usize]>,
        weights: Option<&[f32]>,
        tol: f32,
    ) -> f64 {
        let d = self.obs_dim();
        let all: Vec<usize>;
        let ix = match idx {
            Some(ix) => ix,
            None => {
                all = (0..labels.len()).collect();
                &all
            }
        };
        let mut wrong = 0.0f64;
        let mut mass = 0.0f64;
        for &i in ix {
            let a = self.act_mode(&obs[i * d..(i + 1) * d]);
            let bad = match (&a, labels) {
                (Action::Discrete(x), Labels::Discrete(y)) => *x != y[i],
                (Action::Continuous(x), Labels::Continuous { dim, values }) => {
                    x.iter().zip(&values[i * dim..(i + 1) * dim]).any(|(p, q)| (p - q).abs() > tol)
                }
                _ => true,
            };
            let w = weights.map_or(1.0, |w| w[i] as f64);
            wrong += if bad { w } else { 0.0 };
            mass += w;
        }
        if mass == 0.0 {
            f64::NAN
        } else {
            wrong / mass
        }
    }

    /// The imitation reward of the lecture, `r(s, a*) = log π̂(a* | s)`, averaged over a batch: the
    /// mean log-likelihood of the expert's actions (its negative is the cross-entropy loss).
    pub fn mean_log_likelihood(&mut self, obs: &[f32], labels: &Labels) -> f64 {
        let d = self.obs_dim();
        let n = labels.len();
        if n == 0 {
            return f64::NAN;
        }
        (0..n).map(|i| self.log_prob(&obs[i * d..(i + 1) * d], &labels.get(i))).sum::<f64>() / n as f64
    }

    /// Add the gradient of the mean loss over `idx` plus `l2 · ‖θ‖²` into `grad` (zeroed here);
    /// returns the mean loss (without the L2 term). Backpropagation through the tanh layers.
    pub fn loss_grad(
        &mut self,
        obs: &[f32],
        labels: &Labels,
        idx: &[usize],
        l2: f32,
        grad: &mut [f32],
    ) -> f64 {
        self.weighted_loss_grad(obs, labels, idx, None, l2, grad)
    }

    /// [`loss_grad`](Self::loss_grad) of the weighted objective `(1/|idx|) Σ_{i∈idx} w_i ℓ_i +
    /// l2 · ‖θ‖²` (`weights`: one entry per sample of the batch; `None`: all 1). With weights of
    /// mean 1 over a data set, a uniformly drawn minibatch gives an unbiased gradient of the
    /// weighted risk `Σ_i w_i ℓ_i / Σ_i w_i`. Returns `(1/|idx|) Σ w_i ℓ_i`.
    pub fn weighted_loss_grad(
        &mut self,
        obs: &[f32],
        labels: &Labels,
        idx: &[usize],
        weights: Option<&[f32]>,
        l2: f32,
        grad: &mut [f32],
    ) -> f64 {
        grad.iter_mut().for_each(|g| *g = 0.0);
        self.ensure_scratch();
        let d = self.obs_dim();
        let n_out = self.n_outputs();
        let layers = self.sizes.len() - 1;
        let inv_b = 1.0 / idx.len().max(1) as f32;
        let n_params = self.params.len();
        let mut total = 0.0;
        for &i in idx {
            let x = &obs[i * d..(i + 1) * d];
            // Sample i's share of the minibatch gradient: w_i / |idx| (1 / |idx| unweighted).
            let w_i = weights.map_or(1.0, |w| w[i]);
            let scale = w_i * inv_b;
            total += w_i as f64 * self.sample_loss(x, labels, i); // runs the forward pass
                                                                  // δ_L = ∂ℓ/∂f at the output layer.
            {
                let out = &self.scratch.acts[layers];
                let delta = &mut self.scratch.deltas[layers];
                match (self.loss, labels) {
                    (Loss::CrossEntropy, Labels::Discrete(y)) => {
                        // ∂(−log softmax_y)/∂f_k = p_k − 1[k = y]
                        let m = out.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                        let z: f32 = out.iter().map(|&v| (v - m).exp()).sum();
                        for k in 0..n_out {
                            delta[k] = (out[k] - m).exp() / z - if k == y[i] { 1.0 } else { 0.0 };
                        }
                    }
                    (Loss::Mse, Labels::Continuous { dim, values }) => {
                        let a = &values[i * dim..(i + 1) * dim];
                        for k in 0..n_out {
                            delta[k] = 2.0 * (out[k] - a[k]) / n_out as f32;
                        }
                    }
                    (Loss::GaussianNll, Labels::Continuous { dim, values }) => {
                        let a = &values[i * dim..(i + 1) * dim];
                        for k in 0..n_out {
                            let ls = self.params[n_params - n_out + k];
                            let inv_var = (-2.0 * ls).exp();
                            let r = a[k] - out[k];
                            delta[k] = -r * inv_var; // ∂/∂μ of (a−μ)²/(2σ²)
                                                     // ∂/∂log σ of (a−μ)²/(2σ²) + log σ = 1 − (a−μ)²/σ²
                            grad[n_params - n_out + k] += (1.0 - r * r * inv_var) * scale;
                        }
                    }
                    (Loss::GaussianMixture { .. }, Labels::Continuous { dim, values }) => {
                        crate::approx::mixture::nll_and_grad(out, &values[i * dim..(i + 1) * dim], delta);
                    }
                    _ => {}
                }
            }
            // Backward through the layers: ∂ℓ/∂W_l = δ_l h_{l−1}ᵀ, δ_{l−1} = (W_lᵀ δ_l) ⊙ (1 − h²).
            let mut off_end = n_params - if self.loss == Loss::GaussianNll { n_out } else { 0 };
            for l in (0..layers).rev() {
                let (ni, no) = (self.sizes[l], self.sizes[l + 1]);
                let off = off_end - (ni * no + no);
                let (acts, deltas) = (&self.scratch.acts, &mut self.scratch.deltas);
                let (dlo, dhi) = deltas.split_at_mut(l + 1);
                let delta = &dhi[0];
                let h = &acts[l];
                for o in 0..no {
                    let g = delta[o] * scale;
                    axpy(g, h, &mut grad[off + o * ni..off + (o + 1) * ni]);
                    grad[off + ni * no + o] += g;
                }
                if l > 0 {
                    // δ_{l−1} = (W_lᵀ δ_l) ⊙ (1 − h²), accumulated row by row of W_l (contiguous).
                    let w = &self.params[off..off + ni * no];
                    let prev = &mut dlo[l];
                    prev.iter_mut().for_each(|p| *p = 0.0);
                    for o in 0..no {
                        axpy(delta[o], &w[o * ni..(o + 1) * ni], prev);
                    }
                    for (p, &hk) in prev.iter_mut().zip(h) {
                        *p *= 1.0 - hk * hk;
                    }
                }
                off_end = off;
            }
        }
        if l2 > 0.0 {
            for (g, p) in grad.iter_mut().zip(&self.params) {
                *g += 2.0 * l2 * p;
            }
        }
        total / idx.len().max(1) as f64
    }

    /// Write the policy as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a policy serialises")
    }

    /// Read a policy written by [`to_json`](Self::to_json), checking its invariants: layer sizes
    /// that fit the spaces, the features and the class, a parameter count that fits the sizes, a
    /// loss that fits the action space and finite feature scaling. Anything else is an error
    /// (never a panic, and never a policy that would panic when it acts).
    pub fn from_json(text: &str) -> Result<Self, PolicyError> {
        let p: Self =
            serde_json::from_str(text).map_err(|e| PolicyError::Load(format!("not a mimic policy: {e}")))?;
        p.check_invariants()
            .map_err(|why| PolicyError::Load(format!("saved policy is inconsistent: {why}")))?;
        Ok(p)
    }

    /// Everything [`from_json`](Self::from_json) checks.
    fn check_invariants(&self) -> Result<(), String> {
        let sizes = &self.sizes;
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(format!("layer sizes {sizes:?} need an input and an output, none of width 0"));
        }
        let n_in = match (&self.features, &self.observation_space) {
            (Features::OneHot(n), Space::Discrete(d)) if *n == d.n() => *n,
            (Features::Standardize { mean, inv_std }, Space::Box(b))
                if mean.len() == b.dim() && inv_std.len() == b.dim() =>
            {
                if mean.iter().chain(inv_std).any(|x| !x.is_finite()) {
                    return Err("feature scaling has a non-finite number".into());
                }
                mean.len()
            }
            _ => return Err(format!("features do not fit the observation space {}", self.observation_space)),
        };
        if !self.loss.fits(&self.action_space) {
            return Err(format!("loss {:?} does not fit the action space {}", self.loss, self.action_space));
        }
        let n_out = self.loss.output_width(&self.action_space);
        if sizes[0] != n_in || sizes[sizes.len() - 1] != n_out {
            return Err(format!(
                "layer sizes {sizes:?} do not start at {n_in} inputs and end at {n_out} outputs"
            ));
        }
        match &self.class {
            PolicyClass::Linear if sizes.len() == 2 => {}
            PolicyClass::Mlp { hidden } if hidden[..] == sizes[1..sizes.len() - 1] => {}
            c => return Err(format!("layer sizes {sizes:?} do not fit the class {c:?}")),
        }
        if !self.loss.fits(&self.action_space) {
            return Err(format!("loss {:?} does not fit the action space {}", self.loss, self.action_space));
        }
        let mut want = 0usize;
        for w in sizes.windows(2) {
            want = w[0]
                .checked_mul(w[1])
                .and_then(|x| x.checked_add(w[1]))
                .and_then(|x| x.checked_add(want))
                .ok_or_else(|| format!("layer sizes {sizes:?} overflow"))?;
        }
        if self.loss == Loss::GaussianNll {
            want = want.checked_add(n_out).ok_or_else(|| format!("layer sizes {sizes:?} overflow"))?;
        }
        if self.params.len() != want {
            return Err(format!("{} parameters, the layer sizes {sizes:?} need {want}", self.params.len()));
        }
        Ok(())
    }
}

/// Key of the policy description in a safetensors file's metadata.
pub const SAFETENSORS_KEY: &str = "mimic_policy";

impl LearnedPolicy {
    /// The policy as a safetensors file: one `params` tensor (f32, little-endian; the flat layout
    /// documented on the struct) and, in the metadata under [`SAFETENSORS_KEY`], the JSON of
    /// everything else (class, loss, spaces, env id, feature scaling, layer sizes), plus
    /// `mimic_version`, so the file describes itself.
    pub fn to_safetensors(&self) -> Result<Vec<u8>, PolicyError> {
        let mut header = self.clone();
        header.params = Vec::new();
        let desc = serde_json::to_string(&header).map_err(|e| PolicyError::Load(e.to_string()))?;
        let bytes: Vec<u8> = self.params.iter().flat_map(|p| p.to_le_bytes()).collect();
        let view =
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![self.params.len()], &bytes)
                .map_err(|e| PolicyError::Load(e.to_string()))?;
        let meta = std::collections::BTreeMap::from([
            (SAFETENSORS_KEY.to_string(), desc),
            ("mimic_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ]);
        // Sorted header keys: the same policy gives the same bytes in every process.
        crate::approx::nn::io::safetensors_bytes(vec![("params".to_string(), view)], &meta)
            .map_err(PolicyError::Load)
    }

    /// Read a policy written by [`to_safetensors`](Self::to_safetensors), checking its invariants.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, PolicyError> {
        crate::approx::nn::io::guard_load(|| Self::from_safetensors_inner(bytes), PolicyError::Load)?
    }

    fn from_safetensors_inner(bytes: &[u8]) -> Result<Self, PolicyError> {
        let bad = |w: String| PolicyError::Load(format!("not a mimic policy file: {w}"));
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
        let desc = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(SAFETENSORS_KEY))
            .ok_or_else(|| bad(format!("no '{SAFETENSORS_KEY}' entry in the metadata")))?
            .clone();
        let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
        let t = tensors.tensor("params").map_err(|e| bad(e.to_string()))?;
        if t.dtype() != safetensors::Dtype::F32 {
            return Err(bad(format!("params has dtype {:?}, expected F32", t.dtype())));
        }
        let params: Vec<f32> =
            t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        let mut p: Self = serde_json::from_str(&desc).map_err(|e| bad(e.to_string()))?;
        p.params = params;
        // Same invariant checks as JSON loading.
        Self::from_json(&p.to_json())
    }
}

impl Policy for LearnedPolicy {
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Action {
        if self.stochastic {
            self.act_sample(obs, rng)
        } else {
            self.act_mode(obs)
        }
    }
    fn name(&self) -> String {
        match &self.class {
            PolicyClass::Linear => "learned:linear".into(),
            PolicyClass::Mlp { hidden } => format!("learned:mlp{hidden:?}"),
        }
    }
}

fn log_softmax_at(out: &[f32], i: usize) -> f64 {
    let m = out.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
    let z: f64 = out.iter().map(|&x| (x as f64 - m).exp()).sum();
    out[i] as f64 - m - z.ln()
}

fn gaussian_log_density(x: f64, mu: f64, log_sigma: f64) -> f64 {
    let r = (x - mu) * (-log_sigma).exp();
    -0.5 * r * r - log_sigma - 0.5 * (2.0 * std::f64::consts::PI).ln()
}

/// `Σ_k a_k b_k` with eight independent partial sums, so that the compiler vectorises it (a single
/// running sum cannot be reordered); the partial sums are added pairwise.
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    let mut acc = [0.0f32; 8];
    for (x, y) in ca.zip(cb) {
        for j in 0..8 {
            acc[j] += x[j] * y[j];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// `tanh x` as a rational function, branch-free so that a layer's activations vectorise (glibc's
/// scalar `tanhf` took two thirds of a BC step): `x·P(x²)/Q(x²)` with P of degree 6 and Q of degree 3
/// in x², on `x` clamped to ±7.9053 where `tanh` rounds to ±1 in f32 (the approximation Eigen uses
/// for `tanh` on floats). Largest absolute error 4e-7 over ℝ (a few ulp near ±1; 2e-7 relative
/// near 0), checked against f64 `tanh` by a test.
#[inline]
fn tanh(x: f32) -> f32 {
    const A: [f32; 7] = [
        4.893_524_6e-3,
        6.372_619_3e-4,
        1.485_722_4e-5,
        5.122_297e-8,
        -8.604_671_5e-11,
        2.000_187_9e-13,
        -2.760_768_5e-16,
    ];
    const B: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347_1e-4, 1.198_258_4e-6];
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let mut p = A[6];
    for &c in A[..6].iter().rev() {
        p = p * x2 + c;
    }
    let mut q = B[3];
    for &c in B[..3].iter().rev() {
        q = q * x2 + c;
    }
    x * p / q
}

/// `y ← y + α x` (contiguous: vectorises).
#[inline]
fn axpy(alpha: f32, x: &[f32], y: &mut [f32]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rational_tanh_is_within_its_error_bound() {
        let mut worst: f64 = 0.0;
        for i in -2_000_000..=2_000_000 {
            let x = i as f32 * 5e-6; // ±10 in steps of 5e-6
            let e = (tanh(x) as f64 - (x as f64).tanh()).abs();
            worst = worst.max(e);
            assert!(tanh(x).abs() <= 1.0, "{x}");
        }
        assert!(worst < 4.5e-7, "largest error {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(tanh(-1e30), -1.0);
        // Near 0 the error is relative: tanh x ≈ x.
        assert!(((tanh(1e-5) - 1e-5) / 1e-5).abs() < 1e-6);
    }

    #[test]
    fn safetensors_round_trip_keeps_the_policy_and_rejects_garbage() {
        let mut rng = crate::rng::split(5, "test");
        let obs = Space::flat_box(vec![-1.0, f32::NEG_INFINITY], vec![1.0, f32::INFINITY]);
        let mut p = LearnedPolicy::new(
            PolicyClass::Mlp { hidden: vec![8] },
            Loss::GaussianNll,
            &obs,
            &Space::flat_box(vec![-2.0], vec![2.0]),
            &mut rng,
        )
        .unwrap();
        p.set_env_id("Pendulum-v1");
        let bytes = p.to_safetensors().unwrap();
        let mut q = LearnedPolicy::from_safetensors(&bytes).unwrap();
        assert_eq!(q.params(), p.params());
        assert_eq!(q.env_id(), Some("Pendulum-v1"));
        assert_eq!(q.observation_space(), &obs);
        assert_eq!(q.act_mode(&[0.3, 2.0]), p.act_mode(&[0.3, 2.0]));
        assert!(LearnedPolicy::from_safetensors(b"not a safetensors file").is_err());
        assert!(LearnedPolicy::from_safetensors(&bytes[..bytes.len() - 4]).is_err());
    }

    #[allow(clippy::needless_range_loop)]
    fn finite_difference_check(
        class: PolicyClass,
        loss: Loss,
        obs_space: Space,
        act_space: Space,
        labels: Labels,
    ) {
        let mut rng = crate::rng::split(3, "test");
        let mut p = LearnedPolicy::new(class, loss, &obs_space, &act_space, &mut rng).unwrap();
        let n = labels.len();
        let d = obs_space.flat_dim();
        let obs: Vec<f32> = (0..n * d).map(|i| ((i * 7 % 5) as f32) * 0.3 - 0.5).collect();
        if let Some(ls) = (loss == Loss::GaussianNll).then(|| p.params.len() - p.n_outputs()) {
            p.params[ls] = 0.3;
        }
        let idx: Vec<usize> = (0..n).collect();
        let mut g = vec![0.0; p.params.len()];
        p.loss_grad(&obs, &labels, &idx, 0.01, &mut g);
        for k in 0..p.params.len() {
            let h = 1e-2f32;
            let f = |p: &mut LearnedPolicy, v: f32| {
                p.params[k] = v;
                let l2: f64 = p.params.iter().map(|x| (*x as f64).powi(2)).sum::<f64>() * 0.01;
                p.mean_loss(&obs, &labels, None) + l2
            };
            let x = p.params[k];
            let num = (f(&mut p, x + h) - f(&mut p, x - h)) / (2.0 * h as f64);
            p.params[k] = x;
            assert!(
                (num - g[k] as f64).abs() < 2e-3 * (1.0 + num.abs()),
                "param {k}: numeric {num} vs analytic {}",
                g[k]
            );
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let obs = Space::flat_box(vec![-5.0; 3], vec![5.0; 3]);
        finite_difference_check(
            PolicyClass::Mlp { hidden: vec![4, 3] },
            Loss::CrossEntropy,
            obs.clone(),
            Space::discrete(3),
            Labels::Discrete(vec![0, 2, 1, 2]),
        );
        let cont = Space::flat_box(vec![-2.0; 2], vec![2.0; 2]);
        let y = Labels::Continuous { dim: 2, values: vec![0.5, -1.0, 1.5, 0.2, -0.3, 0.9] };
        finite_difference_check(
            PolicyClass::Mlp { hidden: vec![5] },
            Loss::Mse,
            obs.clone(),
            cont.clone(),
            y.clone(),
        );
        finite_difference_check(
            PolicyClass::Mlp { hidden: vec![5] },
            Loss::GaussianNll,
            obs.clone(),
            cont.clone(),
            y.clone(),
        );
        finite_difference_check(PolicyClass::Mlp { hidden: vec![5] }, Loss::GaussianMixture { k: 2 }, obs.clone(), cont, y);
        finite_difference_check(
            PolicyClass::Linear,
            Loss::CrossEntropy,
            Space::discrete(4),
            Space::discrete(2),
            Labels::Discrete(vec![1, 0, 1]),
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut rng = crate::rng::split(0, "t");
        let obs = Space::flat_box(vec![-1.0], vec![1.0]);
        assert!(matches!(
            LearnedPolicy::new(
                PolicyClass::Linear,
                Loss::CrossEntropy,
                &obs,
                &Space::flat_box(vec![-1.0], vec![1.0]),
                &mut rng
            ),
            Err(PolicyError::LossSpace { .. })
        ));
        assert!(matches!(
            LearnedPolicy::new(
                PolicyClass::Mlp { hidden: vec![3, 0] },
                Loss::CrossEntropy,
                &obs,
                &Space::discrete(2),
                &mut rng
            ),
            Err(PolicyError::EmptyLayer { index: 1 })
        ));
        let p =
            LearnedPolicy::new(PolicyClass::Linear, Loss::CrossEntropy, &obs, &Space::discrete(2), &mut rng)
                .unwrap();
        assert!(p.check_batch(&[0.0, 0.5], &Labels::Discrete(vec![0, 2])).is_err());
        assert!(p.check_batch(&[0.0, 0.5], &Labels::Discrete(vec![0])).is_err());
        let back = LearnedPolicy::from_json(&p.to_json()).unwrap();
        assert_eq!(back.params(), p.params());
        assert!(LearnedPolicy::from_json("{}").is_err());
    }
}
