//! The `heuristic` expert: an environment's scripted controller, queried on the learner's
//! observation.
//!
//! The controllers live with the environments ([`crate::envs::heuristic`]); this wrapper makes any
//! [`Policy`] an [`Expert`], so it can label every state DAgger visits. It reads only the
//! observation (no privileged information).

use super::{unfit, Expert, ExpertError};
use crate::env::{Action, EnvSpec, Simulator};
use crate::env::Policy;
use crate::rng::Rng;

/// A policy used as an expert.
pub struct HeuristicExpert {
    policy: Box<dyn Policy>,
    action_space: crate::env::Space,
}

impl HeuristicExpert {
    /// The scripted controller of `spec.id`; an error if the env has none.
    pub fn new(spec: &EnvSpec) -> Result<Self, ExpertError> {
        let policy = crate::envs::heuristic(&spec.id)
            .ok_or_else(|| unfit("heuristic", &spec.id, "this environment has no scripted controller"))?;
        Ok(Self { policy, action_space: spec.action_space.clone() })
    }

    /// Any policy as an expert for an env of `spec` (e.g. a hand-written rule in a test).
    pub fn from_policy(policy: Box<dyn Policy>, spec: &EnvSpec) -> Self {
        Self { policy, action_space: spec.action_space.clone() }
    }
}

impl Expert for HeuristicExpert {
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError> {
        let a = self.policy.act(obs, rng);
        if !self.action_space.contains(&a) {
            return Err(unfit(
                &self.name(),
                &sim.spec().id,
                format!("it returned {a:?}, outside {}", self.action_space),
            ));
        }
        Ok(a)
    }
    fn reset(&mut self) {
        self.policy.reset()
    }
    fn name(&self) -> String {
        // The envs' controllers are already named `heuristic:ENV`; say it once.
        let p = self.policy.name();
        if p.starts_with("heuristic") {
            p
        } else {
            format!("heuristic:{p}")
        }
    }
}

#[cfg(test)]
mod name_tests {
    use super::*;

    #[test]
    fn the_name_says_heuristic_once() {
        // Before: `heuristic:heuristic:CartPole-v1`.
        let env = crate::envs::make("CartPole-v1").unwrap();
        assert_eq!(HeuristicExpert::new(env.spec()).unwrap().name(), "heuristic:CartPole-v1");
    }
}
