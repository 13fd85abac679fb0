//! The multi-layer perceptron of every learner (DQN, FQI, online Q-learning, BC, DAgger).
//!
//! `h₀ = x`, `hₗ = σ(hₗ₋₁ Wₗ + bₗ)` for hidden layers, `y = h_{L−1} W_L + b_L` (no activation on
//! the output), with `Wₗ` stored `[d_in, d_out]` row-major (burn's `Linear` layout), then `bₗ`.
//! [`MlpLayout`] is the one implementation: it owns no parameters and runs on any flat slice in
//! that layout, so an [`Mlp`] (layout + parameters, a [`Model`]) and a policy
//! ([`crate::policy::LearnedPolicy`]: layout + parameters + a head's own parameters such
//! as a Gaussian's log σ) share it.
//!
//! Initialisation is PyTorch's default for `torch.nn.Linear` (`reset_parameters`:
//! `kaiming_uniform_(weight, a=√5)`, i.e. `U(−1/√fan_in, 1/√fan_in)`, and the bias
//! `U(−1/√fan_in, 1/√fan_in)`), drawn layer by layer, weight then bias, from an explicit [`Rng`]
//! ([`MlpLayout::init`]; DQN, FQI, online Q). [`MlpLayout::init_orthogonal`] is the other scheme
//! of the stack: orthogonal weights with a gain per layer and zero biases (Saxe et al. 2014,
//! `torch.nn.init.orthogonal_`), what Stable-Baselines3's `ActorCriticPolicy` applies
//! (`ortho_init=True`) and so what `imitation`'s BC trains; BC and DAgger policies use it by
//! default ([`crate::policy::PolicyInit`]).
//!
//! Where the passes run:
//! - On the CPU (`ComputeDevice::Flex`, the default) every batched pass is a host pass over the
//!   parameters where they live (no copy into a framework, no per-op dispatch: burn's
//!   per-operation overhead dominates the small networks RL uses). Small layers (under 4,096
//!   weights or 16 rows: the 32-wide policy networks) are loops that process rows four at a time
//!   so that each weight row is read once per four samples, with AVX2 where the CPU has it
//!   (chosen at run time, same IEEE operations in the same order, so the same bits as the
//!   baseline build); larger ones call the `gemm` crate's blocked matrix product (the library
//!   burn-flex's own matmul calls) for `hW`, `hᵀδ` and `δWᵀ`. Before the `gemm` path, batches
//!   above 300k FLOPs went to burn, whose products beat the loops there (docs/nn.md).
//! - On `cuda`/`wgpu` (cargo features of those names) the batched passes run on burn with
//!   autodiff. `Mlp::grad_with_burn` runs the same burn pass on the CPU; the tests check that the
//!   fused host gradient agrees with it and with finite differences for every activation.
//! - A single observation ([`Model::predict_one`]) is always the host loop: a few µs, no
//!   framework call.

#[cfg(feature = "gpu")]
mod burn_pass;
mod kernels;

#[cfg(feature = "gpu")]
use burn::tensor::{activation, Tensor, TensorData};
#[cfg(feature = "gpu")]
pub(crate) use burn_pass::to_vec;
pub use kernels::square_product;
pub(crate) use kernels::{axpy, matmul};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

use super::{check_len, Model, ModelSpec, NnError};
use crate::rng::Rng;

/// Hidden-layer nonlinearity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `max(0, x)` (SB3's default for DQN).
    #[default]
    Relu,
    /// `tanh(x)` (the host passes use [`tanh`], a rational approximation within 4.5e-7).
    Tanh,
    /// No nonlinearity (a deep linear network).
    Identity,
}

/// `max(x, 0)` that keeps NaN: `f32::max` returns the other operand when one is NaN, so
/// `NaN.max(0.0)` is `0.0` and a NaN observation would come out of a ReLU network as a finite,
/// silent output. `x <= 0` is false for NaN, so NaN passes through; every other input gives
/// `f32::max`'s bits (−0 included: `+0`). Branch-free (a compare and a blend), so it vectorises.
#[inline(always)]
pub(crate) fn relu(x: f32) -> f32 {
    if x <= 0.0 {
        0.0
    } else {
        x
    }
}

