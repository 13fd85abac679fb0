//! What a learned policy is built from and trained on: its function class ([`PolicyClass`]), its
//! initialisation ([`PolicyInit`]), the expert's labels ([`Labels`]) and its errors.

use serde::{Deserialize, Serialize};

use super::PolicyHead;
use crate::env::{Action, Space};
use crate::nn::ConvLayerSpec;
use crate::nn::Loss;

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
    /// linear output ([`crate::nn::CnnLayout`]).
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
        Self::image_cnn([1, side, side])
    }
    /// The same CNN for an image of shape `[channels, height, width]` (the forward camera's
    /// `[1, H, W]`).
    pub fn image_cnn(image: [usize; 3]) -> Self {
        let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
        PolicyClass::Cnn { image, conv: vec![conv(16), conv(32)], hidden: vec![64] }
    }
    pub(crate) fn hidden(&self) -> &[usize] {
        match self {
            PolicyClass::Linear => &[],
            PolicyClass::Mlp { hidden } | PolicyClass::Cnn { hidden, .. } => hidden,
        }
    }
    /// Length of the image part of an observation (0 unless a CNN).
    pub(crate) fn image_len(&self) -> usize {
        match self {
            PolicyClass::Cnn { image, .. } => image.iter().product(),
            _ => 0,
        }
    }
}

/// How a fresh policy's network is initialised ([`LearnedPolicy::new_with_init`](crate::policy::LearnedPolicy::new_with_init); BC's and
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
    /// PyTorch's `nn.Linear` default for every layer ([`MlpLayout::init`](crate::nn::MlpLayout::init), the Q-networks' init).
    Torch,
    /// Orthogonal weights, zero biases ([`MlpLayout::init_orthogonal`](crate::nn::MlpLayout::init_orthogonal)): `hidden_gain` on the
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
