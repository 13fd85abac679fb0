//! Gymnasium's `TimeLimit` wrapper: after `max_episode_steps` steps the episode is `truncated`.
//!
//! The wrapper only ever sets `truncated`, never `terminated`: running out of time is not an MDP
//! end, and learners bootstrap through it. It also enforces the order of calls (Gymnasium's
//! `OrderEnforcing`): `step` before `reset` is an error.

use super::{Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Step};

/// Truncates episodes after `spec().max_episode_steps` steps.
#[derive(Clone, Debug)]
pub struct TimeLimit<E> {
    inner: E,
    spec: EnvSpec,
    max_steps: usize,
    elapsed: usize,
    started: bool,
}

impl<E: Env> TimeLimit<E> {
    /// Wrap `inner`, truncating after `max_steps` steps (recorded in the spec).
    pub fn new(inner: E, max_steps: usize) -> Self {
        let mut spec = inner.spec().clone();
        spec.max_episode_steps = Some(max_steps);
        Self { inner, spec, max_steps, elapsed: 0, started: false }
    }
    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> usize {
        self.elapsed
    }
    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.inner.reset(seed, obs)?;
        self.elapsed = 0;
        self.started = true;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        if !self.started {
            return Err(EnvError::NeedsReset {
                env: self.spec.id.clone(),
                what: "step() called before reset()",
            });
        }
        let mut step = self.inner.step(action, obs)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_steps {
            step.truncated = true;
        }
        Ok(step)
    }
    fn render_text(&self) -> String {
        self.inner.render_text()
    }
    fn tabular(&self) -> Option<&crate::env::tabular::TabularMdp> {
        self.inner.tabular()
    }
}

impl<E: Simulator + Clone + 'static> Simulator for TimeLimit<E> {
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn snapshot(&self) -> Snapshot {
        let mut s = self.inner.snapshot();
        s.elapsed_steps = self.elapsed;
        s.started = self.started;
        s
    }
    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        self.inner.restore(snapshot)?;
        self.elapsed = snapshot.elapsed_steps;
        self.started = snapshot.started;
        Ok(())
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        self.inner.as_any()
    }
}
