//! Convolutional networks with an optional vector branch: the image learner of the racing task
//! (Pan et al., RSS 2018: camera pixels joined with wheel speeds) and any image-observation DQN.
//!
//! An input row is `[image | vector]`: the first `c·h·w` numbers are an image in CHW order
//! (PyTorch's `NCHW` without the batch axis), the remaining `vector` numbers a feature vector.
//! The image goes through the convolution layers, each
//! `hₗ = maxpool_{pₗ}(ReLU(conv2d(hₗ₋₁, Wₗ, bₗ; stride sₗ, zero padding padₗ)))` with
//! `Wₗ` `[c_out, c_in, k, k]` (PyTorch's and burn's layout) and
//! `conv2d(h, W, b)[o, y, x] = b[o] + Σ_{i, u, v} W[o, i, u, v] · h[i, s·y + u − pad, s·x + v − pad]`
//! (a pool of 0 or 1 means none; `MaxPool2d(p)` has window and stride `p`, floor mode); the last
//! feature map is flattened in CHW order (`nn.Flatten`), the vector is appended
//! (`torch.cat([flat, vec], dim=1)`), and an [`MlpLayout`] (hidden layers with the spec's
//! activation, a linear output) maps the joined features to the outputs. With no convolution
//! layers and no image this is an MLP; with `vector = 0` it is SB3's `NatureCNN`-style
//! feature extractor plus head.
//!
//! Parameters, flat: per convolution layer `W` then `b`, then the MLP's in its own layout.
//! Initialisation: PyTorch's default for `nn.Conv2d` (the same `kaiming_uniform_(a=√5)` as
//! `nn.Linear`, with `fan_in = c_in·k·k`: `U(±1/√fan_in)` for weight and bias), or orthogonal
//! (the weight seen as `[c_out, c_in·k·k]`, as `torch.nn.init.orthogonal_` flattens it; SB3
//! applies gain √2 to its CNN), then the MLP's init.
//!
//! Where the passes run ([`CnnLayout`] owns no parameters, like [`MlpLayout`]):
//! - on the CPU (`flex`, the default) batched forward and training passes are host passes: every
//!   convolution is im2col (patches in kernel-row, kernel-column, channel order over NHWC maps)
//!   times the weight through the `gemm` crate (the matrix library burn-flex itself calls), the
//!   dense layers the same products, backward the transposed products, col2im and the pooling
//!   argmax. burn's own CPU convolution was the bottleneck: a train step of issue 11's
//!   benchmark CNN took 61 ms through burn's `conv2d` and autodiff against PyTorch's 24 ms on
//!   the same core (docs/nn.md has the table);
//! - on `cuda`/`wgpu` (cargo features) the same passes run on burn (`conv2d`, `max_pool2d`,
//!   matrix products, autodiff): `CnnLayout::grad_with_burn`, which on `flex` is the reference
//!   the host gradient is tested against;
//! - one observation ([`CnnLayout::forward_one`], what acting costs) is a direct convolution
//!   over the image (no im2col, no matrix-product call; blocks of output channels in registers)
//!   on weights reordered once per parameter change, not per act, then the head's one-row loop;
//!   thread-local buffers (no framework call, no allocation once warm).
//!
//! Tests check these against each other and against a direct convolution loop, and the
//! gradients against finite differences for
//! every layer kind (convolution with stride and padding, pooling, flatten, the joined vector,
//! dense).

#[cfg(feature = "gpu")]
mod burn_pass;
mod host;
mod one;

use std::cell::RefCell;

#[cfg(feature = "gpu")]
use burn::tensor::module::{conv2d, max_pool2d};
#[cfg(feature = "gpu")]
use burn::tensor::ops::{ConvOptions, MaxPoolOptions};
#[cfg(feature = "gpu")]
use burn::tensor::{activation, Tensor, TensorData};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

#[cfg(feature = "gpu")]
use super::mlp::to_vec;
use super::mlp::{axpy, human_bytes, matmul, orthogonal, relu};
use super::{
    check_len, Activation, ComputeDevice, MlpLayout, MlpSpec, Model, ModelSpec, NnError, MAX_PARAMS,
};
use crate::rng::Rng;
#[cfg(test)]
use host::conv_layer_host;
use host::HOST_WORK;