impl Activation {
    #[inline(always)]
    pub(crate) fn host(self, x: f32) -> f32 {
        match self {
            Activation::Relu => relu(x),
            Activation::Tanh => tanh(x),
            Activation::Identity => x,
        }
    }
    /// `σ'` written in terms of the activation's output `h = σ(z)`.
    #[inline(always)]
    pub(crate) fn derivative_from_output(self, h: f32) -> f32 {
        match self {
            Activation::Relu => {
                if h > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Activation::Tanh => 1.0 - h * h,
            Activation::Identity => 1.0,
        }
    }
    #[cfg(feature = "gpu")]
    pub(crate) fn tensor(self, x: Tensor<2>) -> Tensor<2> {
        match self {
            Activation::Relu => activation::relu(x),
            Activation::Tanh => activation::tanh(x),
            Activation::Identity => x,
        }
    }
}

/// `tanh x` as a rational function, branch-free so that a layer's activations vectorise (glibc's
/// scalar `tanhf` took two thirds of a BC step): `x·P(x²)/Q(x²)` with P of degree 6 and Q of degree 3
/// in x², on `x` clamped to ±7.9053 where `tanh` rounds to ±1 in f32 (the approximation Eigen uses
/// for `tanh` on floats). Largest absolute error 4.5e-7 over ℝ, checked against f64 `tanh` by a
/// test.
///
/// ```
/// let t = mimic::nn::tanh(0.5);
/// assert!((t as f64 - 0.5f64.tanh()).abs() < 4.5e-7);
/// ```
#[inline]
pub fn tanh(x: f32) -> f32 {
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
/// Where batched passes run. Only `flex` (CPU) is built by default; `cuda` and `wgpu` need mimic's
/// cargo features of those names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ComputeDevice {
    /// burn's pure-Rust CPU backend.
    #[default]
    Flex,
    /// CUDA device 0 (feature `cuda`).
    Cuda,
    /// The default wgpu adapter (feature `wgpu`).
    Wgpu,
}

impl ComputeDevice {
    /// `Ok` when this build can run batched passes on the device: `flex` always, `cuda`/`wgpu`
    /// only with mimic's cargo features of those names (which bring in burn, feature `gpu`);
    /// otherwise an error naming the missing feature.
    pub fn check(self) -> Result<(), NnError> {
        #[cfg(feature = "gpu")]
        {
            self.burn().map(|_| ())
        }
        #[cfg(not(feature = "gpu"))]
        match self {
            ComputeDevice::Flex => Ok(()),
            other => Err(NnError::Config {
                name: "device",
                value: format!("{other:?}").to_lowercase(),
                why: "this build of mimic lacks that cargo feature (build with --features cuda or wgpu); flex is always available",
            }),
        }
    }
    /// The burn device, or an error naming the missing cargo feature.
    #[cfg(feature = "gpu")]
    pub fn burn(self) -> Result<burn::tensor::Device, NnError> {
        match self {
            ComputeDevice::Flex => Ok(burn::tensor::Device::flex()),
            #[cfg(feature = "cuda")]
            ComputeDevice::Cuda => Ok(burn::tensor::Device::cuda(0)),
            #[cfg(feature = "wgpu")]
            ComputeDevice::Wgpu => Ok(burn::tensor::Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[allow(unreachable_patterns)]
            other => Err(NnError::Config {
                name: "device",
                value: format!("{other:?}").to_lowercase(),
                why: "this build of mimic lacks that cargo feature (build with --features cuda or wgpu); flex is always available",
            }),
        }
    }
}

/// The most parameters an [`Mlp`] may have: 50 million, 200 MB of `f32` per copy (a DQN run keeps
/// about six: online, target and best networks, and Adam's moments and gradient). Larger
/// networks are refused by [`MlpSpec::validate`] before anything is allocated.
pub const MAX_PARAMS: usize = 50_000_000;

/// `bytes` as B, kB, MB, GB or TB.
pub(crate) fn human_bytes(bytes: usize) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut x = bytes as f64;
    let mut u = 0;
    while x >= 1000.0 && u + 1 < units.len() {
        x /= 1000.0;
        u += 1;
    }
    format!("{x:.1} {}", units[u])
}

/// Layer sizes and activation of an [`Mlp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpSpec {
    /// Input width.
    pub input: usize,
    /// Hidden widths (SB3's `net_arch`); empty gives a linear model `y = xW + b`.
    pub hidden: Vec<usize>,
    /// Output width.
    pub output: usize,
    /// Hidden nonlinearity.
    #[serde(default)]
    pub activation: Activation,
}

