//! Losses on a batch of outputs, with their gradient with respect to the outputs.
//!
//! The one set of losses of the crate. Each is the mean over the batch, as PyTorch's default
//! `reduction="mean"`:
//! - `Mse`: `mean (o − y)²` (`torch.nn.MSELoss`; no ½, so gradients match PyTorch's);
//! - `Huber`: `mean h(o − y)`, `h(d) = ½d²` for `|d| ≤ 1`, `|d| − ½` otherwise
//!   (`F.smooth_l1_loss`, which SB3's DQN uses);
//! - `CrossEntropy`: `mean −log softmax(o)_c` over rows with class `c` (`F.cross_entropy` on
//!   logits; [`cross_entropy_row`]);
//! - `GaussianNll`: `mean Σ_j [(y_j − μ_j)² / (2σ_j²) + log σ_j + ½ log 2π]` for a diagonal
//!   Gaussian with mean `o` and a log σ that the caller's head owns ([`gaussian_nll_row`]; the
//!   Gaussian policy head of [`crate::policy`] uses it with a state-independent log σ,
//!   as Stable-Baselines3 and `imitation` do).
//!
//! With `Targets::Selected { index, value }` only output `index[i]` of row `i` enters the loss:
//! the regression `½Σ(Q(s_i, a_i) − y_i)²` of fitted Q-iteration and DQN.

use serde::{Deserialize, Serialize};

use super::NnError;

/// Training targets for a batch of `n` rows.
#[derive(Clone, Copy, Debug)]
pub enum Targets<'a> {
    /// Real targets, `n × d_out`.
    Values(&'a [f32]),
    /// One class index per row (cross-entropy).
    Classes(&'a [usize]),
    /// Only output `index[i]` of row `i` is fit to `value[i]` (FQI, DQN).
    Selected {
        /// output index per row
        index: &'a [usize],
        /// target per row
        value: &'a [f32],
    },
}

/// A loss (see the module docs for the equations).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Mean squared error.
    Mse,
    /// Huber with δ = 1 (= PyTorch's smooth L1), as SB3's DQN.
    Huber,
    /// Cross-entropy of a class index against logits (discrete actions).
    CrossEntropy,
    /// Negative log-likelihood under a diagonal Gaussian (a head that owns log σ).
    GaussianNll,
    /// Negative log-likelihood under a mixture of `k` diagonal Gaussians (a policy head:
    /// the raw outputs are mixing logits, means and log-stds, [`crate::policy::mixture`]).
    GaussianMixture {
        /// Number of components, at least 1.
        k: usize,
    },
}

impl std::fmt::Display for Loss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Loss::Mse => "mse",
            Loss::Huber => "huber",
            Loss::CrossEntropy => "cross_entropy",
            Loss::GaussianNll => "gaussian_nll",
            Loss::GaussianMixture { .. } => "gaussian_mixture",
        })
    }
}

fn elementwise(loss: Loss, d: f32) -> (f32, f32) {
    match loss {
        Loss::Huber => {
            if d.abs() < 1.0 {
                (0.5 * d * d, d)
            } else {
                (d.abs() - 0.5, d.signum())
            }
        }
        _ => (d * d, 2.0 * d),
    }
}

impl Loss {
    /// Check that this loss fits these targets for `n` rows of `d_out` outputs.
    pub fn check(&self, targets: &Targets<'_>, n: usize, d_out: usize) -> Result<(), NnError> {
        match (self, targets) {
            (Loss::GaussianNll | Loss::GaussianMixture { .. }, _) => Err(NnError::Config {
                name: "loss",
                value: self.to_string(),
                why: "a likelihood loss needs a policy head (policy's Gaussian or mixture head)",
            }),
            (Loss::CrossEntropy, Targets::Classes(c)) => {
                super::check_len("class targets", c.len(), n)?;
                check_indices(c, d_out)
            }
            (Loss::CrossEntropy, _) | (_, Targets::Classes(_)) => Err(NnError::Config {
                name: "loss",
                value: self.to_string(),
                why: "cross-entropy takes class targets, and class targets need cross-entropy",
            }),
            (_, Targets::Values(v)) => super::check_len("value targets", v.len(), n * d_out),
            (_, Targets::Selected { index, value }) => {
                super::check_len("selected indices", index.len(), n)?;
                super::check_len("selected values", value.len(), n)?;
                check_indices(index, d_out)
            }
        }
    }

