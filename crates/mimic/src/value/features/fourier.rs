//! The Fourier basis (Konidaris, Osentoski & Thomas 2011, "Value Function Approximation in
//! Reinforcement Learning Using the Fourier Basis"; Sutton & Barto 2018 §9.5.2).
//!
//! For an observation scaled into the unit box, `s ∈ [0,1]^d`, the order-n basis has one feature
//! per coefficient vector `c ∈ {0, ..., n}^d`:
//!
//! ```text
//! φ_c(s) = cos(π cᵀs),      (n+1)^d features
//! ```
//!
//! ordered as Python's `itertools.product(range(n+1), repeat=d)` (the first dimension varies
//! slowest), so feature 0 is `c = 0`, the constant 1. The paper's per-feature step sizes
//! `α_i = α / ‖c_i‖₂` (and `α` for `c = 0`) are available as [`Features::step_scales`] when built
//! with `scaled_step = true`.

use super::{checked_pow, FeatureBuf, FeatureVec, Features, Scaling, MAX_DENSE_FEATURES};
use crate::value::ApproxError;

/// The order-n Fourier cosine basis over a scaled Box (see the module docs).
#[derive(Clone, Debug)]
pub struct Fourier {
    scaling: Scaling,
    order: usize,
    /// `(n+1)^d × d` coefficients, row-major.
    coeffs: Vec<f64>,
    scales: Option<Vec<f64>>,
}

impl Fourier {
    /// Order `order` over `scaling.dim()` inputs; errors past [`MAX_DENSE_FEATURES`] features.
    ///
    /// ```
    /// use mimic::value::{FeatureBuf, FeatureVec, Features, Fourier, Scaling};
    /// let f = Fourier::new(Scaling::new(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap(), 1, false).unwrap();
    /// assert_eq!(f.dim(), 4);
    /// let mut buf = FeatureBuf::new();
    /// let FeatureVec::Dense(x) = f.eval(&[0.5, 0.0], &mut buf).unwrap() else { unreachable!() };
    /// // c = (0,0), (0,1), (1,0), (1,1): cos 0, cos 0, cos(π/2), cos(π/2)
    /// assert_eq!(x[0], 1.0);
    /// assert_eq!(x[1], 1.0);
    /// assert!(x[2].abs() < 1e-15 && x[3].abs() < 1e-15);
    /// ```
    pub fn new(scaling: Scaling, order: usize, scaled_step: bool) -> Result<Self, ApproxError> {
        let d = scaling.dim();
        let n =
            checked_pow(order + 1, d, MAX_DENSE_FEATURES, &format!("fourier:{order} over {d} dimensions"))?;
        let mut coeffs = vec![0.0; n * d];
        for k in 0..n {
            // digits of k in base (order+1), most significant first = dimension 0
            let mut rest = k;
            for i in (0..d).rev() {
                coeffs[k * d + i] = (rest % (order + 1)) as f64;
                rest /= order + 1;
            }
        }
        let scales = scaled_step.then(|| {
            (0..n)
                .map(|k| {
                    let norm = coeffs[k * d..(k + 1) * d].iter().map(|c| c * c).sum::<f64>().sqrt();
                    if norm == 0.0 {
                        1.0
                    } else {
                        1.0 / norm
                    }
                })
                .collect()
        });
        Ok(Self { scaling, order, coeffs, scales })
    }

    /// The coefficient vector `c` of feature `k`.
    pub fn coefficients(&self, k: usize) -> &[f64] {
        let d = self.scaling.dim();
        &self.coeffs[k * d..(k + 1) * d]
    }
}

impl Features for Fourier {
    fn dim(&self) -> usize {
        self.coeffs.len() / self.scaling.dim()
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
        let n = self.dim();
        buf.dense.resize(n, 0.0);
        let s = &buf.scaled;
        for (k, out) in buf.dense.iter_mut().enumerate() {
            let c = &self.coeffs[k * d..(k + 1) * d];
            let dot: f64 = c.iter().zip(s).map(|(ci, si)| ci * si).sum();
            // φ_c(s) = cos(π cᵀs)
            *out = (std::f64::consts::PI * dot).cos();
        }
        Ok(FeatureVec::Dense(&buf.dense))
    }
    fn step_scales(&self) -> Option<&[f64]> {
        self.scales.as_deref()
    }
    fn spec(&self) -> String {
        format!("fourier:{}{}", self.order, if self.scales.is_some() { ":scaled" } else { "" })
    }
}
