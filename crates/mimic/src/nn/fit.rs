//! Supervised regression by minibatch gradient descent: the one fit loop of the crate, shared by
//! fitted Q-iteration, DQN and online Q-learning (behavior cloning trains [`crate::policy`] heads
//! on the same MLP).
//!
//! A [`Regressor`] is a [`Model`] (an [`Mlp`](crate::nn::Mlp), a [`Cnn`](crate::nn::Cnn) or a
//! [`LinearModel`](crate::nn::LinearModel)) with a loss and an optimizer. It fits
//! `θ ← argmin_θ (1/n) Σ_i ℓ(f_θ(x_i), t_i) + λ‖θ‖²` (the L2 term is imitation's `l2_weight`) by
//! [`Regressor::fit`]: epochs of shuffled minibatches, an optional held-out validation fraction and
//! early stopping on it. Targets are [`Targets`]: values (MSE or Huber) or one selected output per
//! row (FQI's `½Σ‖Q_φ(s_i, a_i) − y_i‖²`). [`Regressor::train_step`] is one gradient step on one
//! batch (DQN).
//!
//! Where the parameters live: on the CPU (the default) the model's host vector is trained in
//! place by the fused host passes. A model whose [`Model::device`] is an accelerator (`cuda`,
//! `wgpu`) is trained *resident*: at the first step the parameters go to the device as one flat
//! tensor, with the optimizer's moment buffers; each step then uploads only the batch, runs the
//! model's `Model::forward_burn` with autodiff, clips and applies the optimizer there
//! (`Optimizer::step_tensor`: PyTorch's equations as tensor operations) and copies the updated
//! weights back to the host model, so that acting ([`Model::predict_one`]) stays the host loop
//! with current weights and never touches the device. Changing the model or the optimizer
//! through [`Regressor::model_mut`] / [`Regressor::optimizer_mut`] first brings the moments back
//! and ends the residency (the next step uploads again). `Regressor::train_through_burn` runs
//! the same resident path on the CPU backend (the path's reference in tests).
//!

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

#[cfg(feature = "gpu")]
use crate::nn::ComputeDevice;
use crate::nn::{
    clip_grad_norm, Loss, LossValue, Model, NnError, Optimizer, OptimizerConfig, OptimizerState, Targets,
};
use crate::rng::Rng;

/// How [`Regressor::fit`] runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitConfig {
    /// Passes over the training rows (default 10).
    pub epochs: usize,
    /// Rows per gradient step (default 32, imitation's BC default).
    pub batch_size: usize,
    /// Step size (default 1e-3, Adam's usual).
    pub learning_rate: f32,
    /// L2 weight λ on `‖θ‖²` (default 0; imitation's `l2_weight`).
    pub l2: f32,
    /// Fraction of rows held out for validation, in `[0, 1)` (default 0: none). With a held-out
    /// split the fit ends with the parameters of the epoch of lowest held-out loss ([`run_epochs`],
    /// the rule behavior cloning follows too).
    pub validation_fraction: f64,
    /// Stop after this many epochs without a better validation loss (default none: run every
    /// epoch). Needs `validation_fraction > 0`.
    pub patience: Option<usize>,
    /// Shuffle rows each epoch with the caller's generator (default true).
    pub shuffle: bool,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            epochs: 10,
            batch_size: 32,
            learning_rate: 1e-3,
            l2: 0.0,
            validation_fraction: 0.0,
            patience: None,
            shuffle: true,
        }
    }
}

/// One epoch of [`Regressor::fit`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochReport {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches (without the L2 term).
    pub train_loss: f32,
    /// Loss on the validation rows after the epoch, if any were held out.
    pub validation_loss: Option<f32>,
}

/// What [`Regressor::fit`] did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Every epoch run.
    pub epochs: Vec<EpochReport>,
    /// True when early stopping ended the fit before its last epoch.
    pub stopped_early: bool,
    /// Gradient steps taken.
    pub gradient_steps: usize,
}

/// One gradient step's numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// Batch loss before the step.
    pub loss: f32,
    /// Mean of the outputs the loss used (DQN's mean Q).
    pub mean_output: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
}

/// A model, a loss and an optimizer (see the module docs).
#[derive(Clone, Debug)]
pub struct Regressor<M> {
    model: M,
    loss: Loss,
    optimizer: Optimizer,
    learning_rate: f32,
    max_grad_norm: Option<f32>,
    l2: f32,
    grad: Vec<f32>,
    /// Train through burn on the CPU backend too (see `Regressor::train_through_burn`).
    #[cfg(feature = "gpu")]
    burn_on_cpu: bool,
    /// The parameters and moments on the device, while training is resident there.
    resident: Option<Resident>,
}

/// Parameters and optimizer moments held on a burn device between steps.
#[cfg(feature = "gpu")]
#[derive(Clone)]
struct Resident {
    device: burn::tensor::Device,
    theta: burn::tensor::Tensor<1>,
    moments: crate::nn::DeviceMoments,
}

/// Without the `gpu` feature nothing is ever resident on a device: the type has no value.
#[cfg(not(feature = "gpu"))]
#[derive(Clone, Debug)]
enum Resident {}

