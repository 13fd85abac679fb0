//! Pieces shared by the Q-network family (DQN, fitted Q-iteration, online Q-iteration): their
//! error type, the Q-network factory [`q_network_for`], the TD target, SB3's linear ε schedule
//! and the record of one finished training episode. DQN, FQI and online Q import them from here,
//! not from each other.

use serde::{Deserialize, Serialize};

use crate::nn::{
    Activation, AnyModel, Loss, MlpSpec, ModelSpec, NnError, ObsEncoder, OptimizerConfig, QNet,
};
use crate::nn::Regressor;
use crate::env::{EnvError, EnvSpec, Space};
use crate::rng::Rng;

/// Errors of the DQN family (DQN, fitted and online Q-iteration).
#[derive(Debug, thiserror::Error)]
pub enum DqnError {
    /// An unknown preset name.
    #[error("unknown preset '{name}'; valid presets: {valid}")]
    UnknownPreset {
        /// the name given
        name: String,
        /// the valid names
        valid: String,
    },
    /// A preset that has no entry for this env.
    #[error("preset '{preset}' has no settings for {env}; it has: {valid}")]
    PresetEnv {
        /// the preset
        preset: String,
        /// the env id
        env: String,
        /// the envs it has
        valid: String,
    },
    /// An unknown config key in an override.
    #[error("unknown config key '{key}'; valid keys: {valid}")]
    UnknownKey {
        /// the key
        key: String,
        /// the valid keys
        valid: String,
    },
    /// A config value that does not parse or breaks a rule.
    #[error("invalid value for '{key}': {why}")]
    BadValue {
        /// the key
        key: String,
        /// why
        why: String,
    },
    /// DQN needs a discrete action space.
    #[error("{algo} needs a Discrete action space, but {env} has {space}; for continuous actions use behavior cloning (bc) or DAgger (dagger) in mimic (SB3's SAC, TD3 or DDPG also fit, but mimic does not implement them)")]
    ActionSpace {
        /// the algorithm
        algo: &'static str,
        /// the env id
        env: String,
        /// its action space
        space: Space,
    },
    /// The loss became NaN or infinite; the run stops and nothing was changed by the bad step.
    /// The cause (`source`) is not repeated in the message: error chains print it after it.
    #[error("loss is not finite at timestep {timestep} (gradient step {update}); the run stops and the last checkpoint is untouched (try a lower learning_rate or max_grad_norm)")]
    NonFinite {
        /// env timesteps so far
        timestep: u64,
        /// gradient steps so far
        update: u64,
        /// the underlying error
        #[source]
        source: NnError,
    },
    /// A checkpoint that cannot be read or does not fit.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// From the environment.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// A greedy evaluation failed (other than in the env).
    #[error("evaluation: {0}")]
    Eval(String),
    /// From the network.
    #[error(transparent)]
    Nn(#[from] NnError),
}

pub(crate) fn bad(key: &str, why: impl Into<String>) -> DqnError {
    DqnError::BadValue { key: key.into(), why: why.into() }
}

/// The checks DQN's and online Q's configs share: a positive finite value, the discount in
/// [0, 1], and the ε schedule (both ends and the decay fraction in [0, 1]).
pub(crate) fn check_positive(key: &str, v: f64) -> Result<(), DqnError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(bad(key, format!("{v} must be positive")))
    }
}

/// See [`check_positive`].
pub(crate) fn check_gamma_and_epsilon(
    gamma: f64,
    initial: f64,
    fin: f64,
    fraction: f64,
) -> Result<(), DqnError> {
    for (k, v) in [
        ("gamma", gamma),
        ("exploration_fraction", fraction),
        ("exploration_initial_eps", initial),
        ("exploration_final_eps", fin),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(bad(k, format!("{v} must be in [0, 1]")));
        }
    }
    Ok(())
}

/// The errors of [`crate::config::apply_overrides`] (the one implementation of `key=value`
/// overrides) as DQN, FQI and online-Q config errors.
impl From<crate::data::replay::ReplayError> for DqnError {
    fn from(e: crate::data::replay::ReplayError) -> Self {
        DqnError::Nn(e.into())
    }
}

