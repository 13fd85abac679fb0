//! Built-in environments and the registry that makes them by id. Floor 5: imports only `env`
//! (and `rng`); never a learner.
//!
//! Classic control (exact to Gymnasium 1.x, seeds included): `CartPole-v1`, `MountainCar-v0`,
//! `MountainCarContinuous-v0`, `Acrobot-v1`, `Pendulum-v1`. Tabular MDPs with their full model
//! (see [`crate::env::tabular`]): `FrozenLake-v1` (4x4, and `FrozenLake8x8-v1`; slippery or not),
//! `CliffWalking-v0`, a configurable `GridWorld`, and the lecture's `DistributionShift-v0`.
//! Fitted Q-iteration's benchmark: `CarOnHill-v0` ([`car_on_hill`], Ernst et al. 2005).
//! Tasks where imitation fails ([`failure`]): `Obstacle2D-v0`, `Obstacle2DGap-v0`,
//! `MultiRoute-v0`, `Cue-v0`.
//! The lecture's AutoRally example: `Racing-v0` ([`racing`]), which takes kwargs.
//!
//! Kwargs, the way `gym.make(id, **kwargs)` takes them: [`EnvKwargs`] parses `key=value` pairs
//! separated by commas (`track=circuit,obs=camera`); [`make_with`] passes them to the envs that
//! take any ([`KWARGS_ENVS`]) and rejects them for the others. `make(id)` is `make_with(id, none)`.
//!
//! [`make`] returns the environment wrapped in its [`TimeLimit`](crate::env::TimeLimit), as
//! `gymnasium.make` does.

pub mod car_on_hill;
pub mod classic;
pub mod failure;
pub mod racing;
pub mod toytext;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::env::{EnvError, EnvSpec, Simulator};

/// Keyword arguments for an environment constructor: `key=value` pairs in the order given
/// (keys unique; values are strings the env parses and cannot hold commas). Displays as it parses:
/// `track=circuit,obs=camera`; the empty string is no kwargs.
///
/// ```
/// use mimic::envs::EnvKwargs;
/// let kw: EnvKwargs = "track=circuit, obs=camera".parse().unwrap();
/// assert_eq!(kw.get("obs"), Some("camera"));
/// assert_eq!(kw.to_string(), "track=circuit,obs=camera");
/// assert!("track".parse::<EnvKwargs>().unwrap_err().to_string().contains("key=value"));
/// ```
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct EnvKwargs {
    pairs: Vec<(String, String)>,
}

impl EnvKwargs {
    /// No kwargs.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
    /// The value of `key`, if given.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.pairs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
    /// The pairs in order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.pairs.iter().map(|(k, v)| (k.as_str(), v.as_str()))
    }
    /// These kwargs with `over`'s on top: a key of `over` replaces the value of the same key in
    /// place, new keys are appended in `over`'s order.
    ///
    /// ```
    /// use mimic::envs::EnvKwargs;
    /// let base: EnvKwargs = "track=circuit,obs=lidar,speed=6".parse().unwrap();
    /// let kw = base.merged(&"obs=state,beams=8".parse().unwrap());
    /// assert_eq!(kw.to_string(), "track=circuit,obs=state,speed=6,beams=8");
    /// ```
    pub fn merged(&self, over: &EnvKwargs) -> EnvKwargs {
        let mut pairs = self.pairs.clone();
        for (k, v) in &over.pairs {
            match pairs.iter_mut().find(|(p, _)| p == k) {
                Some(slot) => slot.1 = v.clone(),
                None => pairs.push((k.clone(), v.clone())),
            }
        }
        EnvKwargs { pairs }
    }
    /// An error naming the first key not in `valid` and listing the valid ones.
    pub fn check_keys(&self, env: &str, valid: &[&str]) -> Result<(), EnvError> {
        match self.pairs.iter().find(|(k, _)| !valid.contains(&k.as_str())) {
            None => Ok(()),
            Some((k, _)) => {
                Err(EnvError::Make(format!("{env}: unknown kwarg '{k}'; valid kwargs: {}", valid.join(", "))))
            }
        }
    }
}

impl FromStr for EnvKwargs {
    type Err = EnvError;
    fn from_str(s: &str) -> Result<Self, EnvError> {
        let mut pairs: Vec<(String, String)> = Vec::new();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let Some((k, v)) = item.split_once('=') else {
                return Err(EnvError::Make(format!("env kwargs {s:?}: {item:?} is not key=value")));
            };
            let (k, v) = (k.trim(), v.trim());
            if k.is_empty() {
                return Err(EnvError::Make(format!("env kwargs {s:?}: empty key in {item:?}")));
            }
            if pairs.iter().any(|(p, _)| p == k) {
                return Err(EnvError::Make(format!("env kwargs {s:?}: key '{k}' given twice")));
            }
            pairs.push((k.to_string(), v.to_string()));
        }
        Ok(Self { pairs })
    }
}

impl fmt::Display for EnvKwargs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (k, v)) in self.pairs.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{k}={v}")?;
        }
        Ok(())
    }
}

impl TryFrom<String> for EnvKwargs {
    type Error = EnvError;
    fn try_from(s: String) -> Result<Self, EnvError> {
        s.parse()
    }
}

impl From<EnvKwargs> for String {
    fn from(k: EnvKwargs) -> String {
        k.to_string()
    }
}

/// A constructor that takes kwargs (with the time limit applied).
pub type MakeWith = fn(&EnvKwargs) -> Result<Box<dyn Simulator>, EnvError>;

/// The registered environments that take kwargs, with their constructors.
pub const KWARGS_ENVS: &[(&str, MakeWith)] = &[(racing::ID, racing::make_with)];

/// Make a registered environment by id with kwargs, wrapped in its time limit. Empty kwargs are
/// [`make`]; kwargs for an env that takes none are an error.
pub fn make_with(id: &str, kwargs: &EnvKwargs) -> Result<Box<dyn Simulator>, EnvError> {
    if let Some((_, f)) = KWARGS_ENVS.iter().find(|(i, _)| *i == id) {
        return f(kwargs);
    }
    let env = make(id)?;
    if !kwargs.is_empty() {
        let takes: Vec<&str> = KWARGS_ENVS.iter().map(|(i, _)| *i).collect();
        return Err(EnvError::Make(format!(
            "{id} takes no kwargs (got '{kwargs}'); envs with kwargs: {}",
            takes.join(", ")
        )));
    }
    Ok(env)
}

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
    classic::ENTRIES
        .iter()
        .chain(toytext::ENTRIES.iter())
        .chain(car_on_hill::ENTRIES.iter())
        .chain(racing::ENTRIES.iter())
        .chain(failure::ENTRIES.iter())
}

/// The specs of every built-in environment (for `mimic envs`).
pub fn specs() -> Vec<EnvSpec> {
    registry().map(|e| (e.make)().spec().clone()).collect()
}

/// The scripted controller ("heuristic" policy) for an env id, if it has one.
pub fn heuristic(id: &str) -> Option<Box<dyn crate::env::Policy>> {
    classic::heuristic(id)
}
