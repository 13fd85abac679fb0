//! A diagonal Gaussian mixture head as pure functions over a network's raw output vector: the
//! negative log-likelihood and its gradient, the mode and a sample.
//!
//! For `K` components over a `d`-dimensional action the raw output `f` (length
//! [`width`]`(K, d) = K (1 + 2d)`) is laid out as
//! `[z_1..z_K | μ_11..μ_1d, …, μ_K1..μ_Kd | ρ_11..ρ_1d, …, ρ_K1..ρ_Kd]`: mixing logits `z`,
//! means `μ` and log standard deviations `ρ = log σ` (clamped to
//! `[`[`LOG_STD_MIN`]`, `[`LOG_STD_MAX`]`]`, with zero gradient outside). The density is
//!
//! `p(a | f) = Σ_k π_k Π_j N(a_j; μ_kj, σ_kj²)`,  `π = softmax(z)`,
//!
//! and the loss the lecture's imitation cost, `ℓ = −log p(a* | f)`. With the responsibilities
//! `r_k = π_k N_k / Σ_m π_m N_m` its gradient is
//! `∂ℓ/∂z_k = π_k − r_k`, `∂ℓ/∂μ_kj = −r_k (a_j − μ_kj)/σ_kj²`,
//! `∂ℓ/∂ρ_kj = r_k (1 − (a_j − μ_kj)²/σ_kj²)`.
//!
//! The mode is the mean of the most likely component (`argmax_k z_k`, lowest index on ties):
//! not the density's exact maximum, but one of the expert's modes, never their average. A sample
//! picks a component from `π`, then draws from its Gaussian. Everything is computed in f64 and
//! allocates nothing.

use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use crate::rng::Rng;

/// Smallest log standard deviation (σ ≈ 9e-4).
pub const LOG_STD_MIN: f64 = -7.0;
/// Largest log standard deviation (σ ≈ 20).
pub const LOG_STD_MAX: f64 = 3.0;
const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_7;

/// Raw output width for `k` components over a `dim`-dimensional action: `k (1 + 2 dim)`.
///
/// ```
/// assert_eq!(mimic::approx::mixture::width(3, 2), 15);
/// ```
pub fn width(k: usize, dim: usize) -> usize {
    k * (1 + 2 * dim)
}

/// The number of components of a raw output of length `len` for a `dim`-dimensional action.
pub fn components(len: usize, dim: usize) -> usize {
    len / (1 + 2 * dim)
}

fn log_std(raw: &[f32], k: usize, dim: usize, c: usize, j: usize) -> (f64, bool) {
    let v = raw[k + k * dim + c * dim + j] as f64;
    (v.clamp(LOG_STD_MIN, LOG_STD_MAX), (LOG_STD_MIN..=LOG_STD_MAX).contains(&v))
}

/// `log π_c + log N(a; μ_c, σ_c)` for component `c`, without the softmax normaliser.
fn joint(raw: &[f32], k: usize, dim: usize, c: usize, a: &[f32]) -> f64 {
    let mut l = raw[c] as f64;
    for j in 0..dim {
        let mu = raw[k + c * dim + j] as f64;
        let (ls, _) = log_std(raw, k, dim, c, j);
        let r = (a[j] as f64 - mu) * (-ls).exp();
        l += -0.5 * r * r - ls - HALF_LOG_2PI;
    }
    l
}