    /// Loss (batch mean) of outputs `out` (`n × d_out`) against `targets`, writing `∂L/∂out` into
    /// `dout` (same shape). Returns the loss and the mean of the outputs it looked at.
    /// The caller has run [`Loss::check`].
    pub fn eval(
        &self,
        out: &[f32],
        n: usize,
        d_out: usize,
        targets: &Targets<'_>,
        dout: &mut [f32],
    ) -> (f32, f32) {
        dout.fill(0.0);
        let inv_n = 1.0 / n.max(1) as f32;
        let mut total = 0.0f64;
        let mut mean_out = 0.0f64;
        match targets {
            Targets::Values(y) => {
                // PyTorch averages over every element, not only over rows.
                let inv = 1.0 / (n * d_out).max(1) as f32;
                for (j, (&o, &t)) in out.iter().zip(y.iter()).enumerate() {
                    let (l, dl) = elementwise(*self, o - t);
                    total += l as f64;
                    dout[j] = dl * inv;
                    mean_out += o as f64;
                }
                return ((total * inv as f64) as f32, (mean_out * inv as f64) as f32);
            }
            Targets::Classes(c) => {
                for (i, (o, d)) in out.chunks_exact(d_out).zip(dout.chunks_exact_mut(d_out)).enumerate() {
                    total += cross_entropy_row(o, c[i], inv_n, d);
                    mean_out += o.iter().map(|&x| x as f64).sum::<f64>() / d_out as f64;
                }
            }
            Targets::Selected { index, value } => {
                for i in 0..n {
                    let o = out[i * d_out + index[i]];
                    let (l, dl) = elementwise(*self, o - value[i]);
                    total += l as f64;
                    dout[i * d_out + index[i]] = dl * inv_n;
                    mean_out += o as f64;
                }
            }
        }
        ((total * inv_n as f64) as f32, (mean_out * inv_n as f64) as f32)
    }
}

/// `−log softmax(o)_c` of one row of logits, adding `scale · ∂/∂o` (`softmax(o) − e_c`) into
/// `d`. Computed with the maximum subtracted (no overflow); returns the loss in f64.
pub fn cross_entropy_row(o: &[f32], c: usize, scale: f32, d: &mut [f32]) -> f64 {
    let m = o.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let z: f32 = o.iter().map(|&v| (v - m).exp()).sum();
    for (k, (dk, &ok)) in d.iter_mut().zip(o).enumerate() {
        *dk += scale * ((ok - m).exp() / z - if k == c { 1.0 } else { 0.0 });
    }
    let mf = m as f64;
    let zf: f64 = o.iter().map(|&x| (x as f64 - mf).exp()).sum();
    -(o[c] as f64 - mf - zf.ln())
}

/// `−log N(y; μ, diag σ²) = Σ_j [(y_j − μ_j)² / (2σ_j²) + log σ_j + ½ log 2π]` of one row, adding
/// `scale · ∂/∂μ` into `d_mu` and `scale · ∂/∂log σ` (`1 − (y − μ)²/σ²`) into `d_log_std`.
pub fn gaussian_nll_row(
    mu: &[f32],
    y: &[f32],
    log_std: &[f32],
    scale: f32,
    d_mu: &mut [f32],
    d_log_std: &mut [f32],
) -> f64 {
    let mut total = 0.0;
    for j in 0..mu.len() {
        let inv_var = (-2.0 * log_std[j]).exp();
        let r = y[j] - mu[j];
        d_mu[j] += -r * inv_var * scale;
        d_log_std[j] += (1.0 - r * r * inv_var) * scale;
        total -= gaussian_log_density(y[j] as f64, mu[j] as f64, log_std[j] as f64);
    }
    total
}

/// `log N(x; μ, σ²)` for one coordinate, with `log σ` given.
pub fn gaussian_log_density(x: f64, mu: f64, log_sigma: f64) -> f64 {
    let r = (x - mu) * (-log_sigma).exp();
    -0.5 * r * r - log_sigma - 0.5 * (2.0 * std::f64::consts::PI).ln()
}

/// `log softmax(o)_i` in f64.
pub fn log_softmax_at(o: &[f32], i: usize) -> f64 {
    let m = o.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
    let z: f64 = o.iter().map(|&x| (x as f64 - m).exp()).sum();
    o[i] as f64 - m - z.ln()
}

