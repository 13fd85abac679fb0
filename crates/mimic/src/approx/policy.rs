//! Learnable policies for imitation: a head on a model of the shared stack
//! ([`crate::approx::nn`]), with the losses behavior cloning minimises.
//!
//! A [`LearnedPolicy`] is `π_θ(a | s)` built from
//! 1. features `φ(s)`: a one-hot vector for a `Discrete(n)` observation ([`crate::approx::nn::one_hot`];
//!    a linear policy is then a table), the standardised observation `(s − μ) / σ` for a `Box` (μ, σ
//!    from the training data);
//! 2. a network `f_θ(φ)` on the crate's one MLP ([`MlpLayout`]): [`PolicyClass::Linear`]
//!    (`f = φW + b`, no hidden layer) or [`PolicyClass::Mlp`] (tanh hidden layers of configurable
//!    sizes, then a linear output layer), initialised by a [`PolicyInit`] (default: orthogonal
//!    with gain √2 on the hidden layers and 0.01 on the output layer, zero biases: SB3's actor,
//!    what `imitation`'s BC trains);
//! 3. a [`PolicyHead`] on the raw outputs: for `Discrete(n)` actions the logits of a categorical
//!    distribution `π(a|s) = softmax(f(φ(s)))_a`; for `Box` actions the mean `μ(s) = f(φ(s))` of a
//!    diagonal Gaussian, with a state-independent `log σ` (as in Stable-Baselines3, initialised to
//!    0) when trained by likelihood, σ = 1 when trained by MSE.
//!
//! The supervised losses of behavior cloning ([`Loss`], the one loss enum of
//! [`crate::approx::nn`]), per sample, averaged over a minibatch:
//! - cross-entropy `−log softmax(f)_{a*}` (discrete: maximum likelihood of the expert's action);
//! - mean squared error `(1/d) Σ_j (μ_j − a*_j)²` (continuous);
//! - Gaussian negative log-likelihood `Σ_j [(a*_j − μ_j)² / (2σ_j²) + log σ_j + ½ log 2π]`
//!   (continuous maximum likelihood, what `imitation`'s BC minimises).
//!
//! plus `λ‖θ‖²` (L2) over all parameters. A training step is one batched pass of the model
//! ([`MlpLayout::grad_with`]: fused host forward and backward) with the head's loss and gradient on
//! the raw outputs; the parameters are one flat vector (network in [`MlpLayout`]'s layout, then the
//! head's own parameters, `log σ`), so that one optimizer step ([`crate::approx::nn::Optimizer`])
//! updates one slice.
//!
//! **Adding a head** (e.g. a Gaussian mixture, `approx/mixture.rs`): a head is (output width, loss
//! and gradient on the model's raw outputs, mode/sample/log-probability on the raw outputs). Add a
//! [`PolicyHead`] variant and fill in its arm of the six methods of `impl PolicyHead`
//! (`for_loss`, `width`, `n_params`, `loss_row`, `mode`, `sample`, `log_prob`); nothing else in
//! this file or in BC/DAgger depends on the head.
//!
//! Acting is deterministic by default (the argmax or the mean, clipped to the action bounds), the
//! decision rule of ERM; [`LearnedPolicy::set_stochastic`] makes [`Policy::act`] sample instead.
//!
//! Files: [`LearnedPolicy::to_json`] and [`LearnedPolicy::to_safetensors`] write `layout_version`
//! 1 (weights `[d_in, d_out]`, the layout of [`MlpLayout`] and of DQN's network files). Files
//! written before the shared stack (no `layout_version`: weights stored `[d_out, d_in]`) load and
//! are converted on reading, so old `policy.json`/`policy.safetensors` run folders keep working.

use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

pub use crate::approx::nn::Loss;
use crate::approx::nn::{cross_entropy_row, gaussian_log_density, gaussian_nll_row, log_softmax_at};
use crate::approx::nn::{
    one_hot, Activation, CnnLayout, CnnSpec, ComputeDevice, ConvLayerSpec, MlpLayout, MlpSpec, MlpWork,
};
use crate::env::{Action, ActionVec, Space};
use crate::numeric::argmax;
use crate::policy::Policy;
use crate::rng::Rng;

/// The `layout_version` this mimic writes (see the module docs).
pub const POLICY_LAYOUT_VERSION: u32 = 1;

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
    /// A CNN on an image at the start of the observation, joined with the rest of it (Pan et
    /// al.'s camera plus wheel speeds): the first `c·h·w` numbers are the image (CHW order,
    /// fed raw: pixels are not standardised), the remaining ones a vector (standardised as for
    /// an MLP) appended to the flattened convolution features; then tanh hidden layers and a
    /// linear output ([`crate::approx::nn::CnnLayout`]).
    Cnn {
        /// `[channels, height, width]` of the image.
        image: [usize; 3],
        /// Convolution layers (ReLU, optional max-pool), input side first.
        conv: Vec<ConvLayerSpec>,
        /// Hidden widths of the dense head on the joined features.
        hidden: Vec<usize>,
    },
}

impl PolicyClass {
    /// An MLP with two hidden layers of 32 units (imitation's `FeedForward32Policy`).
    pub fn mlp32() -> Self {
        PolicyClass::Mlp { hidden: vec![32, 32] }
    }
    /// The camera learner's CNN for a `side × side` single-channel image: conv 16 and 32 filters
    /// 3×3 stride 2 (the convolution sizes of issue 11's benchmark, the first two layers of
    /// SB3's `NatureCNN` shrunk for 32–64 px images), then one hidden layer of 64.
    pub fn camera_cnn(side: usize) -> Self {
        let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
        PolicyClass::Cnn { image: [1, side, side], conv: vec![conv(16), conv(32)], hidden: vec![64] }
    }
    fn hidden(&self) -> &[usize] {
        match self {
            PolicyClass::Linear => &[],
            PolicyClass::Mlp { hidden } | PolicyClass::Cnn { hidden, .. } => hidden,
        }
    }
    /// Length of the image part of an observation (0 unless a CNN).
    fn image_len(&self) -> usize {
        match self {
            PolicyClass::Cnn { image, .. } => image.iter().product(),
            _ => 0,
        }
    }
}