#[cfg(feature = "gpu")]
impl std::fmt::Debug for Resident {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Resident {{ device: {:?}, params: {} }}", self.device, self.theta.dims()[0])
    }
}

impl<M: Model> Regressor<M> {
    /// Wrap `model` with `loss` and a fresh optimizer stepping with `learning_rate`.
    pub fn new(
        model: M,
        loss: Loss,
        optimizer: OptimizerConfig,
        learning_rate: f32,
    ) -> Result<Self, NnError> {
        check_lr(learning_rate)?;
        let n = model.params().len();
        Ok(Self {
            model,
            loss,
            optimizer: Optimizer::new(optimizer, n)?,
            learning_rate,
            max_grad_norm: None,
            l2: 0.0,
            grad: vec![0.0; n],
            #[cfg(feature = "gpu")]
            burn_on_cpu: false,
            resident: None,
        })
    }
    /// Train through burn's autodiff with the parameters and optimizer state resident on a burn
    /// device even when the model runs on the CPU (`flex`): the path an accelerator model always
    /// takes (module docs), here on burn's CPU backend, slower than the host passes. What the
    /// resident path's tests run on machines without a GPU. Turning it off ends the residency.
    /// Needs mimic's `gpu` feature (burn).
    #[cfg(feature = "gpu")]
    pub fn train_through_burn(&mut self, on: bool) -> Result<(), NnError> {
        if !on {
            self.leave_device()?;
        }
        self.burn_on_cpu = on;
        Ok(())
    }
    /// Whether the parameters are resident on a burn device now (between two steps).
    pub fn is_resident(&self) -> bool {
        self.resident.is_some()
    }

