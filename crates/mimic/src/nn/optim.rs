//! First-order optimizers on a flat parameter vector, with PyTorch's update equations.
//!
//! - Adam (Kingma & Ba 2015, as `torch.optim.Adam`): `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//!   `θ ← θ − (lr / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)`; `weight_decay` adds `λθ` to `g` (L2).
//! - AdamW (Loshchilov & Hutter 2019, `torch.optim.AdamW`): the same, but decoupled decay
//!   `θ ← θ(1 − lr·λ)` before the step.
//! - RMSProp (Tieleman & Hinton 2012, `torch.optim.RMSprop`): `v ← αv + (1−α)g²`,
//!   `θ ← θ − lr · g / (√v + ε)` (centered: `√(v − ḡ²)`; with momentum `b ← μb + g/(√v+ε)`,
//!   `θ ← θ − lr·b`).
//!
//! `Optimizer::step_tensor` is the same update as burn tensor operations on the device where
//! the parameters live (the resident device path of [`crate::nn::Regressor`]):
//! the same equations in the same operation order, so on the CPU backend it gives the host
//! update's bits (tested).
//!
//! [`clip_grad_norm`] rescales a gradient to a maximal global L2 norm, as
//! `torch.nn.utils.clip_grad_norm_` (SB3's `max_grad_norm`).

#[cfg(feature = "gpu")]
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::NnError;

fn d_beta1() -> f32 {
    0.9
}
fn d_beta2() -> f32 {
    0.999
}
fn d_eps() -> f32 {
    1e-8
}
fn d_alpha() -> f32 {
    0.99
}
fn d_wd_adamw() -> f32 {
    0.01
}

/// Which optimizer, with its constants (defaults are PyTorch's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum OptimizerConfig {
    /// `torch.optim.Adam`.
    Adam {
        /// β₁, first-moment decay (PyTorch default 0.9).
        #[serde(default = "d_beta1")]
        beta1: f32,
        /// β₂, second-moment decay (PyTorch default 0.999).
        #[serde(default = "d_beta2")]
        beta2: f32,
        /// ε added to the denominator (PyTorch default 1e-8; SB3's DQN keeps it).
        #[serde(default = "d_eps")]
        eps: f32,
        /// L2 penalty λ added to the gradient (default 0).
        #[serde(default)]
        weight_decay: f32,
    },
    /// `torch.optim.AdamW`.
    AdamW {
        /// β₁ (0.9).
        #[serde(default = "d_beta1")]
        beta1: f32,
        /// β₂ (0.999).
        #[serde(default = "d_beta2")]
        beta2: f32,
        /// ε (1e-8).
        #[serde(default = "d_eps")]
        eps: f32,
        /// Decoupled weight decay λ (PyTorch default 0.01).
        #[serde(default = "d_wd_adamw")]
        weight_decay: f32,
    },
    /// `torch.optim.SGD` without momentum: `θ ← θ − lr·g` (the lecture's plain gradient step).
    Sgd {},
    /// `torch.optim.RMSprop`.
    RmsProp {
        /// Smoothing constant α (PyTorch default 0.99; the DQN paper used 0.95).
        #[serde(default = "d_alpha")]
        alpha: f32,
        /// ε (PyTorch default 1e-8; the DQN paper's "min squared gradient" was 0.01).
        #[serde(default = "d_eps")]
        eps: f32,
        /// Momentum μ (default 0).
        #[serde(default)]
        momentum: f32,
        /// Centered variant (default false).
        #[serde(default)]
        centered: bool,
        /// L2 penalty λ added to the gradient (default 0).
        #[serde(default)]
        weight_decay: f32,
    },
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        OptimizerConfig::adam()
    }
}

