//! A diagonal Gaussian mixture head as pure functions over a network's raw output vector: the
//! negative log-likelihood and its gradient, the mode and a sample.
//!
//! For `K` components over a `d`-dimensional action the raw output `f` (length
//! [`width`]`(K, d) = K (1 + 2d)`) is laid out as
//! `[z_1..z_K | μ_11..μ_1d, …, μ_K1..μ_Kd | ρ_11..ρ_1d, …, ρ_K1..ρ_Kd]`: mixing logits `z`,
//! means `μ` and raw scales `ρ`, mapped smoothly into the bounds
//! `log σ = L + (U − L) sigmoid(ρ)`, `L = `[`LOG_STD_MIN`], `U = `[`LOG_STD_MAX`] (so `ρ = 0`, the
//! initial output, is `σ = e^{−2}`). The density is
//!
//! `p(a | f) = Σ_k π_k Π_j N(a_j; μ_kj, σ_kj²)`,  `π = softmax(z)`,
//!
//! and the loss the lecture's imitation cost, `ℓ = −log p(a* | f)`. With the responsibilities
//! `r_k = π_k N_k / Σ_m π_m N_m` its gradient is
//! `∂ℓ/∂z_k = π_k − r_k`, `∂ℓ/∂μ_kj = −r_k (a_j − μ_kj)/σ_kj²`,
//! `∂ℓ/∂ρ_kj = r_k (1 − (a_j − μ_kj)²/σ_kj²) · (U − L) s (1 − s)`, `s = sigmoid(ρ_kj)`.
//!
//! **Why the bounds** (measured on `Obstacle2D-v0`, 20 demonstrations, seeds 0–4). With log σ
//! clamped to `[−7, 3]` the fit settled in a degenerate optimum: one component a spike
//! (σ ≈ 0.005) at the straight approach's steering 0, the other wide (σ ≈ 3) over both swerves,
//! its mean near 0 too (the mean's gradient scales with 1/σ²); every mode drove straight on and
//! collided. A σ of at most e^{−1} ≈ 0.37 (a fifth of the action range) cannot cover steering
//! 0 and ±1 at once, and at least e^{−3} ≈ 0.05 bounds the spike's likelihood: the components
//! move onto the swerves (K = 2, mode below: 0–2 collisions in 40 report episodes on each of
//! seeds 0–4, against 40 of 40 with the old clamp).
//!
//! The mode is the component mean with the highest mixture density,
//! `argmax_c p(μ_c | f) = argmax_c Σ_k π_k Π_j N(μ_cj; μ_kj, σ_kj²)` (lowest index on ties): the
//! usual approximation of a mixture density network's most probable output by one of the
//! component centres (Bishop 1994, "Mixture Density Networks", NCRG/94/004; evaluating the full
//! density at each centre also counts the overlap of the other components). It
//! is one of the expert's modes, never their average. With components of different widths it
//! differs from the mean of the heaviest component ([`mode_by_weight`]): a wide heavy component
//! has a lower peak than a narrow light one. (On `Obstacle2D-v0` the collisions came from the fit,
//! not from this choice: see "Why the bounds"; once fitted both modes pass.) A sample
//! picks a component from `π`, then draws from its
//! Gaussian. Everything is computed in f64 and allocates nothing.

use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use crate::rng::Rng;

/// Smallest log standard deviation (σ ≈ 0.05; module docs, "Why the bounds").
pub const LOG_STD_MIN: f64 = -3.0;
/// Largest log standard deviation (σ ≈ 0.37; module docs).
pub const LOG_STD_MAX: f64 = -1.0;
const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_7;

/// Raw output width for `k` components over a `dim`-dimensional action: `k (1 + 2 dim)`.
///
/// ```
/// assert_eq!(mimic::policy::mixture::width(3, 2), 15);
/// ```
pub fn width(k: usize, dim: usize) -> usize {
    k * (1 + 2 * dim)
}

/// The number of components of a raw output of length `len` for a `dim`-dimensional action.
pub fn components(len: usize, dim: usize) -> usize {
    len / (1 + 2 * dim)
}