/// How a fresh policy's network is initialised ([`LearnedPolicy::new_with_init`]; BC's and
/// DAgger's `BcConfig::init`).
///
/// Why it matters: the policy's output at initialisation is the prior a finite-data fit is pulled
/// from. PyTorch's `nn.Linear` default gives the output layer weights and biases
/// `U(±1/√fan_in)` (±0.18 behind 32 units), so a fresh policy already outputs actions of order
/// 0.1–0.5 that differ from state to state; training on a few hundred labels keeps part of that
/// arbitrary function where the labels say little (between the two swerves of a multimodal
/// expert, off the expert's states). SB3 and `imitation` start the action net near zero instead
/// (orthogonal, gain 0.01, bias 0), as mimic's own BC MLP did before the shared stack (Glorot,
/// output ×0.1, bias 0). docs/failure-modes.md and docs/racing.md have the measurements.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicyInit {
    /// PyTorch's `nn.Linear` default for every layer ([`MlpLayout::init`], the Q-networks' init).
    Torch,
    /// Orthogonal weights, zero biases ([`MlpLayout::init_orthogonal`]): `hidden_gain` on the
    /// hidden layers, `output_gain` on the output layer.
    Orthogonal {
        /// Gain of the hidden layers (SB3: √2).
        hidden_gain: f32,
        /// Gain of the output layer (SB3's `action_net`: 0.01).
        output_gain: f32,
    },
}

impl Default for PolicyInit {
    /// Stable-Baselines3's `ActorCriticPolicy` with `ortho_init=True` (the default, and the policy
    /// `imitation`'s BC trains): orthogonal, gain √2 on the hidden layers (`mlp_extractor`), 0.01
    /// on the action net, biases 0.
    fn default() -> Self {
        PolicyInit::Orthogonal { hidden_gain: std::f32::consts::SQRT_2, output_gain: 0.01 }
    }
}

impl PolicyInit {
    /// Reject non-finite or negative gains.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            PolicyInit::Torch => Ok(()),
            PolicyInit::Orthogonal { hidden_gain, output_gain } => {
                if [hidden_gain, output_gain].iter().all(|g| g.is_finite() && *g >= 0.0) {
                    Ok(())
                } else {
                    Err(format!(
                        "orthogonal init gains must be finite and non-negative, got {hidden_gain} and {output_gain}"
                    ))
                }
            }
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
    /// Sample `i` as a head reads it.
    pub fn row(&self, i: usize) -> LabelRef<'_> {
        match self {
            Labels::Discrete(v) => LabelRef::Class(v[i]),
            Labels::Continuous { dim, values } => LabelRef::Vector(&values[i * dim..(i + 1) * dim]),
        }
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

/// Whether a loss fits an action space (cross-entropy for discrete actions; MSE and Gaussian NLL
/// for continuous ones).
pub fn loss_fits(loss: Loss, space: &Space) -> bool {
    PolicyHead::for_loss(loss, space).is_some()
}

/// One sample's label, as a head reads it.
#[derive(Clone, Copy, Debug)]
pub enum LabelRef<'a> {
    /// A discrete action index.
    Class(usize),
    /// A continuous action.
    Vector(&'a [f32]),
}

/// How a policy turns the model's raw outputs into an action distribution, a loss and actions
/// (see the module docs: a head is its width, its loss and gradient on the raw outputs, and
/// mode/sample/log-probability).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyHead {
    /// Logits of a categorical distribution (cross-entropy).
    Categorical,
    /// A Gaussian mean with σ = 1 (trained by MSE; sampling and log-probabilities use σ = 1).
    UnitGaussian,
    /// A diagonal Gaussian with a state-independent learned `log σ` (Gaussian NLL).
    Gaussian,
    /// A mixture of `k` diagonal Gaussians whose mixing logits, means and log-stds are all raw
    /// outputs ([`crate::approx::mixture`]), trained by its negative log-likelihood.
    Mixture {
        /// Number of components.
        k: usize,
    },
}