    /// End the residency: read the optimizer's moments back into the host optimizer (the host
    /// parameters are current after every step) and drop the device copies.
    fn leave_device(&mut self) -> Result<(), NnError> {
        if let Some(r) = self.resident.take() {
            #[cfg(feature = "gpu")]
            {
                let st = self.optimizer.state_with(&r.moments)?;
                self.optimizer.set_state(st)?;
            }
            #[cfg(not(feature = "gpu"))]
            match r {}
        }
        Ok(())
    }
    /// Clip the global gradient norm at `max` (SB3's `max_grad_norm`); `None` disables clipping.
    pub fn set_max_grad_norm(&mut self, max: Option<f32>) -> Result<(), NnError> {
        if let Some(m) = max {
            if !(m > 0.0) {
                return Err(NnError::Config {
                    name: "max_grad_norm",
                    value: m.to_string(),
                    why: "must be positive",
                });
            }
        }
        self.max_grad_norm = max;
        Ok(())
    }
    /// Set the step size.
    pub fn set_learning_rate(&mut self, lr: f32) -> Result<(), NnError> {
        check_lr(lr)?;
        self.learning_rate = lr;
        Ok(())
    }
    /// The step size.
    pub fn learning_rate(&self) -> f32 {
        self.learning_rate
    }
    /// The loss.
    pub fn loss_kind(&self) -> Loss {
        self.loss
    }
    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }
    /// The model, mutable (e.g. to load parameters). Ends a device residency first (module docs).
    pub fn model_mut(&mut self) -> &mut M {
        // Reading moments back only fails if the device does; the host state is then the last
        // one read, and the next step uploads it again.
        let _ = self.leave_device();
        self.resident = None;
        &mut self.model
    }
    /// The model, consuming the regressor.
    pub fn into_model(self) -> M {
        self.model
    }
    /// The optimizer's configuration.
    pub fn optimizer_config(&self) -> &OptimizerConfig {
        self.optimizer.config()
    }
    /// The optimizer's state, current (for checkpoints): read back from the device while
    /// training is resident there.
    pub fn optimizer_state(&self) -> Result<OptimizerState, NnError> {
        match &self.resident {
            #[cfg(feature = "gpu")]
            Some(r) => self.optimizer.state_with(&r.moments),
            #[cfg(not(feature = "gpu"))]
            Some(r) => match *r {},
            None => Ok(self.optimizer.state().clone()),
        }
    }
    /// The optimizer, mutable (to restore its state). Ends a device residency first.
    pub fn optimizer_mut(&mut self) -> &mut Optimizer {
        let _ = self.leave_device();
        self.resident = None;
        &mut self.optimizer
    }

    /// One gradient step on a batch of `n` rows. On a NaN or infinite loss or gradient, returns
    /// [`NnError::NonFinite`] and leaves the parameters and optimizer untouched.
    pub fn train_step(&mut self, x: &[f32], n: usize, targets: &Targets<'_>) -> Result<StepReport, NnError> {
        #[cfg(feature = "gpu")]
        if self.burn_on_cpu || self.model.device() != ComputeDevice::Flex {
            return self.train_step_resident(x, n, targets);
        }
        // Without the `gpu` feature a model cannot be given another device (`set_device` refuses).
        #[cfg(not(feature = "gpu"))]
        self.model.device().check()?;
        let LossValue { loss, mean_output } =
            self.model.loss_grad(x, n, targets, self.loss, &mut self.grad)?;
        if self.l2 > 0.0 {
            for (g, &p) in self.grad.iter_mut().zip(self.model.params()) {
                *g += 2.0 * self.l2 * p;
            }
        }
        let grad_norm = match self.max_grad_norm {
            Some(m) => clip_grad_norm(&mut self.grad, m),
            None => crate::nn::grad_norm(&self.grad),
        };
        if let Some(v) = non_finite(loss as f64, grad_norm as f64) {
            return Err(NnError::NonFinite { loss: v as f32 });
        }
        self.optimizer.step(self.learning_rate, self.model.params_mut(), &self.grad);
        Ok(StepReport { loss, mean_output, grad_norm })
    }

    /// [`Regressor::train_step`] with the parameters and moments resident on the model's burn
    /// device (module docs): the same loss head, L2 term, clipping rule and optimizer equations as
    /// the host step, as tensor operations; only the batch goes up and the new weights come back.
    #[cfg(feature = "gpu")]
    fn train_step_resident(
        &mut self,
        x: &[f32],
        n: usize,
        targets: &Targets<'_>,
    ) -> Result<StepReport, NnError> {
        let (d_in, d_out) = (self.model.input_dim(), self.model.output_dim());
        crate::nn::check_len("input batch", x.len(), n * d_in)?;
        self.loss.check(targets, n, d_out)?;
        if n == 0 {
            return Err(NnError::Config {
                name: "rows",
                value: "0".into(),
                why: "a step needs at least one row",
            });
        }
        if self.resident.is_none() {
            let device = self.model.device().burn()?;
            let theta = crate::nn::upload_flat(self.model.params(), &device);
            let moments = self.optimizer.upload_moments(&device);
            self.resident = Some(Resident { device, theta, moments });
        }
        let r = self.resident.as_mut().expect("uploaded above");
        let ad = r.device.clone().autodiff();
        let leaf = r.theta.clone().autodiff().require_grad();
        let (model, loss) = (&self.model, self.loss);
        let mut mean_output = 0.0;
        let mut head = |out: &[f32], dout: &mut [f32]| {
            let (l, m) = loss.eval(out, n, d_out, targets, dout);
            mean_output = m;
            l
        };
        let no_pass = || NnError::Config {
            name: "device",
            value: format!("{:?}", model.device()).to_lowercase(),
            why: "this model has no burn pass to train on a device",
        };
        let Some(out) = model.forward_burn(&leaf, x, n, &ad) else {
            let e = no_pass();
            self.resident = None;
            return Err(e);
        };
        let (loss, mut g) = crate::nn::burn_grad(&leaf, |_| out, n, d_out, &ad, &mut head)?;
        if self.l2 > 0.0 {
            g = g.add(r.theta.clone().mul_scalar(2.0 * self.l2));
        }
        // The global norm (summed on the device in f32; the host sums in f64), read back for the
        // report and the finiteness check, as the host step does before touching anything.
        let grad_norm = g.clone().mul(g.clone()).sum().sqrt().try_into_scalar::<f32>().map_err(|e| {
            NnError::File(format!("reading the gradient norm back from the device failed: {e:?}"))
        })?;
        if let Some(v) = non_finite(loss as f64, grad_norm as f64) {
            return Err(NnError::NonFinite { loss: v as f32 });
        }
        if let Some(m) = self.max_grad_norm {
            let coef = m / (grad_norm + 1e-6);
            if coef < 1.0 {
                g = g.mul_scalar(coef);
            }
        }
        r.theta = self.optimizer.step_tensor(self.learning_rate, &mut r.moments, r.theta.clone(), g);
        // The weights come back to the host after the update, so that acting is the host loop.
        let host = crate::nn::to_host(r.theta.clone())?;
        self.model.params_mut().copy_from_slice(&host);
        Ok(StepReport { loss, mean_output, grad_norm })
    }

    /// Outputs for a batch of `n` rows into `out`: while training is resident on a device, the
    /// model's burn pass on the resident parameters there (no weight upload); otherwise
    /// [`Model::predict`].
    pub fn predict(&self, x: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        let Some(r) = self.resident.as_ref().filter(|_| n > 0) else {
            return self.model.predict(x, n, out);
        };
        #[cfg(not(feature = "gpu"))]
        match *r {}
        #[cfg(feature = "gpu")]
        {
            crate::nn::check_len("input batch", x.len(), n * self.model.input_dim())?;
            match self.model.forward_burn(&r.theta, x, n, &r.device) {
                Some(y) => *out = crate::nn::to_host(y)?,
                None => self.model.predict(x, n, out)?,
            }
            Ok(())
        }
    }

    /// The loss on a batch, without a step.
    pub fn evaluate(&self, x: &[f32], n: usize, targets: &Targets<'_>) -> Result<f32, NnError> {
        let mut g = vec![0.0; self.model.params().len()];
        Ok(self.model.loss_grad(x, n, targets, self.loss, &mut g)?.loss)
    }

    /// Fit on `n` rows by minibatch epochs (see [`FitConfig`]); `on_epoch` sees each epoch.
    pub fn fit(
        &mut self,
        x: &[f32],
        n: usize,
        targets: &Targets<'_>,
        cfg: &FitConfig,
        rng: &mut Rng,
        mut on_epoch: impl FnMut(&EpochReport),
    ) -> Result<FitReport, NnError> {
        validate_fit(cfg)?;
        let d_in = self.model.input_dim();
        crate::nn::check_len("input rows", x.len(), n * d_in)?;
        self.loss.check(targets, n, self.model.output_dim())?;
        self.set_learning_rate(cfg.learning_rate)?;
        self.l2 = cfg.l2;
        let mut order: Vec<usize> = (0..n).collect();
        if cfg.shuffle {
            order.shuffle(rng);
        }
        let n_val = ((n as f64) * cfg.validation_fraction).floor() as usize;
        let (val_rows, train_rows) = order.split_at(n_val);
        let (val_rows, mut train_rows) = (val_rows.to_vec(), train_rows.to_vec());
        if train_rows.is_empty() {
            return Err(NnError::Config {
                name: "validation_fraction",
                value: cfg.validation_fraction.to_string(),
                why: "leaves no training rows",
            });
        }
        let mut val = Gathered::new(targets, d_in, n);
        if n_val > 0 {
            val.gather(x, targets, &val_rows, d_in);
        }
        let plan = EpochPlan {
            epochs: cfg.epochs,
            batch_size: cfg.batch_size,
            patience: cfg.patience,
            shuffle: if cfg.shuffle { Shuffle::AfterFirst } else { Shuffle::Never },
        };
        let mut t = RegressorEpochs {
            reg: self,
            x,
            targets,
            d_in,
            batch: Gathered::new(targets, d_in, cfg.batch_size),
            val,
            n_val,
            report: FitReport { epochs: Vec::new(), stopped_early: false, gradient_steps: 0 },
            on_epoch: &mut on_epoch,
        };
        let run = run_epochs(&mut t, &plan, &mut train_rows, rng)?;
        let mut report = t.report;
        report.stopped_early = run.stopped_early;
        Ok(report)
    }
}

