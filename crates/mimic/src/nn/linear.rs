//! A linear model `y = xW + b`, with its gradient written by hand (no framework).
//!
//! On one-hot inputs it is a table: output `j` for input state `s` is `W[s, j] + b_j`, which makes
//! fitted Q-iteration on tabular features reproduce exact dynamic programming (the known-answer
//! test in `tests/dqn.rs`). On other features it is least-squares regression (`∂L/∂W = xᵀ ∂L/∂y`).

use rand::Rng as _;

use super::{check_len, Model, ModelSpec, NnError};
use crate::rng::Rng;

/// `y = xW + b` with `W` stored `[d_in, d_out]` row-major, then `b` (the same layout as one
/// [`super::Mlp`] layer).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearModel {
    d_in: usize,
    d_out: usize,
    params: Vec<f32>,
}

impl LinearModel {
    /// All-zero weights and bias.
    pub fn zeros(d_in: usize, d_out: usize) -> Result<Self, NnError> {
        if d_in == 0 || d_out == 0 {
            return Err(NnError::Config {
                name: "linear model size",
                value: format!("{d_in} x {d_out}"),
                why: "both widths must be at least 1",
            });
        }
        Ok(Self { d_in, d_out, params: vec![0.0; d_in * d_out + d_out] })
    }
    /// PyTorch's `nn.Linear` initialisation, `U(−1/√d_in, 1/√d_in)`, from `rng`.
    pub fn new(d_in: usize, d_out: usize, rng: &mut Rng) -> Result<Self, NnError> {
        let mut m = Self::zeros(d_in, d_out)?;
        let bound = 1.0 / (d_in as f32).sqrt();
        m.params.iter_mut().for_each(|p| *p = rng.random_range(-bound..bound));
        Ok(m)
    }
}

impl Model for LinearModel {
    fn input_dim(&self) -> usize {
        self.d_in
    }
    fn output_dim(&self) -> usize {
        self.d_out
    }
    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    fn param_tensors(&self) -> Vec<(String, Vec<usize>, usize)> {
        vec![
            ("weight".into(), vec![self.d_in, self.d_out], 0),
            ("bias".into(), vec![self.d_out], self.d_in * self.d_out),
        ]
    }
    fn predict(&self, x: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        check_len("input batch", x.len(), n * self.d_in)?;
        out.resize(n * self.d_out, 0.0);
        for (xi, yi) in x.chunks_exact(self.d_in).zip(out.chunks_exact_mut(self.d_out)) {
            self.predict_one(xi, yi);
        }
        Ok(())
    }
    fn predict_one(&self, x: &[f32], out: &mut [f32]) {
        let (w, b) = self.params.split_at(self.d_in * self.d_out);
        out.copy_from_slice(b);
        for (i, &xi) in x.iter().enumerate() {
            if xi != 0.0 {
                for (o, &wij) in out.iter_mut().zip(&w[i * self.d_out..(i + 1) * self.d_out]) {
                    *o += xi * wij;
                }
            }
        }
    }
    fn grad_with(
        &self,
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        check_len("gradient buffer", grad.len(), self.params.len())?;
        let mut out = Vec::with_capacity(n * self.d_out);
        self.predict(x, n, &mut out)?;
        let mut dout = vec![0.0; n * self.d_out];
        let l = head(&out, &mut dout);
        if !l.is_finite() {
            return Err(NnError::NonFinite { loss: l });
        }
        grad.fill(0.0);
        let (gw, gb) = grad.split_at_mut(self.d_in * self.d_out);
        for (xi, di) in x.chunks_exact(self.d_in).zip(dout.chunks_exact(self.d_out)) {
            // ∂L/∂W = xᵀ ∂L/∂y, ∂L/∂b = Σ_rows ∂L/∂y
            for (i, &xv) in xi.iter().enumerate() {
                if xv != 0.0 {
                    for (g, &d) in gw[i * self.d_out..(i + 1) * self.d_out].iter_mut().zip(di) {
                        *g += xv * d;
                    }
                }
            }
            for (g, &d) in gb.iter_mut().zip(di) {
                *g += d;
            }
        }
        Ok(l)
    }
    fn spec(&self) -> ModelSpec {
        ModelSpec::Linear { input: self.d_in, output: self.d_out }
    }
}
