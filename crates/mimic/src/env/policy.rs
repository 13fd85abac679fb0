//! Policies: maps from observations to actions.
//!
//! A [`Policy`] acts on the learner's observation (a flat `f32` slice) and may draw from an explicit
//! generator. Deterministic policies ignore it. [`RandomPolicy`] samples the action space uniformly,
//! as Gymnasium's `action_space.sample()` does.

use crate::env::{Action, Space};
use crate::rng::Rng;

/// A (possibly stochastic) policy π(a | o).
pub trait Policy: Send {
    /// Choose an action for observation `obs`.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Action;
    /// Called at the start of each episode (for policies with memory). Default: nothing.
    fn reset(&mut self) {}
    /// A short name for reports, e.g. `random`, `heuristic:CartPole-v1`.
    fn name(&self) -> String;
}

impl<P: Policy + ?Sized> Policy for Box<P> {
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Action {
        (**self).act(obs, rng)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn name(&self) -> String {
        (**self).name()
    }
}

/// Uniformly random actions from a space.
#[derive(Clone, Debug)]
pub struct RandomPolicy {
    space: Space,
}

impl RandomPolicy {
    /// Sample from `space`.
    pub fn new(space: Space) -> Self {
        Self { space }
    }
}

impl Policy for RandomPolicy {
    fn act(&mut self, _obs: &[f32], rng: &mut Rng) -> Action {
        self.space.sample(rng)
    }
    fn name(&self) -> String {
        "random".into()
    }
}

/// A deterministic policy from a closure over the observation.
pub struct FnPolicy<F> {
    name: String,
    f: F,
}

impl<F: FnMut(&[f32]) -> Action + Send> FnPolicy<F> {
    /// Wrap `f` under `name`.
    pub fn new(name: impl Into<String>, f: F) -> Self {
        Self { name: name.into(), f }
    }
}

impl<F: FnMut(&[f32]) -> Action + Send> Policy for FnPolicy<F> {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        (self.f)(obs)
    }
    fn name(&self) -> String {
        self.name.clone()
    }
}
