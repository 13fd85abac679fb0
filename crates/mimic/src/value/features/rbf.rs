//! Gaussian radial basis functions (Sutton & Barto 2018, §9.5.5) on a grid over the observation
//! scaled into `[0,1]^d`.
//!
//! N centres per dimension at `0, 1/(N−1), ..., 1` make `N^d` centres `c` (ordered as
//! `itertools.product`, first dimension slowest), and
//!
//! ```text
//! φ_c(s) = exp(−‖s − c‖² / (2σ²))
//! ```
//!
//! with σ, in scaled units, defaulting to the grid spacing `1/(N−1)`. With normalisation the
//! features are divided by their sum (a partition of unity; all zeros stay zeros).

use super::{checked_pow, FeatureBuf, FeatureVec, Features, Scaling, MAX_DENSE_FEATURES};
use crate::value::ApproxError;

/// Gaussian RBFs on an N-per-dimension grid (see the module docs).
#[derive(Clone, Debug)]
pub struct Rbf {
    scaling: Scaling,
    per_dim: usize,
    sigma: f64,
    sigma_given: bool,
    normalize: bool,
    /// `N^d × d` centres, row-major
    centres: Vec<f64>,
}

impl Rbf {
    /// `per_dim >= 2` centres per dimension; `sigma` (> 0, scaled units) defaults to `1/(N−1)`.
    ///
    /// ```
    /// use mimic::value::{FeatureBuf, FeatureVec, Features, Rbf, Scaling};
    /// let r = Rbf::new(Scaling::new(vec![0.0], vec![1.0]).unwrap(), 3, None, false).unwrap();
    /// let mut buf = FeatureBuf::new();
    /// let FeatureVec::Dense(x) = r.eval(&[0.5], &mut buf).unwrap() else { unreachable!() };
    /// // centres 0, 0.5, 1 with σ = 0.5: exp(−0.25/0.5) = e^{-1/2}, 1, e^{-1/2}
    /// assert!((x[0] - (-0.5f64).exp()).abs() < 1e-15 && x[1] == 1.0);
    /// ```
    pub fn new(
        scaling: Scaling,
        per_dim: usize,
        sigma: Option<f64>,
        normalize: bool,
    ) -> Result<Self, ApproxError> {
        if per_dim < 2 {
            return Err(ApproxError::Config(format!(
                "rbf needs at least 2 centres per dimension, got {per_dim}"
            )));
        }
        if let Some(s) = sigma {
            if !(s.is_finite() && s > 0.0) {
                return Err(ApproxError::Config(format!("rbf sigma must be a positive number, got {s}")));
            }
        }
        let d = scaling.dim();
        let n = checked_pow(per_dim, d, MAX_DENSE_FEATURES, &format!("rbf:{per_dim} over {d} dimensions"))?;
        let spacing = 1.0 / (per_dim - 1) as f64;
        let mut centres = vec![0.0; n * d];
        for k in 0..n {
            let mut rest = k;
            for i in (0..d).rev() {
                centres[k * d + i] = (rest % per_dim) as f64 * spacing;
                rest /= per_dim;
            }
        }
        Ok(Self {
            scaling,
            per_dim,
            sigma: sigma.unwrap_or(spacing),
            sigma_given: sigma.is_some(),
            normalize,
            centres,
        })
    }

    /// The width σ in scaled units.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl Features for Rbf {
    fn dim(&self) -> usize {
        self.centres.len() / self.scaling.dim()
    }
    fn obs_dim(&self) -> usize {
        self.scaling.dim()
    }
    fn is_sparse(&self) -> bool {
        false
    }
    fn eval<'b>(&self, obs: &[f32], buf: &'b mut FeatureBuf) -> Result<FeatureVec<'b>, ApproxError> {
        self.scaling.scale_into(obs, &mut buf.scaled)?;
        let d = self.scaling.dim();
        buf.dense.resize(self.dim(), 0.0);
        let s = &buf.scaled;
        let inv = 1.0 / (2.0 * self.sigma * self.sigma);
        let mut total = 0.0;
        for (k, out) in buf.dense.iter_mut().enumerate() {
            let c = &self.centres[k * d..(k + 1) * d];
            let dist2: f64 = c.iter().zip(s).map(|(ci, si)| (si - ci) * (si - ci)).sum();
            // φ_c(s) = exp(−‖s − c‖² / (2σ²))
            *out = (-dist2 * inv).exp();
            total += *out;
        }
        if self.normalize && total > 0.0 {
            for x in buf.dense.iter_mut() {
                *x /= total;
            }
        }
        Ok(FeatureVec::Dense(&buf.dense))
    }
    fn spec(&self) -> String {
        let mut s = format!("rbf:{}", self.per_dim);
        if self.sigma_given {
            s.push_str(&format!(":sigma={}", self.sigma));
        }
        if self.normalize {
            s.push_str(":norm");
        }
        s
    }
}