impl PolicyHead {
    /// The head a loss implies on an action space (`None`: the loss does not fit it).
    pub fn for_loss(loss: Loss, space: &Space) -> Option<Self> {
        match (loss, space) {
            (Loss::CrossEntropy, Space::Discrete(_)) => Some(PolicyHead::Categorical),
            (Loss::Mse, Space::Box(_)) => Some(PolicyHead::UnitGaussian),
            (Loss::GaussianNll, Space::Box(_)) => Some(PolicyHead::Gaussian),
            (Loss::GaussianMixture { k }, Space::Box(_)) if k >= 1 => Some(PolicyHead::Mixture { k }),
            _ => None,
        }
    }
    /// Raw outputs the model must produce: actions (categorical) or action dimensions.
    pub fn width(self, space: &Space) -> usize {
        match (self, space) {
            (_, Space::Discrete(d)) => d.n(),
            (PolicyHead::Mixture { k }, Space::Box(b)) => crate::approx::mixture::width(k, b.dim()),
            (_, Space::Box(b)) => b.dim(),
        }
    }
    /// The head's own parameters after the network's (`log σ` of the Gaussian).
    pub fn n_params(self, width: usize) -> usize {
        match self {
            PolicyHead::Gaussian => width,
            PolicyHead::Categorical | PolicyHead::UnitGaussian | PolicyHead::Mixture { .. } => 0,
        }
    }
    /// The loss of one sample on its raw outputs `out`; with `grad = Some((d_out, d_head))` it
    /// also adds `scale · ∂ℓ/∂out` and `scale · ∂ℓ/∂head_params`. A label of the wrong kind gives
    /// NaN.
    pub fn loss_row(
        self,
        out: &[f32],
        label: LabelRef<'_>,
        head_params: &[f32],
        scale: f32,
        grad: Option<(&mut [f32], &mut [f32])>,
    ) -> f64 {
        let n = out.len();
        match (self, label) {
            (PolicyHead::Categorical, LabelRef::Class(c)) => match grad {
                Some((d, _)) => cross_entropy_row(out, c, scale, d),
                None => -log_softmax_at(out, c),
            },
            (PolicyHead::UnitGaussian, LabelRef::Vector(a)) => {
                if let Some((d, _)) = grad {
                    for k in 0..n {
                        d[k] += scale * 2.0 * (out[k] - a[k]) / n as f32;
                    }
                }
                (0..n).map(|j| (out[j] as f64 - a[j] as f64).powi(2)).sum::<f64>() / n as f64
            }
            (PolicyHead::Gaussian, LabelRef::Vector(a)) => match grad {
                Some((d, dh)) => gaussian_nll_row(out, a, head_params, scale, d, dh),
                None => -(0..n)
                    .map(|j| gaussian_log_density(a[j] as f64, out[j] as f64, head_params[j] as f64))
                    .sum::<f64>(),
            },
            (PolicyHead::Mixture { .. }, LabelRef::Vector(a)) => match grad {
                Some((d, _)) => {
                    // ∂ℓ/∂out into a stack buffer (no allocation for widths up to 64), then scaled.
                    let mut g: SmallVec<[f32; 64]> = SmallVec::from_elem(0.0, n);
                    let l = crate::approx::mixture::nll_and_grad(out, a, &mut g);
                    for (dk, gk) in d.iter_mut().zip(&g) {
                        *dk += scale * gk;
                    }
                    l as f64
                }
                None => crate::approx::mixture::nll(out, a),
            },
            _ => f64::NAN,
        }
    }
    /// The mode: the argmax action (lowest index on ties) or the mean clipped to the bounds.
    pub fn mode(self, out: &[f32], space: &Space) -> Action {
        match space {
            Space::Discrete(_) => Action::Discrete(argmax(out)),
            Space::Box(b) if matches!(self, PolicyHead::Mixture { .. }) => {
                let mut v = ActionVec::from_elem(0.0, b.dim());
                crate::approx::mixture::mode(out, &mut v);
                Action::Continuous(
                    v.iter()
                        .zip(b.low().iter().zip(b.high()))
                        .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
                        .collect(),
                )
            }
            Space::Box(b) => Action::Continuous(
                out.iter().zip(b.low().iter().zip(b.high())).map(|(x, (lo, hi))| x.clamp(*lo, *hi)).collect(),
            ),
        }
    }
    /// A draw: categorical on the softmax, or the Gaussian, clipped to the bounds.
    pub fn sample(self, out: &[f32], head_params: &[f32], space: &Space, rng: &mut Rng) -> Action {
        match space {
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
                Action::Discrete(out.len() - 1)
            }
            Space::Box(b) if matches!(self, PolicyHead::Mixture { .. }) => {
                let mut v = ActionVec::from_elem(0.0, b.dim());
                crate::approx::mixture::sample(out, rng, &mut v);
                Action::Continuous(
                    v.iter()
                        .zip(b.low().iter().zip(b.high()))
                        .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
                        .collect(),
                )
            }
            Space::Box(b) => {
                let v: ActionVec = (0..out.len())
                    .map(|j| {
                        let sigma =
                            if self == PolicyHead::Gaussian { (head_params[j] as f64).exp() } else { 1.0 };
                        let e: f64 = StandardNormal.sample(rng);
                        ((out[j] as f64 + sigma * e) as f32).clamp(b.low()[j], b.high()[j])
                    })
                    .collect();
                Action::Continuous(v)
            }
        }
    }
    /// `log π(a|s)` from the raw outputs; an action of the wrong kind or size gives `-∞`.
    pub fn log_prob(self, out: &[f32], head_params: &[f32], a: &Action) -> f64 {
        let n = out.len();
        match (self, a) {
            (PolicyHead::Categorical, Action::Discrete(i)) if *i < n => log_softmax_at(out, *i),
            (PolicyHead::Mixture { k }, Action::Continuous(x))
                if crate::approx::mixture::width(k, x.len()) == n =>
            {
                -crate::approx::mixture::nll(out, x)
            }
            (PolicyHead::UnitGaussian | PolicyHead::Gaussian, Action::Continuous(x)) if x.len() == n => (0
                ..n)
                .map(|j| {
                    let ls = if self == PolicyHead::Gaussian { head_params[j] as f64 } else { 0.0 };
                    gaussian_log_density(x[j] as f64, out[j] as f64, ls)
                })
                .sum(),
            _ => f64::NEG_INFINITY,
        }
    }
}

/// How observations become network inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Features {
    /// `Discrete(n)` observation → one-hot of length n.
    OneHot(usize),
    /// `(s − mean) · inv_std`, per coordinate.
    Standardize { mean: Vec<f32>, inv_std: Vec<f32> },
}

impl Features {
    fn width(&self) -> usize {
        match self {
            Features::OneHot(n) => *n,
            Features::Standardize { mean, .. } => mean.len(),
        }
    }
    /// Encode one observation (the acting path: an index outside the one-hot rule gives zeros;
    /// batches are checked by [`LearnedPolicy::check_batch`]).
    fn encode(&self, obs: &[f32], out: &mut [f32]) {
        match self {
            Features::OneHot(n) => {
                let _ = one_hot(obs[0], *n, out);
            }
            Features::Standardize { mean, inv_std } => {
                for j in 0..mean.len() {
                    out[j] = (obs[j] - mean[j]) * inv_std[j];
                }
            }
        }
    }
}

