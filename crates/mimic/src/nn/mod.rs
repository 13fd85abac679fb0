//! The neural-network stack: models, losses, optimizers, the one minibatch fit loop, network files.
//! It sits below everything that trains (policies, value functions, algorithms) and imports
//! only `env` (spaces), `data::tensor_io` (safetensors files) and `rng`.
//!
//! The pieces, each in its own file:
//! - [`Model`]: a differentiable map from inputs (`n × d_in` `f32`, row-major) to outputs
//!   (`n × d_out`), with its parameters in one flat host vector. Training goes through one
//!   method, [`Model::grad_with`]: forward on a batch, a *head* turns the raw outputs into a loss and
//!   `∂L/∂outputs`, backward gives `∂L/∂θ`. Implementations: [`Mlp`] (the one multi-layer
//!   perceptron, on [`MlpLayout`]: fused host passes on the CPU, burn with autodiff on `cuda`/`wgpu`;
//!   the host gradient is tested against burn's), [`Cnn`] (convolution layers with ReLU and
//!   max-pooling on an image, flattened and joined with a vector branch, then the same MLP as a
//!   head: Pan et al.'s camera-plus-speeds learner; burn's `conv2d`/`max_pool2d` with autodiff for
//!   batches, a host loop for one observation) and [`LinearModel`] (`y = W x + b`). [`Gru`] is the
//!   recurrent model (one GRU layer and a linear read-out, PyTorch's `nn.GRU`), trained on whole
//!   sequences by backpropagation through time rather than through [`Model::grad_with`].
//! - [`Loss`]: the one set of losses (MSE, Huber = PyTorch's `smooth_l1_loss`, cross-entropy,
//!   Gaussian negative log-likelihood), with their gradients on the raw outputs.
//! - [`OptimizerConfig`] / [`Optimizer`]: Adam, AdamW, SGD and RMSProp with PyTorch's update
//!   equations (and state that a checkpoint can carry), and [`clip_grad_norm`] (global L2 norm, as
//!   `torch.nn.utils.clip_grad_norm_`).
//! - [`QNetwork`]: the small trait Q-learning algorithms use; [`QNet`] implements it on any
//!   [`Model`]. Policies with categorical and Gaussian heads on the same [`MlpLayout`] are in
//!   [`crate::policy`].
//! - [`one_hot`]: the one one-hot rule (an index that is not an integer in `0..n` is an error).
//! - [`save_net`] / [`load_net`]: safetensors files (through [`crate::data::tensor_io`]) with a JSON header
//!   (architecture, observation and action spaces, env id, mimic version) so that a file is
//!   self-describing.
//! - [`keep_freed_memory`]: an opt-in glibc allocator setting for programs that train networks.
//!
//! Parameters live where training happens: on the CPU the host vector is the single source of
//! truth, the fused passes read it in place and the optimizer updates it in place, so nothing is
//! copied per step; single-observation action selection is a plain loop over the same weights (no
//! framework call: a few µs), optimizer state is trivially serializable, and runs are
//! bit-identical for a seed.
//!
//! A *head* (what [`Model::grad_with`] takes) is `FnMut(outputs, d_outputs) -> loss`: it reads the
//! model's raw outputs (`n × d_out`), writes the gradient of its loss with respect to them, and
//! returns the loss. A policy head is that plus how it acts (mode, sample, log-probability) on the
//! same raw outputs; see [`crate::policy`].

mod alloc;
mod cnn;
pub mod fit;
mod gru;
pub mod io;
mod linear;
mod loss;
mod mlp;
mod nets;
mod optim;

pub use alloc::keep_freed_memory;
pub use fit::{
    non_finite, run_epochs, EpochPlan, EpochReport, EpochsRun, FitConfig, FitReport, Minibatches, Regressor, Shuffle,
    StepReport,
};
pub use cnn::{Cnn, CnnLayout, CnnSpec, ConvLayerSpec};
pub use gru::{Gru, GruWork};
pub use io::{load_net, load_net_bytes, net_to_bytes, save_net, AnyModel, LoadedNet, NetHeader, NetKind};
pub use linear::LinearModel;
pub use loss::{cross_entropy_row, gaussian_log_density, gaussian_nll_row, log_softmax_at, Loss, Targets};
#[cfg(feature = "gpu")]
pub(crate) use mlp::to_vec as to_host;
pub use mlp::{
    square_product, tanh, Activation, ComputeDevice, Mlp, MlpLayout, MlpSpec, MlpWork, MAX_PARAMS,
};
pub use nets::{one_hot, ObsEncoder, QNet, QNetwork};
#[cfg(all(test, feature = "gpu"))]
pub(crate) use optim::every_kind;
#[cfg(feature = "gpu")]
pub(crate) use optim::DeviceMoments;
pub use optim::{clip_grad_norm, grad_norm, Optimizer, OptimizerConfig, OptimizerState};