fn one() -> usize {
    1
}

/// One convolution layer: `channels` output channels, a `kernel × kernel` window moved by
/// `stride`, `padding` zeros on each side, ReLU, then an optional `pool × pool` max-pool.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvLayerSpec {
    /// Output channels.
    pub channels: usize,
    /// Kernel side (pixels).
    pub kernel: usize,
    /// Stride (pixels) [1, PyTorch's default].
    #[serde(default = "one")]
    pub stride: usize,
    /// Zero padding on each side (pixels) [0, PyTorch's default].
    #[serde(default)]
    pub padding: usize,
    /// Max-pool window and stride after the ReLU; 0 or 1: no pooling (default 0).
    #[serde(default)]
    pub pool: usize,
}

/// The architecture of a [`Cnn`]: image shape, convolution layers, vector branch, dense head.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CnnSpec {
    /// `[channels, height, width]` of the image at the start of each input row (CHW order).
    pub image: [usize; 3],
    /// Convolution layers, input side first.
    pub conv: Vec<ConvLayerSpec>,
    /// Inputs after the image, joined to the flattened convolution features (0: none).
    #[serde(default)]
    pub vector: usize,
    /// Hidden widths of the dense head on the joined features.
    pub hidden: Vec<usize>,
    /// Output width.
    pub output: usize,
    /// Nonlinearity of the dense hidden layers (convolution layers use ReLU).
    #[serde(default)]
    pub activation: Activation,
}

/// A convolution layer's geometry and where its parameters are.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ConvGeom {
    c_in: usize,
    h_in: usize,
    w_in: usize,
    c_out: usize,
    k: usize,
    s: usize,
    pad: usize,
    /// Size after the convolution.
    h_conv: usize,
    w_conv: usize,
    pool: usize,
    /// Size after pooling (= after the convolution when there is none).
    h_out: usize,
    w_out: usize,
    w: usize,
    b: usize,
}

impl ConvGeom {
    fn n_weights(&self) -> usize {
        self.c_out * self.c_in * self.k * self.k
    }
    fn out_len(&self) -> usize {
        self.c_out * self.h_out * self.w_out
    }
}

impl CnnSpec {
    /// Length of an input row: `c·h·w + vector`.
    pub fn input_dim(&self) -> usize {
        self.image.iter().product::<usize>() + self.vector
    }

    fn geometry(&self) -> Result<(Vec<ConvGeom>, usize), NnError> {
        let bad = |value: String, why: &'static str| NnError::Config { name: "cnn", value, why };
        let [c, h, w] = self.image;
        if c == 0 || h == 0 || w == 0 {
            return Err(bad(format!("image {:?}", self.image), "every image dimension must be at least 1"));
        }
        let (mut c_in, mut h_in, mut w_in) = (c, h, w);
        let mut off = 0usize;
        let mut geoms = Vec::new();
        for (i, l) in self.conv.iter().enumerate() {
            if l.channels == 0 || l.kernel == 0 || l.stride == 0 {
                return Err(bad(
                    format!("conv[{i}] = {l:?}"),
                    "channels, kernel and stride must each be at least 1",
                ));
            }
            if l.kernel > h_in + 2 * l.padding || l.kernel > w_in + 2 * l.padding {
                return Err(bad(
                    format!(
                        "conv[{i}] kernel {} on a {h_in}×{w_in} input with padding {}",
                        l.kernel, l.padding
                    ),
                    "the kernel must fit the padded input",
                ));
            }
            let h_conv = (h_in + 2 * l.padding - l.kernel) / l.stride + 1;
            let w_conv = (w_in + 2 * l.padding - l.kernel) / l.stride + 1;
            let pool = if l.pool <= 1 { 1 } else { l.pool };
            if pool > h_conv || pool > w_conv {
                return Err(bad(
                    format!("conv[{i}] pool {pool} on its {h_conv}×{w_conv} output"),
                    "the pooling window must fit the layer's output",
                ));
            }
            let n_w = l.channels.saturating_mul(c_in).saturating_mul(l.kernel * l.kernel);
            let g = ConvGeom {
                c_in,
                h_in,
                w_in,
                c_out: l.channels,
                k: l.kernel,
                s: l.stride,
                pad: l.padding,
                h_conv,
                w_conv,
                pool,
                h_out: h_conv / pool,
                w_out: w_conv / pool,
                w: off,
                b: off.saturating_add(n_w),
            };
            off = off.saturating_add(n_w).saturating_add(l.channels);
            (c_in, h_in, w_in) = (g.c_out, g.h_out, g.w_out);
            geoms.push(g);
        }
        Ok((geoms, off))
    }