/// A learnable policy `π_θ(a|s)`: features, network and head (see the module docs).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "PolicyRepr")]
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
    /// Flat parameters: the network in [`MlpLayout`]'s layout (per layer `W` `[d_in, d_out]`
    /// row-major, then `b`), then the head's (`log σ`, Gaussian head only).
    params: Vec<f32>,
    stochastic: bool,
    /// [`POLICY_LAYOUT_VERSION`] (absent in files written before the shared stack).
    layout_version: u32,
    #[serde(skip)]
    head: PolicyHeadSlot,
    #[serde(skip)]
    net: NetSlot,
    #[serde(skip)]
    scratch: Scratch,
}

/// The head, derived from the loss and the action space (rebuilt on load).
#[derive(Clone, Copy, Debug)]
struct PolicyHeadSlot(PolicyHead);

impl Default for PolicyHeadSlot {
    fn default() -> Self {
        PolicyHeadSlot(PolicyHead::Categorical)
    }
}

/// The network's layout, derived from the class and `sizes` (rebuilt on load).
#[derive(Clone, Debug)]
enum NetSlot {
    Mlp(MlpLayout),
    Cnn(CnnLayout),
}

impl Default for NetSlot {
    fn default() -> Self {
        NetSlot::Mlp(
            MlpLayout::new(MlpSpec { input: 1, hidden: Vec::new(), output: 1, activation: Activation::Tanh })
                .expect("a 1-1 layout is valid"),
        )
    }
}

impl NetSlot {
    /// The layout for `class` on `n_in` encoded inputs and `n_out` outputs.
    fn build(class: &PolicyClass, n_in: usize, n_out: usize) -> Result<Self, String> {
        let hidden = class.hidden().to_vec();
        Ok(match class {
            PolicyClass::Cnn { image, conv, .. } => {
                let n_img = class.image_len();
                if n_img > n_in {
                    return Err(format!(
                        "the CNN's image {image:?} has {n_img} numbers but an observation has {n_in}"
                    ));
                }
                let spec = CnnSpec {
                    image: *image,
                    conv: conv.clone(),
                    vector: n_in - n_img,
                    hidden,
                    output: n_out,
                    activation: Activation::Tanh,
                };
                NetSlot::Cnn(CnnLayout::new(spec).map_err(|e| e.to_string())?)
            }
            _ => NetSlot::Mlp(
                MlpLayout::new(MlpSpec { input: n_in, hidden, output: n_out, activation: Activation::Tanh })
                    .map_err(|e| e.to_string())?,
            ),
        })
    }
    fn n_params(&self) -> usize {
        match self {
            NetSlot::Mlp(m) => m.n_params(),
            NetSlot::Cnn(c) => c.n_params(),
        }
    }
    /// The dense layers (the whole MLP, or the CNN's head).
    fn mlp(&self) -> &MlpLayout {
        match self {
            NetSlot::Mlp(m) => m,
            NetSlot::Cnn(c) => c.mlp(),
        }
    }
    /// Where the dense layers' parameters start.
    fn mlp_offset(&self) -> usize {
        match self {
            NetSlot::Mlp(_) => 0,
            NetSlot::Cnn(c) => c.n_conv_params(),
        }
    }
    fn forward_one(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        match self {
            NetSlot::Mlp(m) => m.forward_one(params, x, out),
            NetSlot::Cnn(c) => c.forward_one(params, x, out),
        }
    }
    fn grad_with(
        &self,
        params: &[f32],
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
        work: &mut MlpWork,
    ) -> Result<f32, crate::approx::nn::NnError> {
        match self {
            NetSlot::Mlp(m) => m.grad_with(params, x, n, head, grad, work),
            NetSlot::Cnn(c) => c.grad_with(ComputeDevice::Flex, params, x, n, head, grad),
        }
    }
    fn init(&self, params: &mut [f32], init: PolicyInit, rng: &mut Rng) {
        match (self, init) {
            (NetSlot::Mlp(m), PolicyInit::Torch) => m.init(params, rng),
            (NetSlot::Cnn(c), PolicyInit::Torch) => c.init(params, rng),
            (NetSlot::Mlp(m), PolicyInit::Orthogonal { hidden_gain, output_gain }) => {
                m.init_orthogonal(params, hidden_gain, output_gain, rng)
            }
            (NetSlot::Cnn(c), PolicyInit::Orthogonal { hidden_gain, output_gain }) => {
                c.init_orthogonal(params, hidden_gain, output_gain, rng)
            }
        }
    }
}

/// The batch inputs and the model's work buffers, reused across steps.
#[derive(Clone, Debug, Default)]
struct Scratch {
    x: Vec<f32>,
    work: MlpWork,
}

/// What a policy file holds; [`LearnedPolicy`] is read through it (old layouts are converted and
/// every invariant is checked: see [`LearnedPolicy::from_json`]).
#[derive(Deserialize)]
struct PolicyRepr {
    class: PolicyClass,
    loss: Loss,
    observation_space: Space,
    action_space: Space,
    env_id: Option<String>,
    features: Features,
    sizes: Vec<usize>,
    params: Vec<f32>,
    stochastic: bool,
    #[serde(default)]
    layout_version: u32,
}

