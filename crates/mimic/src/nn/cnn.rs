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

#[cfg(test)]
thread_local! {
    /// Two ping-pong feature maps for the direct reference forward.
    static WORK: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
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

    /// Outputs for one input row (`[image | vector]`), on the host: each convolution by direct
    /// loops over the NHWC map (`conv_one`: no im2col, no matrix-product call, blocks of
    /// output channels held in registers), then the head by [`MlpLayout::forward_one`] (which
    /// reads the joined features where they lie). Thread-local buffers: no allocation once warm.
    /// The batched pass on one row (im2col and `gemm`, as training runs it) took 51.4 µs for
    /// the 32×32 camera CNN where this one takes the figure in docs/racing.md; the two agree to
    /// rounding (`tests::one_image_pass_matches_the_batched_pass`), not to the bit: the sums run
    /// in another order.
    pub fn forward_one(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        ONE_WORK.with(|w| {
            let mut w = w.borrow_mut();
            let OneWork { a, b, packed } = &mut *w;
            self.features_one(params, x, a, b, packed);
            self.mlp.forward_one(&params[self.n_conv..], a, out);
        });
    }

    /// The joined features of one input row into `a` (the flattened last map in CHW order, then
    /// the vector), through [`conv_one`] for each layer; `b` is a work buffer, `packed` the
    /// reordered weights (rebuilt here when `params` differ from the ones they were made from).
    fn features_one(
        &self,
        params: &[f32],
        x: &[f32],
        a: &mut Vec<f32>,
        b: &mut Vec<f32>,
        packed: &mut Packed,
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = Avx2::detect() {
            // SAFETY: the CPU supports AVX2 (an `Avx2` exists only where it does).
            unsafe { self.features_one_avx2(avx2, params, x, a, b, packed) };
            return;
        }
        self.features_one_generic(Baseline, params, x, a, b, packed)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn features_one_avx2(
        &self,
        avx2: Avx2,
        params: &[f32],
        x: &[f32],
        a: &mut Vec<f32>,
        b: &mut Vec<f32>,
        packed: &mut Packed,
    ) {
        self.features_one_generic(avx2, params, x, a, b, packed)
    }

    /// `lanes`: [`Baseline`], or an [`Avx2`] (proof that the CPU has AVX2; the kernels then use
    /// its intrinsics, the same multiplies and adds lane by lane as the baseline loops).
    #[inline(always)]
    fn features_one_generic<L: Lanes>(
        &self,
        lanes: L,
        params: &[f32],
        x: &[f32],
        a: &mut Vec<f32>,
        b: &mut Vec<f32>,
        packed: &mut Packed,
    ) {
        let [c, h, wd] = self.spec.image;
        let n_img = c * h * wd;
        packed.refresh(&self.convs, &params[..self.n_conv]);
        let mut wps = packed.wps.iter();
        // CHW to HWC; a one-channel image is read where it lies.
        let mut layers = self.convs.iter();
        if c == 1 {
            if let Some(g) = layers.next() {
                conv_one(lanes, g, params, wps.next().expect("a layer"), &x[..n_img], a);
            } else {
                a.clear();
                a.extend_from_slice(&x[..n_img]);
            }
        } else {
            b.clear();
            b.resize(n_img, 0.0);
            for ch in 0..c {
                for p in 0..h * wd {
                    b[p * c + ch] = x[ch * h * wd + p];
                }
            }
            match layers.next() {
                Some(g) => conv_one(lanes, g, params, wps.next().expect("a layer"), b, a),
                None => std::mem::swap(a, b),
            }
        }
        for g in layers {
            conv_one(lanes, g, params, wps.next().expect("a layer"), a, b);
            std::mem::swap(a, b);
        }
        // Flatten in CHW order (nn.Flatten on NCHW) and join the vector.
        let (ho, wo, co) = self.convs.last().map_or((h, wd, c), |g| (g.h_out, g.w_out, g.c_out));
        let plane = ho * wo;
        b.clear();
        b.resize(co * plane, 0.0);
        for p in 0..plane {
            for ch in 0..co {
                b[ch * plane + p] = a[p * co + ch];
            }
        }
        b.extend_from_slice(&x[n_img..]);
        std::mem::swap(a, b);
    }

    /// [`forward_one`](Self::forward_one) by direct convolution loops (the tests' reference).
    #[cfg(test)]
    fn forward_one_direct(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        let n_img = self.image_len();
        WORK.with(|w| {
            let mut w = w.borrow_mut();
            let (cur, next) = &mut *w;
            cur.clear();
            cur.extend_from_slice(&x[..n_img]);
            for g in &self.convs {
                conv_layer_host(g, params, cur, next);
                std::mem::swap(cur, next);
            }
            cur.extend_from_slice(&x[n_img..]);
            self.mlp.forward_one(&params[self.n_conv..], cur, out);
        });
    }

    /// The batched forward pass as burn operations on parameters held in one flat tensor `theta`
    /// (this layout's order; on `dev`, with autodiff when `dev` is an autodiff device): each
    /// layer's weight and bias are slices of `theta` reshaped on the device (`conv2d`, ReLU,
    /// `max_pool2d`, flatten, the vector branch joined by `cat`, then the head's
    /// `MlpLayout::forward_burn`). Only the batch `x` is uploaded.
    #[cfg(feature = "gpu")]
    pub fn forward_burn(
        &self,
        theta: &Tensor<1>,
        x: &[f32],
        n: usize,
        dev: &burn::tensor::Device,
    ) -> Tensor<2> {
        let [c, h, w] = self.spec.image;
        let n_img = c * h * w;
        let d = self.input_dim();
        let mut img = Vec::with_capacity(n * n_img);
        let mut vec = Vec::with_capacity(n * self.spec.vector);
        for row in x.chunks_exact(d) {
            img.extend_from_slice(&row[..n_img]);
            vec.extend_from_slice(&row[n_img..]);
        }
        let mut hmap = Tensor::<4>::from_data(TensorData::new(img, [n, c, h, w]), dev);
        for g in &self.convs {
            let wt: Tensor<4> = theta.clone().slice([g.w..g.b]).reshape([g.c_out, g.c_in, g.k, g.k]);
            let bt: Tensor<1> = theta.clone().slice([g.b..g.b + g.c_out]);
            let opts = ConvOptions::new([g.s, g.s], [g.pad, g.pad], [1, 1], 1);
            hmap = activation::relu(conv2d(hmap, wt, Some(bt), opts));
            if g.pool > 1 {
                hmap = max_pool2d(hmap, MaxPoolOptions::new([g.pool, g.pool]));
            }
        }
        let flat = self.spec.conv_features().expect("validated");
        let mut feat: Tensor<2> = hmap.reshape([n, flat]);
        if self.spec.vector > 0 {
            let v = Tensor::<2>::from_data(TensorData::new(vec, [n, self.spec.vector]), dev);
            feat = Tensor::cat(vec![feat, v], 1);
        }
        self.mlp.forward_burn(theta, self.n_conv, feat)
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

    /// [`forward_batch`](Self::forward_batch) on burn (the accelerator path; on `flex` the
    /// reference the host pass is tested against).
    #[cfg(feature = "gpu")]
    pub fn forward_batch_burn(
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
        self.burn_forward(device, params, x, n, out)
    }

    /// The burn forward pass on checked inputs (`n ≥ 1`).
    #[cfg(feature = "gpu")]
    fn burn_forward(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        out: &mut Vec<f32>,
    ) -> Result<(), NnError> {
        let dev = device.burn()?;
        let theta = super::upload_flat(params, &dev);
        *out = to_vec(self.forward_burn(&theta, x, n, &dev))?;
        Ok(())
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

    /// [`grad_with`](Self::grad_with) on burn with autodiff (`conv2d`, `max_pool2d`, matrix
    /// products): the `cuda`/`wgpu` path, and on `flex` the reference the host gradient is
    /// tested against.
    #[cfg(feature = "gpu")]
    pub fn grad_with_burn(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        self.check_pass(params, x, n, Some(grad))?;
        let d_out = self.output_dim();
        let dev = device.burn()?.autodiff();
        let theta = super::upload_flat(params, &dev);
        let (l, g) = super::burn_grad(&theta, |t| self.forward_burn(t, x, n, &dev), n, d_out, &dev, head)?;
        grad.copy_from_slice(&to_vec(g)?);
        Ok(l)
    }
}

/// Buffers of the host batched passes (grown once, reused).
#[derive(Debug, Default)]
struct HostWork {
    /// `maps[0]` the input images (NHWC), `maps[l + 1]` the output of convolution layer `l`.
    maps: Vec<Vec<f32>>,
    /// Per layer: im2col patches `[n·h_conv·w_conv, k·k·c_in]` (kernel row, kernel column,
    /// channel).
    cols: Vec<Vec<f32>>,
    /// Per layer: the post-ReLU convolution output (NHWC) when the layer pools, and the argmax
    /// of each pooling window into it.
    relu: Vec<Vec<f32>>,
    argmax: Vec<Vec<u32>>,
    /// Per layer: its weights as `[k·k·c_in, c_out]` (the im2col order).
    wp: Vec<Vec<f32>>,
    /// Dense activations: `dense[0]` the joined features, `dense[j]` after dense layer `j`.
    dense: Vec<Vec<f32>>,
    delta: Vec<f32>,
    prev: Vec<f32>,
    dmap: Vec<f32>,
    dz: Vec<f32>,
    dcols: Vec<f32>,
    gwp: Vec<f32>,
}

thread_local! {
    static HOST_WORK: RefCell<HostWork> = RefCell::new(HostWork::default());
    static ONE_WORK: RefCell<OneWork> = RefCell::new(OneWork::default());
}

/// Buffers of the one-image pass ([`CnnLayout::forward_one`]): two feature maps and the
/// reordered convolution weights.
#[derive(Debug, Default)]
struct OneWork {
    a: Vec<f32>,
    b: Vec<f32>,
    packed: Packed,
}

/// Each convolution layer's weight reordered for [`conv_one`] (`wp[(u, v, ci), co]`, rows
/// zero-padded to a multiple of [`CONV_BLOCK`]), with the geometry and the exact parameter bits
/// they were made from. Acting compares the network's convolution parameters with `src` (a
/// memory compare: 5 KB for the small camera CNN, 19 KB for the default) and reorders only when
/// they differ, i.e. once after each update, not on every act; any change of the parameters,
/// by any path, is seen.
#[derive(Debug, Default)]
struct Packed {
    geometry: Vec<ConvGeom>,
    src: Vec<u32>,
    wps: Vec<Vec<f32>>,
}

impl Packed {
    fn refresh(&mut self, convs: &[ConvGeom], conv_params: &[f32]) {
        let bits = f32_bits(conv_params);
        if self.geometry == convs && self.src == bits {
            return;
        }
        self.geometry.clear();
        self.geometry.extend_from_slice(convs);
        self.src.clear();
        self.src.extend_from_slice(bits);
        self.wps.resize_with(convs.len(), Vec::new);
        for (g, wp) in convs.iter().zip(&mut self.wps) {
            pack_conv(g, conv_params, wp);
        }
    }
}

/// The bit patterns of `x` (`f32` and `u32` have one size and alignment), so that a compare
/// tells `-0.0` from `0.0` and sees a NaN's bits.
fn f32_bits(x: &[f32]) -> &[u32] {
    // SAFETY: f32 and u32 have the same size and alignment and every bit pattern is a valid
    // u32; the slice borrows `x` for its lifetime.
    unsafe { std::slice::from_raw_parts(x.as_ptr().cast::<u32>(), x.len()) }
}

/// Layer `g`'s weight `W[co, ci, u, v]` (in `params`, the network's convolution parameters)
/// as `wp[(u, v, ci), co]`, each row zero-padded to a multiple of [`CONV_BLOCK`].
fn pack_conv(g: &ConvGeom, params: &[f32], wp: &mut Vec<f32>) {
    let (k, ci_n, co_n) = (g.k, g.c_in, g.c_out);
    let kk = k * k * ci_n;
    let cp = co_n.div_ceil(CONV_BLOCK) * CONV_BLOCK;
    wp.clear();
    wp.resize(kk * cp, 0.0);
    // Write the reordered rows in order (row (u, v, ci) gathers W[·, ci, u, v]).
    let wsrc = &params[g.w..g.w + g.n_weights()];
    for (r, row) in wp.chunks_exact_mut(cp).enumerate() {
        let (t, ci) = (r / ci_n, r % ci_n);
        let src = &wsrc[ci * k * k + t..];
        for (co, d) in row[..co_n].iter_mut().enumerate() {
            *d = src[co * kk];
        }
    }
}

/// One convolution layer on one image, by direct loops: `input` (NHWC without the batch axis,
/// `h_in × w_in × c_in`) to `out` (`h_out × w_out × c_out`): convolution, ReLU, max-pool.
/// `wp` is the layer's weight as [`pack_conv`] reorders it, so that each input value multiplies
/// a contiguous row of output channels. Output channels go in blocks of [`CONV_BLOCK`] held in local arrays (registers),
/// two output pixels at a time so that each weight row loaded serves both; each output is
/// `b[co] + Σ_{(u, v, ci) in order} x · W` with separate multiplies and adds (no FMA), so the
/// AVX2 and baseline builds give the same bits. Zero padding: taps outside the image are
/// skipped.
#[inline(always)]
fn conv_one<L: Lanes>(lanes: L, g: &ConvGeom, params: &[f32], wp: &[f32], input: &[f32], out: &mut Vec<f32>) {
    let (k, ci_n, co_n) = (g.k, g.c_in, g.c_out);
    let cp = co_n.div_ceil(CONV_BLOCK) * CONV_BLOCK;
    let mut bias = [0.0f32; CONV_BLOCK];
    let (hc, wc) = (g.h_conv, g.w_conv);
    let row_len = k * ci_n;
    // The convolution (post-ReLU) into `out` at full resolution; pooled in place below.
    out.clear();
    out.resize(hc * wc * co_n, 0.0);
    for c0 in (0..co_n).step_by(CONV_BLOCK) {
        let nb = CONV_BLOCK.min(co_n - c0);
        bias[..nb].copy_from_slice(&params[g.b + c0..g.b + c0 + nb]);
        for y in 0..hc {
            for x in (0..wc).step_by(2) {
                let two = x + 1 < wc;
                let (mut acc0, mut acc1) = (bias, bias);
                for u in 0..k {
                    let Some(iy) = (g.s * y + u).checked_sub(g.pad).filter(|&iy| iy < g.h_in) else {
                        continue;
                    };
                    let w = &wp[u * row_len * cp + c0..];
                    let irow = &input[iy * g.w_in * ci_n..(iy + 1) * g.w_in * ci_n];
                    // Kernel row u of output pixel x: input columns s·x − pad .. + k, each
                    // with its ci_n channels, against weight rows (u, v, ci) in the same order.
                    let span = |x: usize| -> Option<&[f32]> {
                        let x0 = (g.s * x).checked_sub(g.pad)?;
                        (x0 + k <= g.w_in).then(|| &irow[x0 * ci_n..(x0 + k) * ci_n])
                    };
                    match (span(x), if two { span(x + 1) } else { None }) {
                        (Some(a0), Some(a1)) => taps2(lanes, a0, a1, w, cp, &mut acc0, &mut acc1),
                        (Some(a0), None) if !two => taps1(lanes, a0, w, cp, &mut acc0),
                        _ => {
                            // A window over the zero padding: the taps inside the image, one by one.
                            for (xi, acc) in
                                [(x, &mut acc0), (x + 1, &mut acc1)].into_iter().take(1 + two as usize)
                            {
                                for v in 0..k {
                                    let Some(ix) =
                                        (g.s * xi + v).checked_sub(g.pad).filter(|&ix| ix < g.w_in)
                                    else {
                                        continue;
                                    };
                                    taps1(
                                        lanes,
                                        &irow[ix * ci_n..(ix + 1) * ci_n],
                                        &w[v * ci_n * cp..],
                                        cp,
                                        acc,
                                    );
                                }
                            }
                        }
                    }
                }
                let o0 = (y * wc + x) * co_n + c0;
                out[o0..o0 + nb].iter_mut().zip(&acc0).for_each(|(o, a)| *o = relu(*a));
                if two {
                    let o1 = o0 + co_n;
                    out[o1..o1 + nb].iter_mut().zip(&acc1).for_each(|(o, a)| *o = relu(*a));
                }
            }
        }
    }
    if g.pool > 1 {
        // In place: output pixel (y, x) is written at or before the first input of its window.
        let p = g.pool;
        for y in 0..g.h_out {
            for x in 0..g.w_out {
                for co in 0..co_n {
                    let mut m = f32::NEG_INFINITY;
                    for u in 0..p {
                        for v in 0..p {
                            m = m.max(out[((y * p + u) * wc + x * p + v) * co_n + co]);
                        }
                    }
                    out[(y * g.w_out + x) * co_n + co] = m;
                }
            }
        }
        out.truncate(g.h_out * g.w_out * co_n);
    }
}

/// `acc0 += Σ_i a0[i] · w[i]` and `acc1 += Σ_i a1[i] · w[i]` in order of `i`, `w[i]` the
/// block's weight row `i` (rows `stride` apart): a multiply then an add per lane, as AVX2
/// intrinsics for an [`Avx2`] (the caller has AVX2 enabled) and plain loops otherwise, the same
/// IEEE operations either way.
#[inline(always)]
fn taps2<L: Lanes>(
    _lanes: L,
    a0: &[f32],
    a1: &[f32],
    w: &[f32],
    stride: usize,
    acc0: &mut [f32; CONV_BLOCK],
    acc1: &mut [f32; CONV_BLOCK],
) {
    assert!(a1.len() == a0.len() && w.len() >= (a0.len().max(1) - 1) * stride + CONV_BLOCK);
    #[cfg(target_arch = "x86_64")]
    if L::AVX2 {
        use std::arch::x86_64::*;
        // SAFETY: `L::AVX2` holds only for `Avx2`, a value of which exists only on a CPU with
        // AVX2 (`Avx2::detect`; `Lanes` is sealed in this module); every load is inside `w`
        // (asserted above) and the stores are into the arrays.
        unsafe {
            let (mut p0, mut p1) = (_mm256_loadu_ps(acc0.as_ptr()), _mm256_loadu_ps(acc0.as_ptr().add(8)));
            let (mut q0, mut q1) = (_mm256_loadu_ps(acc1.as_ptr()), _mm256_loadu_ps(acc1.as_ptr().add(8)));
            let wptr = w.as_ptr();
            for (i, (&x0, &x1)) in a0.iter().zip(a1).enumerate() {
                let r = wptr.add(i * stride);
                let (w0, w1) = (_mm256_loadu_ps(r), _mm256_loadu_ps(r.add(8)));
                let (b0, b1) = (_mm256_set1_ps(x0), _mm256_set1_ps(x1));
                p0 = _mm256_add_ps(p0, _mm256_mul_ps(b0, w0));
                p1 = _mm256_add_ps(p1, _mm256_mul_ps(b0, w1));
                q0 = _mm256_add_ps(q0, _mm256_mul_ps(b1, w0));
                q1 = _mm256_add_ps(q1, _mm256_mul_ps(b1, w1));
            }
            _mm256_storeu_ps(acc0.as_mut_ptr(), p0);
            _mm256_storeu_ps(acc0.as_mut_ptr().add(8), p1);
            _mm256_storeu_ps(acc1.as_mut_ptr(), q0);
            _mm256_storeu_ps(acc1.as_mut_ptr().add(8), q1);
        }
        return;
    }
    for (i, (&x0, &x1)) in a0.iter().zip(a1).enumerate() {
        let row: &[f32; CONV_BLOCK] = w[i * stride..i * stride + CONV_BLOCK].try_into().expect("a block");
        for j in 0..CONV_BLOCK {
            acc0[j] += x0 * row[j];
            acc1[j] += x1 * row[j];
        }
    }
}

/// [`taps2`] for one pixel.
#[inline(always)]
fn taps1<L: Lanes>(_lanes: L, a: &[f32], w: &[f32], stride: usize, acc: &mut [f32; CONV_BLOCK]) {
    assert!(w.len() >= (a.len().max(1) - 1) * stride + CONV_BLOCK);
    #[cfg(target_arch = "x86_64")]
    if L::AVX2 {
        use std::arch::x86_64::*;
        // SAFETY: as in `taps2`.
        unsafe {
            let (mut p0, mut p1) = (_mm256_loadu_ps(acc.as_ptr()), _mm256_loadu_ps(acc.as_ptr().add(8)));
            let wptr = w.as_ptr();
            for (i, &x) in a.iter().enumerate() {
                let r = wptr.add(i * stride);
                let b = _mm256_set1_ps(x);
                p0 = _mm256_add_ps(p0, _mm256_mul_ps(b, _mm256_loadu_ps(r)));
                p1 = _mm256_add_ps(p1, _mm256_mul_ps(b, _mm256_loadu_ps(r.add(8))));
            }
            _mm256_storeu_ps(acc.as_mut_ptr(), p0);
            _mm256_storeu_ps(acc.as_mut_ptr().add(8), p1);
        }
        return;
    }
    for (i, &x) in a.iter().enumerate() {
        let row: &[f32; CONV_BLOCK] = w[i * stride..i * stride + CONV_BLOCK].try_into().expect("a block");
        for j in 0..CONV_BLOCK {
            acc[j] += x * row[j];
        }
    }
}

/// Proof that the CPU runs AVX2: only [`Avx2::detect`] makes one, after asking the CPU.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2 {
    _checked: (),
}

impl Avx2 {
    /// `Some` where the CPU has AVX2.
    #[inline]
    pub(crate) fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Some(Self { _checked: () });
        }
        None
    }
}