/// How the rows are reordered between epochs of [`run_epochs`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shuffle {
    /// A fresh permutation before every epoch, the first included (behavior cloning).
    EveryEpoch,
    /// Before every epoch but the first (the caller shuffled once when it split off the
    /// validation rows: [`Regressor::fit`]).
    AfterFirst,
    /// Never: the rows' order is the data's.
    Never,
}

/// The epochs of a minibatch fit: how many, rows per step, early stopping, reordering.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpochPlan {
    /// Passes over the training rows.
    pub epochs: usize,
    /// Rows (or episodes) per gradient step.
    pub batch_size: usize,
    /// Stop after this many epochs without a better held-out loss.
    pub patience: Option<usize>,
    /// The reordering between epochs.
    pub shuffle: Shuffle,
}

/// One trainer inside [`run_epochs`]: behavior cloning, recurrent BC and [`Regressor::fit`] each
/// implement it on their own model, loss and optimizer.
pub trait Minibatches {
    /// The trainer's error.
    type Error;
    /// One gradient step on the training rows `rows` (batch `batch` of epoch `epoch`, both from
    /// 1). Returns the batch's loss summed over its rows and the rows' weight (their count, or
    /// their importance weights), so that the epoch's training loss is `Σ loss / Σ weight`. The
    /// step must follow [`non_finite`]: nothing is applied when the loss or the gradient is not
    /// finite, and the error names the value.
    fn step(&mut self, epoch: usize, batch: usize, rows: &[usize]) -> Result<(f64, f64), Self::Error>;
    /// After epoch `epoch`, with its training loss and the training rows in the epoch's order:
    /// report it, and return the held-out loss (`None` without a validation split).
    fn end_epoch(
        &mut self,
        epoch: usize,
        train_loss: f64,
        rows: &[usize],
    ) -> Result<Option<f64>, Self::Error>;
    /// The parameters θ (early stopping keeps a copy of the best epoch's).
    fn params(&self) -> &[f32];
    /// The parameters, to restore the best epoch's.
    fn params_mut(&mut self) -> &mut [f32];
}

/// What [`run_epochs`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpochsRun {
    /// Epochs run.
    pub epochs: usize,
    /// The epoch whose parameters the trainer ends with, when a held-out loss chose it.
    pub best_epoch: Option<usize>,
    /// Early stopping ended the fit before its last epoch.
    pub stopped_early: bool,
}

/// The one minibatch loop of the crate (behavior cloning, recurrent BC and [`Regressor::fit`]):
///
/// ```text
/// for epoch = 1..E: reorder the rows; for each batch B: θ ← step(θ, B)
///     v_epoch = held-out loss; keep θ* of the best v; stop after `patience` epochs without a better v
/// end with θ* when a held-out loss was measured (else the last θ)
/// ```
///
/// The NaN rule is [`non_finite`]'s, applied by each step before it changes anything.
pub fn run_epochs<M: Minibatches>(
    m: &mut M,
    plan: &EpochPlan,
    rows: &mut [usize],
    rng: &mut Rng,
) -> Result<EpochsRun, M::Error> {
    let mut best: Option<(f64, usize, Vec<f32>)> = None;
    let mut run = EpochsRun { epochs: 0, best_epoch: None, stopped_early: false };
    for epoch in 1..=plan.epochs {
        match plan.shuffle {
            Shuffle::EveryEpoch => rows.shuffle(rng),
            Shuffle::AfterFirst if epoch > 1 => rows.shuffle(rng),
            _ => {}
        }
        let (mut sum, mut mass) = (0.0f64, 0.0f64);
        for (b, batch) in rows.chunks(plan.batch_size).enumerate() {
            let (l, w) = m.step(epoch, b + 1, batch)?;
            sum += l;
            mass += w;
        }
        run.epochs = epoch;
        let train_loss = if mass > 0.0 { sum / mass } else { 0.0 };
        // Early stopping on the held-out loss: keep θ of the best epoch.
        if let Some(v) = m.end_epoch(epoch, train_loss, rows)? {
            if best.as_ref().is_none_or(|(b, _, _)| v < *b) {
                best = Some((v, epoch, m.params().to_vec()));
            } else if let (Some(p), Some((_, be, _))) = (plan.patience, &best) {
                if epoch - be >= p {
                    run.stopped_early = epoch < plan.epochs;
                    break;
                }
            }
        }
    }
    if let Some((_, be, params)) = best {
        run.best_epoch = Some(be);
        m.params_mut().copy_from_slice(&params);
    }
    Ok(run)
}