impl MlpSpec {
    /// Widths from input to output.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.input];
        s.extend(&self.hidden);
        s.push(self.output);
        s
    }
    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.sizes().windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }
    /// Check the widths: each at least 1, and at most [`MAX_PARAMS`] parameters in all (checked
    /// before anything is allocated; `net_arch=[100000000]` was killed by the kernel).
    pub fn validate(&self) -> Result<(), NnError> {
        if let Some(w) = self.sizes().iter().find(|&&w| w == 0) {
            return Err(NnError::Config {
                name: "net_arch",
                value: format!("{:?} (width {w})", self.sizes()),
                why: "every layer width must be at least 1",
            });
        }
        let n = self
            .sizes()
            .windows(2)
            .fold(0usize, |acc, w| acc.saturating_add(w[0].saturating_mul(w[1]).saturating_add(w[1])));
        if n > MAX_PARAMS {
            return Err(NnError::Config {
                name: "net_arch",
                value: format!(
                    "{:?} (layer widths {:?}: {} parameters, {} of f32 per copy)",
                    self.hidden,
                    self.sizes(),
                    if n == usize::MAX { "more than 1.8e19".to_string() } else { n.to_string() },
                    human_bytes(n.saturating_mul(4))
                ),
                why: "a network may have at most 50,000,000 parameters (mimic::nn::MAX_PARAMS)",
            });
        }
        Ok(())
    }
    /// FLOPs of one forward pass for one input (2 per multiply-add).
    pub fn forward_flops(&self) -> usize {
        self.sizes().windows(2).map(|w| 2 * w[0] * w[1]).sum()
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Layer {
    d_in: usize,
    d_out: usize,
    w: usize,
    b: usize,
}

/// The layer layout of an MLP and the one implementation of its passes (see the module docs).
/// It owns no parameters: every pass takes the flat parameter slice (length
/// [`n_params`](Self::n_params)).
#[derive(Clone, Debug, PartialEq)]
pub struct MlpLayout {
    spec: MlpSpec,
    layers: Vec<Layer>,
    n_params: usize,
}

/// Work buffers of the batched host passes, reused from one call to the next (no allocation per
/// step once they have grown to the batch size).
#[derive(Debug, Default)]
pub struct MlpWork {
    /// `acts[0]` is the input batch, `acts[l]` the output of layer `l`.
    acts: Vec<Vec<f32>>,
    delta: Vec<f32>,
    prev: Vec<f32>,
    /// A narrow layer's weight and gradient transposed (`[d_out, d_in]`), see [`narrow_backward`].
    wt: Vec<f32>,
    gwt: Vec<f32>,
    /// A block of input rows transposed, see [`narrow_forward`].
    xt: Vec<f32>,
}

impl Clone for MlpWork {
    /// Buffers are scratch: a clone starts empty.
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl MlpLayout {
    /// The layout of `spec` (checked by [`MlpSpec::validate`]).
    pub fn new(spec: MlpSpec) -> Result<Self, NnError> {
        spec.validate()?;
        let mut layers = Vec::new();
        let mut off = 0;
        for w in spec.sizes().windows(2) {
            layers.push(Layer { d_in: w[0], d_out: w[1], w: off, b: off + w[0] * w[1] });
            off += w[0] * w[1] + w[1];
        }
        Ok(Self { spec, layers, n_params: off })
    }
    /// The sizes and activation.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }
    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.n_params
    }
    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.spec.input
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.spec.output
    }
    /// Offsets of layer `l`'s weight `[d_in, d_out]` and bias `[d_out]` in the flat parameters.
    pub fn layer_offsets(&self, l: usize) -> Option<(usize, usize)> {
        self.layers.get(l).map(|x| (x.w, x.b))
    }
    /// PyTorch's default initialisation of `torch.nn.Linear` (see the module docs) into `params`.
    pub fn init(&self, params: &mut [f32], rng: &mut Rng) {
        for l in &self.layers {
            // kaiming_uniform_(a=√5): gain √(2/(1+5)), bound gain·√(3/fan_in) = 1/√fan_in.
            let bound = 1.0 / (l.d_in as f32).sqrt();
            for p in &mut params[l.w..l.b + l.d_out] {
                *p = rng.random_range(-bound..bound);
            }
        }
    }
    /// Orthogonal initialisation (`torch.nn.init.orthogonal_`, Saxe et al. 2014) into `params`:
    /// each weight, seen as PyTorch's `[d_out, d_in]`, is `gain ·` a matrix with orthonormal rows
    /// (`d_out ≤ d_in`) or columns (`d_out > d_in`), drawn uniformly (Haar) as the Q factor of a
    /// standard normal matrix (Gram–Schmidt in f64, which gives R a positive diagonal: the sign
    /// correction of `orthogonal_`); every bias 0. Hidden layers get `hidden_gain`, the output
    /// layer `output_gain`. Stable-Baselines3's actor: `hidden_gain = √2`, `output_gain = 0.01`.
    pub fn init_orthogonal(&self, params: &mut [f32], hidden_gain: f32, output_gain: f32, rng: &mut Rng) {
        let n_layers = self.layers.len();
        for (k, l) in self.layers.iter().enumerate() {
            let gain = if k + 1 == n_layers { output_gain } else { hidden_gain };
            let q = orthogonal(l.d_out, l.d_in, gain, rng);
            for i in 0..l.d_in {
                for o in 0..l.d_out {
                    params[l.w + i * l.d_out + o] = q[o * l.d_in + i];
                }
            }
            params[l.b..l.b + l.d_out].iter_mut().for_each(|b| *b = 0.0);
        }
    }
    /// The named tensors `(name, shape, offset)`: `layers.{i}.weight` `[d_in, d_out]`,
    /// `layers.{i}.bias`.
    pub fn param_tensors(&self) -> Vec<(String, Vec<usize>, usize)> {
        let mut v = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            v.push((format!("layers.{i}.weight"), vec![l.d_in, l.d_out], l.w));
            v.push((format!("layers.{i}.bias"), vec![l.d_out], l.b));
        }
        v
    }

    /// Outputs for one input: a plain loop over the weights, AVX2 where the CPU has it.
    pub fn forward_one(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.forward_one_avx2(params, x, out) };
            return;
        }
        self.forward_one_generic(params, x, out)
    }

    /// Outputs for a batch of `n` inputs (`n × d_in`), computed into `work`; returns them
    /// (`n × d_out`).
    pub fn forward_batch<'w>(
        &self,
        params: &[f32],
        x: &[f32],
        n: usize,
        work: &'w mut MlpWork,
    ) -> Result<&'w [f32], NnError> {
        check_len("input batch", x.len(), n * self.spec.input)?;
        check_len("parameters", params.len(), self.n_params)?;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.forward_batch_avx2(params, x, n, work) };
            return Ok(&work.acts[self.layers.len()]);
        }
        self.forward_batch_generic(params, x, n, work);
        Ok(&work.acts[self.layers.len()])
    }

    /// One training pass: forward on the batch `x` (`n` rows), then `head(outputs, dL/doutputs)`
    /// (the head writes the gradient of its loss with respect to the raw outputs and returns the
    /// loss), then backward: `grad` (length [`n_params`](Self::n_params)) receives `∂L/∂θ`.
    /// A non-finite loss is an error and leaves `grad` unspecified.
    pub fn grad_with(
        &self,
        params: &[f32],
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
        work: &mut MlpWork,
    ) -> Result<f32, NnError> {
        check_len("gradient buffer", grad.len(), self.n_params)?;
        self.forward_batch(params, x, n, work)?;
        let d_out = self.spec.output;
        let mut delta = std::mem::take(&mut work.delta);
        delta.clear();
        delta.resize(n * d_out, 0.0);
        let loss = head(&work.acts[self.layers.len()], &mut delta);
        work.delta = delta;
        if !loss.is_finite() {
            return Err(NnError::NonFinite { loss });
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.backward_avx2(params, n, grad, work) };
            return Ok(loss);
        }
        self.backward_generic(params, n, grad, work);
        Ok(loss)
    }
}

