//! The environment API, with Gymnasium's contract: `Env`, `Simulator`, spaces, `TimeLimit`,
//! vector envs, the `Policy` trait, tabular models and their exact solvers. Floor 1: imports only
//! `numeric` and `rng`.
//!
//! An [`Env`] is a Markov decision process one steps through: [`Env::reset`] with an optional seed
//! writes the first observation, [`Env::step`] applies an action and returns the reward and the two
//! end flags, kept apart everywhere in mimic:
//! - `terminated`: the MDP reached a terminal state; the value beyond it is zero, so learners stop
//!   bootstrapping there;
//! - `truncated`: the episode was cut short from outside (the time limit, [`TimeLimit`]); the state
//!   still has a future, so learners bootstrap through it.
//!
//! Built-in environments never set `truncated` themselves: as in Gymnasium, the [`TimeLimit`]
//! wrapper that [`crate::envs::make`] puts around each of them does.
//!
//! Observations are flat `f32` slices written into a caller's buffer (no allocation per step);
//! a `Discrete(n)` observation is one number holding the state index. Actions are [`Action`]s.
//!
//! A [`Simulator`] is an environment whose whole state can be read ([`Simulator::state`], possibly
//! more than the observation shows: privileged information for experts) and saved and restored
//! ([`Simulator::snapshot`], [`Simulator::restore`]), so that a planner can try actions and roll back.

pub mod check;
pub mod dp;
pub mod policy;
pub mod seeding;
mod space;
pub mod tabular;
mod time_limit;
pub mod vector;

pub use policy::{Policy, RandomPolicy};
pub use space::{BoxSpace, Discrete, Space, SpaceError};
pub use time_limit::TimeLimit;

use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

use seeding::GymRng;

/// Storage for continuous actions: up to 4 numbers inline, no heap allocation per step.
pub type ActionVec = SmallVec<[f32; 4]>;

/// An action: an index for `Discrete` spaces, a flat `f32` vector for `Box` spaces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Action {
    /// An element of `Discrete(n)`.
    Discrete(usize),
    /// An element of a `Box`, flat.
    Continuous(ActionVec),
}

impl Action {
    /// A continuous action from a slice.
    pub fn continuous(v: &[f32]) -> Self {
        Action::Continuous(ActionVec::from_slice(v))
    }
    /// The index of a discrete action.
    pub fn as_discrete(&self) -> Option<usize> {
        match self {
            Action::Discrete(i) => Some(*i),
            Action::Continuous(_) => None,
        }
    }
    /// The vector of a continuous action.
    pub fn as_continuous(&self) -> Option<&[f32]> {
        match self {
            Action::Discrete(_) => None,
            Action::Continuous(v) => Some(v),
        }
    }
}

/// What one [`Env::step`] returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Reward for the transition (Gymnasium returns a Python float: f64).
    pub reward: f64,
    /// The MDP reached a terminal state: do not bootstrap.
    pub terminated: bool,
    /// The episode was cut short (time limit): bootstrap.
    pub truncated: bool,
}

impl Step {
    /// Either flag: the episode is over and the env must be reset.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Static facts about an environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Registered id, e.g. `CartPole-v1`.
    pub id: String,
    /// Observation space.
    pub observation_space: Space,
    /// Action space.
    pub action_space: Space,
    /// Time limit applied by [`TimeLimit`] (Gymnasium's `max_episode_steps`), if any.
    pub max_episode_steps: Option<usize>,
    /// Gymnasium's `reward_threshold`, if it has one.
    pub reward_threshold: Option<f64>,
}

/// Errors an environment reports instead of panicking.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// The action is not in the action space.
    #[error("action {action:?} is not in the action space {space} of {env}")]
    InvalidAction {
        /// env id
        env: String,
        /// the offending action
        action: Action,
        /// the space it should be in
        space: Space,
    },
    /// `step` before the first `reset`, or `reset(None)` with no generator yet.
    #[error("{env}: {what}")]
    NeedsReset {
        /// env id
        env: String,
        /// what was wrong
        what: &'static str,
    },
    /// A snapshot from another environment, or of the wrong size.
    #[error("{env}: cannot restore snapshot: {why}")]
    BadSnapshot {
        /// env id
        env: String,
        /// why
        why: String,
    },
    /// An unknown id or bad constructor arguments.
    #[error("{0}")]
    Make(String),
    /// The observation buffer has the wrong length.
    #[error("{env}: observation buffer has length {got}, expected {expected}")]
    ObsBuffer {
        /// env id
        env: String,
        /// buffer length given
        got: usize,
        /// flat dimension of the observation space
        expected: usize,
    },
}