    /// Width of the flattened convolution features (the image itself when there are no layers).
    pub fn conv_features(&self) -> Result<usize, NnError> {
        let (g, _) = self.geometry()?;
        Ok(g.last().map_or(self.image.iter().product(), |g| g.out_len()))
    }

    /// The dense head's spec: the joined features to the outputs.
    pub fn mlp_spec(&self) -> Result<MlpSpec, NnError> {
        Ok(MlpSpec {
            input: self.conv_features()? + self.vector,
            hidden: self.hidden.clone(),
            output: self.output,
            activation: self.activation,
        })
    }

    /// Check the shapes (every layer fits its input) and the parameter count (at most
    /// [`MAX_PARAMS`]) before anything is allocated.
    pub fn validate(&self) -> Result<(), NnError> {
        let (_, n_conv) = self.geometry()?;
        let mlp = self.mlp_spec()?;
        mlp.validate()?;
        let n = n_conv.saturating_add(mlp.num_params());
        if n > MAX_PARAMS {
            return Err(NnError::Config {
                name: "cnn",
                value: format!("{} parameters ({} of f32 per copy)", n, human_bytes(n.saturating_mul(4))),
                why: "a network may have at most 50,000,000 parameters (mimic::nn::MAX_PARAMS)",
            });
        }
        Ok(())
    }

    /// FLOPs of one forward pass for one input (2 per multiply-add).
    pub fn forward_flops(&self) -> usize {
        let Ok((geoms, _)) = self.geometry() else { return 0 };
        let conv: usize = geoms.iter().map(|g| 2 * g.c_out * g.h_conv * g.w_conv * g.c_in * g.k * g.k).sum();
        conv + self.mlp_spec().map_or(0, |m| m.forward_flops())
    }
}

/// The layout of a CNN and its passes (see the module docs). It owns no parameters: every pass
/// takes the flat parameter slice (length [`n_params`](Self::n_params)).
#[derive(Clone, Debug, PartialEq)]
pub struct CnnLayout {
    spec: CnnSpec,
    convs: Vec<ConvGeom>,
    n_conv: usize,
    mlp: MlpLayout,
}

