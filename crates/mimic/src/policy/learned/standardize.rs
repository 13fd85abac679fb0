//! Observation features of a learned policy: one-hot for `Discrete(n)` observations, per-coordinate
//! standardisation `(s − μ) / σ` for `Box` ones, fitted on the training data, and the refit that
//! re-expresses the first layer so that the function does not change (DAgger's warm start).

use serde::{Deserialize, Serialize};

use super::*;
use crate::env::Space;
use crate::nn::one_hot;
use crate::nn::Loss;

/// How observations become network inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) enum Features {
    /// `Discrete(n)` observation → one-hot of length n.
    OneHot(usize),
    /// `(s − mean) · inv_std`, per coordinate.
    Standardize { mean: Vec<f32>, inv_std: Vec<f32> },
}

impl Features {
    pub(super) fn width(&self) -> usize {
        match self {
            Features::OneHot(n) => *n,
            Features::Standardize { mean, .. } => mean.len(),
        }
    }
    /// Encode one observation (the acting path: an index outside the one-hot rule gives zeros;
    /// batches are checked by [`LearnedPolicy::check_batch`]).
    pub(super) fn encode(&self, obs: &[f32], out: &mut [f32]) {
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

impl LearnedPolicy {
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
    /// use mimic::policy::{LearnedPolicy, Loss, PolicyClass};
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
}
