//! Behavior cloning with a recurrent policy: a GRU trained on whole demonstration episodes by
//! backpropagation through time.
//!
//! A Markovian learner `π(a | o_t)` cannot imitate an expert whose action depends on something
//! the current observation does not show (a cue seen earlier, a velocity it does not measure).
//! Two fixes: give the learner a window of past observations (a frame stack,
//! [`crate::envs::failure::FrameStack`], with plain [`crate::algos::bc`]), or a memory, a
//! recurrent policy `a_t = f(h_t)`, `h_t = GRU(o_t, h_{t−1})`, `h_0 = 0`
//! ([`crate::policy::recurrent::GruPolicy`]), as recurrent BC baselines do (e.g. robomimic's
//! BC-RNN, Mandlekar et al. 2021). The loss is the per-step BC loss averaged over every step of the
//! minibatch's episodes,
//!
//! ```text
//! L(θ) = (1 / Σ_e T_e) Σ_e Σ_t ℓ(f_θ(h_t^e), a_t^e),
//! ```
//!
//! with ℓ the mean squared error for `Box` actions (averaged over coordinates, as PyTorch's
//! `mse_loss`) and cross-entropy for `Discrete` ones; its gradient flows back through every step of
//! each episode (no truncation). Minibatches of whole episodes, drawn without replacement per
//! epoch, and Adam (PyTorch's update, [`crate::nn::Optimizer`]). Observations are
//! standardised by the training data's per-coordinate mean and standard deviation.

use crate::algos::bc::{BcError, Demos};
use crate::env::Space;
use crate::nn::{
    non_finite, run_epochs, EpochPlan, Gru, GruWork, Loss, Minibatches, Optimizer, OptimizerConfig, Shuffle,
    Targets,
};
use crate::policy::recurrent::GruPolicy;
use crate::policy::Labels;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Settings of recurrent BC.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecurrentBcConfig {
    /// GRU hidden units. Default 32 (the width of the BC MLP's layers, `imitation`'s
    /// `FeedForward32Policy`).
    pub hidden: usize,
    /// Passes over the episodes. Default 200 (the failure-modes BC setting).
    pub epochs: usize,
    /// Episodes per minibatch (one Adam step each). Default 8.
    pub batch_episodes: usize,
    /// Adam step size. Default 3e-3 (the failure-modes BC setting).
    pub lr: f64,
    /// Clip the gradient to this global L2 norm before each step (`None`: no clipping). Default
    /// `Some(1.0)`, the usual guard against exploding gradients through time (Pascanu et al. 2013).
    pub max_grad_norm: Option<f32>,
}

impl Default for RecurrentBcConfig {
    fn default() -> Self {
        Self { hidden: 32, epochs: 200, batch_episodes: 8, lr: 3e-3, max_grad_norm: Some(1.0) }
    }
}

impl RecurrentBcConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), BcError> {
        if self.hidden == 0 || self.epochs == 0 || self.batch_episodes == 0 {
            return Err(BcError::Config(format!(
                "hidden ({}), epochs ({}) and batch_episodes ({}) must be at least 1",
                self.hidden, self.epochs, self.batch_episodes
            )));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(BcError::Config(format!("lr = {} must be a positive number", self.lr)));
        }
        if self.max_grad_norm.is_some_and(|m| !(m.is_finite() && m > 0.0)) {
            return Err(BcError::Config(format!(
                "max_grad_norm = {:?} must be a positive number",
                self.max_grad_norm
            )));
        }
        Ok(())
    }
}

/// What training did: the mean loss over the steps of each epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecurrentBcReport {
    /// Per epoch, the step-weighted mean minibatch loss.
    pub epoch_loss: Vec<f64>,
    /// Episodes and steps trained on.
    pub episodes: usize,
    /// Steps over all episodes.
    pub steps: usize,
}

