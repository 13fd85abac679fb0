//! Kernel averagers: Gordon (1995)'s stable function approximation, behind [`BatchRegressor`].
//!
//! An averager predicts a fixed convex combination of the fit's targets,
//!
//! ```text
//! f(x) = Σ_i w_i(x) y_i,   w_i(x) = K(‖x − x_i‖ / h) / Σ_j K(‖x − x_j‖ / h),   K(u) = exp(−u²/2) for u ≤ 3
//! ```
//!
//! over the standardised inputs (each divided by its standard deviation over the fit's rows, as in
//! [`crate::value::knn`]). The weights are non-negative, sum to one and depend on the sample
//! points only, never on the targets, so `f` is a non-expansion in the sup norm:
//! `‖f_y − f_y'‖_∞ ≤ ‖y − y'‖_∞`. Composed with the Bellman operator (a γ-contraction) fitted
//! Q-iteration then converges (Gordon 1995, Theorem 4.1): the property that made averagers
//! "stable". The Gaussian is cut at 3h (weights below e^(−4.5) ≈ 0.011 of the peak are dropped,
//! which keeps the weights non-negative and normalised); a query with no sample within 3h takes
//! its nearest sample's target (still an averager).

use crate::value::knn::{check_parts, par_predict, Points};
use crate::nn::NnError;
use crate::value::regressor::{check_fit_rows, BatchRegressor};
use crate::rng::Rng;

/// Gordon's kernel averager (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct KernelAverager {
    bandwidth: f32,
    points: Points,
    values: Vec<f32>,
}

impl KernelAverager {
    /// An empty averager with bandwidth `h` in standardised input units (positive, finite).
    pub fn new(bandwidth: f32) -> Result<Self, NnError> {
        if !(bandwidth > 0.0 && bandwidth.is_finite()) {
            return Err(NnError::Config {
                name: "bandwidth",
                value: bandwidth.to_string(),
                why: "must be positive and finite",
            });
        }
        Ok(Self { bandwidth, points: Points::empty(), values: vec![] })
    }
    /// The bandwidth `h`.
    pub fn bandwidth(&self) -> f32 {
        self.bandwidth
    }
    /// A fitted averager from saved rows, scale and targets.
    pub fn from_parts(
        bandwidth: f32,
        x: &[f32],
        n: usize,
        d: usize,
        scale: Vec<f32>,
        values: Vec<f32>,
    ) -> Result<Self, NnError> {
        let mut s = Self::new(bandwidth)?;
        check_parts(x, n, d, &scale, &values)?;
        s.points.set_scaled(x, n, d, scale);
        s.values = values;
        Ok(s)
    }
    /// The fitted rows (row-major), the per-input scale and the targets.
    pub fn parts(&self) -> (&[f32], &[f32], &[f32]) {
        (&self.points.raw, &self.points.scale, &self.values)
    }
}