impl From<crate::config::ConfigError> for DqnError {
    fn from(e: crate::config::ConfigError) -> Self {
        use crate::config::ConfigError;
        match e {
            ConfigError::UnknownKey { key, valid } => DqnError::UnknownKey { key, valid },
            ConfigError::BadValue { key, value, why } => bad(&key, format!("'{value}': {why}")),
            ConfigError::NotATable { key, part } => bad(&key, format!("'{part}' is not a table of settings")),
            other => bad("config", other.to_string()),
        }
    }
}

/// SB3's linear schedule: `initial + p·(final − initial)/fraction` with `p = t / T`, then `final`.
pub fn linear_epsilon(initial: f64, fin: f64, fraction: f64, t: u64, total: u64) -> f64 {
    let p = t as f64 / total.max(1) as f64;
    // A decay over no part of the run (`fraction = 0`) is at its final value from step 0 (SB3's
    // `get_linear_fn` divides by zero there; this used to give NaN, so ε-greedy never explored).
    if p > fraction || fraction <= 0.0 {
        fin
    } else {
        initial + p * (fin - initial) / fraction
    }
}

/// One finished training episode of a Q-network learner (DQN, online Q-iteration): when it ended
/// in env timesteps, on which env copy, its return and length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DqnEpisode {
    /// Env timesteps when it ended.
    pub timestep: u64,
    /// Episode number, from 1.
    pub episode: u64,
    /// Undiscounted return.
    pub ret: f64,
    /// Length in steps.
    pub length: u64,
    /// Which env copy.
    pub env: usize,
    /// Ended by termination (true) or truncation (false).
    pub terminated: bool,
}

/// `y = r + γ · (1 − terminated) · next`: the TD target. Truncated transitions bootstrap
/// (`terminated = false`), terminal ones do not.
///
/// ```
/// use mimic::algos::dqn::td_target;
/// assert_eq!(td_target(1.0, 0.5, false, 4.0), 3.0); // truncated or ongoing: bootstrap
/// assert_eq!(td_target(1.0, 0.5, true, 4.0), 1.0);  // terminated: no future
/// ```
pub fn td_target(reward: f32, gamma: f32, terminated: bool, next_value: f32) -> f32 {
    if terminated {
        reward
    } else {
        reward + gamma * next_value
    }
}

/// `max_a Q(s', a)` over one row of action values: the one greedy backup of the DQN family (DQN's
/// target, fitted Q-iteration's `y = r + γ max_a Q̂_{N−1}(s', a)`, online Q-learning). A fold of
/// `f32::max` from −∞, as `torch.max`/`np.max` on finite rows; a NaN value is skipped (the loss
/// check of each trainer stops on non-finite targets or losses).
///
/// ```
/// use mimic::algos::dqn::max_q;
/// assert_eq!(max_q(&[1.0, 3.0, -2.0]), 3.0);
/// ```
#[inline]
pub fn max_q(row: &[f32]) -> f32 {
    row.iter().copied().fold(f32::NEG_INFINITY, f32::max)
}

/// A Q-network for an env: an [`Mlp`](crate::nn::Mlp) with hidden widths `net_arch`, or
/// with `net_arch = None` a [`LinearModel`](crate::nn::LinearModel) starting at zero; the
/// observation encoder follows the observation space. Errors if the action space is not discrete.
#[allow(clippy::too_many_arguments)]
pub fn q_network_for(
    algo: &'static str,
    spec: &EnvSpec,
    net_arch: Option<&[usize]>,
    activation: Activation,
    loss: Loss,
    optimizer: OptimizerConfig,
    learning_rate: f32,
    rng: &mut Rng,
) -> Result<QNet<AnyModel>, DqnError> {
    let n_actions = match &spec.action_space {
        Space::Discrete(d) => d.n(),
        other => return Err(DqnError::ActionSpace { algo, env: spec.id.clone(), space: other.clone() }),
    };
    let encoder = ObsEncoder::for_space(&spec.observation_space);
    let model = match net_arch {
        Some(h) => AnyModel::new(
            &ModelSpec::Mlp(MlpSpec {
                input: encoder.feature_dim(),
                hidden: h.to_vec(),
                output: n_actions,
                activation,
            }),
            rng,
        )?,
        None => AnyModel::zeros(&ModelSpec::Linear { input: encoder.feature_dim(), output: n_actions })?,
    };
    Ok(QNet::new(encoder, Regressor::new(model, loss, optimizer, learning_rate)?)?)
}