#[cfg(feature = "gpu")]
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Errors from models, losses, optimizers and network files.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// Inputs, targets or parameters with the wrong length.
    #[error("shape mismatch in {what}: got {got}, expected {expected}")]
    Shape {
        /// which buffer
        what: &'static str,
        /// its length
        got: usize,
        /// the length it should have
        expected: usize,
    },
    /// A class or action index outside `0..d_out`.
    #[error("target index {index} at row {row} is out of range for {d_out} outputs")]
    Index {
        /// row of the batch
        row: usize,
        /// the index
        index: usize,
        /// number of outputs
        d_out: usize,
    },
    /// A `Discrete(n)` observation that is not an integer in `0..n` (the one-hot rule).
    #[error(
        "one-hot index {value} is not an integer in 0..{n} (observation outside its Discrete({n}) space)"
    )]
    OneHot {
        /// the number that should hold the index
        value: f32,
        /// the number of states
        n: usize,
    },
    /// The loss or a gradient became NaN or infinite.
    #[error("non-finite loss {loss} (NaN or infinite): stopping; parameters were left unchanged")]
    NonFinite {
        /// the loss value
        loss: f32,
    },
    /// A bad configuration value.
    #[error("invalid {name} = {value}: {why}")]
    Config {
        /// the setting
        name: &'static str,
        /// its value
        value: String,
        /// the rule it breaks
        why: &'static str,
    },
    /// A network or checkpoint file that cannot be read or does not fit.
    #[error("{0}")]
    File(String),
    /// I/O. The OS error is the `source` (error chains print it once, after this message).
    #[error("cannot access {path}")]
    Io {
        /// the file
        path: String,
        /// the error
        #[source]
        source: std::io::Error,
    },
}

impl From<crate::data::tensor_io::TensorIoError> for NnError {
    fn from(e: crate::data::tensor_io::TensorIoError) -> Self {
        match e {
            crate::data::tensor_io::TensorIoError::File(m) => NnError::File(m),
            crate::data::tensor_io::TensorIoError::Io { path, source } => NnError::Io { path, source },
        }
    }
}

impl From<crate::data::replay::ReplayError> for NnError {
    fn from(e: crate::data::replay::ReplayError) -> Self {
        use crate::data::replay::ReplayError as R;
        match e {
            R::Shape { what, got, expected } => NnError::Shape { what, got, expected },
            R::Config { name, value, why } => NnError::Config { name, value, why },
            R::File(m) => NnError::File(m),
            R::Tensor(t) => t.into(),
        }
    }
}

