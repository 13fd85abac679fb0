//! A gated recurrent unit (GRU, Cho et al. 2014) with a linear read-out: the recurrent policy of
//! the non-Markovian imitation task (issue 13 §2).
//!
//! One layer, PyTorch's `nn.GRU` equations and parameter layout (gate order r, z, n):
//!
//! ```text
//! r_t = σ(W_ir x_t + b_ir + W_hr h_{t−1} + b_hr)
//! z_t = σ(W_iz x_t + b_iz + W_hz h_{t−1} + b_hz)
//! n_t = tanh(W_in x_t + b_in + r_t ⊙ (W_hn h_{t−1} + b_hn))
//! h_t = (1 − z_t) ⊙ n_t + z_t ⊙ h_{t−1},      h_0 = 0
//! y_t = W_o h_t + b_o
//! ```
//!
//! The flat parameters are, in order, `weight_ih_l0` `[3H, D]`, `weight_hh_l0` `[3H, H]`,
//! `bias_ih_l0` `[3H]`, `bias_hh_l0` `[3H]` (PyTorch's `named_parameters` order, rows r | z | n),
//! then the read-out's `weight` `[O, H]` and `bias` `[O]` (`nn.Linear`). Initialisation is
//! PyTorch's: every GRU parameter `U(−1/√H, 1/√H)` (`nn.GRU.reset_parameters`), the read-out
//! `U(−1/√H, 1/√H)` (`nn.Linear`'s `kaiming_uniform_(a=√5)`).
//!
//! Training is backpropagation through time over whole sequences ([`Gru::grad_sequence`]): the
//! forward pass keeps each step's gates in a [`GruWork`] (reused between calls, so a training
//! loop allocates nothing per sequence once it has seen its longest one), the backward pass runs
//! the steps in reverse with the carried `∂L/∂h_t`. Acting is [`Gru::step`] on one observation and
//! a hidden state the caller keeps. Known answers: the forward outputs and the gradient of a fixed
//! loss equal PyTorch's (`tests/nn_stack.rs`, fixture made by `tests/fixtures/gru_torch.py`), and
//! the gradient equals finite differences for every parameter (unit test below).

use super::{check_len, NnError};
use crate::rng::Rng;
use rand::Rng as _;

/// A one-layer GRU of `hidden` units over `d_in` inputs with a linear read-out to `d_out`
/// (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Gru {
    d_in: usize,
    hidden: usize,
    d_out: usize,
}

/// Per-step values of a forward pass, kept for the backward pass (reused between sequences).
#[derive(Clone, Debug, Default)]
pub struct GruWork {
    /// `h_0 … h_T`, `(T + 1) × H`.
    h: Vec<f32>,
    /// `r_t`, `z_t`, `n_t` and `W_hn h_{t−1} + b_hn`, each `T × H`.
    r: Vec<f32>,
    z: Vec<f32>,
    n: Vec<f32>,
    hn: Vec<f32>,
    /// The carried `∂L/∂h` and the pre-activation gradients `[da_r | da_z | da_n]` of one step.
    dh: Vec<f32>,
    dh_prev: Vec<f32>,
    da: Vec<f32>,
}

#[inline]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `out[i] += Σ_j m[i, j] v[j]` for a row-major `m` of `out.len()` rows.
#[inline]
fn mat_vec_add(m: &[f32], v: &[f32], out: &mut [f32]) {
    for (o, row) in out.iter_mut().zip(m.chunks_exact(v.len())) {
        *o += row.iter().zip(v).map(|(a, b)| a * b).sum::<f32>();
    }
}