impl OptimizerConfig {
    /// Adam with PyTorch's defaults.
    pub fn adam() -> Self {
        OptimizerConfig::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 }
    }
    /// AdamW with PyTorch's defaults.
    pub fn adamw() -> Self {
        OptimizerConfig::AdamW { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.01 }
    }
    /// RMSProp with PyTorch's defaults.
    pub fn rmsprop() -> Self {
        OptimizerConfig::RmsProp { alpha: 0.99, eps: 1e-8, momentum: 0.0, centered: false, weight_decay: 0.0 }
    }
    /// The name (`adam`, `adamw`, `rmsprop`).
    pub fn name(&self) -> &'static str {
        match self {
            OptimizerConfig::Adam { .. } => "adam",
            OptimizerConfig::AdamW { .. } => "adamw",
            OptimizerConfig::RmsProp { .. } => "rmsprop",
            OptimizerConfig::Sgd {} => "sgd",
        }
    }
    /// Check the constants.
    pub fn validate(&self) -> Result<(), NnError> {
        let unit = |name: &'static str, v: f32| {
            if (0.0..1.0).contains(&v) {
                Ok(())
            } else {
                Err(NnError::Config { name, value: v.to_string(), why: "must be in [0, 1)" })
            }
        };
        let pos = |name: &'static str, v: f32| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(NnError::Config { name, value: v.to_string(), why: "must be positive" })
            }
        };
        let nonneg = |name: &'static str, v: f32| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(NnError::Config { name, value: v.to_string(), why: "must be >= 0" })
            }
        };
        match *self {
            OptimizerConfig::Adam { beta1, beta2, eps, weight_decay }
            | OptimizerConfig::AdamW { beta1, beta2, eps, weight_decay } => {
                unit("beta1", beta1)?;
                unit("beta2", beta2)?;
                pos("eps", eps)?;
                nonneg("weight_decay", weight_decay)
            }
            OptimizerConfig::RmsProp { alpha, eps, momentum, weight_decay, .. } => {
                unit("alpha", alpha)?;
                pos("eps", eps)?;
                unit("momentum", momentum)?;
                nonneg("weight_decay", weight_decay)
            }
            OptimizerConfig::Sgd {} => Ok(()),
        }
    }
}

/// An optimizer's moment buffers and step count (what a checkpoint must carry).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OptimizerState {
    /// Steps taken (`t` in Adam's bias correction).
    pub step: u64,
    /// First moment (Adam), momentum buffer (RMSProp), or empty.
    pub m: Vec<f32>,
    /// Second moment / squared-gradient average.
    pub v: Vec<f32>,
    /// Gradient average (centered RMSProp), or empty.
    pub g: Vec<f32>,
}

/// An optimizer bound to a parameter count.
#[derive(Clone, Debug)]
pub struct Optimizer {
    config: OptimizerConfig,
    state: OptimizerState,
    n_params: usize,
}

impl Optimizer {
    /// A fresh optimizer for `n_params` parameters.
    pub fn new(config: OptimizerConfig, n_params: usize) -> Result<Self, NnError> {
        config.validate()?;
        let (m, g) = match config {
            OptimizerConfig::RmsProp { momentum, centered, .. } => (
                if momentum > 0.0 { vec![0.0; n_params] } else { Vec::new() },
                if centered { vec![0.0; n_params] } else { Vec::new() },
            ),
            OptimizerConfig::Sgd {} => (Vec::new(), Vec::new()),
            _ => (vec![0.0; n_params], Vec::new()),
        };
        let v = if matches!(config, OptimizerConfig::Sgd {}) { Vec::new() } else { vec![0.0; n_params] };
        Ok(Self { config, state: OptimizerState { step: 0, m, v, g }, n_params })
    }
    /// The configuration.
    pub fn config(&self) -> &OptimizerConfig {
        &self.config
    }
    /// The state (for checkpoints).
    pub fn state(&self) -> &OptimizerState {
        &self.state
    }
    /// Replace the state (from a checkpoint); the buffer lengths must fit.
    pub fn set_state(&mut self, state: OptimizerState) -> Result<(), NnError> {
        let fresh = Optimizer::new(self.config.clone(), self.n_params)?;
        super::check_len("optimizer first moment", state.m.len(), fresh.state.m.len())?;
        super::check_len("optimizer second moment", state.v.len(), fresh.state.v.len())?;
        super::check_len("optimizer gradient average", state.g.len(), fresh.state.g.len())?;
        self.state = state;
        Ok(())
    }