/// The NaN rule of every gradient step in the crate: a step is applied only when its loss and
/// its gradient's norm are finite. Returns the value to report when not (the loss if it is the
/// non-finite one, else the norm); the trainer then stops with its parameters as they were.
pub fn non_finite(loss: f64, grad_norm: f64) -> Option<f64> {
    if !loss.is_finite() {
        Some(loss)
    } else if !grad_norm.is_finite() {
        Some(grad_norm)
    } else {
        None
    }
}

/// [`Regressor::fit`] as a [`Minibatches`] trainer.
struct RegressorEpochs<'a, 'b, M: Model, F: FnMut(&EpochReport)> {
    reg: &'a mut Regressor<M>,
    x: &'a [f32],
    targets: &'a Targets<'b>,
    d_in: usize,
    batch: Gathered,
    val: Gathered,
    n_val: usize,
    report: FitReport,
    on_epoch: F,
}

impl<M: Model, F: FnMut(&EpochReport)> Minibatches for RegressorEpochs<'_, '_, M, F> {
    type Error = NnError;
    fn step(&mut self, _epoch: usize, _batch: usize, rows: &[usize]) -> Result<(f64, f64), NnError> {
        self.batch.gather(self.x, self.targets, rows, self.d_in);
        let s = self.reg.train_step(&self.batch.x, rows.len(), &self.batch.targets())?;
        self.report.gradient_steps += 1;
        Ok((s.loss as f64 * rows.len() as f64, rows.len() as f64))
    }
    fn end_epoch(&mut self, epoch: usize, train_loss: f64, _rows: &[usize]) -> Result<Option<f64>, NnError> {
        let validation_loss = if self.n_val > 0 {
            Some(self.reg.evaluate(&self.val.x, self.n_val, &self.val.targets())?)
        } else {
            None
        };
        let e = EpochReport { epoch, train_loss: train_loss as f32, validation_loss };
        (self.on_epoch)(&e);
        self.report.epochs.push(e);
        Ok(validation_loss.map(f64::from))
    }
    fn params(&self) -> &[f32] {
        self.reg.model().params()
    }
    fn params_mut(&mut self) -> &mut [f32] {
        self.reg.model_mut().params_mut()
    }
}

fn check_lr(lr: f32) -> Result<(), NnError> {
    if lr > 0.0 && lr.is_finite() {
        Ok(())
    } else {
        Err(NnError::Config {
            name: "learning_rate",
            value: lr.to_string(),
            why: "must be positive and finite",
        })
    }
}

fn validate_fit(cfg: &FitConfig) -> Result<(), NnError> {
    if cfg.batch_size == 0 {
        return Err(NnError::Config { name: "batch_size", value: "0".into(), why: "must be at least 1" });
    }
    if !(0.0..1.0).contains(&cfg.validation_fraction) {
        return Err(NnError::Config {
            name: "validation_fraction",
            value: cfg.validation_fraction.to_string(),
            why: "must be in [0, 1)",
        });
    }
    if cfg.patience.is_some() && cfg.validation_fraction == 0.0 {
        return Err(NnError::Config {
            name: "patience",
            value: format!("{:?}", cfg.patience),
            why: "early stopping needs validation_fraction > 0",
        });
    }
    if !(cfg.l2 >= 0.0) {
        return Err(NnError::Config { name: "l2", value: cfg.l2.to_string(), why: "must be >= 0" });
    }
    Ok(())
}

/// Rows gathered into contiguous buffers (allocated once per fit, reused per batch).
struct Gathered {
    x: Vec<f32>,
    classes: Vec<usize>,
    values: Vec<f32>,
    kind: u8,
}