/// `gain ·` a `rows × cols` matrix (row-major, PyTorch's `[d_out, d_in]` for a weight) with
/// orthonormal rows (`rows ≤ cols`) or columns (`rows > cols`), drawn uniformly (Haar) as the Q
/// factor of a standard normal matrix: `torch.nn.init.orthogonal_` (modified Gram–Schmidt in f64,
/// twice, which gives R a positive diagonal: the sign correction of `orthogonal_`). Used by
/// [`MlpLayout::init_orthogonal`] and by the convolution layers (weights seen as
/// `[c_out, c_in·k·k]`, as `orthogonal_` flattens them).
pub(crate) fn orthogonal(rows: usize, cols: usize, gain: f32, rng: &mut Rng) -> Vec<f32> {
    use rand_distr::{Distribution, StandardNormal};
    // `count` orthonormal vectors of length `len`: the columns when rows > cols, else the rows.
    let (count, len) = (rows.min(cols), rows.max(cols));
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(count);
    while basis.len() < count {
        let mut v: Vec<f64> = (0..len).map(|_| StandardNormal.sample(&mut *rng)).collect();
        for _ in 0..2 {
            for u in &basis {
                let d: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum();
                v.iter_mut().zip(u).for_each(|(a, b)| *a -= d * b);
            }
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > 1e-8 {
            v.iter_mut().for_each(|a| *a /= norm);
            basis.push(v);
        }
    }
    let mut q = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let v = if rows > cols { basis[c][r] } else { basis[r][c] };
            q[r * cols + c] = (gain as f64 * v) as f32;
        }
    }
    q
}

/// A multi-layer perceptron: an [`MlpLayout`] with its parameters (see the module docs).
#[derive(Debug)]
pub struct Mlp {
    layout: MlpLayout,
    params: Vec<f32>,
    device: ComputeDevice,
    work: std::sync::Mutex<MlpWork>,
}

impl Clone for Mlp {
    fn clone(&self) -> Self {
        Self {
            layout: self.layout.clone(),
            params: self.params.clone(),
            device: self.device,
            work: Default::default(),
        }
    }
}

impl Mlp {
    /// A network with PyTorch's default initialisation drawn from `rng`.
    pub fn new(spec: MlpSpec, rng: &mut Rng) -> Result<Self, NnError> {
        let mut m = Self::zeros(spec)?;
        m.layout.init(&mut m.params, rng);
        Ok(m)
    }
    /// A network with every parameter zero (to be filled by [`Model::params_mut`]).
    pub fn zeros(spec: MlpSpec) -> Result<Self, NnError> {
        let layout = MlpLayout::new(spec)?;
        let params = vec![0.0; layout.n_params()];
        Ok(Self { layout, params, device: ComputeDevice::Flex, work: Default::default() })
    }
    /// The sizes and activation.
    pub fn mlp_spec(&self) -> &MlpSpec {
        self.layout.spec()
    }
    /// The layout (the passes over any parameter slice).
    pub fn layout(&self) -> &MlpLayout {
        &self.layout
    }
    /// Run batched passes on `device` (checked now).
    pub fn set_device(&mut self, device: ComputeDevice) -> Result<(), NnError> {
        device.check()?;
        self.device = device;
        Ok(())
    }
}

