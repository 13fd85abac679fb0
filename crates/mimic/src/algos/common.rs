//! Pieces shared by the classical value-based algorithms (TD, Monte-Carlo, LSTD, Sarsa,
//! Q-learning, Expected Sarsa): per-episode statistics, the schedule clock, ε-greedy action
//! selection, the control configuration and the error type.
//!
//! ε-greedy (Sutton & Barto 2018, §2.2, §5.4): with probability ε a uniformly random action, else
//! the greedy one, `argmax_a q̂(s, a)` with the lowest index among ties. Its action probabilities,
//! used by Expected Sarsa, are `π(a|s) = ε/|A| + (1 − ε)·[a = greedy(s)]`.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::value::{ApproxError, QFunction};
use crate::env::{Env, EnvError, Space};
use crate::rng::Rng;
use crate::schedule::{Schedule, ScheduleConfig, ScheduleError};
use crate::seeds::{EpisodeSeeds, Purpose};

/// One finished training episode of a classical value-based learner (TD, Monte-Carlo, LSTD,
/// Sarsa, Q-learning, Expected Sarsa): return, length, and the ε and α in effect at its end.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueEpisode {
    /// Episode number, from 0.
    pub episode: usize,
    /// Undiscounted sum of rewards.
    pub ret: f64,
    /// Number of steps.
    pub length: usize,
    /// Ended in a terminal state (else truncated by a time limit).
    pub terminated: bool,
    /// Exploration rate ε in effect at the episode's last step (0 for prediction).
    pub epsilon: f64,
    /// Step size α in effect at the episode's last step (NaN for Monte-Carlo sample averages).
    pub alpha: f64,
}

/// Per-episode returns and lengths of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    /// Undiscounted return of each episode.
    pub returns: Vec<f64>,
    /// Length of each episode.
    pub lengths: Vec<usize>,
    /// Total environment steps.
    pub steps: u64,
}

impl TrainLog {
    pub(crate) fn push(&mut self, s: &ValueEpisode) {
        self.returns.push(s.ret);
        self.lengths.push(s.length);
    }
}

/// What schedules count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// Environment steps taken so far (Stable-Baselines3's `num_timesteps`).
    #[default]
    Steps,
    /// Episodes finished so far.
    Episodes,
}

impl Clock {
    /// The schedule argument after `steps` steps and `episodes` finished episodes.
    pub fn tick(self, steps: u64, episodes: usize) -> u64 {
        match self {
            Clock::Steps => steps,
            Clock::Episodes => episodes as u64,
        }
    }
}