impl Gru {
    /// A GRU with these sizes; each must be at least 1.
    pub fn new(d_in: usize, hidden: usize, d_out: usize) -> Result<Self, NnError> {
        if d_in == 0 || hidden == 0 || d_out == 0 {
            return Err(NnError::Config {
                name: "gru sizes",
                value: format!("d_in {d_in}, hidden {hidden}, d_out {d_out}"),
                why: "each must be at least 1",
            });
        }
        Ok(Self { d_in, hidden, d_out })
    }
    /// Inputs per step.
    pub fn input_dim(&self) -> usize {
        self.d_in
    }
    /// Hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }
    /// Outputs per step.
    pub fn output_dim(&self) -> usize {
        self.d_out
    }
    /// Offsets of `weight_ih`, `weight_hh`, `bias_ih`, `bias_hh`, read-out weight and bias.
    fn offsets(&self) -> [usize; 6] {
        let (d, h, o) = (self.d_in, self.hidden, self.d_out);
        let w_ih = 0;
        let w_hh = w_ih + 3 * h * d;
        let b_ih = w_hh + 3 * h * h;
        let b_hh = b_ih + 3 * h;
        let w_o = b_hh + 3 * h;
        let b_o = w_o + o * h;
        [w_ih, w_hh, b_ih, b_hh, w_o, b_o]
    }
    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.offsets()[5] + self.d_out
    }
    /// PyTorch's initialisation (module docs), drawn in parameter order from `rng`.
    pub fn init(&self, rng: &mut Rng) -> Vec<f32> {
        let bound = 1.0 / (self.hidden as f32).sqrt();
        (0..self.n_params()).map(|_| rng.random_range(-bound..bound)).collect()
    }

    /// One step for acting: `h ← GRU(x, h)`, `out ← W_o h + b_o`. `scratch` holds `3H` numbers.
    /// Allocates nothing. The caller has checked the lengths (`params`: [`Gru::n_params`]).
    pub fn step(&self, params: &[f32], x: &[f32], h: &mut [f32], scratch: &mut [f32], out: &mut [f32]) {
        let hd = self.hidden;
        let [w_ih, w_hh, b_ih, b_hh, w_o, b_o] = self.offsets();
        // gh = W_hh h + b_hh (3H); the input side is added per gate below.
        let gh = &mut scratch[..3 * hd];
        gh.copy_from_slice(&params[b_hh..b_hh + 3 * hd]);
        mat_vec_add(&params[w_hh..w_hh + 3 * hd * hd], h, gh);
        for j in 0..hd {
            let gate = |g: usize| {
                let row = &params[w_ih + (g * hd + j) * self.d_in..][..self.d_in];
                params[b_ih + g * hd + j] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f32>()
            };
            let r = sigmoid(gate(0) + gh[j]);
            let z = sigmoid(gate(1) + gh[hd + j]);
            let n = (gate(2) + r * gh[2 * hd + j]).tanh();
            h[j] = (1.0 - z) * n + z * h[j];
        }
        out.copy_from_slice(&params[b_o..b_o + self.d_out]);
        mat_vec_add(&params[w_o..w_o + self.d_out * hd], h, out);
    }

    /// Forward over a sequence of `t = xs.len() / d_in` steps from `h_0 = 0`, writing the outputs
    /// (`t × d_out`) into `out` and keeping the gates in `work` for [`Gru::backward_sequence`].
    pub fn forward_sequence(
        &self,
        params: &[f32],
        xs: &[f32],
        out: &mut [f32],
        work: &mut GruWork,
    ) -> Result<(), NnError> {
        check_len("gru parameters", params.len(), self.n_params())?;
        let t = xs.len() / self.d_in;
        check_len("gru inputs", xs.len(), t * self.d_in)?;
        check_len("gru outputs", out.len(), t * self.d_out)?;
        let (d, hd, o) = (self.d_in, self.hidden, self.d_out);
        let [w_ih, w_hh, b_ih, b_hh, w_o, b_o] = self.offsets();
        for (v, len) in [(&mut work.h, (t + 1) * hd), (&mut work.r, t * hd), (&mut work.z, t * hd)] {
            v.clear();
            v.resize(len, 0.0);
        }
        for (v, len) in [(&mut work.n, t * hd), (&mut work.hn, t * hd), (&mut work.da, 3 * hd)] {
            v.clear();
            v.resize(len, 0.0);
        }
        for s in 0..t {
            let x = &xs[s * d..(s + 1) * d];
            let (hs, rest) = work.h.split_at_mut((s + 1) * hd);
            let h_prev = &hs[s * hd..];
            let h_next = &mut rest[..hd];
            // da as scratch: the input side W_i x + b_i (3H), then the hidden side into hn/r/z.
            let gi = &mut work.da;
            gi.copy_from_slice(&params[b_ih..b_ih + 3 * hd]);
            mat_vec_add(&params[w_ih..w_ih + 3 * hd * d], x, gi);
            for j in 0..hd {
                let row = |g: usize| &params[w_hh + (g * hd + j) * hd..][..hd];
                let dot = |g: usize| {
                    params[b_hh + g * hd + j] + row(g).iter().zip(h_prev).map(|(a, b)| a * b).sum::<f32>()
                };
                let r = sigmoid(gi[j] + dot(0));
                let z = sigmoid(gi[hd + j] + dot(1));
                let hn = dot(2);
                let n = (gi[2 * hd + j] + r * hn).tanh();
                work.r[s * hd + j] = r;
                work.z[s * hd + j] = z;
                work.hn[s * hd + j] = hn;
                work.n[s * hd + j] = n;
                h_next[j] = (1.0 - z) * n + z * h_prev[j];
            }
            let y = &mut out[s * o..(s + 1) * o];
            y.copy_from_slice(&params[b_o..b_o + o]);
            mat_vec_add(&params[w_o..w_o + o * hd], h_next, y);
        }
        Ok(())
    }

    /// Backpropagation through time after [`Gru::forward_sequence`] on the same `params` and `xs`:
    /// adds `∂L/∂θ` into `grad` given `dout = ∂L/∂y_t` (`t × d_out`).
    pub fn backward_sequence(
        &self,
        params: &[f32],
        xs: &[f32],
        dout: &[f32],
        work: &mut GruWork,
        grad: &mut [f32],
    ) -> Result<(), NnError> {
        check_len("gru gradient", grad.len(), self.n_params())?;
        let t = xs.len() / self.d_in;
        check_len("gru output gradient", dout.len(), t * self.d_out)?;
        check_len("gru work (run forward_sequence first)", work.r.len(), t * self.hidden)?;
        let (d, hd, o) = (self.d_in, self.hidden, self.d_out);
        let [w_ih, w_hh, b_ih, b_hh, w_o, b_o] = self.offsets();
        work.dh.clear();
        work.dh.resize(hd, 0.0);
        work.dh_prev.clear();
        work.dh_prev.resize(hd, 0.0);
        work.da.clear();
        work.da.resize(3 * hd, 0.0);
        for s in (0..t).rev() {
            let x = &xs[s * d..(s + 1) * d];
            let h_prev = &work.h[s * hd..(s + 1) * hd];
            let h_t = &work.h[(s + 1) * hd..(s + 2) * hd];
            let dy = &dout[s * o..(s + 1) * o];
            // Read-out: dW_o += dy ⊗ h_t, db_o += dy, ∂L/∂h_t += W_oᵀ dy.
            for (k, &g) in dy.iter().enumerate() {
                grad[b_o + k] += g;
                let (wrow, grow) = (&params[w_o + k * hd..][..hd], &mut grad[w_o + k * hd..][..hd]);
                for j in 0..hd {
                    grow[j] += g * h_t[j];
                    work.dh[j] += g * wrow[j];
                }
            }
            // Through h_t = (1 − z) n + z h_{t−1} and the gates; da = [da_r | da_z | da_n] on the
            // input side, with ∂L/∂(W_hn h + b_hn) = da_n ⊙ r on the hidden side's third block.
            for j in 0..hd {
                let i = s * hd + j;
                let (r, z, n, hn) = (work.r[i], work.z[i], work.n[i], work.hn[i]);
                let dh = work.dh[j];
                let dn = dh * (1.0 - z);
                let dz = dh * (h_prev[j] - n);
                work.dh_prev[j] = dh * z;
                let dan = dn * (1.0 - n * n);
                let dr = dan * hn;
                work.da[j] = dr * r * (1.0 - r);
                work.da[hd + j] = dz * z * (1.0 - z);
                work.da[2 * hd + j] = dan;
            }
            // Input side: dW_ih += da ⊗ x, db_ih += da.
            for g in 0..3 * hd {
                let a = work.da[g];
                grad[b_ih + g] += a;
                for (gw, &xv) in grad[w_ih + g * d..][..d].iter_mut().zip(x) {
                    *gw += a * xv;
                }
            }
            // Hidden side (the n block scaled by r): dW_hh += dah ⊗ h_{t−1}, db_hh += dah,
            // ∂L/∂h_{t−1} += W_hhᵀ dah.
            for g in 0..3 * hd {
                let a = if g >= 2 * hd { work.da[g] * work.r[s * hd + g - 2 * hd] } else { work.da[g] };
                grad[b_hh + g] += a;
                let (wrow, grow) = (&params[w_hh + g * hd..][..hd], &mut grad[w_hh + g * hd..][..hd]);
                for j in 0..hd {
                    grow[j] += a * h_prev[j];
                    work.dh_prev[j] += a * wrow[j];
                }
            }
            std::mem::swap(&mut work.dh, &mut work.dh_prev);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loss(net: &Gru, p: &[f32], xs: &[f32], ys: &[f32], work: &mut GruWork) -> f64 {
        let mut out = vec![0.0; ys.len()];
        net.forward_sequence(p, xs, &mut out, work).unwrap();
        out.iter().zip(ys).map(|(&o, &y)| 0.5 * ((o - y) as f64).powi(2)).sum()
    }

    #[test]
    fn gradient_matches_finite_differences_for_every_parameter() {
        let net = Gru::new(3, 4, 2).unwrap();
        let mut rng = crate::rng::split(7, "gru-test");
        // Weights scaled up from PyTorch's init so that every gate is away from its linear range.
        let p: Vec<f32> = net.init(&mut rng).iter().map(|v| 2.0 * v).collect();
        let t = 6;
        let xs: Vec<f32> = (0..t * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ys: Vec<f32> = (0..t * 2).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut work = GruWork::default();
        let mut out = vec![0.0; t * 2];
        net.forward_sequence(&p, &xs, &mut out, &mut work).unwrap();
        let dout: Vec<f32> = out.iter().zip(&ys).map(|(o, y)| o - y).collect();
        let mut grad = vec![0.0; net.n_params()];
        net.backward_sequence(&p, &xs, &dout, &mut work, &mut grad).unwrap();
        // Central differences in f64 of the f32 loss, step 1e-2 (the loss is smooth; f32 rounding
        // of a sum of ~12 squares is ~1e-6, so the difference quotient is good to ~1e-4).
        let eps = 1e-2f32;
        let mut worst = 0.0f64;
        for i in 0..net.n_params() {
            let (mut up, mut dn) = (p.clone(), p.clone());
            up[i] += eps;
            dn[i] -= eps;
            let fd = (loss(&net, &up, &xs, &ys, &mut work) - loss(&net, &dn, &xs, &ys, &mut work))
                / (2.0 * eps as f64);
            let err = (fd - grad[i] as f64).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            assert!(err < 2e-3, "parameter {i}: backprop {} vs finite difference {fd}", grad[i]);
        }
        assert!(worst > 0.0);
    }

    #[test]
    fn step_equals_the_sequence_pass() {
        let net = Gru::new(2, 5, 3).unwrap();
        let mut rng = crate::rng::split(3, "gru-test");
        let p = net.init(&mut rng);
        let xs: Vec<f32> = (0..8 * 2).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut seq = vec![0.0; 8 * 3];
        net.forward_sequence(&p, &xs, &mut seq, &mut GruWork::default()).unwrap();
        let (mut h, mut scratch, mut y) = (vec![0.0; 5], vec![0.0; 15], vec![0.0; 3]);
        for s in 0..8 {
            net.step(&p, &xs[s * 2..s * 2 + 2], &mut h, &mut scratch, &mut y);
            for k in 0..3 {
                assert!((y[k] - seq[s * 3 + k]).abs() < 1e-5, "step {s}: {} vs {}", y[k], seq[s * 3 + k]);
            }
        }
    }
}