impl TryFrom<PolicyRepr> for LearnedPolicy {
    type Error = String;
    fn try_from(r: PolicyRepr) -> Result<Self, String> {
        let inconsistent = |why: String| format!("saved policy is inconsistent: {why}");
        if r.layout_version > POLICY_LAYOUT_VERSION {
            return Err(format!(
                "policy layout_version {} is newer than this mimic ({POLICY_LAYOUT_VERSION}): upgrade mimic",
                r.layout_version
            ));
        }
        let head = PolicyHead::for_loss(r.loss, &r.action_space).ok_or_else(|| {
            inconsistent(format!("loss {:?} does not fit the action space {}", r.loss, r.action_space))
        })?;
        let mut p = LearnedPolicy {
            class: r.class,
            loss: r.loss,
            observation_space: r.observation_space,
            action_space: r.action_space,
            env_id: r.env_id,
            features: r.features,
            sizes: r.sizes,
            params: r.params,
            stochastic: r.stochastic,
            layout_version: POLICY_LAYOUT_VERSION,
            head: PolicyHeadSlot(head),
            net: NetSlot::default(),
            scratch: Scratch::default(),
        };
        p.check_invariants().map_err(inconsistent)?;
        p.net = NetSlot::build(&p.class, p.features.width(), p.n_outputs()).map_err(inconsistent)?;
        if r.layout_version == 0 {
            // Written before the shared stack: each weight was stored [d_out, d_in]; transpose.
            let mut off = 0;
            for w in p.sizes.clone().windows(2) {
                let (ni, no) = (w[0], w[1]);
                let old = p.params[off..off + ni * no].to_vec();
                for o in 0..no {
                    for i in 0..ni {
                        p.params[off + i * no + o] = old[o * ni + i];
                    }
                }
                off += ni * no + no;
            }
        }
        Ok(p)
    }
}

impl LearnedPolicy {
    /// A freshly initialised policy with the default [`PolicyInit`] (SB3's actor init); see
    /// [`new_with_init`](Self::new_with_init).
    pub fn new(
        class: PolicyClass,
        loss: Loss,
        observation_space: &Space,
        action_space: &Space,
        rng: &mut Rng,
    ) -> Result<Self, PolicyError> {
        Self::new_with_init(class, loss, observation_space, action_space, PolicyInit::default(), rng)
    }