impl Model for Mlp {
    fn input_dim(&self) -> usize {
        self.layout.spec.input
    }
    fn output_dim(&self) -> usize {
        self.layout.spec.output
    }
    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    fn param_tensors(&self) -> Vec<(String, Vec<usize>, usize)> {
        self.layout.param_tensors()
    }
    fn predict(&self, x: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        check_len("input batch", x.len(), n * self.layout.spec.input)?;
        if n == 0 {
            out.clear();
            return Ok(());
        }
        if self.device == ComputeDevice::Flex {
            let mut work = self.work.lock().unwrap_or_else(|e| e.into_inner());
            let y = self.layout.forward_batch(&self.params, x, n, &mut work)?;
            out.clear();
            out.extend_from_slice(y);
            return Ok(());
        }
        #[cfg(feature = "gpu")]
        {
            let dev = self.device.burn()?;
            let theta = super::upload_flat(&self.params, &dev);
            *out = to_vec(self.burn_pass(&theta, x, n, &dev))?;
            Ok(())
        }
        // Without the `gpu` feature `set_device` refuses every device but `flex`: the same error.
        #[cfg(not(feature = "gpu"))]
        self.device.check()
    }
    fn predict_one(&self, x: &[f32], out: &mut [f32]) {
        self.layout.forward_one(&self.params, x, out)
    }
    fn grad_with(
        &self,
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        #[cfg(feature = "gpu")]
        if self.device != ComputeDevice::Flex {
            return self.grad_with_burn(self.device, x, n, head, grad);
        }
        let mut work = self.work.lock().unwrap_or_else(|e| e.into_inner());
        self.layout.grad_with(&self.params, x, n, head, grad, &mut work)
    }
    fn spec(&self) -> ModelSpec {
        ModelSpec::Mlp(self.layout.spec.clone())
    }
    fn device(&self) -> ComputeDevice {
        self.device
    }
    #[cfg(feature = "gpu")]
    fn forward_burn(
        &self,
        theta: &Tensor<1>,
        x: &[f32],
        n: usize,
        dev: &burn::tensor::Device,
    ) -> Option<Tensor<2>> {
        Some(self.burn_pass(theta, x, n, dev))
    }
}

#[cfg(test)]
mod tests {
    use super::kernels::*;
    use super::*;
    use crate::nn::{Loss, Targets};