impl CnnLayout {
    /// The layout of `spec` (checked by [`CnnSpec::validate`]).
    pub fn new(spec: CnnSpec) -> Result<Self, NnError> {
        spec.validate()?;
        let (convs, n_conv) = spec.geometry()?;
        let mlp = MlpLayout::new(spec.mlp_spec()?)?;
        Ok(Self { spec, convs, n_conv, mlp })
    }
    /// The architecture.
    pub fn spec(&self) -> &CnnSpec {
        &self.spec
    }
    /// The dense head (its parameters start at [`n_conv_params`](Self::n_conv_params)).
    pub fn mlp(&self) -> &MlpLayout {
        &self.mlp
    }
    /// Parameters of the convolution layers (they come first in the flat vector).
    pub fn n_conv_params(&self) -> usize {
        self.n_conv
    }
    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.n_conv + self.mlp.n_params()
    }
    /// Input width (`c·h·w + vector`).
    pub fn input_dim(&self) -> usize {
        self.spec.input_dim()
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.spec.output
    }
    #[cfg(test)]
    fn image_len(&self) -> usize {
        self.spec.image.iter().product()
    }

    /// PyTorch's default initialisation of `nn.Conv2d` and `nn.Linear` (see the module docs).
    pub fn init(&self, params: &mut [f32], rng: &mut Rng) {
        for g in &self.convs {
            let bound = 1.0 / ((g.c_in * g.k * g.k) as f32).sqrt();
            for p in &mut params[g.w..g.b + g.c_out] {
                *p = rng.random_range(-bound..bound);
            }
        }
        self.mlp.init(&mut params[self.n_conv..], rng);
    }

    /// Orthogonal initialisation: convolution weights (as `[c_out, c_in·k·k]`) and the dense
    /// hidden layers with `hidden_gain`, the output layer with `output_gain`, biases 0.
    pub fn init_orthogonal(&self, params: &mut [f32], hidden_gain: f32, output_gain: f32, rng: &mut Rng) {
        for g in &self.convs {
            let q = orthogonal(g.c_out, g.c_in * g.k * g.k, hidden_gain, rng);
            params[g.w..g.b].copy_from_slice(&q);
            params[g.b..g.b + g.c_out].iter_mut().for_each(|b| *b = 0.0);
        }
        self.mlp.init_orthogonal(&mut params[self.n_conv..], hidden_gain, output_gain, rng);
    }

    /// The named tensors `(name, shape, offset)`: `conv.{i}.weight` `[c_out, c_in, k, k]`,
    /// `conv.{i}.bias`, then the head's `layers.{i}.weight` `[d_in, d_out]`, `layers.{i}.bias`.
    pub fn param_tensors(&self) -> Vec<(String, Vec<usize>, usize)> {
        let mut v = Vec::new();
        for (i, g) in self.convs.iter().enumerate() {
            v.push((format!("conv.{i}.weight"), vec![g.c_out, g.c_in, g.k, g.k], g.w));
            v.push((format!("conv.{i}.bias"), vec![g.c_out], g.b));
        }
        for (name, shape, off) in self.mlp.param_tensors() {
            v.push((name, shape, off + self.n_conv));
        }
        v
    }

    /// The lengths every batched pass checks: `n` input rows, the parameters, and (training) the
    /// gradient buffer.
    fn check_pass(&self, params: &[f32], x: &[f32], n: usize, grad: Option<&[f32]>) -> Result<(), NnError> {
        check_len("input batch", x.len(), n * self.input_dim())?;
        check_len("parameters", params.len(), self.n_params())?;
        match grad {
            Some(g) => check_len("gradient buffer", g.len(), self.n_params()),
            None => Ok(()),
        }
    }

    /// Outputs for a batch of `n` rows into `out` (`n × d_out`): the host pass on `flex`, burn on
    /// an accelerator.
    pub fn forward_batch(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        out: &mut Vec<f32>,
    ) -> Result<(), NnError> {
        self.check_pass(params, x, n, None)?;
        out.clear();
        if n == 0 {
            return Ok(());
        }
        if device == ComputeDevice::Flex {
            HOST_WORK.with(|w| {
                let mut w = w.borrow_mut();
                self.host_forward(params, x, n, &mut w);
                out.extend_from_slice(w.dense.last().expect("an output layer"));
            });
            return Ok(());
        }
        #[cfg(feature = "gpu")]
        {
            self.burn_forward(device, params, x, n, out)
        }
        // Without the `gpu` feature no model holds another device (`set_device` refuses it).
        #[cfg(not(feature = "gpu"))]
        device.check()
    }

    /// One training pass on burn with autodiff: forward on the batch, `head(outputs,
    /// dL/doutputs)` (returns the loss), then backward: `grad` (length
    /// [`n_params`](Self::n_params)) receives `∂L/∂θ`. A non-finite loss is an error.
    pub fn grad_with(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        self.check_pass(params, x, n, Some(grad))?;
        if device != ComputeDevice::Flex {
            #[cfg(feature = "gpu")]
            return self.grad_with_burn(device, params, x, n, head, grad);
            #[cfg(not(feature = "gpu"))]
            return device.check().map(|_| 0.0);
        }
        let d_out = self.output_dim();
        // The buffers are taken out of the thread's slot for the pass (and put back after), so a
        // head that itself runs a CNN on this thread gets buffers of its own.
        let mut w = HOST_WORK.with(|w| std::mem::take(&mut *w.borrow_mut()));
        self.host_forward(params, x, n, &mut w);
        let mut delta = std::mem::take(&mut w.delta);
        delta.clear();
        delta.resize(n * d_out, 0.0);
        let loss = head(w.dense.last().expect("an output layer"), &mut delta);
        w.delta = delta;
        let result = if loss.is_finite() {
            self.host_backward(params, n, grad, &mut w);
            Ok(loss)
        } else {
            Err(NnError::NonFinite { loss })
        };
        HOST_WORK.with(|slot| *slot.borrow_mut() = w);
        result
    }
}