impl Gathered {
    fn new(t: &Targets<'_>, d_in: usize, rows: usize) -> Self {
        let kind = match t {
            Targets::Values(_) => 1,
            Targets::Selected { .. } => 2,
            Targets::Classes(_) => 3,
        };
        Self {
            x: Vec::with_capacity(rows * d_in),
            classes: Vec::with_capacity(rows),
            values: Vec::new(),
            kind,
        }
    }
    fn gather(&mut self, x: &[f32], t: &Targets<'_>, rows: &[usize], d_in: usize) {
        self.x.clear();
        self.classes.clear();
        self.values.clear();
        for &r in rows {
            self.x.extend_from_slice(&x[r * d_in..(r + 1) * d_in]);
        }
        match t {
            Targets::Values(v) => {
                let n = x.len() / d_in.max(1);
                let w = v.len() / n.max(1);
                for &r in rows {
                    self.values.extend_from_slice(&v[r * w..(r + 1) * w]);
                }
            }
            Targets::Selected { index, value } => {
                self.classes.extend(rows.iter().map(|&r| index[r]));
                self.values.extend(rows.iter().map(|&r| value[r]));
            }
            Targets::Classes(c) => self.classes.extend(rows.iter().map(|&r| c[r])),
        }
    }
    fn targets(&self) -> Targets<'_> {
        match self.kind {
            1 => Targets::Values(&self.values),
            3 => Targets::Classes(&self.classes),
            _ => Targets::Selected { index: &self.classes, value: &self.values },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A trainer whose parameter is the epoch number and whose held-out losses are given.
    struct Scripted {
        theta: Vec<f32>,
        val: Vec<Option<f64>>,
        steps: Vec<(usize, usize, Vec<usize>)>,
    }

    impl Minibatches for Scripted {
        type Error = String;
        fn step(&mut self, epoch: usize, batch: usize, rows: &[usize]) -> Result<(f64, f64), String> {
            self.theta[0] = epoch as f32;
            self.steps.push((epoch, batch, rows.to_vec()));
            Ok((rows.len() as f64 * 2.0, rows.len() as f64))
        }
        fn end_epoch(&mut self, epoch: usize, train_loss: f64, _rows: &[usize]) -> Result<Option<f64>, String> {
            assert_eq!(train_loss, 2.0);
            Ok(self.val[epoch - 1])
        }
        fn params(&self) -> &[f32] {
            &self.theta
        }
        fn params_mut(&mut self) -> &mut [f32] {
            &mut self.theta
        }
    }

    #[test]
    fn run_epochs_keeps_the_best_epoch_and_stops_after_patience() {
        // Held-out losses 5, 3, 4, 4, 1: with patience 2 the loop stops after epoch 4 (two
        // epochs without beating epoch 2's 3) and ends with epoch 2's parameters.
        let val = [5.0, 3.0, 4.0, 4.0, 1.0].map(Some).to_vec();
        let mut t = Scripted { theta: vec![0.0], val, steps: Vec::new() };
        let plan = EpochPlan { epochs: 5, batch_size: 2, patience: Some(2), shuffle: Shuffle::Never };
        let mut rows = vec![0, 1, 2, 3, 4];
        let run = run_epochs(&mut t, &plan, &mut rows, &mut crate::rng::split(0, "t")).unwrap();
        assert_eq!(run, EpochsRun { epochs: 4, best_epoch: Some(2), stopped_early: true });
        assert_eq!(t.theta, vec![2.0]);
        // Batches of 2, 2 and 1 rows in the data's order, numbered from 1.
        assert_eq!(t.steps[..3], [(1, 1, vec![0, 1]), (1, 2, vec![2, 3]), (1, 3, vec![4])]);
        // Without a held-out loss the last parameters stay and every epoch runs.
        let mut t = Scripted { theta: vec![0.0], val: vec![None; 5], steps: Vec::new() };
        let run = run_epochs(&mut t, &plan, &mut rows, &mut crate::rng::split(0, "t")).unwrap();
        assert_eq!(run, EpochsRun { epochs: 5, best_epoch: None, stopped_early: false });
        assert_eq!(t.theta, vec![5.0]);
        // Patience reached on the last epoch is not an early stop, and the best epoch is kept.
        let val = [2.0, 3.0, 3.0].map(Some).to_vec();
        let mut t = Scripted { theta: vec![0.0], val, steps: Vec::new() };
        let plan = EpochPlan { epochs: 3, batch_size: 5, patience: Some(2), shuffle: Shuffle::EveryEpoch };
        let run = run_epochs(&mut t, &plan, &mut rows, &mut crate::rng::split(0, "t")).unwrap();
        assert_eq!(run, EpochsRun { epochs: 3, best_epoch: Some(1), stopped_early: false });
        assert_eq!(t.theta, vec![1.0]);
    }

    #[test]
    fn the_nan_rule_names_the_loss_before_the_norm() {
        assert_eq!(non_finite(1.0, 2.0), None);
        assert!(non_finite(f64::NAN, 2.0).unwrap().is_nan());
        assert_eq!(non_finite(f64::INFINITY, f64::NAN), Some(f64::INFINITY));
        assert_eq!(non_finite(1.0, f64::NEG_INFINITY), Some(f64::NEG_INFINITY));
    }
    use crate::nn::{Activation, LinearModel, Mlp, MlpSpec};

    /// The resident device path against the host passes, on burn's CPU backend (feature `gpu`).
    #[cfg(feature = "gpu")]
    mod resident {
        use super::*;
        use crate::nn::{Cnn, CnnSpec, ConvLayerSpec};

        /// A DQN-like regression batch: `n` rows of width `d`, one selected output of `k` per row.
        fn q_batch(n: usize, d: usize, k: usize, salt: usize) -> (Vec<f32>, Vec<usize>, Vec<f32>) {
            let x = (0..n * d).map(|i| (((i * 7919 + salt * 104_729) % 257) as f32 / 128.0) - 1.0).collect();
            let a = (0..n).map(|i| (i * 31 + salt) % k).collect();
            let y = (0..n).map(|i| (((i * 13 + salt * 7) % 29) as f32 / 7.0) - 2.0).collect();
            (x, a, y)
        }

        fn close(a: &[f32], b: &[f32], tol: f32) -> Result<(), String> {
            for (j, (u, v)) in a.iter().zip(b).enumerate() {
                if (u - v).abs() > tol * (1.0 + u.abs()) {
                    return Err(format!("θ{j}: host {u}, resident {v}"));
                }
            }
            Ok(())
        }

        /// Two regressors on the same model, one on the host passes and one resident on burn's CPU
        /// backend, take the same `steps` steps; the parameters, the losses and the optimizer state
        /// must agree. The gradients differ only in summation order (autodiff against the fused
        /// host pass), so the trajectories agree to 2e-3 relative after 40 Adam steps (the host pass
        /// is tested against burn's gradient in `mlp.rs`/`cnn.rs`; here the loop around it is).
        fn resident_agrees_with_host<M: Model + Clone>(model: M, loss: Loss, cfg: OptimizerConfig, l2: f32) {
            let (d, k) = (model.input_dim(), model.output_dim());
            let mut host = Regressor::new(model.clone(), loss, cfg.clone(), 3e-3).unwrap();
            let mut dev = Regressor::new(model, loss, cfg.clone(), 3e-3).unwrap();
            dev.train_through_burn(true).unwrap();
            for r in [&mut host, &mut dev] {
                r.set_max_grad_norm(Some(1.0)).unwrap();
                r.l2 = l2;
            }
            for step in 0..40 {
                let (x, a, y) = q_batch(16, d, k, step);
                let t = Targets::Selected { index: &a, value: &y };
                let h = host.train_step(&x, 16, &t).unwrap();
                let g = dev.train_step(&x, 16, &t).unwrap();
                assert!(dev.is_resident(), "{cfg:?}: the resident path did not keep its copy");
                assert!(
                    (h.loss - g.loss).abs() <= 2e-3 * (1.0 + h.loss.abs()),
                    "{cfg:?} step {step}: loss {} vs {}",
                    h.loss,
                    g.loss
                );
                assert!(
                    (h.grad_norm - g.grad_norm).abs() <= 2e-3 * (1.0 + h.grad_norm),
                    "{cfg:?} step {step}: norm"
                );
                if step == 19 {
                    // Reloading the weights ends the residency; the moments come back to the host and
                    // the next step uploads both again.
                    let p = dev.model().params().to_vec();
                    dev.model_mut().params_mut().copy_from_slice(&p);
                    assert!(!dev.is_resident());
                }
            }
            close(host.model().params(), dev.model().params(), 2e-3)
                .unwrap_or_else(|e| panic!("{cfg:?}: {e}"));
            let (sh, sd) = (host.optimizer_state().unwrap(), dev.optimizer_state().unwrap());
            assert_eq!(sh.step, sd.step);
            for (a, b) in [(&sh.m, &sd.m), (&sh.v, &sd.v), (&sh.g, &sd.g)] {
                assert_eq!(a.len(), b.len(), "{cfg:?}");
                let scale = a.iter().fold(0.0f32, |s, x| s.max(x.abs())).max(1e-12);
                for (u, v) in a.iter().zip(b.iter()) {
                    assert!((u - v).abs() <= 5e-3 * scale, "{cfg:?}: moment {u} vs {v} (scale {scale})");
                }
            }
            // Moving the model off the device path leaves the moments on the host.
            dev.train_through_burn(false).unwrap();
            assert!(!dev.is_resident());
            assert_eq!(dev.optimizer_state().unwrap(), sd);
        }

        #[test]
        fn resident_mlp_training_agrees_with_the_host_passes() {
            let spec = MlpSpec { input: 4, hidden: vec![32, 32], output: 3, activation: Activation::Relu };
            let mlp = Mlp::new(spec, &mut crate::rng::split(0, "resident")).unwrap();
            for cfg in crate::nn::every_kind() {
                resident_agrees_with_host(mlp.clone(), Loss::Huber, cfg, 0.0);
            }
            resident_agrees_with_host(mlp, Loss::Mse, OptimizerConfig::adam(), 1e-3);
        }

        #[test]
        fn resident_cnn_training_agrees_with_the_host_passes() {
            let conv =
                |channels, stride, pool| ConvLayerSpec { channels, kernel: 3, stride, padding: 1, pool };
            let spec = CnnSpec {
                image: [2, 9, 9],
                conv: vec![conv(4, 1, 2), conv(6, 2, 0)],
                vector: 3,
                hidden: vec![16],
                output: 2,
                activation: Activation::Tanh,
            };
            let cnn = Cnn::new(spec, &mut crate::rng::split(1, "resident")).unwrap();
            resident_agrees_with_host(cnn, Loss::Huber, OptimizerConfig::adam(), 0.0);
        }

        /// A model without a burn pass cannot be trained resident: an error naming the device, not
        /// a panic; a NaN target stops the step with the parameters unchanged, as on the host.
        #[test]
        fn resident_errors_leave_the_parameters_alone() {
            let mut reg =
                Regressor::new(LinearModel::zeros(2, 1).unwrap(), Loss::Mse, OptimizerConfig::adam(), 0.1)
                    .unwrap();
            reg.train_through_burn(true).unwrap();
            let e = reg.train_step(&[1.0, 2.0], 1, &Targets::Values(&[1.0])).unwrap_err().to_string();
            assert!(e.contains("device") && e.contains("burn pass"), "{e}");
            assert!(!reg.is_resident());
            let spec = MlpSpec { input: 2, hidden: vec![8], output: 1, activation: Activation::Tanh };
            let mut reg = Regressor::new(
                Mlp::new(spec, &mut crate::rng::split(2, "r")).unwrap(),
                Loss::Mse,
                OptimizerConfig::adam(),
                0.1,
            )
            .unwrap();
            reg.train_through_burn(true).unwrap();
            reg.train_step(&[1.0, 2.0], 1, &Targets::Values(&[1.0])).unwrap();
            let before = reg.model().params().to_vec();
            let e = reg.train_step(&[1.0, 2.0], 1, &Targets::Values(&[f32::NAN])).unwrap_err();
            assert!(matches!(e, NnError::NonFinite { .. }), "{e}");
            assert_eq!(reg.model().params(), &before[..]);
            assert_eq!(reg.optimizer_state().unwrap().step, 1);
        }
    }

    #[test]
    fn linear_regression_recovers_the_coefficients() {
        // y = 2 x0 − x1 + 0.5, exactly representable.
        let mut rng = crate::rng::split(0, "data");
        let xs: Vec<f32> = (0..400).map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0).collect();
        let ys: Vec<f32> = xs.chunks(2).map(|p| 2.0 * p[0] - p[1] + 0.5).collect();
        let mut reg =
            Regressor::new(LinearModel::zeros(2, 1).unwrap(), Loss::Mse, OptimizerConfig::adam(), 0.05)
                .unwrap();
        let cfg = FitConfig { epochs: 200, batch_size: 50, learning_rate: 0.05, ..FitConfig::default() };
        reg.fit(&xs, 200, &Targets::Values(&ys), &cfg, &mut rng, |_| {}).unwrap();
        let p = reg.model().params();
        assert!((p[0] - 2.0).abs() < 1e-2 && (p[1] + 1.0).abs() < 1e-2 && (p[2] - 0.5).abs() < 1e-2, "{p:?}");
    }