/// Errors from running an algorithm.
#[derive(Debug, thiserror::Error)]
pub enum AlgoError {
    /// The environment refused a call (boxed: `EnvError` is large and errors are rare).
    #[error(transparent)]
    Env(Box<EnvError>),
    /// The approximator refused an input.
    #[error(transparent)]
    Approx(#[from] ApproxError),
    /// A bad schedule.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// A config value out of range, or an environment the algorithm cannot handle.
    #[error("{0}")]
    Config(String),
    /// A linear system with no unique solution (LSTD).
    #[error("{0}")]
    Singular(String),
}

impl From<EnvError> for AlgoError {
    fn from(e: EnvError) -> Self {
        AlgoError::Env(Box::new(e))
    }
}

/// The run's episode seeds for `episodes` training episodes ([`crate::seeds`]): episode `k` is
/// reset with [`Purpose::Train`] seed `k` of run seed `seed` (`seed · 10⁶ + k`), so no training
/// episode is ever a selection or report episode. An error names the field for a run seed of
/// 10¹² or more, or more than 10⁶ episodes.
pub(crate) fn train_seeds(seed: u64, episodes: usize) -> Result<EpisodeSeeds, AlgoError> {
    let s = EpisodeSeeds::new(seed).map_err(|e| AlgoError::Config(format!("seed: {e}")))?;
    s.check_count(Purpose::Train, episodes as u64)
        .map_err(|e| AlgoError::Config(format!("episodes: {e}")))?;
    Ok(s)
}

/// The reset seed of training episode `k` (see [`train_seeds`]).
pub(crate) fn train_seed(seeds: &EpisodeSeeds, k: usize) -> Result<u64, AlgoError> {
    seeds.seed(Purpose::Train, k as u64).map_err(|e| AlgoError::Config(format!("episodes: {e}")))
}

/// Check a discount factor: `0 <= γ <= 1`.
pub(crate) fn check_gamma(gamma: f64) -> Result<(), AlgoError> {
    if !(0.0..=1.0).contains(&gamma) {
        return Err(AlgoError::Config(format!("gamma = {gamma} must be in [0, 1]")));
    }
    Ok(())
}

/// The number of discrete actions of `env`, checked against the Q function's.
pub(crate) fn discrete_actions(env: &dyn Env, q: &dyn QFunction) -> Result<usize, AlgoError> {
    match &env.spec().action_space {
        Space::Discrete(d) if d.n() == q.n_actions() => Ok(d.n()),
        Space::Discrete(d) => Err(AlgoError::Config(format!(
            "{} has {} actions but the Q function has {}",
            env.spec().id,
            d.n(),
            q.n_actions()
        ))),
        other => Err(AlgoError::Config(format!(
            "value-based control needs a Discrete action space; {} has {other}",
            env.spec().id
        ))),
    }
}

/// ε-greedy: with probability ε a uniform action, else `q.greedy(obs)`.
///
/// Draws one `f64` from `rng` always, and one action index only when exploring.
pub fn epsilon_greedy(
    q: &mut dyn QFunction,
    obs: &[f32],
    epsilon: f64,
    rng: &mut Rng,
) -> Result<usize, ApproxError> {
    if rng.random::<f64>() < epsilon {
        Ok(rng.random_range(0..q.n_actions()))
    } else {
        q.greedy(obs)
    }
}

/// Configuration of the one-step TD control algorithms ([`sarsa`](super::sarsa),
/// [`q_learning`](super::q_learning), [`expected_sarsa`](super::expected_sarsa)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Episodes to run. Default 500 (S&B Example 6.6 runs 500).
    pub episodes: usize,
    /// Discount γ ∈ [0, 1]. Default 0.99 (Stable-Baselines3's default `gamma`).
    pub gamma: f64,
    /// Step size α as a schedule. Default `const:0.1`.
    pub alpha: ScheduleConfig,
    /// Exploration rate ε of the ε-greedy behaviour policy, as a schedule. Default `const:0.1`
    /// (S&B Example 6.6).
    pub epsilon: ScheduleConfig,
    /// What the schedules count. Default `steps` (SB3 counts timesteps).
    pub clock: Clock,
    /// Run seed (below 10¹²): episode `k` is reset with the run's training episode seed `k`
    /// (`seed · 10⁶ + k`, [`crate::seeds`]; Gymnasium's `reset(seed=...)`). Default 0.
    pub seed: u64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            episodes: 500,
            gamma: 0.99,
            alpha: ScheduleConfig::constant(0.1),
            epsilon: ScheduleConfig::constant(0.1),
            clock: Clock::Steps,
            seed: 0,
        }
    }
}

impl ControlConfig {
    /// Sutton & Barto (2018) Example 6.6, cliff walking: α = 0.5, ε = 0.1, γ = 1, 500 episodes.
    pub fn cliff_walking() -> Self {
        Self {
            gamma: 1.0,
            alpha: ScheduleConfig::constant(0.5),
            epsilon: ScheduleConfig::constant(0.1),
            ..Self::default()
        }
    }

    /// Sutton & Barto (2018) §10.1, Mountain Car with `tiles:8x8x8`: α = 0.5/8 (0.5 spread over
    /// 8 tilings), ε = 0 (zero initial values are optimistic there), γ = 1, 500 episodes.
    pub fn mountain_car_tiles() -> Self {
        Self {
            gamma: 1.0,
            alpha: ScheduleConfig::constant(0.5 / 8.0),
            epsilon: ScheduleConfig::constant(0.0),
            ..Self::default()
        }
    }

    pub(crate) fn validate(&self) -> Result<(), AlgoError> {
        check_gamma(self.gamma)?;
        self.alpha.validate()?;
        self.epsilon.validate()?;
        Ok(())
    }
}

/// The current (α, ε), checked: α ≥ 0, ε ∈ [0, 1].
pub(crate) fn rates(cfg: &ControlConfig, steps: u64, episodes: usize) -> Result<(f64, f64), AlgoError> {
    let t = cfg.clock.tick(steps, episodes);
    let (alpha, eps) = (cfg.alpha.value(t), cfg.epsilon.value(t));
    if !(0.0..=1.0).contains(&eps) {
        return Err(AlgoError::Config(format!("epsilon schedule gave {eps} at {t}; it must be in [0, 1]")));
    }
    if alpha < 0.0 {
        return Err(AlgoError::Config(format!("alpha schedule gave {alpha} at {t}; it must be >= 0")));
    }
    Ok((alpha, eps))
}