    /// One update of `params` with gradient `grad` and learning rate `lr`.
    pub fn step(&mut self, lr: f32, params: &mut [f32], grad: &[f32]) {
        let s = &mut self.state;
        s.step += 1;
        match self.config {
            OptimizerConfig::Sgd {} => {
                for (p, &g) in params.iter_mut().zip(grad) {
                    *p -= lr * g;
                }
            }
            OptimizerConfig::Adam { beta1, beta2, eps, weight_decay }
            | OptimizerConfig::AdamW { beta1, beta2, eps, weight_decay } => {
                let decoupled = matches!(self.config, OptimizerConfig::AdamW { .. });
                let t = s.step as i32;
                let bc1 = 1.0 - beta1.powi(t);
                let bc2_sqrt = (1.0 - beta2.powi(t)).sqrt();
                let step_size = lr / bc1;
                let k = AdamStep {
                    beta1,
                    beta2,
                    eps,
                    bc2_sqrt,
                    step_size,
                    decay: if decoupled {
                        Decay::Decoupled(1.0 - lr * weight_decay)
                    } else if weight_decay != 0.0 {
                        Decay::L2(weight_decay)
                    } else {
                        Decay::None
                    },
                };
                k.apply(params, grad, &mut s.m, &mut s.v);
            }
            OptimizerConfig::RmsProp { alpha, eps, momentum, centered, weight_decay } => {
                for i in 0..params.len() {
                    let g = grad[i] + weight_decay * params[i];
                    s.v[i] = alpha * s.v[i] + (1.0 - alpha) * g * g;
                    let avg = if centered {
                        s.g[i] = alpha * s.g[i] + (1.0 - alpha) * g;
                        (s.v[i] - s.g[i] * s.g[i]).sqrt() + eps
                    } else {
                        s.v[i].sqrt() + eps
                    };
                    if momentum > 0.0 {
                        s.m[i] = momentum * s.m[i] + g / avg;
                        params[i] -= lr * s.m[i];
                    } else {
                        params[i] -= lr * g / avg;
                    }
                }
            }
        }
    }
}

/// An optimizer's moment buffers as device tensors (the resident device path); `None` where the
/// host state's buffer is empty (plain RMSProp has no momentum buffer, SGD none at all).
#[cfg(feature = "gpu")]
#[derive(Clone)]
pub(crate) struct DeviceMoments {
    m: Option<Tensor<1>>,
    v: Option<Tensor<1>>,
    g: Option<Tensor<1>>,
}

#[cfg(feature = "gpu")]
impl Optimizer {
    /// The host moment buffers uploaded to `dev`.
    pub(crate) fn upload_moments(&self, dev: &Device) -> DeviceMoments {
        let up = |b: &Vec<f32>| (!b.is_empty()).then(|| super::upload_flat(b, dev));
        DeviceMoments { m: up(&self.state.m), v: up(&self.state.v), g: up(&self.state.g) }
    }
    /// The state with the moments read back from the device (the step count is the host's).
    pub(crate) fn state_with(&self, d: &DeviceMoments) -> Result<OptimizerState, NnError> {
        let down = |t: &Option<Tensor<1>>| {
            t.clone().map(super::mlp::to_vec).transpose().map(Option::unwrap_or_default)
        };
        Ok(OptimizerState { step: self.state.step, m: down(&d.m)?, v: down(&d.v)?, g: down(&d.g)? })
    }

    /// [`Optimizer::step`] as burn tensor operations: `params` and `grad` on one device, the
    /// moments in `d` on the same device; returns the updated parameters. The step count is kept
    /// on the host (it enters Adam's bias correction as scalars).
    pub(crate) fn step_tensor(
        &mut self,
        lr: f32,
        d: &mut DeviceMoments,
        params: Tensor<1>,
        grad: Tensor<1>,
    ) -> Tensor<1> {
        self.state.step += 1;
        let take = |b: &mut Option<Tensor<1>>| b.take().expect("moment buffer uploaded with the state");
        match self.config {
            OptimizerConfig::Sgd {} => params.sub(grad.mul_scalar(lr)),
            OptimizerConfig::Adam { beta1, beta2, eps, weight_decay }
            | OptimizerConfig::AdamW { beta1, beta2, eps, weight_decay } => {
                let t = self.state.step as i32;
                let bc2_sqrt = (1.0 - beta2.powi(t)).sqrt();
                let step_size = lr / (1.0 - beta1.powi(t));
                // The host loop's operations, in its order (AdamStep::apply_generic).
                let (p, g) = match self.config {
                    OptimizerConfig::AdamW { .. } => (params.mul_scalar(1.0 - lr * weight_decay), grad),
                    _ if weight_decay != 0.0 => {
                        let g = grad.add(params.clone().mul_scalar(weight_decay));
                        (params, g)
                    }
                    _ => (params, grad),
                };
                let m = take(&mut d.m).mul_scalar(beta1).add(g.clone().mul_scalar(1.0 - beta1));
                let v = take(&mut d.v).mul_scalar(beta2).add(g.clone().mul_scalar(1.0 - beta2).mul(g));
                let denom = v.clone().sqrt().div_scalar(bc2_sqrt).add_scalar(eps);
                let p = p.sub(m.clone().mul_scalar(step_size).div(denom));
                d.m = Some(m);
                d.v = Some(v);
                p
            }
            OptimizerConfig::RmsProp { alpha, eps, momentum, centered, weight_decay } => {
                let g = grad.add(params.clone().mul_scalar(weight_decay));
                let v =
                    take(&mut d.v).mul_scalar(alpha).add(g.clone().mul_scalar(1.0 - alpha).mul(g.clone()));
                let avg = if centered {
                    let ga = take(&mut d.g).mul_scalar(alpha).add(g.clone().mul_scalar(1.0 - alpha));
                    let a = v.clone().sub(ga.clone().mul(ga.clone())).sqrt().add_scalar(eps);
                    d.g = Some(ga);
                    a
                } else {
                    v.clone().sqrt().add_scalar(eps)
                };
                d.v = Some(v);
                if momentum > 0.0 {
                    let m = take(&mut d.m).mul_scalar(momentum).add(g.div(avg));
                    let p = params.sub(m.clone().mul_scalar(lr));
                    d.m = Some(m);
                    p
                } else {
                    params.sub(g.mul_scalar(lr).div(avg))
                }
            }
        }
    }
}