impl BatchRegressor for KernelAverager {
    fn input_dim(&self) -> usize {
        self.points.d
    }
    fn fit_rows(&mut self, x: &[f32], n: usize, y: &[f32], _rng: &mut Rng) -> Result<(), NnError> {
        let d = if n == 0 { 0 } else { x.len() / n };
        if d > 32 {
            return Err(NnError::Config {
                name: "input_dim",
                value: d.to_string(),
                why: "must be at most 32",
            });
        }
        check_fit_rows(x, n, d.max(1), y)?;
        self.points.set(x, n, d);
        self.values.clear();
        self.values.extend_from_slice(y);
        Ok(())
    }
    fn predict_one(&self, x: &[f32]) -> f32 {
        if self.values.is_empty() {
            return 0.0;
        }
        // A NaN or infinite coordinate: no sample is near, the value is NaN (issue 28 item 8:
        // it used to index `u32::MAX` and panic).
        if x.iter().any(|v| !v.is_finite()) {
            return f32::NAN;
        }
        let mut q = [0.0f32; 32];
        let q = &mut q[..self.points.d];
        self.points.scaled_query(x, q);
        let h2 = self.bandwidth * self.bandwidth;
        let (mut sw, mut swy) = (0.0f64, 0.0f64);
        self.points.tree.within(q, 9.0 * h2, &mut |d2, i| {
            let w = (-(d2 / (2.0 * h2)) as f64).exp();
            sw += w;
            swy += w * self.values[i as usize] as f64;
        });
        if sw > 0.0 {
            (swy / sw) as f32
        } else {
            let mut best = [(f32::INFINITY, u32::MAX); 1];
            self.points.tree.nearest(q, &mut best);
            match best[0].1 {
                // Every distance overflowed f32: no nearest sample either.
                u32::MAX => f32::NAN,
                i => self.values[i as usize],
            }
        }
    }
    fn predict_rows(&self, x: &[f32], n: usize, out: &mut [f32]) -> Result<(), NnError> {
        par_predict(self, x, n, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    /// Issue 28 item 8: NaN, infinite and far-away queries give NaN (or the nearest sample's value
    /// where the distance is finite), never a panic, in one-row and batched prediction.
    #[test]
    fn nan_and_far_queries_do_not_panic() {
        let mut rng = crate::rng::split(2, "k");
        let x = [0.0f32, 0.0, 1.0, 1.0, 2.0, 0.5];
        let y = [1.0f32, 2.0, 3.0];
        let mut a = KernelAverager::new(0.1).unwrap();
        a.fit_rows(&x, 3, &y, &mut rng).unwrap();
        let mut k = crate::value::knn::Knn::new(2).unwrap();
        k.fit_rows(&x, 3, &y, &mut rng).unwrap();
        for q in [[f32::NAN, 0.0], [0.0, f32::INFINITY], [f32::NEG_INFINITY, f32::NAN]] {
            assert!(a.predict_one(&q).is_nan(), "{q:?}");
            assert!(k.predict_one(&q).is_nan(), "{q:?}");
            let mut out = [0.0f32; 1];
            a.predict_rows(&q, 1, &mut out).unwrap();
            assert!(out[0].is_nan());
            k.predict_rows(&q, 1, &mut out).unwrap();
            assert!(out[0].is_nan());
        }
        // Far but finite: the nearest sample (sample 2 at (2, 0.5)).
        assert_eq!(a.predict_one(&[1e6, 0.5]), 3.0);
        // So far that squared distances overflow f32: no panic; a target or NaN.
        for q in [[3e38f32, -3e38], [-3e38, 3e38]] {
            for v in [a.predict_one(&q), k.predict_one(&q)] {
                assert!(v.is_nan() || (1.0..=3.0).contains(&v), "{q:?}: {v}");
            }
        }
    }

    #[test]
    fn the_averager_is_a_non_expansion_and_keeps_constants() {
        let mut rng = crate::rng::split(9, "k");
        let n = 500;
        let x: Vec<f32> = (0..2 * n).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
        let y1: Vec<f32> = (0..n).map(|_| rng.random::<f32>()).collect();
        let y2: Vec<f32> = y1.iter().map(|v| v + rng.random::<f32>() * 0.2 - 0.1).collect();
        let sup = y1.iter().zip(&y2).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        let mut a = KernelAverager::new(0.1).unwrap();
        let mut b = a.clone();
        a.fit_rows(&x, n, &y1, &mut rng).unwrap();
        b.fit_rows(&x, n, &y2, &mut rng).unwrap();
        let mut c = KernelAverager::new(0.1).unwrap();
        c.fit_rows(&x, n, &vec![0.7; n], &mut rng).unwrap();
        for _ in 0..200 {
            // Queries inside the data and far outside it (nearest-sample fallback).
            let q = [rng.random::<f32>() * 6.0 - 3.0, rng.random::<f32>() * 6.0 - 3.0];
            assert!((a.predict_one(&q) - b.predict_one(&q)).abs() <= sup + 1e-6);
            assert!((c.predict_one(&q) - 0.7).abs() < 1e-6);
            let p = a.predict_one(&q);
            assert!((0.0..=1.0).contains(&p), "{p} outside the targets' hull");
        }
        assert!(KernelAverager::new(0.0).is_err() && KernelAverager::new(f32::NAN).is_err());
    }

    #[test]
    fn weights_are_the_normalised_gaussian() {
        // Two points at 0 and 1 (std 0.5 → scaled 0 and 2), targets 0 and 1, h = 1: at the
        // scaled midpoint the weights are equal; at scaled 0 they are 1 and e^(−2).
        let mut a = KernelAverager::new(1.0).unwrap();
        a.fit_rows(&[0.0, 1.0], 2, &[0.0, 1.0], &mut crate::rng::split(0, "k")).unwrap();
        assert!((a.predict_one(&[0.5]) - 0.5).abs() < 1e-6);
        let w = (-2.0f64).exp();
        assert!((a.predict_one(&[0.0]) as f64 - w / (1.0 + w)).abs() < 1e-6);
    }
}