    /// The narrow-layer forward pass gives the bits of [`dense_forward`] for 1–7 outputs, with
    /// a batch that leaves partial blocks (of 16 rows and of 4) and partial 8 × 8 transpose blocks
    /// (13 and 20 inputs; 5 and 13 rows in the last block).
    #[test]
    fn narrow_forward_gives_the_bits_of_the_general_loop() {
        use rand::Rng as _;
        let rng = &mut crate::rng::split(6, "narrow-fwd");
        for (d_in, n) in [(13, 37), (256, 64), (3, 5), (20, 29), (8, 8)] {
            for d_out in 1..8 {
                let mut r = |k: usize| -> Vec<f32> {
                    (0..k).map(|i| if i % 7 == 0 { -0.0 } else { rng.random_range(-1.0f32..1.0) }).collect()
                };
                let (w, b, x) = (r(d_in * d_out), r(d_out), r(n * d_in));
                let (mut y, mut y2, mut xt) = (vec![0.0; n * d_out], vec![5.0; n * d_out], vec![1.0; 3]);
                dense_forward(&w, &b, &x, d_in, d_out, &mut y);
                narrow_forward(&w, &b, &x, d_in, d_out, &mut y2, &mut xt);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&y), bits(&y2), "{d_in} inputs, {d_out} outputs, {n} rows");
            }
        }
    }

    /// The narrow-layer backward pass gives the bits of the general loops it replaces, for
    /// every width it takes (1–7 outputs), with a batch that leaves a partial block of rows,
    /// zeros of both signs and both activations' derivatives.
    #[test]
    fn narrow_backward_gives_the_bits_of_the_general_loops() {
        use rand::Rng as _;
        let rng = &mut crate::rng::split(5, "narrow");
        let (d_in, n) = (13, 11);
        for d_out in 1..8 {
            for act in [Activation::Relu, Activation::Tanh] {
                let mut r = |k: usize| -> Vec<f32> {
                    (0..k)
                        .map(|i| match i % 9 {
                            0 => 0.0,
                            1 => -0.0,
                            _ => rng.random_range(-1.0f32..1.0),
                        })
                        .collect()
                };
                let (w, h, delta) = (r(d_in * d_out), r(n * d_in), r(n * d_out));
                // The general loops.
                let (mut gw, mut gb) = (vec![0.0; d_in * d_out], vec![0.0; d_out]);
                dense_backward_params(&h, &delta, d_in, d_out, &mut gw, &mut gb);
                let mut prev = vec![0.0; n * d_in];
                for ((pr, dr), hr) in
                    prev.chunks_exact_mut(d_in).zip(delta.chunks_exact(d_out)).zip(h.chunks_exact(d_in))
                {
                    for (i, (p, &hv)) in pr.iter_mut().zip(hr).enumerate() {
                        *p = dot(&w[i * d_out..(i + 1) * d_out], dr) * act.derivative_from_output(hv);
                    }
                }
                // The narrow pass, on dirty buffers.
                let (mut gw2, mut gb2) = (vec![7.0; d_in * d_out], vec![7.0; d_out]);
                let (mut wt, mut gwt, mut prev2) = (vec![3.0; 5], vec![3.0; 99], vec![1.0; 3]);
                narrow_backward(
                    &w,
                    &h,
                    &delta,
                    d_in,
                    d_out,
                    &mut gw2,
                    &mut gb2,
                    &mut wt,
                    &mut gwt,
                    Some((&mut prev2, act)),
                );
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&gw), bits(&gw2), "gW, {d_out} outputs");
                assert_eq!(bits(&gb), bits(&gb2), "gb, {d_out} outputs");
                assert_eq!(bits(&prev), bits(&prev2), "δ_prev, {d_out} outputs, {act:?}");
            }
        }
    }

    fn net(act: Activation) -> Mlp {
        let spec = MlpSpec { input: 3, hidden: vec![5, 4], output: 2, activation: act };
        Mlp::new(spec, &mut crate::rng::split(1, "init")).unwrap()
    }

    /// Issue 28 item 12: a NaN in the input comes out as NaN from every activation, in the batched
    /// pass and the one-observation pass (it used to come out of ReLU as a finite number, since
    /// `NaN.max(0.0)` is `0.0`); and `relu` gives `f32::max`'s bits on every other input.
    #[test]
    fn nan_inputs_give_nan_outputs_for_every_activation() {
        for x in [-3.5f32, -0.0, 0.0, 1e-40, 2.25, f32::INFINITY, f32::NEG_INFINITY] {
            assert_eq!(relu(x).to_bits(), x.max(0.0).to_bits(), "{x}");
        }
        assert!(relu(f32::NAN).is_nan());
        for act in [Activation::Relu, Activation::Tanh, Activation::Identity] {
            let m = net(act);
            let x = [0.3, f32::NAN, -1.0];
            let mut one = [0.0f32; 2];
            m.predict_one(&x, &mut one);
            assert!(one.iter().all(|v| v.is_nan()), "{act:?} one: {one:?}");
            let mut out = Vec::new();
            m.predict(&x, 1, &mut out).unwrap();
            assert!(out.iter().all(|v| v.is_nan()), "{act:?} batch: {out:?}");
        }
    }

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
        assert!(((tanh(1e-5) - 1e-5) / 1e-5).abs() < 1e-6);
    }

    #[test]
    fn batched_and_single_forward_agree() {
        for act in [Activation::Relu, Activation::Tanh, Activation::Identity] {
            let m = net(act);
            // 5 rows: one block of four and a remainder row.
            let x: Vec<f32> = (0..15).map(|i| (i as f32 * 0.37).sin() * 2.0).collect();
            let mut out = Vec::new();
            m.predict(&x, 5, &mut out).unwrap();
            let mut one = [0.0; 2];
            for i in 0..5 {
                m.predict_one(&x[i * 3..(i + 1) * 3], &mut one);
                for j in 0..2 {
                    assert!((one[j] - out[i * 2 + j]).abs() < 1e-5, "{act:?}");
                }
            }
        }
    }

    /// The net and batch of the two `gemm` path tests: 4-64-80-3 (the 64×80 layer through `gemm`,
    /// the 4×64 and 80×3 ones through the loops) at 37 rows, parameters nudged off the init.
    fn gemm_case(act: Activation) -> (Mlp, usize, Vec<f32>) {
        let spec = MlpSpec { input: 4, hidden: vec![64, 80], output: 3, activation: act };
        let mut m = Mlp::new(spec, &mut crate::rng::split(2, "gemm")).unwrap();
        m.params_mut().iter_mut().enumerate().for_each(|(i, p)| *p += (i as f32 * 0.37).sin() * 0.05);
        let n = 37;
        assert!(use_gemm(&m.layout.layers[1], n) && !use_gemm(&m.layout.layers[0], n));
        let x: Vec<f32> = (0..n * 4).map(|i| (i as f32 * 0.41).cos() * 2.0).collect();
        (m, n, x)
    }

    /// The `gemm` path without burn: on the same 4-64-80-3 net at 37 rows as
    /// [`gemm_path_matches_burn`], the outputs equal a plain triple loop in f64 (to f32 rounding)
    /// and the gradient equals central finite differences of that f64 loop (tanh and identity:
    /// smooth, so the differences are two-sided). The f64 loop is a reference written apart from
    /// every pass under test (no shared code but the parameter layout).
    #[test]
    fn gemm_path_matches_a_plain_loop_and_finite_differences() {
        fn reference(l: &MlpLayout, p: &[f64], x: &[f32], n: usize, act: Activation) -> Vec<f64> {
            let mut h: Vec<f64> = x.iter().map(|&v| v as f64).collect();
            let last = l.layers.len() - 1;
            for (k, layer) in l.layers.iter().enumerate() {
                let mut o = vec![0.0f64; n * layer.d_out];
                for r in 0..n {
                    for j in 0..layer.d_out {
                        let mut a = p[layer.b + j];
                        for i in 0..layer.d_in {
                            a += h[r * layer.d_in + i] * p[layer.w + i * layer.d_out + j];
                        }
                        o[r * layer.d_out + j] = if k == last {
                            a
                        } else {
                            match act {
                                Activation::Tanh => a.tanh(),
                                Activation::Identity => a,
                                Activation::Relu => a.max(0.0),
                            }
                        };
                    }
                }
                h = o;
            }
            h
        }
        for act in [Activation::Tanh, Activation::Identity] {
            let (m, n, x) = gemm_case(act);
            let p64: Vec<f64> = m.params.iter().map(|&v| v as f64).collect();
            let want = reference(&m.layout, &p64, &x, n, act);
            let mut work = MlpWork::default();
            let got = m.layout.forward_batch(&m.params, &x, n, &mut work).unwrap().to_vec();
            for (k, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!((*a as f64 - b).abs() < 1e-4 * (1.0 + b.abs()), "{act:?} out {k}: {a} vs {b}");
            }
            // L = Σ out · c with fixed weights c: ∂L/∂out = c.
            let c: Vec<f32> = (0..n * 3).map(|i| (i as f32 * 0.23).sin()).collect();
            let mut head = |_o: &[f32], d: &mut [f32]| {
                d.copy_from_slice(&c);
                0.0
            };
            let mut g = vec![0.0; m.params.len()];
            m.layout.grad_with(&m.params, &x, n, &mut head, &mut g, &mut work).unwrap();
            let lossf = |p: &[f64]| {
                reference(&m.layout, p, &x, n, act).iter().zip(&c).map(|(o, c)| o * *c as f64).sum::<f64>()
            };
            // Every 7th parameter (about 1,000 of 7,000) keeps the test under a second.
            for j in (0..p64.len()).step_by(7) {
                let (mut a, mut b) = (p64.clone(), p64.clone());
                a[j] += 1e-5;
                b[j] -= 1e-5;
                let fd = (lossf(&a) - lossf(&b)) / 2e-5;
                assert!(
                    (fd - g[j] as f64).abs() < 1e-3 + 1e-3 * fd.abs(),
                    "{act:?} param {j}: fd {fd} vs {}",
                    g[j]
                );
            }
        }
    }

    /// Layers of 4,096 weights and more at 16 rows and more run their products through `gemm`
    /// ([`use_gemm`]): outputs and gradient against burn's autodiff, per activation, on a
    /// 4-64-80-3 net (64×80 and the 4×64 / 80×3 loop layers mixed) at 37 rows.
    #[test]
    #[cfg(feature = "gpu")]
    fn gemm_path_matches_burn() {
        for act in [Activation::Relu, Activation::Tanh] {
            let (m, n, x) = gemm_case(act);
            let y: Vec<f32> = (0..n * 3).map(|i| (i as f32 * 0.23).sin()).collect();
            let t = Targets::Values(&y);
            let mut work = MlpWork::default();
            let mut g_host = vec![0.0; m.params().len()];
            let mut head = |o: &[f32], d: &mut [f32]| Loss::Mse.eval(o, n, 3, &t, d).0;
            let l_host = m.layout.grad_with(&m.params, &x, n, &mut head, &mut g_host, &mut work).unwrap();
            let mut g_burn = vec![0.0; m.params().len()];
            let l_burn = m.grad_with_burn(ComputeDevice::Flex, &x, n, &mut head, &mut g_burn).unwrap();
            assert!((l_host - l_burn).abs() < 1e-5 * (1.0 + l_burn.abs()), "{act:?}: {l_host} vs {l_burn}");
            for (j, (a, b)) in g_host.iter().zip(&g_burn).enumerate() {
                assert!((a - b).abs() < 1e-5 + 1e-4 * b.abs(), "{act:?} param {j}: host {a} vs burn {b}");
            }
        }
    }

    /// The fused host gradient agrees with burn's autodiff and with central finite differences,
    /// for every activation, on a batch that is not a multiple of four rows.
    #[test]
    fn host_gradient_matches_burn_and_finite_differences() {
        for act in [Activation::Relu, Activation::Tanh, Activation::Identity] {
            let m = net(act);
            let n = 6;
            let x: Vec<f32> = (0..n * 3).map(|i| (i as f32 * 0.71).cos() * 1.5).collect();
            let y: Vec<f32> = (0..n * 2).map(|i| (i as f32 * 0.3).sin()).collect();
            let t = Targets::Values(&y);
            let mut g_host = vec![0.0; m.params().len()];
            let l_host = m.loss_grad(&x, n, &t, Loss::Huber, &mut g_host).unwrap().loss;
            #[cfg(feature = "gpu")]
            {
                let mut g_burn = vec![0.0; m.params().len()];
                let mut head = |o: &[f32], d: &mut [f32]| Loss::Huber.eval(o, n, 2, &t, d).0;
                let l_burn = m.grad_with_burn(ComputeDevice::Flex, &x, n, &mut head, &mut g_burn).unwrap();
                assert!((l_host - l_burn).abs() < 1e-5, "{act:?}: loss {l_host} vs {l_burn}");
                for (j, (a, b)) in g_host.iter().zip(&g_burn).enumerate() {
                    assert!((a - b).abs() < 1e-5 + 1e-4 * b.abs(), "{act:?} param {j}: host {a} vs burn {b}");
                }
            }
            let _ = l_host;
            let mut scratch = vec![0.0; g_host.len()];
            let mut g = vec![0.0; g_host.len()];
            m.loss_grad(&x, n, &t, Loss::Mse, &mut g).unwrap();
            for j in 0..g_host.len() {
                let (mut a, mut b) = (m.clone(), m.clone());
                a.params_mut()[j] += 1e-2;
                b.params_mut()[j] -= 1e-2;
                let la = a.loss_grad(&x, n, &t, Loss::Mse, &mut scratch).unwrap().loss;
                let lb = b.loss_grad(&x, n, &t, Loss::Mse, &mut scratch).unwrap().loss;
                let fd = (la - lb) / 2e-2;
                // ReLU kinks make a few finite differences one-sided; the burn check above is exact.
                let tol = if act == Activation::Relu { 2e-2 } else { 2e-3 };
                assert!((fd - g[j]).abs() < tol + 1e-2 * fd.abs(), "{act:?} param {j}: {fd} vs {}", g[j]);
            }
        }
    }

    #[test]
    /// The AVX2 build of the host passes gives the baseline build's bits. Issue 28 item 11: the
    /// 3-5-4-2 net alone is too narrow for the wide AVX2 loops, so the nets also include layers of
    /// 24, 17 and 40 units (full 8-lane chunks and remainders, under the 16 rows and 4,096 weights
    /// where `gemm` takes over, and the narrow output layer's row blocks) and a batch of 13 rows
    /// (three blocks of four and one left over), for every activation.
    fn host_passes_are_the_same_with_and_without_avx2() {
        let wide = |act| {
            let spec = MlpSpec { input: 6, hidden: vec![24, 17, 40], output: 3, activation: act };
            Mlp::new(spec, &mut crate::rng::split(4, "wide")).unwrap()
        };
        for (m, n) in [
            (net(Activation::Tanh), 7),
            (wide(Activation::Tanh), 13),
            (wide(Activation::Relu), 13),
            (wide(Activation::Identity), 5),
        ] {
            let d_in = m.layout.spec.input;
            let last = m.layout.layers.len();
            assert!(m.layout.layers.iter().all(|l| !use_gemm(l, n)), "these passes must be the loops");
            let x: Vec<f32> = (0..n * d_in).map(|i| (i as f32 * 0.71).cos() * 1.5).collect();
            let (mut w1, mut w2) = (MlpWork::default(), MlpWork::default());
            let a = m.layout.forward_batch(&m.params, &x, n, &mut w1).unwrap().to_vec();
            m.layout.forward_batch_generic(&m.params, &x, n, &mut w2);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&w2.acts[last]));
            let mut g1 = vec![0.0; m.params.len()];
            let mut g2 = vec![0.0; m.params.len()];
            let mut head = |o: &[f32], d: &mut [f32]| {
                d.copy_from_slice(o);
                1.0
            };
            m.layout.grad_with(&m.params, &x, n, &mut head, &mut g1, &mut w1).unwrap();
            m.layout.forward_batch_generic(&m.params, &x, n, &mut w2);
            w2.delta = w2.acts[last].clone();
            m.layout.backward_generic(&m.params, n, &mut g2, &mut w2);
            assert_eq!(bits(&g1), bits(&g2));
        }
    }

    /// Issue 28 item 9: the bounds the unsafe `gemm` call trusts are checked in every build (a
    /// `debug_assert!` before, which CI's release builds never ran): short buffers panic with
    /// the shapes instead of reading past their end.
    #[test]
    #[should_panic(expected = "matmul: buffers too short for 4x3 times 3x5")]
    fn matmul_refuses_short_buffers_in_release_too() {
        let (a, b) = (vec![1.0f32; 12], vec![1.0f32; 14]);
        let mut c = vec![0.0f32; 20];
        matmul(4, 5, 3, &mut c, false, &a, false, &b, false);
    }

    #[test]
    fn zero_width_is_an_error() {
        let spec = MlpSpec { input: 3, hidden: vec![0], output: 2, activation: Activation::Relu };
        assert!(Mlp::zeros(spec).unwrap_err().to_string().contains("net_arch"));
    }
}
