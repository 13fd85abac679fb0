//! A recurrent policy: a [`Gru`] over standardised observations whose read-out is the action
//! (the mean for `Box` actions, logits for `Discrete` ones), with the hidden state carried from
//! step to step and cleared by [`Policy::reset`] at each episode's start.
//!
//! A Markovian policy maps the current observation to an action; this one maps the history
//! `o_0 … o_t` to an action through `h_t = GRU(o_t, h_{t−1})`, so it can act on what an earlier
//! observation showed and the current one does not (issue 13 §2, the lecture's non-Markovian
//! expert). Trained by [`crate::algos::bc_recurrent`]. Acting allocates nothing: the hidden state
//! and the buffers live in the policy.

use crate::env::Policy;
use crate::env::{Action, Space};
use crate::nn::Gru;
use crate::policy::PolicyHead;
use crate::rng::Rng;

/// A GRU policy (module docs).
#[derive(Clone, Debug)]
pub struct GruPolicy {
    net: Gru,
    params: Vec<f32>,
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    action_space: Space,
    h: Vec<f32>,
    x: Vec<f32>,
    scratch: Vec<f32>,
    out: Vec<f32>,
}

impl GruPolicy {
    /// A policy from a network, its parameters and the input standardisation `(o − mean) ·
    /// inv_std`. The lengths must agree with `net` and the action space with its read-out (one
    /// output per `Box` coordinate, or one logit per `Discrete` action).
    pub fn new(
        net: Gru,
        params: Vec<f32>,
        mean: Vec<f32>,
        inv_std: Vec<f32>,
        action_space: Space,
    ) -> Result<Self, String> {
        let d_out = match &action_space {
            Space::Discrete(n) => n.n(),
            Space::Box(b) => b.dim(),
        };
        if params.len() != net.n_params()
            || mean.len() != net.input_dim()
            || inv_std.len() != net.input_dim()
            || d_out != net.output_dim()
        {
            return Err(format!(
                "GRU policy: {} parameters (expected {}), standardisation {} / {} (expected {}), \
                 action space {action_space} needs {d_out} outputs (the network has {})",
                params.len(),
                net.n_params(),
                mean.len(),
                inv_std.len(),
                net.input_dim(),
                net.output_dim()
            ));
        }
        let (h, d, o) = (net.hidden(), net.input_dim(), net.output_dim());
        Ok(Self {
            net,
            params,
            mean,
            inv_std,
            action_space,
            h: vec![0.0; h],
            x: vec![0.0; d],
            scratch: vec![0.0; 3 * h],
            out: vec![0.0; o],
        })
    }
    /// The network.
    pub fn net(&self) -> &Gru {
        &self.net
    }
    /// The flat parameters ([`Gru`]'s layout).
    pub fn params(&self) -> &[f32] {
        &self.params
    }
    /// The hidden state after the last [`Policy::act`] (zeros after [`Policy::reset`]).
    pub fn hidden_state(&self) -> &[f32] {
        &self.h
    }
}

impl Policy for GruPolicy {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        for ((x, &o), (&m, &s)) in self.x.iter_mut().zip(obs).zip(self.mean.iter().zip(&self.inv_std)) {
            *x = (o - m) * s;
        }
        self.net.step(&self.params, &self.x, &mut self.h, &mut self.scratch, &mut self.out);
        // The read-out as the action: the argmax of the logits, or the mean clipped to the bounds
        // (the MLP policies' mode, `PolicyHead::mode`).
        PolicyHead::UnitGaussian.mode(&self.out, &self.action_space)
    }
    fn reset(&mut self) {
        self.h.fill(0.0);
    }
    fn name(&self) -> String {
        format!("gru:{}", self.net.hidden())
    }
}