/// A differentiable model with its parameters in one flat host vector.
///
/// Inputs are `n × input_dim()` row-major, outputs `n × output_dim()`. `loss_grad` evaluates the
/// loss on a batch and writes `∂L/∂θ` (same layout as [`Model::params`]) into `grad`.
pub trait Model: Send {
    /// Input width `d_in`.
    fn input_dim(&self) -> usize;
    /// Output width `d_out`.
    fn output_dim(&self) -> usize;
    /// All parameters, flat (the layout is the model's; [`Model::param_tensors`] names the parts).
    fn params(&self) -> &[f32];
    /// All parameters, mutable (optimizers write here).
    fn params_mut(&mut self) -> &mut [f32];
    /// The named parts of [`Model::params`]: `(name, shape, offset)`, for files and reports.
    fn param_tensors(&self) -> Vec<(String, Vec<usize>, usize)>;
    /// Outputs for a batch of `n` inputs, written into `out` (resized to `n × d_out`).
    fn predict(&self, x: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError>;
    /// Outputs for one input (a plain loop over the weights: cheap, no framework call).
    fn predict_one(&self, x: &[f32], out: &mut [f32]);
    /// One training pass on a batch of `n` inputs: forward, then `head(outputs, d_outputs)` writes
    /// `∂L/∂outputs` (`n × d_out`) and returns the loss, then backward writes `∂L/∂θ` into `grad`
    /// (length `params().len()`). A non-finite loss is [`NnError::NonFinite`].
    fn grad_with(
        &self,
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError>;
    /// Loss on a batch and its gradient with respect to the parameters (written into `grad`,
    /// length `params().len()`): [`Model::grad_with`] with `loss` as the head. Also returns the
    /// mean of the outputs the loss looked at (for `Targets::Selected`: the mean of the selected
    /// outputs, DQN's "mean Q").
    fn loss_grad(
        &self,
        x: &[f32],
        n: usize,
        targets: &Targets<'_>,
        loss: Loss,
        grad: &mut [f32],
    ) -> Result<LossValue, NnError> {
        let d_out = self.output_dim();
        check_len("input batch", x.len(), n * self.input_dim())?;
        loss.check(targets, n, d_out)?;
        let mut mean_output = 0.0;
        let l = self.grad_with(
            x,
            n,
            &mut |out, dout| {
                let (l, m) = loss.eval(out, n, d_out, targets, dout);
                mean_output = m;
                l
            },
            grad,
        )?;
        Ok(LossValue { loss: l, mean_output })
    }
    /// A description for headers (architecture).
    fn spec(&self) -> ModelSpec;
    /// Where this model's batched passes run ([`ComputeDevice::Flex`], the host passes, unless a
    /// model was told otherwise). A [`crate::nn::Regressor`] on a model whose
    /// device is not `Flex` keeps the parameters and optimizer state resident on that device.
    fn device(&self) -> ComputeDevice {
        ComputeDevice::Flex
    }
    /// The batched forward pass as burn operations on parameters held in one flat tensor `theta`
    /// (the layout of [`Model::params`], on `dev`, which may be an autodiff device): the one burn
    /// pass of the model, which the device path trains through and the host gradient is tested
    /// against. `None` for a model without one (it then trains on the host only).
    #[cfg(feature = "gpu")]
    fn forward_burn(&self, theta: &Tensor<1>, x: &[f32], n: usize, dev: &Device) -> Option<Tensor<2>> {
        let _ = (theta, x, n, dev);
        None
    }
}

/// `params` as one flat tensor on `dev` (an autodiff device gives a leaf that keeps its gradient).
#[cfg(feature = "gpu")]
pub(crate) fn upload_flat(params: &[f32], dev: &Device) -> Tensor<1> {
    let t = Tensor::<1>::from_data(TensorData::new(params.to_vec(), [params.len()]), dev);
    if dev.is_autodiff() {
        t.require_grad()
    } else {
        t
    }
}

/// One training pass through burn's autodiff: `forward(θ)` on the batch (`n × d_out` outputs),
/// the head's loss and `∂L/∂outputs` evaluated on the host (the outputs are read back, the
/// output gradient sent over: `n × d_out` numbers each way), then backward as the
/// vector-Jacobian product of `Σ out ⊙ ∂L/∂out`. `theta` is a gradient-keeping leaf on the
/// autodiff device `dev`; returns the loss and `∂L/∂θ` (flat, on `dev`'s inner device). A
/// non-finite loss is [`NnError::NonFinite`].
#[cfg(feature = "gpu")]
pub(crate) fn burn_grad(
    theta: &Tensor<1>,
    forward: impl FnOnce(&Tensor<1>) -> Tensor<2>,
    n: usize,
    d_out: usize,
    dev: &Device,
    head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
) -> Result<(f32, Tensor<1>), NnError> {
    let out = forward(theta);
    let out_host = mlp::to_vec(out.clone().detach())?;
    let mut dout = vec![0.0; n * d_out];
    let l = head(&out_host, &mut dout);
    if !l.is_finite() {
        return Err(NnError::NonFinite { loss: l });
    }
    let dt = Tensor::<2>::from_data(TensorData::new(dout, [n, d_out]), dev);
    let grads = out.mul(dt).sum().backward();
    let g = match theta.grad(&grads) {
        Some(g) => g,
        None => Tensor::<1>::zeros([theta.dims()[0]], &dev.clone().inner()),
    };
    Ok((l, g))
}

/// What [`Model::loss_grad`] reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossValue {
    /// The loss (mean over the batch).
    pub loss: f32,
    /// Mean of the outputs the loss used (selected outputs for `Selected`, all otherwise).
    pub mean_output: f32,
}

/// The architecture of a model, as stored in file headers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum ModelSpec {
    /// A multi-layer perceptron.
    Mlp(MlpSpec),
    /// A convolutional network with an optional vector branch ([`Cnn`]).
    Cnn(CnnSpec),
    /// `y = W x + b`.
    Linear {
        /// input width
        input: usize,
        /// output width
        output: usize,
    },
}

impl ModelSpec {
    /// Input width.
    pub fn input_dim(&self) -> usize {
        match self {
            ModelSpec::Mlp(s) => s.input,
            ModelSpec::Cnn(s) => s.input_dim(),
            ModelSpec::Linear { input, .. } => *input,
        }
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        match self {
            ModelSpec::Mlp(s) => s.output,
            ModelSpec::Cnn(s) => s.output,
            ModelSpec::Linear { output, .. } => *output,
        }
    }
}

pub(crate) fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), NnError> {
    if got == expected {
        Ok(())
    } else {
        Err(NnError::Shape { what, got, expected })
    }
}
