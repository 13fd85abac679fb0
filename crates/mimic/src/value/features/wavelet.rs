//! Haar wavelet features at chosen levels, per dimension or as tensor products (Haar 1910;
//! Mallat 1989's multiresolution analysis), beside the Fourier basis.
//!
//! On the observation scaled into the unit box, the one-dimensional Haar basis of `L` levels is
//! the scaling function and the wavelets of levels `0..L`,
//!
//! ```text
//! φ(x) = 1,     ψ_{j,k}(x) = 2^{j/2} ψ(2^j x − k),   ψ = +1 on [0, ½), −1 on [½, 1), 0 elsewhere
//! ```
//!
//! for `k = 0..2^j`: `2^L` functions, orthonormal in L²[0, 1], spanning exactly the functions
//! constant on the `2^L` cells `[i 2^{−L}, (i+1) 2^{−L})` (`x = 1` belongs to the last cell).
//! Feature `0` is φ, feature `2^j + k` is `ψ_{j,k}`.
//!
//! - `haar:L` is the **tensor product** over the `d` dimensions: `(2^L)^d` features
//!   `Π_i b_{c_i}(s_i)`, ordered as [`Fourier`](super::Fourier)'s coefficients (dimension 0 varies
//!   slowest); they are orthonormal on the unit box and represent every function constant on the
//!   `2^L × … × 2^L` grid of cells exactly.
//! - `haar:L:additive` keeps **each dimension's** wavelets on their own: the constant plus
//!   `d (2^L − 1)` features `ψ_{j,k}(s_i)` (dimension 0's first), the additive model
//!   `f_0 + Σ_i f_i(s_i)` with each `f_i` piecewise constant.

use super::{checked_pow, FeatureBuf, FeatureVec, Features, Scaling, MAX_DENSE_FEATURES};
use crate::value::ApproxError;

/// Most levels: 2^12 = 4,096 cells per dimension.
pub const MAX_LEVELS: usize = 12;

/// Haar wavelet features (see the module docs).
#[derive(Clone, Debug)]
pub struct Haar {
    scaling: Scaling,
    levels: usize,
    tensor: bool,
    dim: usize,
}

/// The `2^levels` one-dimensional basis values at `x ∈ [0, 1]` into `out`.
fn basis_1d(x: f64, levels: usize, out: &mut [f64]) {
    let cells = 1usize << levels;
    let cell = ((x * cells as f64) as usize).min(cells - 1);
    out.fill(0.0);
    out[0] = 1.0;
    for j in 0..levels {
        // At level j, x lies in wavelet k = cell >> (levels − j), left half if the next bit is 0.
        let k = cell >> (levels - j);
        let right = (cell >> (levels - j - 1)) & 1 == 1;
        let amp = (2.0f64).powf(j as f64 / 2.0);
        out[(1 << j) + k] = if right { -amp } else { amp };
    }
}

impl Haar {
    /// `levels` levels (0..=12) over `scaling.dim()` inputs, tensor product or additive; errors
    /// past [`MAX_DENSE_FEATURES`] features.
    ///
    /// ```
    /// use mimic::value::{FeatureBuf, FeatureVec, Features, Haar, Scaling};
    /// let h = Haar::new(Scaling::new(vec![0.0], vec![1.0]).unwrap(), 1, true).unwrap();
    /// let mut buf = FeatureBuf::new();
    /// let FeatureVec::Dense(x) = h.eval(&[0.25], &mut buf).unwrap() else { unreachable!() };
    /// assert_eq!(x, &[1.0, 1.0]); // φ, and ψ's left half
    /// let FeatureVec::Dense(x) = h.eval(&[0.75], &mut buf).unwrap() else { unreachable!() };
    /// assert_eq!(x, &[1.0, -1.0]);
    /// ```
    pub fn new(scaling: Scaling, levels: usize, tensor: bool) -> Result<Self, ApproxError> {
        if levels > MAX_LEVELS {
            return Err(ApproxError::Bounds(format!("haar:{levels}: at most {MAX_LEVELS} levels")));
        }
        let d = scaling.dim();
        let per = 1usize << levels;
        let dim = if tensor {
            checked_pow(per, d, MAX_DENSE_FEATURES, &format!("haar:{levels} over {d} dimensions"))?
        } else {
            1 + d * (per - 1)
        };
        Ok(Self { scaling, levels, tensor, dim })
    }
}