    /// A freshly initialised policy: the network by `init`, `log σ = 0` (SB3's `log_std_init`);
    /// a mixture head's component means then start spread over the action range. Features
    /// standardise with mean 0 and std 1 until [`fit_features`](Self::fit_features) is called.
    pub fn new_with_init(
        class: PolicyClass,
        loss: Loss,
        observation_space: &Space,
        action_space: &Space,
        init: PolicyInit,
        rng: &mut Rng,
    ) -> Result<Self, PolicyError> {
        init.validate().map_err(PolicyError::Shape)?;
        let head = PolicyHead::for_loss(loss, action_space)
            .ok_or_else(|| PolicyError::LossSpace { loss, space: action_space.clone() })?;
        let features = match observation_space {
            Space::Discrete(d) => Features::OneHot(d.n()),
            Space::Box(b) => Features::Standardize { mean: vec![0.0; b.dim()], inv_std: vec![1.0; b.dim()] },
        };
        let n_out = head.width(action_space);
        if let Some(index) = class.hidden().iter().position(|&h| h == 0) {
            return Err(PolicyError::EmptyLayer { index });
        }
        if matches!(class, PolicyClass::Cnn { .. }) && matches!(features, Features::OneHot(_)) {
            return Err(PolicyError::Shape("a CNN policy needs a Box observation (an image)".into()));
        }
        let net = NetSlot::build(&class, features.width(), n_out).map_err(PolicyError::Shape)?;
        let sizes = net.mlp().spec().sizes();
        let mut params = vec![0.0; net.n_params() + head.n_params(n_out)];
        net.init(&mut params[..net.n_params()], init, rng);
        if let (PolicyHead::Mixture { k }, Space::Box(b)) = (head, action_space) {
            // Spread the components' mean biases over the action range so that they start apart
            // (outputs: k logits, then k·dim means, then k·dim log-stds).
            let last = sizes.len() - 2;
            let (_, bias0) = net.mlp().layer_offsets(last).expect("the output layer exists");
            let bias0 = bias0 + net.mlp_offset();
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
            layout_version: POLICY_LAYOUT_VERSION,
            head: PolicyHeadSlot(head),
            net,
            scratch: Scratch::default(),
        })
    }

    /// The head on the network's outputs.
    pub fn head(&self) -> PolicyHead {
        self.head.0
    }

    /// The network's dense layers (shared with every other learner: [`MlpLayout`]): the whole
    /// network for a linear or MLP policy, the head on the joined features for a CNN.
    pub fn layout(&self) -> &MlpLayout {
        self.net.mlp()
    }

    /// The CNN's layout, for a [`PolicyClass::Cnn`] policy.
    pub fn cnn_layout(&self) -> Option<&CnnLayout> {
        match &self.net {
            NetSlot::Cnn(c) => Some(c),
            NetSlot::Mlp(_) => None,
        }
    }

    /// Set the standardisation of `Box` observations from data (`obs` flat, row-major):
    /// per coordinate mean and `1 / max(std, 1e-6)`. No effect for one-hot features.
    /// A CNN's image coordinates keep mean 0 and scale 1 (pixels are fed raw).
    pub fn fit_features(&mut self, obs: &[f32]) {
        let n_img = self.class.image_len();
        if let Features::Standardize { mean, inv_std } = &mut self.features {
            let d = mean.len();
            let n = obs.len() / d.max(1);
            if n == 0 {
                return;
            }
            for j in n_img..d {
                let m = (0..n).map(|i| obs[i * d + j] as f64).sum::<f64>() / n as f64;
                let v = (0..n).map(|i| (obs[i * d + j] as f64 - m).powi(2)).sum::<f64>() / n as f64;
                mean[j] = m as f32;
                inv_std[j] = (1.0 / v.sqrt().max(1e-6)) as f32;
            }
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

    /// Refit the standardisation of `Box` observations to `obs` (as [`fit_features`](Self::fit_features))
    /// **without changing the function**: the first layer is re-expressed in the new coordinates,
    /// `W' = diag(inv_std / inv_std') · W`, `b' = b + (mean' − mean) · diag(inv_std) · W` (weights
    /// `[d_in, d_out]`), so that `((s − mean')·inv_std') W' + b' = ((s − mean)·inv_std) W + b` for
    /// every `s` (up to rounding).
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
        // Observation coordinate j feeds dense input row j (an MLP), or row
        // `conv_features + j − image_len` (a CNN's vector branch; image coordinates never change
        // their scaling).
        let n_img = self.class.image_len();
        let row0 = self.sizes[0] - (old_mean.len() - n_img);
        let (ni, no) = (self.sizes[0], self.sizes[1]);
        let off = self.net.mlp_offset();
        let (w, b) = self.params[off..off + ni * no + no].split_at_mut(ni * no);
        for o in 0..no {
            // (μ' − μ)·diag(a)·W, accumulated with the old weights.
            let shift: f64 = (n_img..old_mean.len())
                .map(|j| {
                    let r = row0 + j - n_img;
                    w[r * no + o] as f64 * old_inv[j] as f64 * (new_mean[j] as f64 - old_mean[j] as f64)
                })
                .sum();
            b[o] = (b[o] as f64 + shift) as f32;
        }
        for j in n_img..old_mean.len() {
            let r = row0 + j - n_img;
            let s = old_inv[j] as f64 / new_inv[j] as f64;
            for v in &mut w[r * no..(r + 1) * no] {
                *v = (*v as f64 * s) as f32;
            }
        }
    }

    fn log_std(&self) -> &[f32] {
        &self.params[self.net.n_params()..]
    }

    /// The raw outputs for one observation (features, then the network's host loop: no
    /// allocation for networks up to 512 wide).
    fn forward_into(&self, obs: &[f32], out: &mut [f32]) {
        let width = self.features.width();
        let net = &self.params[..self.net.n_params()];
        if width <= 64 {
            let mut x: SmallVec<[f32; 64]> = SmallVec::from_elem(0.0, width);
            self.features.encode(obs, &mut x);
            self.net.forward_one(net, &x, out);
            return;
        }
        // Wider inputs (a camera image) reuse one thread-local buffer: no allocation per act.
        thread_local!(static ENCODED: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) });
        let mut x = ENCODED.with(|b| std::mem::take(&mut *b.borrow_mut()));
        x.clear();
        x.resize(width, 0.0);
        self.features.encode(obs, &mut x);
        self.net.forward_one(net, &x, out);
        ENCODED.with(|b| *b.borrow_mut() = x);
    }

    fn forward(&self, obs: &[f32]) -> SmallVec<[f32; 16]> {
        let mut out: SmallVec<[f32; 16]> = SmallVec::from_elem(0.0, self.n_outputs());
        self.forward_into(obs, &mut out);
        out
    }

    /// The network output `f_θ(φ(s))` (logits or mean) for one observation, into `out`.
    pub fn output(&mut self, obs: &[f32], out: &mut [f32]) {
        self.forward_into(obs, out);
    }

    /// The mode of `π(·|s)`: the argmax action (lowest index on ties) or the mean clipped to the
    /// action bounds.
    pub fn act_mode(&mut self, obs: &[f32]) -> Action {
        let out = self.forward(obs);
        self.head.0.mode(&out, &self.action_space)
    }

    /// A draw from `π(·|s)`: categorical on the softmax, or the Gaussian (σ = 1 for an MSE policy),
    /// clipped to the bounds.
    pub fn act_sample(&mut self, obs: &[f32], rng: &mut Rng) -> Action {
        let out = self.forward(obs);
        self.head.0.sample(&out, self.log_std(), &self.action_space, rng)
    }

    /// `log π(a|s)`. For an MSE-trained policy the Gaussian has σ = 1 (documented convention).
    /// An action of the wrong kind gives `-∞`.
    pub fn log_prob(&mut self, obs: &[f32], a: &Action) -> f64 {
        let out = self.forward(obs);
        self.head.0.log_prob(&out, self.log_std(), a)
    }

    /// The per-sample loss of this policy on one `(s, a*)` pair (no L2 term).
    fn sample_loss(&mut self, obs: &[f32], labels: &Labels, i: usize) -> f64 {
        let out = self.forward(obs);
        self.head.0.loss_row(&out, labels.row(i), self.log_std(), 1.0, None)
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
        if let Features::OneHot(k) = &self.features {
            let mut v: SmallVec<[f32; 64]> = SmallVec::from_elem(0.0, *k);
            if let Some((i, e)) =
                obs.iter().enumerate().find_map(|(i, &o)| one_hot(o, *k, &mut v).err().map(|e| (i, e)))
            {
                return Err(PolicyError::Shape(format!("observation {i}: {e}")));
            }
        }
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
    /// returns the mean loss (without the L2 term).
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
    /// weighted risk `Σ_i w_i ℓ_i / Σ_i w_i`. Returns `(1/|idx|) Σ w_i ℓ_i` (NaN, with `grad`
    /// unspecified, when the loss is not finite).
    ///
    /// One batched pass of the shared MLP ([`MlpLayout::grad_with`]) with the head's loss and
    /// gradient on the raw outputs.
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
        let d = self.obs_dim();
        let n_in = self.features.width();
        let n_out = self.n_outputs();
        let b = idx.len();
        let inv_b = 1.0 / b.max(1) as f32;
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.x.clear();
        scratch.x.resize(b * n_in, 0.0);
        for (row, &i) in scratch.x.chunks_exact_mut(n_in.max(1)).zip(idx) {
            self.features.encode(&obs[i * d..(i + 1) * d], row);
        }
        let n_net = self.net.n_params();
        let (net_p, head_p) = self.params.split_at(n_net);
        let (g_net, g_head) = grad.split_at_mut(n_net);
        let head = self.head.0;
        let mut total = 0.0f64;
        let r = self.net.grad_with(
            net_p,
            &scratch.x,
            b,
            &mut |out, dout| {
                for ((k, &i), (o, d)) in
                    idx.iter().enumerate().zip(out.chunks_exact(n_out).zip(dout.chunks_exact_mut(n_out)))
                {
                    debug_assert_eq!(o.len(), n_out, "row {k}");
                    // Sample i's share of the minibatch gradient: w_i / |idx| (1 / |idx| unweighted).
                    let w_i = weights.map_or(1.0, |w| w[i]);
                    total +=
                        w_i as f64 * head.loss_row(o, labels.row(i), head_p, w_i * inv_b, Some((d, g_head)));
                }
                (total * inv_b as f64) as f32
            },
            g_net,
            &mut scratch.work,
        );
        self.scratch = scratch;
        if r.is_err() {
            return f64::NAN;
        }
        if l2 > 0.0 {
            for (g, p) in grad.iter_mut().zip(&self.params) {
                *g += 2.0 * l2 * p;
            }
        }
        total / b.max(1) as f64
    }

    /// Write the policy as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a policy serialises")
    }

    /// Read a policy written by [`to_json`](Self::to_json) (by this mimic, or by one from before
    /// the shared stack: its weights are converted), checking its invariants: layer sizes that fit
    /// the spaces, the features and the class, a parameter count that fits the sizes, a loss that
    /// fits the action space and finite feature scaling. Anything else is an error (never a panic,
    /// and never a policy that would panic when it acts).
    pub fn from_json(text: &str) -> Result<Self, PolicyError> {
        serde_json::from_str(text).map_err(|e| PolicyError::Load(format!("not a mimic policy: {e}")))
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
        let n_out = match &self.action_space {
            Space::Discrete(d) => d.n(),
            Space::Box(b) => b.dim(),
        };
        // The dense layers' input: the encoded observation, or for a CNN its convolution
        // features joined with the vector part.
        let (dense_in, n_conv) = match &self.class {
            PolicyClass::Cnn { .. } => {
                let net = NetSlot::build(&self.class, n_in, n_out)?;
                let NetSlot::Cnn(c) = &net else { unreachable!("a CNN class builds a CNN") };
                (c.mlp().input_dim(), c.n_conv_params())
            }
            _ => (n_in, 0),
        };
        if sizes[0] != dense_in || sizes[sizes.len() - 1] != n_out {
            return Err(format!(
                "layer sizes {sizes:?} do not start at {dense_in} inputs and end at {n_out} outputs"
            ));
        }
        match &self.class {
            PolicyClass::Linear if sizes.len() == 2 => {}
            PolicyClass::Mlp { hidden } | PolicyClass::Cnn { hidden, .. }
                if hidden[..] == sizes[1..sizes.len() - 1] => {}
            c => return Err(format!("layer sizes {sizes:?} do not fit the class {c:?}")),
        }
        if !loss_fits(self.loss, &self.action_space) {
            return Err(format!("loss {:?} does not fit the action space {}", self.loss, self.action_space));
        }
        let mut want = n_conv;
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
    /// everything else (class, loss, spaces, env id, feature scaling, layer sizes, layout
    /// version), plus `mimic_version`, so the file describes itself.
    pub fn to_safetensors(&self) -> Result<Vec<u8>, PolicyError> {
        let mut desc: serde_json::Value =
            serde_json::to_value(self).map_err(|e| PolicyError::Load(e.to_string()))?;
        desc["params"] = serde_json::Value::Array(Vec::new());
        let desc = desc.to_string();
        let bytes: Vec<u8> = self.params.iter().flat_map(|p| p.to_le_bytes()).collect();
        let view =
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![self.params.len()], &bytes)
                .map_err(|e| PolicyError::Load(e.to_string()))?;
        let meta = std::collections::BTreeMap::from([
            (SAFETENSORS_KEY.to_string(), desc),
            ("mimic_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ]);
        // Sorted header keys: the same policy gives the same bytes in every process.
        crate::tensor_io::safetensors_bytes(vec![("params".to_string(), view)], &meta)
            .map_err(PolicyError::Load)
    }

    /// Read a policy written by [`to_safetensors`](Self::to_safetensors) (old layouts are converted,
    /// as for [`from_json`](Self::from_json)), checking its invariants.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, PolicyError> {
        crate::tensor_io::guard_load(|| Self::from_safetensors_inner(bytes), PolicyError::Load)?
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
        let mut v: serde_json::Value = serde_json::from_str(&desc).map_err(|e| bad(e.to_string()))?;
        if !v.is_object() {
            return Err(bad("the policy description is not a JSON object".into()));
        }
        v["params"] = serde_json::to_value(params).map_err(|e| bad(e.to_string()))?;
        // Same conversion and invariant checks as JSON loading.
        serde_json::from_value(v).map_err(|e| bad(e.to_string()))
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
            PolicyClass::Cnn { image, conv, hidden } => format!(
                "learned:cnn{image:?}{:?}{hidden:?}",
                conv.iter().map(|c| c.channels).collect::<Vec<_>>()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    fn tiny_cnn() -> PolicyClass {
        PolicyClass::Cnn {
            image: [1, 5, 4],
            conv: vec![ConvLayerSpec { channels: 2, kernel: 2, stride: 1, padding: 1, pool: 2 }],
            hidden: vec![3],
        }
    }

    /// The CNN class through the policy's own loss and gradient: image, pooling, the vector
    /// branch (two coordinates after the 5×4 image) and each head kind.
    #[test]
    fn cnn_policy_gradients_match_finite_differences() {
        let obs = Space::flat_box(vec![-5.0; 22], vec![5.0; 22]);
        finite_difference_check(
            tiny_cnn(),
            Loss::CrossEntropy,
            obs.clone(),
            Space::discrete(3),
            Labels::Discrete(vec![0, 2, 1, 2]),
        );
        let cont = Space::flat_box(vec![-2.0; 2], vec![2.0; 2]);
        let y = Labels::Continuous { dim: 2, values: vec![0.5, -1.0, 1.5, 0.2, -0.3, 0.9] };
        finite_difference_check(tiny_cnn(), Loss::GaussianNll, obs.clone(), cont.clone(), y.clone());
        finite_difference_check(tiny_cnn(), Loss::GaussianMixture { k: 2 }, obs, cont, y);
    }

    /// A CNN policy saves and loads, refits its vector standardisation without changing its
    /// function (image coordinates stay raw), and BC on images learns what an MLP on the same
    /// pixels would: which half of a 8×8 image holds a bright bar. Threshold: 95% on fresh
    /// images (chance is 50%), seed 0.
    #[test]
    fn cnn_policy_learns_saves_and_refits() {
        let mut rng = crate::rng::split(0, "cnn-policy");
        let side = 8;
        let d = side * side + 1;
        let obs_space = Space::flat_box(vec![0.0; d], vec![1.0; d]);
        let conv = |c| ConvLayerSpec { channels: c, kernel: 3, stride: 1, padding: 1, pool: 2 };
        let class =
            PolicyClass::Cnn { image: [1, side, side], conv: vec![conv(4), conv(8)], hidden: vec![16] };
        let mut p =
            LearnedPolicy::new(class, Loss::CrossEntropy, &obs_space, &Space::discrete(2), &mut rng).unwrap();
        let make = |rng: &mut Rng, n: usize| {
            let (mut obs, mut y) = (Vec::new(), Vec::new());
            for _ in 0..n {
                let right = rng.random_bool(0.5);
                let col =
                    if right { rng.random_range(side / 2..side) } else { rng.random_range(0..side / 2) };
                for r in 0..side {
                    for c in 0..side {
                        let noise: f32 = rng.random_range(0.0..0.3);
                        obs.push(if c == col { 1.0 } else { noise } * if r % 3 == 0 { 0.8 } else { 1.0 });
                    }
                }
                obs.push(rng.random_range(0.0..5.0)); // an uninformative vector coordinate
                y.push(usize::from(right));
            }
            (obs, Labels::Discrete(y))
        };
        let (obs, labels) = make(&mut rng, 256);
        p.fit_features(&obs);
        let (mean, inv) = p.standardization().unwrap();
        assert!(
            mean[..side * side].iter().all(|&m| m == 0.0) && inv[..side * side].iter().all(|&s| s == 1.0)
        );
        assert!(mean[side * side] > 1.0, "the vector coordinate is standardised");
        let mut opt =
            crate::approx::nn::Optimizer::new(crate::approx::nn::OptimizerConfig::adam(), p.params().len())
                .unwrap();
        let mut g = vec![0.0; p.params().len()];
        for step in 0..300 {
            let idx: Vec<usize> = (0..32).map(|k| (step * 32 + k) % 256).collect();
            p.loss_grad(&obs, &labels, &idx, 0.0, &mut g);
            opt.step(3e-3, p.params_mut(), &g);
        }
        let (test, test_y) = make(&mut rng, 200);
        let err = p.disagreement(&test, &test_y, None, 0.0);
        assert!(err < 0.05, "CNN policy test error {err}");
        // Save and load: same function.
        let q = LearnedPolicy::from_safetensors(&p.to_safetensors().unwrap()).unwrap();
        let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
        p.output(&test[..d], &mut a);
        q.clone().output(&test[..d], &mut b);
        assert_eq!(a, b);
        // Refit on shifted vector statistics: the function is unchanged.
        let shifted: Vec<f32> =
            obs.chunks(d).flat_map(|r| r[..d - 1].iter().copied().chain([r[d - 1] * 3.0 + 7.0])).collect();
        p.refit_features(&shifted);
        p.output(&test[..d], &mut b);
        assert!((a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4, "{a:?} vs {b:?}");
        assert!(p.name().starts_with("learned:cnn"));
        // An image larger than the observation is refused.
        let big = PolicyClass::Cnn { image: [1, 9, 9], conv: vec![conv(2)], hidden: vec![] };
        assert!(
            LearnedPolicy::new(big, Loss::CrossEntropy, &obs_space, &Space::discrete(2), &mut rng).is_err()
        );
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
        finite_difference_check(
            PolicyClass::Mlp { hidden: vec![5] },
            Loss::GaussianMixture { k: 2 },
            obs.clone(),
            cont,
            y,
        );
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

    /// A file from before the shared stack (no `layout_version`, weights `[d_out, d_in]`) loads
    /// into the same function: its weights are transposed on reading.
    #[test]
    fn old_layout_files_are_converted() {
        let mut rng = crate::rng::split(2, "test");
        let obs = Space::flat_box(vec![-1.0; 3], vec![1.0; 3]);
        let mut p = LearnedPolicy::new(
            PolicyClass::Mlp { hidden: vec![4] },
            Loss::CrossEntropy,
            &obs,
            &Space::discrete(2),
            &mut rng,
        )
        .unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&p.to_json()).unwrap();
        assert_eq!(v["layout_version"], 1);
        v.as_object_mut().unwrap().remove("layout_version");
        let mut old = p.params().to_vec();
        let mut off = 0;
        for (ni, no) in [(3usize, 4usize), (4, 2)] {
            for o in 0..no {
                for i in 0..ni {
                    old[off + o * ni + i] = p.params()[off + i * no + o];
                }
            }
            off += ni * no + no;
        }
        v["params"] = serde_json::to_value(&old).unwrap();
        let mut q = LearnedPolicy::from_json(&v.to_string()).unwrap();
        assert_eq!(q.params(), p.params());
        assert_eq!(q.act_mode(&[0.2, -0.5, 0.9]), p.act_mode(&[0.2, -0.5, 0.9]));
        v["layout_version"] = 7.into();
        let e = LearnedPolicy::from_json(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("newer"), "{e}");
    }
}