fn log_sum_exp(xs: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = xs.clone().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + xs.map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// `−log p(a | raw)` (module docs). `raw.len()` must be [`width`]`(k, a.len())`.
///
/// ```
/// use mimic::approx::mixture::nll;
/// // One component, μ = 0, log σ = 0: the standard normal's NLL at 0 is ½ log 2π.
/// assert!((nll(&[0.0, 0.0, 0.0], &[0.0]) - 0.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
/// ```
pub fn nll(raw: &[f32], a: &[f32]) -> f64 {
    let dim = a.len();
    let k = components(raw.len(), dim);
    let lse_z = log_sum_exp((0..k).map(|c| raw[c] as f64));
    -(log_sum_exp((0..k).map(|c| joint(raw, k, dim, c, a))) - lse_z)
}

/// `−log p(a | raw)`, and its gradient with respect to `raw` written into `grad` (same length).
pub fn nll_and_grad(raw: &[f32], a: &[f32], grad: &mut [f32]) -> f32 {
    let dim = a.len();
    let k = components(raw.len(), dim);
    let lse_z = log_sum_exp((0..k).map(|c| raw[c] as f64));
    let lse = log_sum_exp((0..k).map(|c| joint(raw, k, dim, c, a)));
    for c in 0..k {
        let pi = (raw[c] as f64 - lse_z).exp();
        let r = (joint(raw, k, dim, c, a) - lse).exp();
        grad[c] = (pi - r) as f32;
        for j in 0..dim {
            let mu = raw[k + c * dim + j] as f64;
            let (ls, inside) = log_std(raw, k, dim, c, j);
            let inv_var = (-2.0 * ls).exp();
            let e = a[j] as f64 - mu;
            grad[k + c * dim + j] = (-r * e * inv_var) as f32;
            grad[k + k * dim + c * dim + j] = if inside { (r * (1.0 - e * e * inv_var)) as f32 } else { 0.0 };
        }
    }
    (lse_z - lse) as f32
}

/// The mean of the most likely component into `out` (length `dim`).
///
/// ```
/// use mimic::approx::mixture::mode;
/// // Two components over 1-D: weights softmax(0, 1), means −1 and +1.
/// let raw = [0.0, 1.0, -1.0, 1.0, 0.0, 0.0];
/// let mut a = [0.0f32];
/// mode(&raw, &mut a);
/// assert_eq!(a, [1.0]);
/// ```
pub fn mode(raw: &[f32], out: &mut [f32]) {
    let dim = out.len();
    let k = components(raw.len(), dim);
    let c = crate::numeric::argmax(&raw[..k]);
    out.copy_from_slice(&raw[k + c * dim..k + (c + 1) * dim]);
}

/// A draw from the mixture into `out` (length `dim`): a component from `softmax(z)`, then its
/// Gaussian.
pub fn sample(raw: &[f32], rng: &mut Rng, out: &mut [f32]) {
    let dim = out.len();
    let k = components(raw.len(), dim);
    let lse_z = log_sum_exp((0..k).map(|c| raw[c] as f64));
    let mut u: f64 = rng.random();
    let mut c = k - 1;
    for m in 0..k {
        u -= (raw[m] as f64 - lse_z).exp();
        if u < 0.0 {
            c = m;
            break;
        }
    }
    for j in 0..dim {
        let mu = raw[k + c * dim + j] as f64;
        let (ls, _) = log_std(raw, k, dim, c, j);
        let e: f64 = StandardNormal.sample(rng);
        out[j] = (mu + ls.exp() * e) as f32;
    }
}

/// The mixing weights `softmax(z)` into `out` (length `k`).
pub fn weights(raw: &[f32], dim: usize, out: &mut [f64]) {
    let k = components(raw.len(), dim);
    let lse_z = log_sum_exp((0..k).map(|c| raw[c] as f64));
    for c in 0..k {
        out[c] = (raw[c] as f64 - lse_z).exp();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        // K = 3 over 2-D, log σ inside the clamp.
        let raw: Vec<f32> =
            vec![0.3, -0.2, 0.5, 0.1, -0.4, 0.9, 0.2, -1.1, 0.6, 0.2, -0.3, 0.1, 0.4, -0.5, 0.0];
        assert_eq!(raw.len(), width(3, 2));
        for a in [[0.2f32, -0.1], [1.5, 0.7], [-1.0, 0.3]] {
            let mut g = vec![0.0f32; raw.len()];
            let l = nll_and_grad(&raw, &a, &mut g);
            assert!((l as f64 - nll(&raw, &a)).abs() < 1e-5);
            for i in 0..raw.len() {
                let h = 1e-3f32;
                let (mut p, mut m) = (raw.clone(), raw.clone());
                p[i] += h;
                m[i] -= h;
                let num = (nll(&p, &a) - nll(&m, &a)) / (2.0 * h as f64);
                assert!((num - g[i] as f64).abs() < 1e-3 * (1.0 + num.abs()), "{i}: {num} vs {}", g[i]);
            }
        }
    }

    #[test]
    fn known_answers() {
        // Two equal components at ±1, σ = 1 (log σ = 0), 1-D: p(0) = N(0; 1, 1) = e^{−½}/√(2π).
        let raw = [0.0f32, 0.0, -1.0, 1.0, 0.0, 0.0];
        assert!((nll(&raw, &[0.0]) - (0.5 + HALF_LOG_2PI)).abs() < 1e-12);
        // At a = 1: p = ½ N(0) + ½ N(2) with N(x) the standard normal density.
        let n = |x: f64| (-0.5 * x * x - HALF_LOG_2PI).exp();
        assert!((nll(&raw, &[1.0]) + (0.5 * n(0.0) + 0.5 * n(2.0)).ln()).abs() < 1e-12);
        // The logits' gradient is π − r: at a = 1 the right component takes the responsibility.
        let mut g = [0.0f32; 6];
        nll_and_grad(&raw, &[1.0], &mut g);
        let r1 = n(0.0) / (n(0.0) + n(2.0));
        assert!((g[1] as f64 - (0.5 - r1)).abs() < 1e-6 && (g[0] + g[1]).abs() < 1e-6);
        // A log σ outside the clamp has zero gradient.
        let mut raw2 = raw;
        raw2[4] = -20.0;
        nll_and_grad(&raw2, &[0.5], &mut g);
        assert_eq!(g[4], 0.0);
        // Sampling hits the components in proportion to their weights, near their means.
        let raw = [(0.3f32 / 0.7).ln(), 0.0, -1.0, 1.0, -3.0, -3.0];
        let rng = &mut crate::rng::split(1, "test");
        let mut hits = 0;
        let mut a = [0.0f32];
        for _ in 0..10_000 {
            sample(&raw, rng, &mut a);
            assert!((a[0].abs() - 1.0).abs() < 0.3);
            hits += (a[0] < 0.0) as usize;
        }
        assert!((hits as f64 / 1e4 - 0.3).abs() < 0.02, "{hits}");
        let mut w = [0.0f64; 2];
        weights(&raw, 1, &mut w);
        assert!((w[0] - 0.3).abs() < 1e-6);
    }
}
