//! Built-in environments and the registry that makes them by id.
//!
//! Classic control (exact to Gymnasium 1.x, seeds included): `CartPole-v1`, `MountainCar-v0`,
//! `MountainCarContinuous-v0`, `Acrobot-v1`, `Pendulum-v1`. Tabular MDPs with their full model
//! (see [`crate::env::tabular`]): `FrozenLake-v1` (4x4, and `FrozenLake8x8-v1`; slippery or not),
//! `CliffWalking-v0`, a configurable `GridWorld`, and the lecture's `DistributionShift-v0`.
//! Fitted Q-iteration's benchmark: `CarOnHill-v0` ([`car_on_hill`], Ernst et al. 2005). Tasks
//! where imitation fails ([`failure`]): `Obstacle2D-v0`, `Obstacle2DGap-v0`, `MultiRoute-v0`,
//! `Cue-v0`.
//!
//! [`make`] returns the environment wrapped in its [`TimeLimit`](crate::env::TimeLimit), as
//! `gymnasium.make` does.

pub mod car_on_hill;
pub mod classic;
pub mod failure;
pub mod toytext;

use crate::env::{EnvError, EnvSpec, Simulator};

/// Make a registered environment by id, wrapped in its time limit.
pub fn make(id: &str) -> Result<Box<dyn Simulator>, EnvError> {
    registry().find(|e| e.id == id).map(|e| (e.make)()).ok_or_else(|| {
        let known: Vec<&str> = registry().map(|e| e.id).collect();
        EnvError::Make(format!("unknown environment id '{id}'; known ids: {}", known.join(", ")))
    })
}

/// One registry entry.
pub struct Registered {
    /// The id, as in Gymnasium where the env exists there.
    pub id: &'static str,
    /// One line on what it is.
    pub description: &'static str,
    /// Constructor (with the time limit applied).
    pub make: fn() -> Box<dyn Simulator>,
}

/// Every built-in environment.
pub fn registry() -> impl Iterator<Item = &'static Registered> {
    classic::ENTRIES.iter().chain(toytext::ENTRIES.iter()).chain(car_on_hill::ENTRIES.iter())
        .chain(failure::ENTRIES.iter())
}

/// The specs of every built-in environment (for `mimic envs`).
pub fn specs() -> Vec<EnvSpec> {
    registry().map(|e| (e.make)().spec().clone()).collect()
}

/// The scripted controller ("heuristic" policy) for an env id, if it has one.
pub fn heuristic(id: &str) -> Option<Box<dyn crate::policy::Policy>> {
    classic::heuristic(id)
}