/// Rescale `grad` so that its global L2 norm is at most `max_norm`; returns the norm before
/// clipping. As `torch.nn.utils.clip_grad_norm_`: factor `min(1, max_norm / (norm + 1e-6))`.
///
/// ```
/// let mut g = [3.0f32, 4.0];
/// let norm = mimic::nn::clip_grad_norm(&mut g, 1.0);
/// assert_eq!(norm, 5.0);
/// assert!((g[0] - 0.6).abs() < 1e-6 && (g[1] - 0.8).abs() < 1e-6);
/// ```
pub fn clip_grad_norm(grad: &mut [f32], max_norm: f32) -> f32 {
    let norm = grad_norm(grad);
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        grad.iter_mut().for_each(|g| *g *= coef);
    }
    norm
}

/// How Adam's weight decay enters: not at all, as L2 in the gradient (Adam), or decoupled (AdamW,
/// `p ← p · keep` first).
#[derive(Clone, Copy)]
enum Decay {
    None,
    L2(f32),
    Decoupled(f32),
}

/// One Adam update's constants.
#[derive(Clone, Copy)]
struct AdamStep {
    beta1: f32,
    beta2: f32,
    eps: f32,
    bc2_sqrt: f32,
    step_size: f32,
    decay: Decay,
}

impl AdamStep {
    /// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `p ← p − step · m / (√v / √bc2 + ε)` over all
    /// parameters. The loop runs with AVX2 where the CPU has it (chosen at run time): the same
    /// IEEE operations element by element, so the result is identical, twice as wide as the
    /// baseline SSE2 build (the update was a sixth of a DQN step with 4-256-256-2 networks).
    fn apply(self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.apply_avx2(p, g, m, v) };
            return;
        }
        self.apply_generic(p, g, m, v)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn apply_avx2(self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        self.apply_generic(p, g, m, v)
    }

    /// Once `√(1 − β₂ᵗ)` is exactly 1 in `f32` (from step ≈ 17,320 with β₂ = 0.999), dividing by
    /// it changes no bit, so that division (one of the three divider operations per parameter
    /// that bound this loop) is skipped: the same result, bit for bit (tested).
    #[inline(always)]
    fn apply_generic(self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        if self.bc2_sqrt == 1.0 {
            self.apply_loops::<true>(p, g, m, v)
        } else {
            self.apply_loops::<false>(p, g, m, v)
        }
    }

    /// Branch-free loops (one per kind of decay) so that each one vectorises.
    #[inline(always)]
    fn apply_loops<const UNBIASED_V: bool>(self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        let AdamStep { beta1, beta2, eps, bc2_sqrt, step_size, decay } = self;
        let update = |p: &mut f32, g: f32, m: &mut f32, v: &mut f32| {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            let denom = if UNBIASED_V { v.sqrt() + eps } else { v.sqrt() / bc2_sqrt + eps };
            *p -= step_size * *m / denom;
        };
        let it = p.iter_mut().zip(g).zip(m.iter_mut().zip(v.iter_mut()));
        match decay {
            Decay::None => {
                for ((p, &g), (m, v)) in it {
                    update(p, g, m, v);
                }
            }
            Decay::L2(wd) => {
                for ((p, &g), (m, v)) in it {
                    let g = g + wd * *p;
                    update(p, g, m, v);
                }
            }
            Decay::Decoupled(keep) => {
                for ((p, &g), (m, v)) in it {
                    *p *= keep;
                    update(p, g, m, v);
                }
            }
        }
    }
}