    #[test]
    fn mlp_learns_xor_with_validation_reports() {
        let mut rng = crate::rng::split(3, "init");
        let spec = MlpSpec { input: 2, hidden: vec![16], output: 1, activation: Activation::Tanh };
        let mut reg =
            Regressor::new(Mlp::new(spec, &mut rng).unwrap(), Loss::Mse, OptimizerConfig::adam(), 1e-2)
                .unwrap();
        let mut x = Vec::new();
        let mut c = Vec::new();
        for i in 0..200 {
            let (a, b) = ((i % 2) as f32, ((i / 2) % 2) as f32);
            x.extend([a, b]);
            c.push(((a as usize) ^ (b as usize)) as f32);
        }
        let cfg = FitConfig {
            epochs: 60,
            batch_size: 20,
            learning_rate: 1e-2,
            validation_fraction: 0.2,
            ..FitConfig::default()
        };
        let mut seen = 0;
        let r = reg
            .fit(&x, 200, &Targets::Values(&c), &cfg, &mut rng, |e| {
                seen += 1;
                assert!(e.validation_loss.is_some());
            })
            .unwrap();
        assert_eq!(seen, 60);
        assert!(r.epochs.last().unwrap().validation_loss.unwrap() < 0.05, "{:?}", r.epochs.last());
    }