impl CnnLayout {}

/// A CNN with its parameters: a [`Model`] (Q-networks on image observations, file headers).
#[derive(Clone, Debug)]
pub struct Cnn {
    layout: CnnLayout,
    params: Vec<f32>,
    device: ComputeDevice,
}

impl Cnn {
    /// A CNN with PyTorch's default initialisation.
    pub fn new(spec: CnnSpec, rng: &mut Rng) -> Result<Self, NnError> {
        let mut m = Self::zeros(spec)?;
        m.layout.init(&mut m.params, rng);
        Ok(m)
    }
    /// A CNN with every parameter 0 (what a file is read into).
    pub fn zeros(spec: CnnSpec) -> Result<Self, NnError> {
        let layout = CnnLayout::new(spec)?;
        let params = vec![0.0; layout.n_params()];
        Ok(Self { layout, params, device: ComputeDevice::Flex })
    }
    /// The layout.
    pub fn layout(&self) -> &CnnLayout {
        &self.layout
    }
    /// Run batched passes on `device` (checked now).
    pub fn set_device(&mut self, device: ComputeDevice) -> Result<(), NnError> {
        device.check()?;
        self.device = device;
        Ok(())
    }
}

impl Model for Cnn {
    fn input_dim(&self) -> usize {
        self.layout.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.layout.output_dim()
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
        self.layout.forward_batch(self.device, &self.params, x, n, out)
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
        self.layout.grad_with(self.device, &self.params, x, n, head, grad)
    }
    fn spec(&self) -> ModelSpec {
        ModelSpec::Cnn(self.layout.spec.clone())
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
        Some(self.layout.forward_burn(theta, x, n, dev))
    }
}

#[cfg(test)]
mod tests {
    use super::one::*;
    use super::*;

    fn spec() -> CnnSpec {
        CnnSpec {
            image: [2, 7, 6],
            conv: vec![
                ConvLayerSpec { channels: 3, kernel: 3, stride: 1, padding: 1, pool: 2 },
                ConvLayerSpec { channels: 4, kernel: 2, stride: 2, padding: 0, pool: 0 },
            ],
            vector: 2,
            hidden: vec![5],
            output: 3,
            activation: Activation::Tanh,
        }
    }