/// The baseline x86-64 (or any CPU): plain loops.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Baseline;

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Avx2 {}
    impl Sealed for super::Baseline {}
}

/// Which kernels a pass may use: [`Baseline`] or [`Avx2`] (sealed: no other type can claim AVX2).
pub(crate) trait Lanes: Copy + sealed::Sealed {
    /// Whether the kernels use AVX2 intrinsics.
    const AVX2: bool;
}

impl Lanes for Avx2 {
    const AVX2: bool = true;
}

impl Lanes for Baseline {
    const AVX2: bool = false;
}

/// Output channels per register block of [`conv_one`] (two 8-wide AVX2 registers a pixel, four
/// for the pair).
const CONV_BLOCK: usize = 16;

impl CnnLayout {
    /// The batched forward pass on the host (im2col and `gemm` for every layer), leaving every
    /// intermediate in `w` for [`Self::host_backward`]; the outputs end in `w.dense.last()`.
    /// The loops around the products run with AVX2 where the CPU has it (chosen at run time, as
    /// the MLP's: the same IEEE operations, so the same bits).
    fn host_forward(&self, params: &[f32], x: &[f32], n: usize, w: &mut HostWork) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.host_forward_avx2(params, x, n, w) };
            return;
        }
        self.host_forward_generic(params, x, n, w)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn host_forward_avx2(&self, params: &[f32], x: &[f32], n: usize, w: &mut HostWork) {
        self.host_forward_generic(params, x, n, w)
    }

    fn host_backward(&self, params: &[f32], n: usize, grad: &mut [f32], w: &mut HostWork) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.host_backward_avx2(params, n, grad, w) };
            return;
        }
        self.host_backward_generic(params, n, grad, w)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn host_backward_avx2(&self, params: &[f32], n: usize, grad: &mut [f32], w: &mut HostWork) {
        self.host_backward_generic(params, n, grad, w)
    }

    #[inline(always)]
    fn host_forward_generic(&self, params: &[f32], x: &[f32], n: usize, w: &mut HostWork) {
        let [c, h, wd] = self.spec.image;
        let n_img = c * h * wd;
        let d = self.input_dim();
        let nl = self.convs.len();
        w.maps.resize_with(nl + 1, Vec::new);
        w.cols.resize_with(nl, Vec::new);
        w.relu.resize_with(nl, Vec::new);
        w.argmax.resize_with(nl, Vec::new);
        w.wp.resize_with(nl, Vec::new);
        // CHW rows to NHWC.
        let m0 = &mut w.maps[0];
        m0.clear();
        m0.resize(n * n_img, 0.0);
        for (b, row) in x.chunks_exact(d).enumerate() {
            for ch in 0..c {
                for p in 0..h * wd {
                    m0[(b * h * wd + p) * c + ch] = row[ch * h * wd + p];
                }
            }
        }
        for (l, g) in self.convs.iter().enumerate() {
            let kk = g.k * g.k * g.c_in;
            let rows = n * g.h_conv * g.w_conv;
            // im2col: row (b, y, x), column (u, v, ci).
            let (before, after) = w.maps.split_at_mut(l + 1);
            let input = &before[l];
            let cols = &mut w.cols[l];
            cols.clear();
            cols.resize(rows * kk, 0.0);
            for b in 0..n {
                for y in 0..g.h_conv {
                    for xo in 0..g.w_conv {
                        let r = (b * g.h_conv + y) * g.w_conv + xo;
                        let dst = &mut cols[r * kk..(r + 1) * kk];
                        for u in 0..g.k {
                            let iy = (g.s * y + u) as isize - g.pad as isize;
                            if iy < 0 || iy >= g.h_in as isize {
                                continue;
                            }
                            for v in 0..g.k {
                                let ix = (g.s * xo + v) as isize - g.pad as isize;
                                if ix < 0 || ix >= g.w_in as isize {
                                    continue;
                                }
                                let src = ((b * g.h_in + iy as usize) * g.w_in + ix as usize) * g.c_in;
                                let o = (u * g.k + v) * g.c_in;
                                dst[o..o + g.c_in].copy_from_slice(&input[src..src + g.c_in]);
                            }
                        }
                    }
                }
            }
            // Wp[(u, v, ci), co] = W[co, ci, u, v].
            let wp = &mut w.wp[l];
            wp.clear();
            wp.resize(kk * g.c_out, 0.0);
            for co in 0..g.c_out {
                for ci in 0..g.c_in {
                    for u in 0..g.k {
                        for v in 0..g.k {
                            wp[((u * g.k + v) * g.c_in + ci) * g.c_out + co] =
                                params[g.w + ((co * g.c_in + ci) * g.k + u) * g.k + v];
                        }
                    }
                }
            }
            let out = if g.pool > 1 { &mut w.relu[l] } else { &mut after[0] };
            out.clear();
            for _ in 0..rows {
                out.extend_from_slice(&params[g.b..g.b + g.c_out]);
            }
            if kk <= 16 {
                // A first layer on few channels (K = 9 for a 3×3 grey image): gemm's packing
                // costs more than the products; a row loop over the small weight vectorises.
                for (zr, cr) in out.chunks_exact_mut(g.c_out).zip(cols.chunks_exact(kk)) {
                    for (q, &a) in cr.iter().enumerate() {
                        axpy(a, &wp[q * g.c_out..(q + 1) * g.c_out], zr);
                    }
                    zr.iter_mut().for_each(|z| *z = relu(*z));
                }
            } else {
                matmul(rows, g.c_out, kk, out, true, cols, false, wp, false);
                out.iter_mut().for_each(|z| *z = relu(*z));
            }
            if g.pool > 1 {
                let (p, relu) = (g.pool, &w.relu[l]);
                let pooled = &mut after[0];
                let am = &mut w.argmax[l];
                pooled.clear();
                am.clear();
                for b in 0..n {
                    for y in 0..g.h_out {
                        for xo in 0..g.w_out {
                            for co in 0..g.c_out {
                                let mut best = (f32::NEG_INFINITY, 0u32);
                                for u in 0..p {
                                    for v in 0..p {
                                        let i = ((b * g.h_conv + y * p + u) * g.w_conv + xo * p + v)
                                            * g.c_out
                                            + co;
                                        if relu[i] > best.0 {
                                            best = (relu[i], i as u32);
                                        }
                                    }
                                }
                                pooled.push(best.0);
                                am.push(best.1);
                            }
                        }
                    }
                }
            }
        }
        // Flatten in CHW order (nn.Flatten on NCHW) and join the vector.
        let sizes = self.mlp.spec().sizes();
        w.dense.resize_with(sizes.len(), Vec::new);
        let (feat_w, last) = (sizes[0], &w.maps[nl]);
        let (ho, wo, co) = self.convs.last().map_or((h, wd, c), |g| (g.h_out, g.w_out, g.c_out));
        let plane = ho * wo;
        let f0 = &mut w.dense[0];
        f0.clear();
        f0.resize(n * feat_w, 0.0);
        for (b, row) in x.chunks_exact(d).enumerate() {
            let fr = &mut f0[b * feat_w..(b + 1) * feat_w];
            for p in 0..plane {
                for ch in 0..co {
                    fr[ch * plane + p] = last[(b * plane + p) * co + ch];
                }
            }
            fr[co * plane..].copy_from_slice(&row[n_img..]);
        }
        let mp = &params[self.n_conv..];
        let nd = sizes.len() - 1;
        for j in 0..nd {
            let (wo_, bo) = self.mlp.layer_offsets(j).expect("layer exists");
            let (di, dout) = (sizes[j], sizes[j + 1]);
            let (lo, hi) = w.dense.split_at_mut(j + 1);
            let y = &mut hi[0];
            y.clear();
            for _ in 0..n {
                y.extend_from_slice(&mp[bo..bo + dout]);
            }
            matmul(n, dout, di, y, true, &lo[j], false, &mp[wo_..bo], false);
            if j + 1 < nd {
                let act = self.spec.activation;
                y.iter_mut().for_each(|v| *v = act.host(*v));
            }
        }
    }

    /// Backward from `w.delta` (`∂L/∂y`) through the intermediates of [`Self::host_forward`]:
    /// `∂L/∂θ` into `grad` (every entry written).
    #[inline(always)]
    fn host_backward_generic(&self, params: &[f32], n: usize, grad: &mut [f32], w: &mut HostWork) {
        let sizes = self.mlp.spec().sizes();
        let nd = sizes.len() - 1;
        let mp = &params[self.n_conv..];
        let (gconv, gdense) = grad.split_at_mut(self.n_conv);
        // Dense layers: gW = hᵀ δ, gb = Σ δ, δ_prev = δ Wᵀ ⊙ σ'(h) (no σ' at the joined features).
        for j in (0..nd).rev() {
            let (wo_, bo) = self.mlp.layer_offsets(j).expect("layer exists");
            let (di, dout) = (sizes[j], sizes[j + 1]);
            let h = &w.dense[j];
            matmul(di, dout, n, &mut gdense[wo_..bo], false, h, true, &w.delta, false);
            let gb = &mut gdense[bo..bo + dout];
            gb.fill(0.0);
            for dr in w.delta.chunks_exact(dout) {
                gb.iter_mut().zip(dr).for_each(|(g, d)| *g += d);
            }
            w.prev.clear();
            w.prev.resize(n * di, 0.0);
            matmul(n, di, dout, &mut w.prev, false, &w.delta, false, &mp[wo_..bo], true);
            if j > 0 {
                let act = self.spec.activation;
                w.prev.iter_mut().zip(h).for_each(|(p, &hv)| *p *= act.derivative_from_output(hv));
            }
            std::mem::swap(&mut w.delta, &mut w.prev);
        }
        let nl = self.convs.len();
        if nl == 0 {
            return;
        }
        // Unflatten ∂L/∂features (CHW) to the last map (NHWC); the vector part has no parameters.
        let feat_w = sizes[0];
        let gl = self.convs[nl - 1];
        let plane = gl.h_out * gl.w_out;
        w.dmap.clear();
        w.dmap.resize(n * plane * gl.c_out, 0.0);
        for b in 0..n {
            for p in 0..plane {
                for ch in 0..gl.c_out {
                    w.dmap[(b * plane + p) * gl.c_out + ch] = w.delta[b * feat_w + ch * plane + p];
                }
            }
        }
        for l in (0..nl).rev() {
            let g = self.convs[l];
            let kk = g.k * g.k * g.c_in;
            let rows = n * g.h_conv * g.w_conv;
            // Through the pool (to each window's argmax) and the ReLU.
            w.dz.clear();
            if g.pool > 1 {
                w.dz.resize(rows * g.c_out, 0.0);
                for (&i, &d) in w.argmax[l].iter().zip(&w.dmap) {
                    w.dz[i as usize] += d;
                }
                w.dz.iter_mut().zip(&w.relu[l]).for_each(|(d, &r)| *d = if r > 0.0 { *d } else { 0.0 });
            } else {
                let out = &w.maps[l + 1];
                w.dz.extend(w.dmap.iter().zip(out).map(|(&d, &r)| if r > 0.0 { d } else { 0.0 }));
            }
            // gWp = colsᵀ dz, back to [c_out, c_in, k, k]; gb = Σ dz.
            w.gwp.clear();
            w.gwp.resize(kk * g.c_out, 0.0);
            matmul(kk, g.c_out, rows, &mut w.gwp, false, &w.cols[l], true, &w.dz, false);
            for co in 0..g.c_out {
                for ci in 0..g.c_in {
                    for u in 0..g.k {
                        for v in 0..g.k {
                            gconv[g.w + ((co * g.c_in + ci) * g.k + u) * g.k + v] =
                                w.gwp[((u * g.k + v) * g.c_in + ci) * g.c_out + co];
                        }
                    }
                }
            }
            let gb = &mut gconv[g.b..g.b + g.c_out];
            gb.fill(0.0);
            for dr in w.dz.chunks_exact(g.c_out) {
                gb.iter_mut().zip(dr).for_each(|(s, d)| *s += d);
            }
            if l == 0 {
                break;
            }
            // ∂L/∂input: dcols = dz Wpᵀ, then col2im (scatter-add into the NHWC input map).
            w.dcols.clear();
            w.dcols.resize(rows * kk, 0.0);
            matmul(rows, kk, g.c_out, &mut w.dcols, false, &w.dz, false, &w.wp[l], true);
            w.dmap.clear();
            w.dmap.resize(n * g.h_in * g.w_in * g.c_in, 0.0);
            for b in 0..n {
                for y in 0..g.h_conv {
                    for xo in 0..g.w_conv {
                        let r = (b * g.h_conv + y) * g.w_conv + xo;
                        for u in 0..g.k {
                            let iy = (g.s * y + u) as isize - g.pad as isize;
                            if iy < 0 || iy >= g.h_in as isize {
                                continue;
                            }
                            for v in 0..g.k {
                                let ix = (g.s * xo + v) as isize - g.pad as isize;
                                if ix < 0 || ix >= g.w_in as isize {
                                    continue;
                                }
                                let dst = ((b * g.h_in + iy as usize) * g.w_in + ix as usize) * g.c_in;
                                let src = r * kk + (u * g.k + v) * g.c_in;
                                for ci in 0..g.c_in {
                                    w.dmap[dst + ci] += w.dcols[src + ci];
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// One convolution layer by direct loops (the tests' reference): `input` (`c_in × h_in × w_in`) to `out`
/// (`c_out × h_out × w_out`): convolution (output channel outer, kernel tap in the middle, the
/// output row inner), ReLU, max-pool.
#[cfg(test)]
fn conv_layer_host(g: &ConvGeom, params: &[f32], input: &[f32], out: &mut Vec<f32>) {
    let (hc, wc) = (g.h_conv, g.w_conv);
    let plane = hc * wc;
    out.clear();
    out.resize(g.c_out * plane, 0.0);
    for o in 0..g.c_out {
        let dst = &mut out[o * plane..(o + 1) * plane];
        dst.fill(params[g.b + o]);
        for i in 0..g.c_in {
            let src = &input[i * g.h_in * g.w_in..(i + 1) * g.h_in * g.w_in];
            for u in 0..g.k {
                for v in 0..g.k {
                    let wv = params[g.w + ((o * g.c_in + i) * g.k + u) * g.k + v];
                    for y in 0..hc {
                        let iy = (g.s * y + u) as isize - g.pad as isize;
                        if iy < 0 || iy >= g.h_in as isize {
                            continue;
                        }
                        let srow = &src[iy as usize * g.w_in..(iy as usize + 1) * g.w_in];
                        let drow = &mut dst[y * wc..(y + 1) * wc];
                        if g.s == 1 && g.pad == 0 {
                            axpy(wv, &srow[v..v + wc], drow);
                        } else {
                            for (x, d) in drow.iter_mut().enumerate() {
                                let ix = (g.s * x + v) as isize - g.pad as isize;
                                if ix >= 0 && (ix as usize) < g.w_in {
                                    *d += wv * srow[ix as usize];
                                }
                            }
                        }
                    }
                }
            }
        }
        dst.iter_mut().for_each(|z| *z = relu(*z));
    }
    if g.pool > 1 {
        let p = g.pool;
        let (ho, wo) = (g.h_out, g.w_out);
        // In place: pooled plane o is written to [o·ho·wo ..], which never passes the unread
        // part of plane o or later planes (ho·wo ≤ plane).
        for o in 0..g.c_out {
            for y in 0..ho {
                for x in 0..wo {
                    let mut m = f32::NEG_INFINITY;
                    for u in 0..p {
                        for v in 0..p {
                            m = m.max(out[o * plane + (y * p + u) * wc + x * p + v]);
                        }
                    }
                    out[(o * ho + y) * wo + x] = m;
                }
            }
        }
        out.truncate(g.c_out * ho * wo);
    }
}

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