/// The L2 norm of `grad`, summed in f64 with eight partial sums (so that the sum vectorises; a
/// single running sum cannot be reordered); with AVX2 where the CPU has it (chosen at run time:
/// the same operations lane by lane, so the same bits).
pub fn grad_norm(grad: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { grad_norm_avx2(grad) };
    }
    grad_norm_generic(grad)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn grad_norm_avx2(grad: &[f32]) -> f32 {
    grad_norm_generic(grad)
}

#[inline(always)]
fn grad_norm_generic(grad: &[f32]) -> f32 {
    let chunks = grad.chunks_exact(8);
    let mut tail = 0.0f64;
    for &g in chunks.remainder() {
        tail += (g as f64) * (g as f64);
    }
    let mut acc = [0.0f64; 8];
    for c in chunks {
        for j in 0..8 {
            acc[j] += (c[j] as f64) * (c[j] as f64);
        }
    }
    (acc.iter().sum::<f64>() + tail).sqrt() as f32
}

/// One setting of each optimizer and of each branch of its update (L2 decay, decoupled decay,
/// centered RMSProp with momentum), for tests that must cover every update rule.
#[cfg(test)]
pub(crate) fn every_kind() -> [OptimizerConfig; 6] {
    [
        OptimizerConfig::Sgd {},
        OptimizerConfig::adam(),
        OptimizerConfig::Adam { beta1: 0.8, beta2: 0.99, eps: 1e-6, weight_decay: 1e-2 },
        OptimizerConfig::adamw(),
        OptimizerConfig::rmsprop(),
        OptimizerConfig::RmsProp {
            alpha: 0.95,
            eps: 0.01,
            momentum: 0.9,
            centered: true,
            weight_decay: 1e-3,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gradient norm's AVX2 build gives the baseline build's bits.
    #[test]
    fn grad_norm_is_the_same_with_and_without_avx2() {
        for n in [0, 1, 7, 8, 1003, 67_074] {
            let g: Vec<f32> =
                (0..n).map(|i| ((i * 37 % 101) as f32 - 50.0) * 1e-3 * (1.0 + (i % 13) as f32)).collect();
            assert_eq!(grad_norm(&g).to_bits(), grad_norm_generic(&g).to_bits(), "n = {n}");
        }
    }

    /// The run-time choice of loop width (AVX2 or baseline) changes nothing: same bits.
    #[test]
    fn adam_update_is_the_same_with_and_without_avx2() {
        let n = 1003;
        let g: Vec<f32> = (0..n).map(|i| ((i * 37 % 101) as f32 - 50.0) * 1e-2).collect();
        for decay in [Decay::None, Decay::L2(1e-2), Decay::Decoupled(0.999)] {
            let k = AdamStep { beta1: 0.9, beta2: 0.999, eps: 1e-8, bc2_sqrt: 0.3, step_size: 1e-3, decay };
            let (mut p1, mut m1, mut v1) = (vec![0.5f32; n], vec![0.1f32; n], vec![0.2f32; n]);
            let (mut p2, mut m2, mut v2) = (p1.clone(), m1.clone(), v1.clone());
            k.apply(&mut p1, &g, &mut m1, &mut v1);
            k.apply_generic(&mut p2, &g, &mut m2, &mut v2);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&p1), bits(&m1), bits(&v1)), (bits(&p2), bits(&m2), bits(&v2)));
        }
    }

    /// The tensor form of every optimizer (the resident device path) on burn's CPU backend gives
    /// the host update's bits: the same IEEE operations in the same order, element by element.
    #[test]
    #[cfg(feature = "gpu")]
    fn tensor_step_gives_the_host_steps_bits_on_the_cpu_backend() {
        let dev = burn::tensor::Device::flex();
        let n = 1003;
        for cfg in every_kind() {
            let mut host = Optimizer::new(cfg.clone(), n).unwrap();
            let mut tens = host.clone();
            let mut moments = tens.upload_moments(&dev);
            let mut p: Vec<f32> = (0..n).map(|i| ((i * 17 % 89) as f32 - 44.0) * 1e-2).collect();
            let mut pt = super::super::upload_flat(&p, &dev);
            for step in 0..5 {
                let g: Vec<f32> = (0..n).map(|i| ((i * 37 + step * 11) % 101) as f32 * 1e-2 - 0.5).collect();
                host.step(1e-2, &mut p, &g);
                pt = tens.step_tensor(1e-2, &mut moments, pt, super::super::upload_flat(&g, &dev));
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let back = super::super::mlp::to_vec(pt).unwrap();
            assert_eq!(bits(&back), bits(&p), "{cfg:?}: parameters");
            assert_eq!(tens.state_with(&moments).unwrap(), *host.state(), "{cfg:?}: state");
        }
    }

    /// Skipping the division by `√(1 − β₂ᵗ)` once it is exactly 1 changes no bit, for any
    /// moment values (including 0, subnormal and large ones) and every kind of decay.
    #[test]
    fn skipping_the_division_by_one_changes_no_bit() {
        let n = 2003;
        let g: Vec<f32> =
            (0..n).map(|i| ((i * 37 % 101) as f32 - 50.0) * 10f32.powi((i % 9) as i32 - 6)).collect();
        let v0: Vec<f32> = (0..n)
            .map(|i| if i % 7 == 0 { 0.0 } else { ((i * 13 % 97) as f32) * 10f32.powi((i % 11) as i32 - 40) })
            .collect();
        for decay in [Decay::None, Decay::L2(1e-2), Decay::Decoupled(0.999)] {
            let k = AdamStep { beta1: 0.9, beta2: 0.999, eps: 1e-8, bc2_sqrt: 1.0, step_size: 1e-3, decay };
            let (mut p1, mut m1, mut v1) = (vec![0.5f32; n], vec![0.1f32; n], v0.clone());
            let (mut p2, mut m2, mut v2) = (p1.clone(), m1.clone(), v1.clone());
            k.apply(&mut p1, &g, &mut m1, &mut v1);
            k.apply_loops::<false>(&mut p2, &g, &mut m2, &mut v2);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&p1), bits(&m1), bits(&v1)), (bits(&p2), bits(&m2), bits(&v2)));
        }
        // The step from which the skip applies with PyTorch's β₂.
        let first = (1..100_000).find(|&t| (1.0f32 - 0.999f32.powi(t)).sqrt() == 1.0).unwrap();
        assert!((17_000..18_000).contains(&first), "{first}");
    }

    /// Adam's equations on two steps of p = [1.0, -2.0] with gradients [0.5, -1.0] then
    /// [0.2, 0.3]: the first step moves each coordinate by lr·sign(g) (up to ε), p₁ = [0.9, -1.9];
    /// the second is the module docs' equations in f64. PyTorch's own numbers for every optimizer
    /// are `tests/nn_stack.rs::optimizers_match_pytorch`.
    #[test]
    fn adam_matches_the_equations() {
        let mut opt = Optimizer::new(OptimizerConfig::adam(), 2).unwrap();
        let mut p = [1.0f32, -2.0];
        opt.step(0.1, &mut p, &[0.5, -1.0]);
        assert!((p[0] - 0.9).abs() < 1e-6 && (p[1] + 1.9).abs() < 1e-6, "{p:?}");
        opt.step(0.1, &mut p, &[0.2, 0.3]);
        let expect = |p1: f64, g1: f64, g2: f64| {
            let (b1, b2) = (0.9f64, 0.999f64);
            let m = b1 * (1.0 - b1) * g1 + (1.0 - b1) * g2;
            let v = b2 * (1.0 - b2) * g1 * g1 + (1.0 - b2) * g2 * g2;
            p1 - 0.1 / (1.0 - b1 * b1) * m / (v.sqrt() / (1.0 - b2 * b2).sqrt() + 1e-8)
        };
        assert!((p[0] as f64 - expect(0.9, 0.5, 0.2)).abs() < 1e-5);
        assert!((p[1] as f64 - expect(-1.9, -1.0, 0.3)).abs() < 1e-5);
    }

    #[test]
    fn optimizers_minimise_a_quadratic() {
        for cfg in every_kind() {
            let mut opt = Optimizer::new(cfg.clone(), 2).unwrap();
            let mut p = [3.0f32, -2.0];
            for _ in 0..2000 {
                let g = [2.0 * (p[0] - 1.0), 2.0 * (p[1] + 1.0)];
                opt.step(0.01, &mut p, &g);
            }
            assert!((p[0] - 1.0).abs() < 0.05 && (p[1] + 1.0).abs() < 0.05, "{cfg:?}: {p:?}");
        }
    }

    #[test]
    fn bad_constants_are_errors() {
        let e = Optimizer::new(
            OptimizerConfig::Adam { beta1: 1.5, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 },
            1,
        );
        assert!(e.unwrap_err().to_string().contains("beta1"));
    }
}