/// A reinforcement-learning environment with Gymnasium's contract (see the module docs).
pub trait Env: Send {
    /// Id, spaces and time limit.
    fn spec(&self) -> &EnvSpec;

    /// Start an episode and write the first observation into `obs`
    /// (length `spec().observation_space.flat_dim()`).
    ///
    /// `Some(seed)` reseeds the environment's generator exactly as Gymnasium's
    /// `reset(seed=seed)` does; `None` continues the current generator. `None` before any seed is
    /// an error: mimic has no hidden global randomness.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError>;

    /// Apply `action`, write the next observation into `obs`, return reward and end flags.
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError>;

    /// A short text picture of the current state, for `--render` in a terminal.
    fn render_text(&self) -> String {
        String::new()
    }

    /// The full tabular model, for environments that have one (toy-text MDPs). Default: `None`.
    fn tabular(&self) -> Option<&crate::env::tabular::TabularMdp> {
        None
    }
}

/// Everything needed to put a [`Simulator`] back where it was.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Id of the environment that made it.
    pub env_id: String,
    /// The full simulator state, as [`Simulator::state`] returns it.
    pub state: Vec<f64>,
    /// Internal bookkeeping that is not physical state (e.g. steps since termination), per env.
    pub extra: Vec<f64>,
    /// The environment's generator, if seeded.
    pub rng: Option<GymRng>,
    /// Steps taken in this episode (filled by [`TimeLimit`]).
    pub elapsed_steps: usize,
    /// Whether an episode is under way (reset was called and it has not ended).
    pub started: bool,
}

/// An environment whose full state can be read, saved and restored: what planners and
/// privileged experts need.
pub trait Simulator: Env {
    /// The full simulator state (e.g. CartPole's `[x, ẋ, θ, θ̇]` in float64; a tabular env's
    /// state index). May hold more than the observation.
    fn state(&self) -> &[f64];
    /// Save everything that determines the future given the actions.
    fn snapshot(&self) -> Snapshot;
    /// Restore a snapshot made by this kind of environment; replays the same future.
    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError>;
    /// A boxed copy (for planners that search on threads).
    fn boxed_clone(&self) -> Box<dyn Simulator>;
    /// The concrete environment, for env-specific experts and readers of env-specific per-step
    /// information (e.g. `envs::racing::racing_env`); wrappers forward to what they wrap.
    /// Default: `None`.
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        None
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn spec(&self) -> &EnvSpec {
        (**self).spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        (**self).reset(seed, obs)
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        (**self).step(action, obs)
    }
    fn render_text(&self) -> String {
        (**self).render_text()
    }
    fn tabular(&self) -> Option<&crate::env::tabular::TabularMdp> {
        (**self).tabular()
    }
}

impl<E: Simulator + ?Sized> Simulator for Box<E> {
    fn state(&self) -> &[f64] {
        (**self).state()
    }
    fn snapshot(&self) -> Snapshot {
        (**self).snapshot()
    }
    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        (**self).restore(snapshot)
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        (**self).boxed_clone()
    }
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        (**self).as_any()
    }
}

impl Clone for Box<dyn Simulator> {
    fn clone(&self) -> Self {
        self.boxed_clone()
    }
}

/// Check an action against a space, producing [`EnvError::InvalidAction`].
pub fn check_action(spec: &EnvSpec, action: &Action) -> Result<(), EnvError> {
    if spec.action_space.contains(action) {
        Ok(())
    } else {
        Err(EnvError::InvalidAction {
            env: spec.id.clone(),
            action: action.clone(),
            space: spec.action_space.clone(),
        })
    }
}

/// Check the observation buffer's length.
pub fn check_obs_buffer(spec: &EnvSpec, obs: &[f32]) -> Result<(), EnvError> {
    let expected = spec.observation_space.flat_dim();
    if obs.len() == expected {
        Ok(())
    } else {
        Err(EnvError::ObsBuffer { env: spec.id.clone(), got: obs.len(), expected })
    }
}

/// The environment generator after `reset(seed)`: reseed on `Some`, keep on `None`,
/// error if there is none yet.
pub fn reseed(rng: &mut Option<GymRng>, seed: Option<u64>, env: &str) -> Result<(), EnvError> {
    match seed {
        Some(s) => {
            *rng = Some(GymRng::from_seed(s));
            Ok(())
        }
        None if rng.is_some() => Ok(()),
        None => Err(EnvError::NeedsReset {
            env: env.to_string(),
            what: "reset(None) before any seed: pass a seed to the first reset",
        }),
    }
}
