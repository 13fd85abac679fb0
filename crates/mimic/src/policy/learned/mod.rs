//! The learned policy for imitation: a head on a model of the shared stack
//! ([`crate::nn`]), with the losses behavior cloning minimises.
//!
//! A [`LearnedPolicy`] is `π_θ(a | s)` built from
//! 1. features `φ(s)`: a one-hot vector for a `Discrete(n)` observation ([`crate::nn::one_hot`];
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
//! [`crate::nn`]), per sample, averaged over a minibatch:
//! - cross-entropy `−log softmax(f)_{a*}` (discrete: maximum likelihood of the expert's action);
//! - mean squared error `(1/d) Σ_j (μ_j − a*_j)²` (continuous);
//! - Gaussian negative log-likelihood `Σ_j [(a*_j − μ_j)² / (2σ_j²) + log σ_j + ½ log 2π]`
//!   (continuous maximum likelihood, what `imitation`'s BC minimises).
//!
//! plus `λ‖θ‖²` (L2) over all parameters. A training step is one batched pass of the model
//! ([`MlpLayout::grad_with`]: fused host forward and backward) with the head's loss and gradient on
//! the raw outputs; the parameters are one flat vector (network in [`MlpLayout`]'s layout, then the
//! head's own parameters, `log σ`), so that one optimizer step ([`crate::nn::Optimizer`])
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

mod standardize;
mod storage;

use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

use super::*;
use crate::env::Policy;
use crate::env::{Action, Space};
use crate::nn::Loss;
use crate::nn::{one_hot, Activation, CnnLayout, CnnSpec, ComputeDevice, MlpLayout, MlpSpec, MlpWork};
use crate::rng::Rng;
use standardize::Features;
use storage::PolicyRepr;
pub use storage::SAFETENSORS_KEY;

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
    ) -> Result<f32, crate::nn::NnError> {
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
    use crate::nn::ConvLayerSpec;
    use rand::Rng as _;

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
            crate::nn::Optimizer::new(crate::nn::OptimizerConfig::adam(), p.params().len()).unwrap();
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