fn check_indices(idx: &[usize], d_out: usize) -> Result<(), NnError> {
    match idx.iter().position(|&c| c >= d_out) {
        Some(row) => Err(NnError::Index { row, index: idx[row], d_out }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central differences of the loss agree with the analytic ∂L/∂out.
    fn check_grad(loss: Loss, out: &[f32], n: usize, d: usize, t: &Targets<'_>) {
        let mut g = vec![0.0; out.len()];
        let mut scratch = vec![0.0; out.len()];
        loss.check(t, n, d).unwrap();
        loss.eval(out, n, d, t, &mut g);
        for j in 0..out.len() {
            let (mut a, mut b) = (out.to_vec(), out.to_vec());
            a[j] += 1e-3;
            b[j] -= 1e-3;
            let fd = (loss.eval(&a, n, d, t, &mut scratch).0 - loss.eval(&b, n, d, t, &mut scratch).0) / 2e-3;
            assert!((fd - g[j]).abs() < 2e-3, "{loss} grad {j}: {fd} vs {}", g[j]);
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let out = [0.3, -1.2, 2.5, 0.1, 0.7, -0.4];
        check_grad(Loss::Mse, &out, 3, 2, &Targets::Values(&[0.0, 1.0, 2.0, 0.5, 0.2, 0.1]));
        check_grad(Loss::Huber, &out, 3, 2, &Targets::Values(&[0.0, 1.0, 0.0, 0.5, 0.2, 0.1]));
        check_grad(
            Loss::Huber,
            &out,
            3,
            2,
            &Targets::Selected { index: &[1, 0, 1], value: &[2.0, 0.0, 0.0] },
        );
    }

    #[test]
    fn known_values() {
        let mut g = [0.0; 2];
        // Huber: |d| = 3 → 3 − ½ = 2.5; |d| = 0.5 → 0.125; mean 1.3125 (torch smooth_l1_loss gives the same).
        let (l, _) = Loss::Huber.eval(&[3.0, 0.5], 2, 1, &Targets::Values(&[0.0, 0.0]), &mut g);
        assert!((l - 1.3125).abs() < 1e-6);
    }

    #[test]
    fn cross_entropy_gradient_and_known_value() {
        let out = [0.3, -1.2, 2.5, 0.1, 0.7, -0.4];
        check_grad(Loss::CrossEntropy, &out, 2, 3, &Targets::Classes(&[2, 0]));
        let mut g = [0.0; 2];
        // Equal logits: −log ½ = ln 2 (F.cross_entropy gives the same).
        let (l, _) = Loss::CrossEntropy.eval(&[1.0, 1.0], 1, 2, &Targets::Classes(&[1]), &mut g);
        assert!((l - std::f32::consts::LN_2).abs() < 1e-6);
        assert!((g[0] - 0.5).abs() < 1e-6 && (g[1] + 0.5).abs() < 1e-6);
    }

    #[test]
    fn gaussian_nll_row_matches_finite_differences() {
        let (mu, y, ls) = ([0.3f32, -1.0], [0.5f32, 0.2], [0.1f32, -0.4]);
        let (mut dm, mut dl) = ([0.0; 2], [0.0; 2]);
        let l0 = gaussian_nll_row(&mu, &y, &ls, 1.0, &mut dm, &mut dl);
        // σ = 1, y = μ: ½ log 2π per coordinate.
        let (mut a, mut b) = ([0.0; 1], [0.0; 1]);
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((gaussian_nll_row(&[1.0], &[1.0], &[0.0], 1.0, &mut a, &mut b) - half_log_2pi).abs() < 1e-12);
        for j in 0..2 {
            let h = 1e-3f32;
            let f = |mu: &[f32], ls: &[f32]| gaussian_nll_row(mu, &y, ls, 1.0, &mut [0.0; 2], &mut [0.0; 2]);
            let (mut mp, mut mm) = (mu, mu);
            mp[j] += h;
            mm[j] -= h;
            assert!(((f(&mp, &ls) - f(&mm, &ls)) / (2.0 * h as f64) - dm[j] as f64).abs() < 1e-3);
            let (mut lp, mut lm) = (ls, ls);
            lp[j] += h;
            lm[j] -= h;
            assert!(((f(&mu, &lp) - f(&mu, &lm)) / (2.0 * h as f64) - dl[j] as f64).abs() < 1e-3);
        }
        assert!(l0.is_finite());
    }

    #[test]
    fn mismatches_are_errors() {
        assert!(Loss::CrossEntropy.check(&Targets::Classes(&[3]), 1, 3).is_err());
        assert!(Loss::CrossEntropy.check(&Targets::Values(&[0.0, 0.0]), 1, 2).is_err());
        assert!(Loss::Mse.check(&Targets::Classes(&[0]), 1, 2).is_err());
        assert!(Loss::GaussianNll.check(&Targets::Values(&[0.0]), 1, 1).is_err());
        assert!(Loss::Mse.check(&Targets::Values(&[0.0]), 1, 2).is_err());
        assert!(Loss::Mse.check(&Targets::Selected { index: &[2], value: &[0.0] }, 1, 2).is_err());
    }
}