impl Features for Haar {
    fn dim(&self) -> usize {
        self.dim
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
        let per = 1usize << self.levels;
        let mut one = [0.0f64; 1 << MAX_LEVELS];
        buf.dense.resize(self.dim, 0.0);
        if self.tensor {
            // Outer products, dimension 0 slowest: out has per^i entries after dimension i.
            buf.dense[0] = 1.0;
            let mut len = 1;
            for i in 0..d {
                basis_1d(buf.scaled[i], self.levels, &mut one[..per]);
                for a in (0..len).rev() {
                    let v = buf.dense[a];
                    for (b, &o) in one[..per].iter().enumerate() {
                        buf.dense[a * per + b] = v * o;
                    }
                }
                len *= per;
            }
        } else {
            buf.dense[0] = 1.0;
            for i in 0..d {
                basis_1d(buf.scaled[i], self.levels, &mut one[..per]);
                buf.dense[1 + i * (per - 1)..1 + (i + 1) * (per - 1)].copy_from_slice(&one[1..per]);
            }
        }
        Ok(FeatureVec::Dense(&buf.dense))
    }
    fn spec(&self) -> String {
        format!("haar:{}{}", self.levels, if self.tensor { "" } else { ":additive" })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn features(h: &Haar, x: &[f32]) -> Vec<f64> {
        let mut buf = FeatureBuf::new();
        match h.eval(x, &mut buf).unwrap() {
            FeatureVec::Dense(v) => v.to_vec(),
            FeatureVec::Sparse(_) => unreachable!(),
        }
    }

    #[test]
    fn the_tensor_basis_is_orthonormal_and_represents_cell_functions_exactly() {
        // Two dimensions, 2 levels: 16 features; the cells' midpoints are an exact quadrature for
        // products of piecewise-constant functions, so the Gram matrix must be the identity.
        let h = Haar::new(Scaling::new(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap(), 2, true).unwrap();
        assert_eq!(h.dim(), 16);
        let mids: Vec<[f32; 2]> = (0..4)
            .flat_map(|i| (0..4).map(move |j| [(i as f32 + 0.5) / 4.0, (j as f32 + 0.5) / 4.0]))
            .collect();
        let phi: Vec<Vec<f64>> = mids.iter().map(|m| features(&h, m)).collect();
        for a in 0..16 {
            for b in 0..16 {
                let g: f64 = phi.iter().map(|p| p[a] * p[b]).sum::<f64>() / 16.0;
                assert!((g - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12, "gram[{a}][{b}] = {g}");
            }
        }
        // f = any value per cell: the projection w_a = mean(f φ_a) reproduces f at every point.
        let f: Vec<f64> = (0..16).map(|c| ((c * 7) % 5) as f64 - 2.0).collect();
        let w: Vec<f64> =
            (0..16).map(|a| phi.iter().zip(&f).map(|(p, fv)| p[a] * fv).sum::<f64>() / 16.0).collect();
        for (c, m) in mids.iter().enumerate() {
            // Off the midpoint, inside the same cell: still exact.
            let q = [m[0] + 0.1, m[1] - 0.1];
            let v: f64 = features(&h, &q).iter().zip(&w).map(|(p, wi)| p * wi).sum();
            assert!((v - f[c]).abs() < 1e-12, "cell {c}: {v} vs {}", f[c]);
        }
        assert_eq!(features(&h, &[1.0, 1.0]), features(&h, &[0.99, 0.99]), "x = 1 is in the last cell");
    }

    #[test]
    fn additive_features_are_each_dimensions_wavelets() {
        let h = Haar::new(Scaling::new(vec![0.0, -1.0], vec![1.0, 1.0]).unwrap(), 2, false).unwrap();
        assert_eq!(h.dim(), 1 + 2 * 3);
        assert_eq!(h.spec(), "haar:2:additive");
        // x0 = 0.1 (cell 0), x1 = 0.9 → scaled 0.95 (cell 3).
        let r2 = 2f64.sqrt();
        assert_eq!(features(&h, &[0.1, 0.9]), vec![1.0, 1.0, r2, 0.0, -1.0, 0.0, -r2]);
        assert!(Haar::new(Scaling::new(vec![0.0], vec![1.0]).unwrap(), 13, true).is_err());
    }
}