/// Recurrent BC on `episodes` (one [`Demos`] per episode, steps in order; all with the same
/// spaces): a fresh [`GruPolicy`] drawn from `rng`, trained as the module docs say.
///
/// ```
/// use mimic::algos::bc::Demos;
/// use mimic::algos::bc_recurrent::{train, RecurrentBcConfig};
/// use mimic::policy::Labels;
/// use mimic::env::{Action, Space};
/// use mimic::policy::Policy;
/// // The label is the first observation's sign, repeated: no Markovian policy of the current
/// // observation (always 0 after the first step) can produce it; a recurrent one can.
/// let space = Space::flat_box(vec![-1.0], vec![1.0]);
/// let eps: Vec<Demos> = (0..8)
///     .map(|e| {
///         let c = if e % 2 == 0 { 1.0 } else { -1.0 };
///         let obs: Vec<f32> = (0..5).map(|t| if t == 0 { c } else { 0.0 }).collect();
///         Demos::from_arrays(&space, &space, obs, Labels::Continuous { dim: 1, values: vec![c; 5] }).unwrap()
///     })
///     .collect();
/// let cfg = RecurrentBcConfig { hidden: 8, epochs: 300, batch_episodes: 8, ..Default::default() };
/// let rng = &mut mimic::rng::split(0, "bc-rnn");
/// let (mut pi, report) = train(&cfg, &eps, rng).unwrap();
/// assert!(report.epoch_loss.last().unwrap() < &0.01);
/// pi.reset();
/// let mut last = 0.0;
/// for t in 0..5 {
///     if let Action::Continuous(a) = pi.act(&[if t == 0 { -1.0 } else { 0.0 }], rng) {
///         last = a[0];
///     }
/// }
/// assert!(last < -0.8, "remembers the cue: {last}");
/// ```
pub fn train(
    cfg: &RecurrentBcConfig,
    episodes: &[Demos],
    rng: &mut Rng,
) -> Result<(GruPolicy, RecurrentBcReport), BcError> {
    cfg.validate()?;
    let first = episodes.iter().find(|e| !e.is_empty()).ok_or(BcError::Empty)?;
    let (obs_space, act_space) = (first.observation_space().clone(), first.action_space().clone());
    let Space::Box(ob) = &obs_space else {
        return Err(BcError::SpaceMismatch(format!("recurrent BC takes Box observations, not {obs_space}")));
    };
    let d = ob.dim();
    for (i, e) in episodes.iter().enumerate() {
        if e.observation_space() != &obs_space || e.action_space() != &act_space {
            return Err(BcError::SpaceMismatch(format!(
                "episode {i} has spaces {} / {}, episode 0 {obs_space} / {act_space}",
                e.observation_space(),
                e.action_space()
            )));
        }
    }
    let (loss, d_out) = match &act_space {
        Space::Discrete(n) => (Loss::CrossEntropy, n.n()),
        Space::Box(b) => (Loss::Mse, b.dim()),
    };
    // Standardisation from every observation (f64 sums).
    let steps: usize = episodes.iter().map(|e| e.len()).sum();
    let (mut mean, mut inv_std) = (vec![0.0f32; d], vec![1.0f32; d]);
    for j in 0..d {
        let vals = || episodes.iter().flat_map(|e| e.obs().chunks_exact(d).map(move |o| o[j] as f64));
        let m = vals().sum::<f64>() / steps as f64;
        let v = vals().map(|x| (x - m).powi(2)).sum::<f64>() / steps as f64;
        mean[j] = m as f32;
        inv_std[j] = (1.0 / v.sqrt().max(1e-6)) as f32;
    }
    let xs: Vec<Vec<f32>> = episodes
        .iter()
        .map(|e| {
            e.obs().chunks_exact(d).flat_map(|o| (0..d).map(|j| (o[j] - mean[j]) * inv_std[j])).collect()
        })
        .collect();

    let net = Gru::new(d, cfg.hidden, d_out).map_err(|e| BcError::Config(e.to_string()))?;
    let params = net.init(rng);
    let opt =
        Optimizer::new(OptimizerConfig::adam(), params.len()).map_err(|e| BcError::Config(e.to_string()))?;
    let mut order: Vec<usize> = (0..episodes.len()).filter(|&i| !episodes[i].is_empty()).collect();
    let mut t = RecurrentEpochs {
        cfg,
        net: &net,
        episodes,
        xs: &xs,
        loss,
        d_out,
        params,
        opt,
        grad: Vec::new(),
        work: GruWork::default(),
        out: Vec::new(),
        dout: Vec::new(),
        epoch_loss: Vec::with_capacity(cfg.epochs),
        epoch_sum: 0.0,
        epoch_steps: 0,
    };
    t.grad.resize(t.params.len(), 0.0);
    // The crate's one minibatch loop (`nn::run_epochs`) over whole episodes, a fresh permutation
    // each epoch, no held-out split.
    let plan = EpochPlan {
        epochs: cfg.epochs,
        batch_size: cfg.batch_episodes,
        patience: None,
        shuffle: Shuffle::EveryEpoch,
    };
    run_epochs(&mut t, &plan, &mut order, rng)?;
    let RecurrentEpochs { params, epoch_loss, .. } = t;
    let policy = GruPolicy::new(net, params, mean, inv_std, act_space).map_err(BcError::Demos)?;
    Ok((policy, RecurrentBcReport { epoch_loss, episodes: order.len(), steps }))
}

/// Recurrent BC's epochs as a [`Minibatches`] trainer of [`run_epochs`]: a batch is a set of
/// episodes, each run forward and back through time.
struct RecurrentEpochs<'a> {
    cfg: &'a RecurrentBcConfig,
    net: &'a Gru,
    episodes: &'a [Demos],
    xs: &'a [Vec<f32>],
    loss: Loss,
    d_out: usize,
    params: Vec<f32>,
    opt: Optimizer,
    grad: Vec<f32>,
    work: GruWork,
    out: Vec<f32>,
    dout: Vec<f32>,
    epoch_loss: Vec<f64>,
    /// The epoch's loss summed episode by episode, and its steps (the epoch's mean loss in the
    /// summation order of the episodes).
    epoch_sum: f64,
    epoch_steps: usize,
}