/// `log σ` of component `c`, coordinate `j`, and its derivative with respect to the raw `ρ`.
fn log_std(raw: &[f32], k: usize, dim: usize, c: usize, j: usize) -> (f64, f64) {
    let v = raw[k + k * dim + c * dim + j] as f64;
    let s = 1.0 / (1.0 + (-v).exp());
    let span = LOG_STD_MAX - LOG_STD_MIN;
    (LOG_STD_MIN + span * s, span * s * (1.0 - s))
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
/// use mimic::policy::mixture::nll;
/// // One component, μ = 0, raw scale 0 (log σ = −2, the middle of the bounds):
/// // the NLL at 0 is log σ + ½ log 2π.
/// let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
/// assert!((nll(&[0.0, 0.0, 0.0], &[0.0]) - (-2.0 + half_log_2pi)).abs() < 1e-12);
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
            let (ls, dls) = log_std(raw, k, dim, c, j);
            let inv_var = (-2.0 * ls).exp();
            let e = a[j] as f64 - mu;
            grad[k + c * dim + j] = (-r * e * inv_var) as f32;
            grad[k + k * dim + c * dim + j] = (r * (1.0 - e * e * inv_var) * dls) as f32;
        }
    }
    (lse_z - lse) as f32
}

/// The component mean with the highest mixture density into `out` (length `dim`; module docs).
///
/// ```
/// use mimic::policy::mixture::mode;
/// // Two components over 1-D: weights softmax(0, 1), means −1 and +1, σ = 1.
/// let raw = [0.0, 1.0, -1.0, 1.0, 0.0, 0.0];
/// let mut a = [0.0f32];
/// mode(&raw, &mut a);
/// assert_eq!(a, [1.0]);
/// // A wide heavy component at 0 (weight 0.8, raw scale 20: σ ≈ e^{−1}) against a narrow one at 1
/// // (0.2, raw scale −20: σ ≈ e^{−3}): the density peaks at the narrow one's centre, while the
/// // heaviest component's mean is 0.
/// let raw = [(0.8f32).ln(), (0.2f32).ln(), 0.0, 1.0, 20.0, -20.0];
/// mode(&raw, &mut a);
/// assert_eq!(a, [1.0]);
/// mimic::policy::mixture::mode_by_weight(&raw, &mut a);
/// assert_eq!(a, [0.0]);
/// ```
pub fn mode(raw: &[f32], out: &mut [f32]) {
    let dim = out.len();
    let k = components(raw.len(), dim);
    let (mut best, mut best_c) = (f64::NEG_INFINITY, 0);
    for c in 0..k {
        let mu = &raw[k + c * dim..k + (c + 1) * dim];
        // log Σ_m π_m N(μ_c; μ_m, σ_m) up to the softmax normaliser (the same for every c).
        let l = log_sum_exp((0..k).map(|m| joint(raw, k, dim, m, mu)));
        if l > best {
            (best, best_c) = (l, c);
        }
    }
    out.copy_from_slice(&raw[k + best_c * dim..k + (best_c + 1) * dim]);
}

/// The mean of the component with the largest weight (`argmax_k z_k`, lowest index on ties) into
/// `out`: the cruder mode, kept for comparison (module docs).
pub fn mode_by_weight(raw: &[f32], out: &mut [f32]) {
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
        // K = 3 over 2-D.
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
        // Two equal components at ±1, raw scale 0: σ = e^{−2}, 1-D. n(x) = N(x; 0, σ²).
        let sigma = (-2.0f64).exp();
        let n = |x: f64| (-0.5 * x * x / (sigma * sigma) - HALF_LOG_2PI).exp() / sigma;
        let raw = [0.0f32, 0.0, -1.0, 1.0, 0.0, 0.0];
        // p(0) = ½ n(1) + ½ n(1) = n(1).
        assert!((nll(&raw, &[0.0]) + n(1.0).ln()).abs() < 1e-9);
        // At a = 1: p = ½ n(0) + ½ n(2).
        assert!((nll(&raw, &[1.0]) + (0.5 * n(0.0) + 0.5 * n(2.0)).ln()).abs() < 1e-9);
        // The logits' gradient is π − r: at a = 1 the right component takes the responsibility.
        let mut g = [0.0f32; 6];
        nll_and_grad(&raw, &[1.0], &mut g);
        let r1 = n(0.0) / (n(0.0) + n(2.0));
        assert!((g[1] as f64 - (0.5 - r1)).abs() < 1e-6 && (g[0] + g[1]).abs() < 1e-6);
        // The raw scale maps into the bounds: far out it saturates at them, with no gradient.
        let (lo, dlo) = log_std(&[0.0, 0.0, -30.0], 1, 1, 0, 0);
        let (hi, dhi) = log_std(&[0.0, 0.0, 30.0], 1, 1, 0, 0);
        assert!((lo - LOG_STD_MIN).abs() < 1e-9 && (hi - LOG_STD_MAX).abs() < 1e-9);
        assert!(dlo < 1e-9 && dhi < 1e-9);
        assert_eq!(log_std(&[0.0, 0.0, 0.0], 1, 1, 0, 0), (-2.0, 0.5));
        // Sampling hits the components in proportion to their weights, near their means
        // (raw scale −3: σ ≈ 0.055).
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
