//! The `policy:RUN` expert: a trained mimic policy loaded from a run folder.
//!
//! A run folder holds `policy.json`, a [`LearnedPolicy`] as written by
//! [`LearnedPolicy::to_json`] (what BC and DAgger runs save; see
//! [`crate::algos::dagger::DaggerTrainer::save`]). The path may also name the JSON file itself.
//! Loading checks that the policy was trained for this env (its recorded env id, and its
//! observation and action spaces), so that a run for another env is a clear error. The expert acts
//! with the policy's mode (argmax or mean) on the observation.

use std::path::{Path, PathBuf};

use super::{Expert, ExpertError};
use crate::approx::policy::LearnedPolicy;
use crate::env::{Action, EnvSpec, Simulator};
use crate::rng::Rng;

/// File name of the policy in a run folder.
pub const POLICY_FILE: &str = "policy.json";

/// A saved policy used as an expert.
pub struct PolicyExpert {
    policy: LearnedPolicy,
    path: PathBuf,
}

impl PolicyExpert {
    /// Load `run/policy.json` (or `run` itself if it is a file) for an env of `spec`.
    pub fn load(run: &Path, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let file = if run.is_dir() { run.join(POLICY_FILE) } else { run.to_path_buf() };
        let err = |why: String| ExpertError::Load { path: file.clone(), why };
        let text = std::fs::read_to_string(&file).map_err(|e| err(e.to_string()))?;
        let policy = LearnedPolicy::from_json(&text).map_err(|e| err(e.to_string()))?;
        let mut expert = Self::new(policy, spec).map_err(|e| match e {
            ExpertError::Load { why, .. } => err(why),
            other => other,
        })?;
        expert.path = file;
        Ok(expert)
    }

    /// Use `policy` as an expert for an env of `spec`, checking that it was trained for it.
    pub fn new(policy: LearnedPolicy, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let err = |why: String| ExpertError::Load { path: PathBuf::new(), why };
        if let Some(id) = policy.env_id() {
            if id != spec.id {
                return Err(err(format!("the policy was trained on {id}, not {}", spec.id)));
            }
        }
        if policy.observation_space() != &spec.observation_space
            || policy.action_space() != &spec.action_space
        {
            return Err(err(format!(
                "the policy's spaces {} → {} are not {}'s {} → {}",
                policy.observation_space(),
                policy.action_space(),
                spec.id,
                spec.observation_space,
                spec.action_space
            )));
        }
        Ok(Self { policy, path: PathBuf::new() })
    }
}

impl Expert for PolicyExpert {
    fn label(&mut self, _sim: &dyn Simulator, obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        Ok(self.policy.act_mode(obs))
    }
    fn name(&self) -> String {
        format!("policy:{}", self.path.display())
    }
}
