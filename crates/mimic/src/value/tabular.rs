//! Tabular value functions: one number per state (V) or state-action pair (Q).
//!
//! The observation is one `f32` holding the state index of a `Discrete(n)` space. The semi-gradient
//! update with one-hot gradients touches one entry (Sutton & Barto 2018, eq. 6.8 form):
//! `Q(S,A) ← Q(S,A) + α [U − Q(S,A)]`.

use super::{check_update, discrete_index, ApproxError, QFunction, ValueFunction};
use crate::numeric::argmax;

/// `Q(s, a)` as a dense `n_states × n_actions` table (row `s` holds the actions of state `s`).
#[derive(Clone, Debug, PartialEq)]
pub struct TabularQ {
    n_states: usize,
    n_actions: usize,
    table: Vec<f64>,
}

impl TabularQ {
    /// A table filled with `init` (e.g. 0, or an optimistic value); sizes must be positive and
    /// `init` finite.
    ///
    /// ```
    /// use mimic::value::{QFunction, TabularQ};
    /// let mut q = TabularQ::new(3, 2, 0.0).unwrap();
    /// let delta = q.update(&[1.0], 0, 10.0, 0.1).unwrap();
    /// assert_eq!(delta, 10.0);
    /// assert_eq!(q.q(&[1.0], 0).unwrap(), 1.0); // moved by α·(target − q) = 0.1 · 10
    /// assert_eq!(q.greedy(&[1.0]).unwrap(), 0);
    /// assert_eq!(q.greedy(&[2.0]).unwrap(), 0); // ties: lowest index
    /// ```
    pub fn new(n_states: usize, n_actions: usize, init: f64) -> Result<Self, ApproxError> {
        if n_states == 0 || n_actions == 0 {
            return Err(ApproxError::Config(format!(
                "a Q table needs at least one state and one action, got {n_states} x {n_actions}"
            )));
        }
        if !init.is_finite() {
            return Err(ApproxError::BadNumber { what: "initial value", value: init, extra: "" });
        }
        let len = n_states
            .checked_mul(n_actions)
            .ok_or_else(|| ApproxError::Config(format!("a {n_states} x {n_actions} Q table is too large")))?;
        Ok(Self { n_states, n_actions, table: vec![init; len] })
    }
    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }
    /// The row `Q(s, ·)` of a state index.
    pub fn row(&self, s: usize) -> Option<&[f64]> {
        (s < self.n_states).then(|| &self.table[s * self.n_actions..(s + 1) * self.n_actions])
    }
    fn check_action(&self, a: usize) -> Result<(), ApproxError> {
        if a >= self.n_actions {
            return Err(ApproxError::Action { action: a, n_actions: self.n_actions });
        }
        Ok(())
    }
}

impl QFunction for TabularQ {
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn q(&mut self, obs: &[f32], a: usize) -> Result<f64, ApproxError> {
        self.check_action(a)?;
        let s = discrete_index(obs, self.n_states)?;
        Ok(self.table[s * self.n_actions + a])
    }
    fn q_values(&mut self, obs: &[f32], out: &mut [f64]) -> Result<(), ApproxError> {
        if out.len() != self.n_actions {
            return Err(ApproxError::BufLen { what: "q-values", got: out.len(), expected: self.n_actions });
        }
        let s = discrete_index(obs, self.n_states)?;
        out.copy_from_slice(&self.table[s * self.n_actions..(s + 1) * self.n_actions]);
        Ok(())
    }
    fn greedy(&mut self, obs: &[f32]) -> Result<usize, ApproxError> {
        let s = discrete_index(obs, self.n_states)?;
        Ok(argmax(&self.table[s * self.n_actions..(s + 1) * self.n_actions]))
    }
    fn update(&mut self, obs: &[f32], a: usize, target: f64, step_size: f64) -> Result<f64, ApproxError> {
        self.check_action(a)?;
        check_update(target, step_size)?;
        let s = discrete_index(obs, self.n_states)?;
        let entry = &mut self.table[s * self.n_actions + a];
        // Q(S,A) ← Q(S,A) + α [U − Q(S,A)]
        let delta = target - *entry;
        *entry += step_size * delta;
        Ok(delta)
    }
    fn params(&self) -> &[f64] {
        &self.table
    }
    fn params_mut(&mut self) -> &mut [f64] {
        &mut self.table
    }
    fn name(&self) -> String {
        format!("tabular({}x{})", self.n_states, self.n_actions)
    }
}

/// `V(s)` as a dense table over `n_states` states.
#[derive(Clone, Debug, PartialEq)]
pub struct TabularV {
    table: Vec<f64>,
}

impl TabularV {
    /// A table of `n_states >= 1` entries filled with a finite `init`.
    pub fn new(n_states: usize, init: f64) -> Result<Self, ApproxError> {
        if n_states == 0 {
            return Err(ApproxError::Config("a V table needs at least one state".into()));
        }
        if !init.is_finite() {
            return Err(ApproxError::BadNumber { what: "initial value", value: init, extra: "" });
        }
        Ok(Self { table: vec![init; n_states] })
    }
    /// The values, indexed by state.
    pub fn values(&self) -> &[f64] {
        &self.table
    }
}

impl ValueFunction for TabularV {
    fn value(&mut self, obs: &[f32]) -> Result<f64, ApproxError> {
        Ok(self.table[discrete_index(obs, self.table.len())?])
    }
    fn update(&mut self, obs: &[f32], target: f64, step_size: f64) -> Result<f64, ApproxError> {
        check_update(target, step_size)?;
        let s = discrete_index(obs, self.table.len())?;
        // V(S) ← V(S) + α [U − V(S)]
        let delta = target - self.table[s];
        self.table[s] += step_size * delta;
        Ok(delta)
    }
    fn params(&self) -> &[f64] {
        &self.table
    }
    fn params_mut(&mut self) -> &mut [f64] {
        &mut self.table
    }
    fn name(&self) -> String {
        format!("tabular({})", self.table.len())
    }
}