impl Minibatches for RecurrentEpochs<'_> {
    type Error = BcError;
    fn step(&mut self, _epoch: usize, _batch: usize, batch: &[usize]) -> Result<(f64, f64), BcError> {
        let (episodes, d_out) = (self.episodes, self.d_out);
        self.grad.fill(0.0);
        let total: usize = batch.iter().map(|&i| episodes[i].len()).sum();
        let (mut sum, mut n) = (0.0f64, 0usize);
        for &i in batch {
            let t = episodes[i].len();
            self.out.resize(t * d_out, 0.0);
            self.dout.resize(t * d_out, 0.0);
            self.net
                .forward_sequence(&self.params, &self.xs[i], &mut self.out, &mut self.work)
                .map_err(|e| BcError::Demos(e.to_string()))?;
            let targets = match episodes[i].labels() {
                Labels::Continuous { values, .. } => Targets::Values(values),
                Labels::Discrete(c) => Targets::Classes(c),
            };
            self.loss.check(&targets, t, d_out).map_err(|e| BcError::Demos(e.to_string()))?;
            // Loss::eval averages over this episode's steps; weight it by T_e / Σ T_e so that the
            // minibatch loss is the mean over all its steps (module docs).
            let (l, _) = self.loss.eval(&self.out, t, d_out, &targets, &mut self.dout);
            let w = t as f32 / total as f32;
            self.dout.iter_mut().for_each(|g| *g *= w);
            sum += l as f64 * t as f64;
            n += t;
            self.epoch_sum += l as f64 * t as f64;
            self.epoch_steps += t;
            self.net
                .backward_sequence(&self.params, &self.xs[i], &self.dout, &mut self.work, &mut self.grad)
                .map_err(|e| BcError::Demos(e.to_string()))?;
        }
        let norm = match self.cfg.max_grad_norm {
            Some(m) => crate::nn::clip_grad_norm(&mut self.grad, m),
            None => crate::nn::grad_norm(&self.grad),
        };
        // The crate's NaN rule (`nn::non_finite`): no step on a non-finite loss or gradient.
        if let Some(v) = non_finite(sum, norm as f64) {
            return Err(BcError::Demos(format!("the loss became {v} (non-finite)")));
        }
        self.opt.step(self.cfg.lr as f32, &mut self.params, &self.grad);
        Ok((sum, n as f64))
    }
    fn end_epoch(
        &mut self,
        _epoch: usize,
        _train_loss: f64,
        _rows: &[usize],
    ) -> Result<Option<f64>, BcError> {
        self.epoch_loss.push(self.epoch_sum / self.epoch_steps.max(1) as f64);
        (self.epoch_sum, self.epoch_steps) = (0.0, 0);
        Ok(None)
    }
    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episodes() -> Vec<Demos> {
        let space = Space::flat_box(vec![-1.0, -1.0], vec![1.0, 1.0]);
        let act = Space::flat_box(vec![-1.0], vec![1.0]);
        (0..6)
            .map(|e| {
                let c = if e % 2 == 0 { 1.0 } else { -1.0 };
                let t = 4 + e;
                let obs: Vec<f32> =
                    (0..t).flat_map(|s| [if s == 0 { c } else { 0.0 }, s as f32 / 10.0]).collect();
                Demos::from_arrays(&space, &act, obs, Labels::Continuous { dim: 1, values: vec![c; t] })
                    .unwrap()
            })
            .collect()
    }

    #[test]
    fn same_seed_same_policy_other_seed_other_policy() {
        let cfg = RecurrentBcConfig { hidden: 6, epochs: 20, batch_episodes: 4, ..Default::default() };
        let eps = episodes();
        let run = |seed| train(&cfg, &eps, &mut crate::rng::split(seed, "bc-rnn")).unwrap();
        let (a, ra) = run(1);
        let (b, rb) = run(1);
        assert_eq!(a.params(), b.params(), "bit-identical for one seed");
        assert_eq!(ra, rb);
        assert_eq!((ra.episodes, ra.steps), (6, (4..10).sum::<usize>()));
        let (c, _) = run(2);
        assert_ne!(a.params(), c.params());
    }

    #[test]
    fn bad_configs_and_data_are_errors() {
        let eps = episodes();
        let rng = &mut crate::rng::split(0, "bc-rnn");
        let bad = RecurrentBcConfig { hidden: 0, ..Default::default() };
        assert!(matches!(train(&bad, &eps, rng), Err(BcError::Config(_))));
        let bad = RecurrentBcConfig { max_grad_norm: Some(-1.0), ..Default::default() };
        assert!(matches!(train(&bad, &eps, rng), Err(BcError::Config(_))));
        assert_eq!(train(&RecurrentBcConfig::default(), &[], rng).unwrap_err(), BcError::Empty);
        // Episodes with other spaces are refused, naming the episode.
        let mut mixed = eps.clone();
        let s3 = Space::flat_box(vec![-1.0; 3], vec![1.0; 3]);
        let act = Space::flat_box(vec![-1.0], vec![1.0]);
        mixed.push(
            Demos::from_arrays(&s3, &act, vec![0.0; 3], Labels::Continuous { dim: 1, values: vec![0.0] })
                .unwrap(),
        );
        let e = train(&RecurrentBcConfig::default(), &mixed, rng).unwrap_err().to_string();
        assert!(e.contains("episode 6"), "{e}");
    }
}