    fn input(n: usize, d: usize, rng: &mut Rng) -> Vec<f32> {
        (0..n * d).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    #[test]
    fn shapes_follow_pytorchs_formulas() {
        let l = CnnLayout::new(spec()).unwrap();
        // 7×6 → conv 3×3 pad 1 → 7×6 → pool 2 → 3×3; conv 2×2 stride 2 → 1×1; 4 features + 2.
        assert_eq!(l.spec.conv_features().unwrap(), 4);
        assert_eq!(l.mlp.input_dim(), 6);
        assert_eq!(l.n_conv_params(), 3 * 2 * 9 + 3 + 4 * 3 * 4 + 4);
        assert_eq!(l.input_dim(), 2 * 7 * 6 + 2);
        let mut s = spec();
        s.conv[1].kernel = 9;
        assert!(CnnLayout::new(s).unwrap_err().to_string().contains("kernel must fit"));
        let mut s = spec();
        s.conv[0].stride = 0;
        assert!(CnnLayout::new(s).is_err());
    }

    /// The batched pass, the one-image pass and the direct convolution loops agree; with the
    /// `gpu` feature, burn's `conv2d`/`max_pool2d` pass is the reference they all meet, without
    /// it the direct loops are.
    #[test]
    fn host_forward_matches_burn() {
        let rng = &mut crate::rng::split(3, "cnn-test");
        let m = Cnn::new(spec(), rng).unwrap();
        let n = 5;
        let x = input(n, m.input_dim(), rng);
        let mut host_out = Vec::new();
        #[cfg(feature = "gpu")]
        let reference = {
            let mut burn_out = Vec::new();
            m.layout.forward_batch_burn(ComputeDevice::Flex, &m.params, &x, n, &mut burn_out).unwrap();
            burn_out
        };
        #[cfg(not(feature = "gpu"))]
        let reference: Vec<f32> = x
            .chunks_exact(m.input_dim())
            .flat_map(|row| {
                let mut o = vec![0.0; 3];
                m.layout.forward_one_direct(&m.params, row, &mut o);
                o
            })
            .collect();
        m.predict(&x, n, &mut host_out).unwrap();
        let (mut one, mut direct) = (vec![0.0; 3], vec![0.0; 3]);
        for r in 0..n {
            let row = &x[r * m.input_dim()..(r + 1) * m.input_dim()];
            m.predict_one(row, &mut one);
            m.layout.forward_one_direct(&m.params, row, &mut direct);
            for (k, b) in reference[r * 3..(r + 1) * 3].iter().enumerate() {
                let (a, c, e) = (one[k], host_out[r * 3 + k], direct[k]);
                assert!(
                    (a - b).abs() < 1e-5 && (c - b).abs() < 1e-5 && (e - b).abs() < 1e-5,
                    "row {r}: one {a} batch {c} direct {e} burn {b}"
                );
            }
        }
    }

    /// The one-image pass (acting) on the shapes it must get right beyond `spec()`'s: full
    /// blocks of 16 output channels, a short block (20 = 16 + 4), an odd output width (the
    /// unpaired last pixel), a second input channel, padding and pooling; it equals the batched
    /// pass (im2col and `gemm`) and the direct loops to rounding, and its AVX2 build equals its
    /// baseline build bit for bit.
    #[test]
    fn one_image_pass_matches_the_batched_pass() {
        let rng = &mut crate::rng::split(11, "cnn-one");
        let conv = |channels, kernel, stride, padding, pool| ConvLayerSpec {
            channels,
            kernel,
            stride,
            padding,
            pool,
        };
        for (image, layers) in [
            ([1, 32, 32], vec![conv(16, 3, 2, 0, 0), conv(32, 3, 2, 0, 0)]),
            ([1, 32, 32], vec![conv(8, 4, 4, 0, 0), conv(16, 3, 2, 0, 0)]),
            ([2, 13, 11], vec![conv(20, 3, 1, 1, 2), conv(5, 3, 2, 1, 0)]),
        ] {
            let s = CnnSpec {
                image,
                conv: layers,
                vector: 3,
                hidden: vec![64],
                output: 2,
                activation: Activation::Tanh,
            };
            let m = Cnn::new(s, rng).unwrap();
            let n = 4;
            let x = input(n, m.input_dim(), rng);
            let mut batch = Vec::new();
            m.predict(&x, n, &mut batch).unwrap();
            let (mut one, mut direct) = (vec![0.0; 2], vec![0.0; 2]);
            for r in 0..n {
                let row = &x[r * m.input_dim()..(r + 1) * m.input_dim()];
                m.predict_one(row, &mut one);
                m.layout.forward_one_direct(&m.params, row, &mut direct);
                for k in 0..2 {
                    let b = batch[r * 2 + k];
                    assert!(
                        (one[k] - b).abs() < 1e-5 && (direct[k] - b).abs() < 1e-5,
                        "{image:?} row {r}: one {} batch {b} direct {}",
                        one[k],
                        direct[k]
                    );
                }
                let (mut a, mut bb, mut wp) = (Vec::new(), Vec::new(), Packed::default());
                m.layout.features_one(&m.params, row, &mut a, &mut bb, &mut wp);
                let mut base = (Vec::new(), Vec::new(), Packed::default());
                m.layout.features_one_generic(
                    Baseline,
                    &m.params,
                    row,
                    &mut base.0,
                    &mut base.1,
                    &mut base.2,
                );
                assert_eq!(a, base.0, "{image:?}: AVX2 and baseline features differ");
            }
        }
    }

    /// The one-image pass keeps the reordered weights between acts; a change of any parameter
    /// bit (an update, a sign of zero) or another network on the same thread is seen.
    #[test]
    fn one_image_pass_sees_every_parameter_change() {
        let rng = &mut crate::rng::split(12, "cnn-cache");
        let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
        let s = CnnSpec {
            image: [1, 16, 16],
            conv: vec![conv(16), conv(16)],
            vector: 0,
            hidden: vec![8],
            output: 2,
            activation: Activation::Tanh,
        };
        let mut m = Cnn::new(s.clone(), rng).unwrap();
        let other = Cnn::new(s, rng).unwrap();
        let x = input(1, m.input_dim(), rng);
        let check = |m: &Cnn| {
            let (mut one, mut batch) = (vec![0.0; 2], Vec::new());
            m.predict_one(&x, &mut one);
            m.predict(&x, 1, &mut batch).unwrap();
            assert!(one.iter().zip(&batch).all(|(a, b)| (a - b).abs() < 1e-5), "one {one:?} batch {batch:?}");
            one
        };
        let before = check(&m);
        // Alternate with another network of the same shape.
        check(&other);
        assert_eq!(check(&m), before);
        // An update to one weight of the last convolution layer (after the first act).
        let g = m.layout.convs[1];
        m.params[g.w + 5] += 0.5;
        assert_ne!(check(&m), before);
        // Every weight of the first layer zeroed, then set to -0.0: the packed copy follows.
        let g0 = m.layout.convs[0];
        m.params[g0.w..g0.w + g0.n_weights()].fill(0.0);
        let zero = check(&m);
        m.params[g0.w..g0.w + g0.n_weights()].fill(-0.0);
        let mut packed = Packed::default();
        packed.refresh(&m.layout.convs, &m.params[..m.layout.n_conv]);
        assert!(packed.wps[0].iter().take(16).all(|v| v.to_bits() == (-0.0f32).to_bits()));
        assert_eq!(check(&m), zero);
    }

    /// A head may run the network itself (on the same thread) while the training pass holds its
    /// buffers: it gets buffers of its own, and the gradient is unchanged.
    #[test]
    fn a_head_may_run_the_network_during_a_training_pass() {
        let rng = &mut crate::rng::split(7, "cnn-nested");
        let m = Cnn::new(spec(), rng).unwrap();
        let n = 3;
        let x = input(n, m.input_dim(), rng);
        let mut plain = |o: &[f32], d: &mut [f32]| {
            d.copy_from_slice(o);
            0.5 * o.iter().map(|v| v * v).sum::<f32>()
        };
        let mut g1 = vec![0.0; m.params.len()];
        m.grad_with(&x, n, &mut plain, &mut g1).unwrap();
        let mut seen = Vec::new();
        let mut nested = |o: &[f32], d: &mut [f32]| {
            m.predict(&x, n, &mut seen).unwrap();
            d.copy_from_slice(o);
            0.5 * o.iter().map(|v| v * v).sum::<f32>()
        };
        let mut g2 = vec![0.0; m.params.len()];
        m.grad_with(&x, n, &mut nested, &mut g2).unwrap();
        assert_eq!(g1, g2);
        assert_eq!(seen.len(), n * 3);
    }

    /// The host gradient equals burn's autodiff gradient, parameter by parameter.
    #[test]
    #[cfg(feature = "gpu")]
    fn host_gradient_matches_burn() {
        let rng = &mut crate::rng::split(6, "cnn-burn");
        let mut s = spec();
        s.conv.push(ConvLayerSpec { channels: 2, kernel: 1, stride: 1, padding: 0, pool: 0 });
        let m = Cnn::new(s, rng).unwrap();
        let n = 4;
        let x = input(n, m.input_dim(), rng);
        let mut head = |out: &[f32], dout: &mut [f32]| {
            dout.iter_mut().zip(out).enumerate().for_each(|(k, (d, o))| *d = o * (1.0 + k as f32 * 0.1));
            out.iter().map(|o| o * o).sum::<f32>()
        };
        let (mut g_host, mut g_burn) = (vec![0.0; m.params.len()], vec![0.0; m.params.len()]);
        let lh = m.grad_with(&x, n, &mut head, &mut g_host).unwrap();
        let lb =
            m.layout.grad_with_burn(ComputeDevice::Flex, &m.params, &x, n, &mut head, &mut g_burn).unwrap();
        assert!((lh - lb).abs() < 1e-5 * (1.0 + lb.abs()));
        for (name, shape, off) in m.param_tensors() {
            for j in off..off + shape.iter().product::<usize>() {
                let (a, b) = (g_host[j], g_burn[j]);
                assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{name}[{}]: host {a} burn {b}", j - off);
            }
        }
    }

    /// Every parameter's gradient (convolution weights and biases of both layers, through stride,
    /// padding and pooling; the dense head through the joined vector) against central
    /// differences of the one-observation forward, in f64 accumulation of a smooth loss: the
    /// host pass's gradient here, burn's in [`host_gradient_matches_burn`].
    #[test]
    fn host_gradient_matches_finite_differences_for_every_layer() {
        let rng = &mut crate::rng::split(4, "cnn-grad");
        let mut m = Cnn::new(spec(), rng).unwrap();
        let n = 3;
        let d = m.input_dim();
        let x = input(n, d, rng);
        let target = input(n, 3, rng);
        let loss_of = |m: &Cnn| -> f64 {
            let mut o = vec![0.0; 3];
            let mut l = 0.0;
            for r in 0..n {
                m.predict_one(&x[r * d..(r + 1) * d], &mut o);
                for j in 0..3 {
                    l += 0.5 * ((o[j] - target[r * 3 + j]) as f64).powi(2);
                }
            }
            l / n as f64
        };
        let mut grad = vec![0.0; m.params().len()];
        let l = m
            .grad_with(
                &x,
                n,
                &mut |out, dout| {
                    let mut l = 0.0;
                    for (k, (o, t)) in out.iter().zip(&target).enumerate() {
                        dout[k] = (o - t) / n as f32;
                        l += 0.5 * (o - t) * (o - t);
                    }
                    l / n as f32
                },
                &mut grad,
            )
            .unwrap();
        assert!((l as f64 - loss_of(&m)).abs() < 1e-5);
        let names = m.param_tensors();
        let eps = 1e-3f32;
        let mut checked = 0;
        for (name, shape, off) in names.iter().map(|(n, s, o)| (n, s, *o)) {
            let len: usize = shape.iter().product();
            for j in off..off + len {
                let p0 = m.params()[j];
                m.params_mut()[j] = p0 + eps;
                let lp = loss_of(&m);
                m.params_mut()[j] = p0 - eps;
                let lm = loss_of(&m);
                m.params_mut()[j] = p0;
                let fd = (lp - lm) / (2.0 * eps as f64);
                let g = grad[j] as f64;
                assert!((fd - g).abs() < 2e-3 + 2e-2 * g.abs(), "{name}[{}]: host {g} fd {fd}", j - off);
                checked += 1;
            }
        }
        assert_eq!(checked, m.params().len());
        assert!(grad[..m.layout.n_conv_params()].iter().any(|g| g.abs() > 1e-4), "conv gradients flow");
    }

    #[test]
    fn inits_are_pytorchs_bounds_and_orthogonal() {
        let l = CnnLayout::new(spec()).unwrap();
        let mut p = vec![0.0; l.n_params()];
        l.init(&mut p, &mut crate::rng::split(5, "i"));
        let g = l.convs[0];
        let bound = 1.0 / ((g.c_in * 9) as f32).sqrt();
        assert!(p[g.w..g.b + g.c_out].iter().all(|v| v.abs() <= bound));
        l.init_orthogonal(&mut p, 2.0f32.sqrt(), 0.01, &mut crate::rng::split(5, "o"));
        // Rows of conv 0's weight ([3, 18]) are orthogonal with norm √2.
        let r = 18;
        for a in 0..3 {
            for b in 0..3 {
                let dot: f32 = (0..r).map(|k| p[g.w + a * r + k] * p[g.w + b * r + k]).sum();
                let want = if a == b { 2.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-4, "{a}{b}: {dot}");
            }
        }
        assert!(p[g.b..g.b + 3].iter().all(|&b| b == 0.0));
    }

    #[test]
    fn spec_round_trips_and_rejects_unknown_fields() {
        let s = spec();
        let j = serde_json::to_string(&ModelSpec::Cnn(s.clone())).unwrap();
        assert_eq!(serde_json::from_str::<ModelSpec>(&j).unwrap(), ModelSpec::Cnn(s));
        let bad = r#"{"channels": 4, "kernel": 3, "strid": 2}"#;
        assert!(serde_json::from_str::<ConvLayerSpec>(bad).is_err());
    }
}