    #[test]
    fn bad_fit_settings_are_errors() {
        let mut reg =
            Regressor::new(LinearModel::zeros(1, 1).unwrap(), Loss::Mse, OptimizerConfig::adam(), 0.1)
                .unwrap();
        let mut rng = crate::rng::split(0, "x");
        let cfg = FitConfig { patience: Some(2), ..FitConfig::default() };
        let e = reg.fit(&[1.0], 1, &Targets::Values(&[1.0]), &cfg, &mut rng, |_| {}).unwrap_err();
        assert!(e.to_string().contains("patience"), "{e}");
        assert!(Regressor::new(LinearModel::zeros(1, 1).unwrap(), Loss::Mse, OptimizerConfig::adam(), -1.0)
            .is_err());
    }

    #[test]
    fn nan_loss_leaves_parameters_unchanged() {
        let mut reg =
            Regressor::new(LinearModel::zeros(1, 1).unwrap(), Loss::Mse, OptimizerConfig::adam(), 0.1)
                .unwrap();
        let before = reg.model().params().to_vec();
        let e = reg.train_step(&[1.0], 1, &Targets::Values(&[f32::NAN])).unwrap_err();
        assert!(matches!(e, NnError::NonFinite { .. }));
        assert_eq!(reg.model().params(), &before[..]);
    }
}
