//! Polynomial features (Sutton & Barto 2018, §9.5.1) over the observation scaled into `[0,1]^d`.
//!
//! Degree n gives **all monomials of total degree ≤ n**, `φ_e(s) = Π_i s_i^{e_i}` with
//! `Σ_i e_i ≤ n`: `C(n+d, d)` features, the constant 1 first. The exponent vectors `e` are ordered
//! as Python's `itertools.product(range(n+1), repeat=d)` filtered to total degree ≤ n (the first
//! dimension varies slowest). (S&B's eq. 9.17 uses per-dimension degree ≤ n, `(n+1)^d` features;
//! the total-degree family grows far more slowly with d and spans the same polynomials of degree
//! ≤ n.)

use super::{checked_pow, FeatureBuf, FeatureVec, Features, Scaling, MAX_DENSE_FEATURES};
use crate::value::ApproxError;

/// All monomials of total degree ≤ n (see the module docs).
#[derive(Clone, Debug)]
pub struct Polynomial {
    scaling: Scaling,
    degree: usize,
    /// exponents, `dim × d`, row-major
    exponents: Vec<i32>,
}

impl Polynomial {
    /// Degree `degree` over `scaling.dim()` inputs.
    ///
    /// ```
    /// use mimic::value::{Features, Polynomial, Scaling};
    /// let p = Polynomial::new(Scaling::new(vec![0.0; 2], vec![1.0; 2]).unwrap(), 2).unwrap();
    /// assert_eq!(p.dim(), 6); // 1, y, y², x, xy, x²
    /// ```
    pub fn new(scaling: Scaling, degree: usize) -> Result<Self, ApproxError> {
        let d = scaling.dim();
        if degree > i32::MAX as usize {
            return Err(ApproxError::Config(format!("poly:{degree} is too large a degree")));
        }
        // Enumerate {0..n}^d in product order, keep total degree ≤ n. Guard the enumeration size.
        let total = checked_pow(
            degree + 1,
            d,
            MAX_DENSE_FEATURES * 16,
            &format!("poly:{degree} over {d} dimensions"),
        )?;
        let mut exponents = Vec::new();
        let mut e = vec![0usize; d];
        for k in 0..total {
            let mut rest = k;
            for i in (0..d).rev() {
                e[i] = rest % (degree + 1);
                rest /= degree + 1;
            }
            if e.iter().sum::<usize>() <= degree {
                exponents.extend(e.iter().map(|&x| x as i32));
            }
        }
        if exponents.len() / d > MAX_DENSE_FEATURES {
            return Err(ApproxError::Config(format!(
                "poly:{degree} over {d} dimensions would have more than {MAX_DENSE_FEATURES} features"
            )));
        }
        Ok(Self { scaling, degree, exponents })
    }

    /// The exponent vector of feature `k`.
    pub fn exponents(&self, k: usize) -> &[i32] {
        let d = self.scaling.dim();
        &self.exponents[k * d..(k + 1) * d]
    }
}

impl Features for Polynomial {
    fn dim(&self) -> usize {
        self.exponents.len() / self.scaling.dim()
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
        for (k, out) in buf.dense.iter_mut().enumerate() {
            let e = &self.exponents[k * d..(k + 1) * d];
            // φ_e(s) = Π_i s_i^{e_i}
            *out = e.iter().zip(s).map(|(&ei, &si)| si.powi(ei)).product();
        }
        Ok(FeatureVec::Dense(&buf.dense))
    }
    fn spec(&self) -> String {
        format!("poly:{}", self.degree)
    }
}
