//! Deep Q-Networks (Mnih et al. 2015, "Human-level control through deep reinforcement learning"),
//! with Stable-Baselines3's semantics and config names, and double DQN (van Hasselt et al. 2016)
//! as an option.
//!
//! The algorithm (Mnih et al. 2015, Algorithm 1), as SB3's `DQN.learn` runs it:
//! ```text
//! for each vector step:                         (n_envs transitions)
//!     a ← uniform            if t < learning_starts
//!         ε-greedy(Q_θ(s))   otherwise           ε: linear from initial to final over fraction·T;
//!                                                 one draw per vector step decides for all copies (SB3)
//!     step the envs; store (s, a, r, s', terminated, truncated) in the replay buffer D
//!     every target_update_interval / n_envs vector steps: θ⁻ ← τθ + (1−τ)θ⁻
//!     every train_freq vector steps, once t > learning_starts, gradient_steps times
//!     (−1: as many as transitions collected):
//!         sample a minibatch from D
//!         y = r + γ (1 − terminated) max_a' Q_θ⁻(s', a')          (truncation bootstraps)
//!             double DQN: y = r + γ (1 − terminated) Q_θ⁻(s', argmax_a' Q_θ(s', a'))
//!         θ ← θ − lr ∇_θ mean ℓ(Q_θ(s, a) − y)    ℓ: Huber (SB3) or squared error;
//!                                                 the gradient's global norm clipped at max_grad_norm
//! ```
//! Environments are N copies in a [`VecEnv`] with Gymnasium's next-step autoreset: the step after an
//! episode ends resets that copy, and its transition (final observation → reset observation) is not
//! stored; such reset steps are not counted as timesteps, so a one-env run counts steps as SB3 does.
//!
//! With an eval env ([`Dqn::set_eval_env`]) the trainer evaluates greedily every `eval_freq` steps
//! and keeps the online network of the best evaluation ([`Dqn::best_model`]), as SB3's
//! `EvalCallback` keeps `best_model.zip`; the final network is the last one, as SB3's `learn`
//! returns it. Reports name which one they evaluate.
//!
//! Episode seeds follow [`crate::seeds`]: copy `i` of the training envs is first reset with the
//! run's training seed `i` ([`Purpose::Train`]); every periodic evaluation runs the selection
//! episodes `0..n_eval_episodes` ([`Purpose::Select`], the same ones each time, so the best network
//! is chosen on equal terms); reported numbers ([`Dqn::evaluate`] with [`Purpose::Report`], as
//! `mimic train dqn` does for both networks) come from the report range, which no evaluation that
//! chose anything used. All evaluations run [`crate::eval::evaluate_with`], capped at
//! [`crate::eval::episode_step_cap`].
//!
//! A [`Dqn`] trainer is resumable: [`Dqn::checkpoint`] captures weights, target weights, optimizer
//! moments, the replay buffer, generator states, env snapshots, counters and the best network; [`Dqn::resume`]
//! continues bit-identically to an uninterrupted run.

use std::collections::VecDeque;
use std::path::Path;
use std::time::Instant;

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::approx::nn::io::{get_model, put_model};
use crate::tensor_io::{write_atomic, TensorReader, TensorWriter};
use crate::approx::nn::{
    Activation, AnyModel, Loss, MlpSpec, Model, ModelSpec, NetHeader, NetKind, NnError, ObsEncoder,
    OptimizerConfig, OptimizerState, QNet, QNetwork,
};
use crate::approx::regressor::Regressor;
use crate::data::replay::{ReplayBatch, ReplayBuffer};
use crate::env::vector::VecEnv;
use crate::env::{Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Space, Step};
use crate::eval::EvalEpisodes;
use crate::rng::{split, Rng};
use crate::seeds::{EpisodeSeeds, Purpose};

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

fn bad(key: &str, why: impl Into<String>) -> DqnError {
    DqnError::BadValue { key: key.into(), why: why.into() }
}

/// The errors of [`crate::config::apply_overrides`] (the one implementation of `key=value`
/// overrides) as DQN, FQI and online-Q config errors.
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

/// DQN settings. Names and defaults are SB3's (`stable_baselines3.DQN`) unless said otherwise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// Env steps to train for, counted over all copies (SB3's `learn(total_timesteps)`; default 1e5).
    pub total_timesteps: u64,
    /// Adam step size (SB3 default 1e-4).
    pub learning_rate: f32,
    /// Replay capacity in transitions (SB3 default 1,000,000).
    pub buffer_size: usize,
    /// Env steps of uniform random actions before learning starts (SB3 default 100).
    pub learning_starts: u64,
    /// Minibatch size (SB3 default 32).
    pub batch_size: usize,
    /// Polyak coefficient for the target network; 1 = hard copy (SB3 default 1.0).
    pub tau: f32,
    /// Discount γ (SB3 default 0.99).
    pub gamma: f32,
    /// Vector steps between training rounds (SB3 default 4, in steps).
    pub train_freq: u64,
    /// Gradient steps per round; −1 = as many as env steps collected (SB3 default 1).
    pub gradient_steps: i64,
    /// Env steps between target updates, divided by `n_envs` as SB3 does (SB3 default 10,000).
    pub target_update_interval: u64,
    /// Fraction of `total_timesteps` over which ε decays linearly (SB3 default 0.1).
    pub exploration_fraction: f64,
    /// ε at the start (SB3 default 1.0).
    pub exploration_initial_eps: f64,
    /// ε at the end of the decay (SB3 default 0.05).
    pub exploration_final_eps: f64,
    /// Clip the gradient's global L2 norm at this value; `null` = no clipping (SB3 default 10).
    pub max_grad_norm: Option<f32>,
    /// Hidden layer widths (SB3 default `[64, 64]`); `[]` gives a linear Q-function.
    pub net_arch: Vec<usize>,
    /// Hidden activation (SB3 default ReLU).
    pub activation: Activation,
    /// Env copies stepped together (default 1).
    pub n_envs: usize,
    /// Use double-DQN targets (van Hasselt et al. 2016; SB3 has none: default false).
    pub double_dqn: bool,
    /// TD loss: `huber` (SB3) or `mse` (CleanRL).
    pub loss: Loss,
    /// Optimizer and its constants (SB3: Adam with PyTorch defaults).
    pub optimizer: OptimizerConfig,
    /// Run seed (below 10¹²): env copy `i` is first reset with the run's training episode seed
    /// `i` ([`crate::seeds`]: `seed · 10⁶ + i`); the network, ε-greedy and replay sampling draw
    /// from `split(seed, "init" | "policy" | "replay")`. Default 0.
    pub seed: u64,
    /// Env steps between evaluations when an eval env is set (default 10,000; 0 = never).
    pub eval_freq: u64,
    /// Episodes per periodic evaluation (default 20). Their seeds are not a setting: each
    /// evaluation runs the run's selection episodes `0..n_eval_episodes` ([`crate::seeds`]), and
    /// reported numbers use the report episodes, so the best network is never reported on the
    /// episodes it was chosen on.
    pub n_eval_episodes: usize,
    /// Env steps between [`DqnEvent::Log`] reports (default 1,000).
    pub log_interval: u64,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            total_timesteps: 100_000,
            learning_rate: 1e-4,
            buffer_size: 1_000_000,
            learning_starts: 100,
            batch_size: 32,
            tau: 1.0,
            gamma: 0.99,
            train_freq: 4,
            gradient_steps: 1,
            target_update_interval: 10_000,
            exploration_fraction: 0.1,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.05,
            max_grad_norm: Some(10.0),
            net_arch: vec![64, 64],
            activation: Activation::Relu,
            n_envs: 1,
            double_dqn: false,
            loss: Loss::Huber,
            optimizer: OptimizerConfig::adam(),
            seed: 0,
            eval_freq: 10_000,
            n_eval_episodes: 20,
            log_interval: 1_000,
        }
    }
}

/// Names accepted by [`DqnConfig::preset`].
pub const DQN_PRESETS: &[&str] = &["zoo", "cleanrl", "sb3"];
const ZOO_ENVS: &[&str] = &["CartPole-v1", "MountainCar-v0", "Acrobot-v1"];

impl DqnConfig {
    /// rl-baselines3-zoo `hyperparams/dqn.yml`, CartPole-v1 (50k steps). Training settings are the
    /// zoo's; mimic's own periodic evaluation (which keeps the best network) runs every 2,500 steps
    /// here, 20 times over the run, instead of the default 10,000 (5 evaluations).
    ///
    /// This `eval_freq` was tuned: it was chosen after looking at the best network's scores on the
    /// episodes then used for reports (reset seeds run seed + 1,000,000 + k, before the seed scheme
    /// of [`crate::seeds`]): with 10,000 the best network scored ≥ 475 for 3 of seeds 0–4, with
    /// 2,500 for all 5. Numbers of this preset on today's report episodes are therefore of a tuned
    /// setting; `examples/dqn_results.rs --untuned` prints the untuned row (`eval_freq` 10,000)
    /// beside it (docs/dqn.md).
    pub fn cartpole_zoo() -> Self {
        Self {
            total_timesteps: 50_000,
            learning_rate: 2.3e-3,
            batch_size: 64,
            buffer_size: 100_000,
            learning_starts: 1000,
            gamma: 0.99,
            target_update_interval: 10,
            train_freq: 256,
            gradient_steps: 128,
            exploration_fraction: 0.16,
            exploration_final_eps: 0.04,
            net_arch: vec![256, 256],
            eval_freq: 2_500,
            ..Self::default()
        }
    }
    /// rl-baselines3-zoo, MountainCar-v0 (120k steps).
    pub fn mountaincar_zoo() -> Self {
        Self {
            total_timesteps: 120_000,
            learning_rate: 4e-3,
            batch_size: 128,
            buffer_size: 10_000,
            learning_starts: 1000,
            gamma: 0.98,
            target_update_interval: 600,
            train_freq: 16,
            gradient_steps: 8,
            exploration_fraction: 0.2,
            exploration_final_eps: 0.07,
            net_arch: vec![256, 256],
            ..Self::default()
        }
    }
    /// rl-baselines3-zoo, Acrobot-v1 (100k steps; γ is SB3's default 0.99).
    pub fn acrobot_zoo() -> Self {
        Self {
            total_timesteps: 100_000,
            learning_rate: 6.3e-4,
            batch_size: 128,
            buffer_size: 50_000,
            learning_starts: 0,
            gamma: 0.99,
            target_update_interval: 250,
            train_freq: 4,
            gradient_steps: -1,
            exploration_fraction: 0.12,
            exploration_final_eps: 0.1,
            net_arch: vec![256, 256],
            ..Self::default()
        }
    }
    /// CleanRL `dqn.py` defaults (written for CartPole-v1; usable on any discrete env):
    /// 500k steps, lr 2.5e-4, batch 128, buffer 10k, target copy every 500 steps, ε 1 → 0.05 over
    /// half the run, learning_starts 10k, train every 10 steps, net [120, 84], MSE, no clipping.
    pub fn cleanrl() -> Self {
        Self {
            total_timesteps: 500_000,
            learning_rate: 2.5e-4,
            batch_size: 128,
            buffer_size: 10_000,
            gamma: 0.99,
            tau: 1.0,
            target_update_interval: 500,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.05,
            exploration_fraction: 0.5,
            learning_starts: 10_000,
            train_freq: 10,
            gradient_steps: 1,
            net_arch: vec![120, 84],
            loss: Loss::Mse,
            max_grad_norm: None,
            ..Self::default()
        }
    }
    /// A named preset for an env: `zoo` (CartPole-v1, MountainCar-v0, Acrobot-v1), `cleanrl` (any
    /// env) or `sb3` (SB3's defaults, any env).
    pub fn preset(name: &str, env_id: &str) -> Result<Self, DqnError> {
        match name {
            "zoo" => match env_id {
                "CartPole-v1" => Ok(Self::cartpole_zoo()),
                "MountainCar-v0" => Ok(Self::mountaincar_zoo()),
                "Acrobot-v1" => Ok(Self::acrobot_zoo()),
                _ => Err(DqnError::PresetEnv {
                    preset: name.into(),
                    env: env_id.into(),
                    valid: ZOO_ENVS.join(", "),
                }),
            },
            "cleanrl" => Ok(Self::cleanrl()),
            "sb3" => Ok(Self::default()),
            _ => Err(DqnError::UnknownPreset { name: name.into(), valid: DQN_PRESETS.join(", ") }),
        }
    }
    /// This config with `key=value` overrides applied (see [`crate::config::apply_overrides`]:
    /// values read as TOML, JSON or a bare string; `optimizer=rmsprop` selects that optimizer with
    /// its defaults; an unknown key is an error listing the valid ones), validated.
    pub fn with_overrides(&self, overrides: &[(String, String)]) -> Result<Self, DqnError> {
        let c = crate::config::apply_overrides(self, overrides)?;
        c.validate()?;
        Ok(c)
    }
    /// Check every rule a value must follow.
    pub fn validate(&self) -> Result<(), DqnError> {
        let pos = |k: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(bad(k, format!("{v} must be positive")))
            }
        };
        pos("learning_rate", self.learning_rate as f64)?;
        pos("buffer_size", self.buffer_size as f64)?;
        pos("batch_size", self.batch_size as f64)?;
        pos("train_freq", self.train_freq as f64)?;
        pos("n_envs", self.n_envs as f64)?;
        pos("total_timesteps", self.total_timesteps as f64)?;
        pos("log_interval", self.log_interval as f64)?;
        let seeds = EpisodeSeeds::new(self.seed).map_err(|e| bad("seed", e.to_string()))?;
        seeds
            .check_count(Purpose::Select, self.n_eval_episodes as u64)
            .map_err(|e| bad("n_eval_episodes", e.to_string()))?;
        seeds.check_count(Purpose::Train, self.n_envs as u64).map_err(|e| bad("n_envs", e.to_string()))?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(bad("tau", format!("{} must be in (0, 1]", self.tau)));
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(bad("gamma", format!("{} must be in [0, 1]", self.gamma)));
        }
        if self.gradient_steps < -1 {
            return Err(bad(
                "gradient_steps",
                format!("{} must be >= 0, or -1 for as many as env steps", self.gradient_steps),
            ));
        }
        if !(0.0..=1.0).contains(&self.exploration_fraction) {
            return Err(bad(
                "exploration_fraction",
                format!("{} must be in [0, 1]", self.exploration_fraction),
            ));
        }
        for (k, v) in [
            ("exploration_initial_eps", self.exploration_initial_eps),
            ("exploration_final_eps", self.exploration_final_eps),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(k, format!("{v} must be in [0, 1]")));
            }
        }
        if let Some(m) = self.max_grad_norm {
            pos("max_grad_norm", m as f64)?;
        }
        if self.net_arch.contains(&0) {
            return Err(bad("net_arch", format!("{:?}: every width must be at least 1", self.net_arch)));
        }
        self.optimizer.validate()?;
        Ok(())
    }

    /// ε after `timesteps` env steps: SB3's `get_linear_fn(initial, final, fraction)`.
    pub fn epsilon(&self, timesteps: u64) -> f64 {
        linear_epsilon(
            self.exploration_initial_eps,
            self.exploration_final_eps,
            self.exploration_fraction,
            timesteps,
            self.total_timesteps,
        )
    }
}

/// SB3's linear schedule: `initial + p·(final − initial)/fraction` with `p = t / T`, then `final`.
pub fn linear_epsilon(initial: f64, fin: f64, fraction: f64, t: u64, total: u64) -> f64 {
    let p = t as f64 / total.max(1) as f64;
    if p > fraction {
        fin
    } else {
        initial + p * (fin - initial) / fraction
    }
}

/// One finished training episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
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

/// The periodic training report (every `log_interval` env steps).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogStats {
    /// Env timesteps so far.
    pub timestep: u64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Current ε.
    pub epsilon: f64,
    /// Mean TD loss over the gradient steps since the last report (None if none).
    pub loss: Option<f32>,
    /// Mean `Q(s, a)` over those minibatches.
    pub mean_q: Option<f32>,
    /// Gradient steps so far.
    pub updates: u64,
    /// Mean return of the last 100 episodes (SB3's `ep_rew_mean`).
    pub mean_return: Option<f64>,
    /// Mean length of the last 100 episodes.
    pub mean_length: Option<f64>,
    /// Env steps per second of wall time since the last report.
    pub steps_per_sec: f64,
}

/// The best periodic evaluation of a run (SB3's `EvalCallback` keeps `best_model.zip` the same
/// way: the online network at the evaluation with the highest mean return, ties keep the first).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestEval {
    /// Env timesteps of training at that evaluation.
    pub timestep: u64,
    /// Its mean return.
    pub mean_return: f64,
}

/// A greedy evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalStats {
    /// Env timesteps of training when it ran.
    pub timestep: u64,
    /// The episodes (reset seeds) it ran.
    pub episodes: EvalEpisodes,
    /// Episodes cut at [`crate::eval::episode_step_cap`] (an env without a time limit).
    pub capped: usize,
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Length of each episode.
    pub lengths: Vec<u64>,
    /// Mean return.
    pub mean_return: f64,
    /// Standard deviation of the returns (population, as NumPy's `std`).
    pub std_return: f64,
}

/// What [`Dqn::train_until`] reports to its callback.
#[derive(Clone, Debug, PartialEq)]
pub enum DqnEvent {
    /// An episode ended.
    Episode(EpisodeStats),
    /// A periodic report.
    Log(LogStats),
    /// A periodic evaluation (only with an eval env).
    Eval(EvalStats),
}

/// An env wrapper that lets a resumed run continue from snapshots inside a [`VecEnv`]: its first
/// `reset` restores the snapshot (and observation) instead of resetting, and if the copy had just
/// ended, its next `step` performs the reset that the vector env would have done.
struct Resumable<E> {
    inner: E,
    pending: Option<(Snapshot, Vec<f32>)>,
    reset_on_next_step: bool,
}

impl<E: Simulator> Env for Resumable<E> {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        match self.pending.take() {
            Some((snap, o)) => {
                self.inner.restore(&snap)?;
                obs.copy_from_slice(&o);
                Ok(())
            }
            None => self.inner.reset(seed, obs),
        }
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        if self.reset_on_next_step {
            self.reset_on_next_step = false;
            self.inner.reset(None, obs)?;
            return Ok(Step { reward: 0.0, terminated: false, truncated: false });
        }
        self.inner.step(action, obs)
    }
}

/// Counters and small state saved in checkpoints (JSON in the safetensors header).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct DqnState {
    num_timesteps: u64,
    n_calls: u64,
    n_updates: u64,
    episodes: u64,
    collected: u64,
    collected_transitions: u64,
    epsilon: f64,
    pending_reset: Vec<bool>,
    ep_return: Vec<f64>,
    ep_len: Vec<u64>,
    recent: VecDeque<(f64, u64)>,
    log_loss: (f64, f64, u64),
    next_log: u64,
    next_eval: u64,
    /// The best periodic evaluation so far (its parameters are `Dqn::best_params`).
    #[serde(default)]
    best: Option<BestEval>,
    /// The last periodic report, so that a resumed run's per-episode rows carry the same loss and
    /// mean Q as an uninterrupted run's ([`Dqn::last_log`]).
    #[serde(default)]
    last_log: Option<LogStats>,
    /// Every periodic evaluation so far, so that a resumed run's `eval.csv` keeps the rows before
    /// its checkpoint ([`Dqn::evaluations`]).
    #[serde(default)]
    evals: Vec<EvalStats>,
    rng_policy: Rng,
    rng_replay: Rng,
}

#[derive(Serialize, Deserialize)]
struct CheckpointHeader {
    format: String,
    format_version: u32,
    mimic_version: String,
    env_id: String,
    config: DqnConfig,
    state: DqnState,
    optimizer_step: u64,
    snapshots: Vec<Snapshot>,
}

const CKPT_FORMAT: &str = "mimic-dqn-checkpoint";

/// A resumable DQN trainer over `n_envs` copies of a [`Simulator`] (see the module docs).
pub struct Dqn<E: Simulator> {
    cfg: DqnConfig,
    spec: EnvSpec,
    envs: VecEnv<Resumable<E>>,
    q: QNet<AnyModel>,
    target: AnyModel,
    replay: ReplayBuffer,
    s: DqnState,
    n_actions: usize,
    obs: Vec<f32>,
    batch: ReplayBatch,
    next_q: Vec<f32>,
    /// Encoded s' for one-hot observations (reused across gradient steps).
    next_features: Vec<f32>,
    next_q_online: Vec<f32>,
    y: Vec<f32>,
    actions: Vec<Action>,
    eval_env: Option<Box<dyn Env>>,
    best_params: Option<Vec<f32>>,
    clock: (Instant, u64),
}

impl<E: Simulator> Dqn<E> {
    /// A fresh trainer. `envs` are the `cfg.n_envs` copies (e.g. `envs::make` results); copy `i`
    /// is reset with the run's training episode seed `i` (`cfg.seed · 10⁶ + i`, [`crate::seeds`]).
    pub fn new(cfg: DqnConfig, envs: Vec<E>) -> Result<Self, DqnError> {
        let mut d = Self::build(cfg, envs, None)?;
        let first = d.episode_seeds().first(Purpose::Train);
        d.envs.reset(Some(first))?;
        d.obs.copy_from_slice(d.envs.observations());
        Ok(d)
    }

    /// `restore`: per copy, the snapshot, observation and "ended last step" flag to resume from.
    #[allow(clippy::type_complexity)]
    fn build(
        cfg: DqnConfig,
        envs: Vec<E>,
        restore: Option<Vec<(Snapshot, Vec<f32>, bool)>>,
    ) -> Result<Self, DqnError> {
        cfg.validate()?;
        if envs.len() != cfg.n_envs {
            return Err(bad("n_envs", format!("{} but {} env copies were given", cfg.n_envs, envs.len())));
        }
        let mut restore = restore.map(|v| v.into_iter());
        let wrapped = envs
            .into_iter()
            .map(|inner| match restore.as_mut().and_then(|r| r.next()) {
                Some((snap, obs, pending)) => {
                    Resumable { inner, pending: Some((snap, obs)), reset_on_next_step: pending }
                }
                None => Resumable { inner, pending: None, reset_on_next_step: false },
            })
            .collect();
        let envs = VecEnv::new(wrapped)?;
        let spec = envs.spec().clone();
        let n_actions = match &spec.action_space {
            Space::Discrete(d) => d.n(),
            other => {
                return Err(DqnError::ActionSpace { algo: "DQN", env: spec.id.clone(), space: other.clone() })
            }
        };
        let encoder = ObsEncoder::for_space(&spec.observation_space);
        let mspec = MlpSpec {
            input: encoder.feature_dim(),
            hidden: cfg.net_arch.clone(),
            output: n_actions,
            activation: cfg.activation,
        };
        let mut init = split(cfg.seed, "init");
        let model = AnyModel::new(&ModelSpec::Mlp(mspec), &mut init)?;
        let target = model.clone();
        let mut reg = Regressor::new(model, cfg.loss, cfg.optimizer.clone(), cfg.learning_rate)?;
        reg.set_max_grad_norm(cfg.max_grad_norm)?;
        let q = QNet::new(encoder, reg)?;
        let n = cfg.n_envs;
        let obs_dim = spec.observation_space.flat_dim();
        let replay = ReplayBuffer::new(cfg.buffer_size, obs_dim)?;
        let s = DqnState {
            num_timesteps: 0,
            n_calls: 0,
            n_updates: 0,
            episodes: 0,
            collected: 0,
            collected_transitions: 0,
            epsilon: cfg.exploration_initial_eps,
            pending_reset: vec![false; n],
            ep_return: vec![0.0; n],
            ep_len: vec![0; n],
            recent: VecDeque::new(),
            log_loss: (0.0, 0.0, 0),
            next_log: cfg.log_interval,
            next_eval: cfg.eval_freq,
            best: None,
            last_log: None,
            evals: Vec::new(),
            rng_policy: split(cfg.seed, "policy"),
            rng_replay: split(cfg.seed, "replay"),
        };
        Ok(Self {
            spec,
            envs,
            q,
            target,
            replay,
            s,
            n_actions,
            obs: vec![0.0; n * obs_dim],
            batch: ReplayBatch::default(),
            next_q: Vec::new(),
            next_features: Vec::new(),
            next_q_online: Vec::new(),
            y: Vec::new(),
            actions: vec![Action::Discrete(0); n],
            eval_env: None,
            best_params: None,
            clock: (Instant::now(), 0),
            cfg,
        })
    }

    /// The run's episode seeds (from `cfg.seed`, checked by [`DqnConfig::validate`]).
    pub fn episode_seeds(&self) -> EpisodeSeeds {
        EpisodeSeeds::new(self.cfg.seed).expect("validated")
    }
    /// Evaluate every `eval_freq` steps on `env` during [`Dqn::train_until`].
    pub fn set_eval_env(&mut self, env: Box<dyn Env>) {
        self.eval_env = Some(env);
    }
    /// The config.
    pub fn config(&self) -> &DqnConfig {
        &self.cfg
    }
    /// The env spec.
    pub fn env_spec(&self) -> &EnvSpec {
        &self.spec
    }
    /// Env timesteps so far.
    pub fn timesteps(&self) -> u64 {
        self.s.num_timesteps
    }
    /// Gradient steps so far.
    pub fn updates(&self) -> u64 {
        self.s.n_updates
    }
    /// Episodes finished so far.
    pub fn episodes(&self) -> u64 {
        self.s.episodes
    }
    /// Current ε.
    pub fn epsilon(&self) -> f64 {
        self.s.epsilon
    }
    /// True once `total_timesteps` have been taken and the last rollout is complete.
    pub fn done(&self) -> bool {
        self.s.num_timesteps >= self.cfg.total_timesteps && self.s.collected == 0
    }
    /// The online Q-network.
    pub fn q_network(&self) -> &QNet<AnyModel> {
        &self.q
    }
    /// The target network's model.
    pub fn target_model(&self) -> &AnyModel {
        &self.target
    }
    /// The replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }
    /// The last periodic report ([`DqnEvent::Log`]) so far; restored by [`Dqn::resume`].
    pub fn last_log(&self) -> Option<LogStats> {
        self.s.last_log
    }
    /// Every periodic evaluation so far ([`DqnEvent::Eval`]), oldest first; restored by
    /// [`Dqn::resume`], so a resumed run reports the whole history.
    pub fn evaluations(&self) -> &[EvalStats] {
        &self.s.evals
    }
    /// Train for `total` env steps in all instead of the config's `total_timesteps` (a resumed run
    /// given more steps). Refused below the steps already taken. ε's schedule is a fraction of
    /// the total, so it stretches with it from here on: the run is then not the same as one
    /// started with `total`.
    pub fn set_total_timesteps(&mut self, total: u64) -> Result<(), DqnError> {
        if total < self.s.num_timesteps {
            return Err(bad(
                "total_timesteps",
                format!("{total}, but the run has already taken {} steps", self.s.num_timesteps),
            ));
        }
        let cfg = DqnConfig { total_timesteps: total, ..self.cfg.clone() };
        cfg.validate()?;
        self.cfg = cfg;
        Ok(())
    }
    /// The best periodic evaluation so far, if any evaluation ran.
    pub fn best_eval(&self) -> Option<BestEval> {
        self.s.best
    }
    /// The online network as it was at the best periodic evaluation ([`Dqn::best_eval`]).
    pub fn best_model(&self) -> Option<AnyModel> {
        let params = self.best_params.as_ref()?;
        let mut m = self.q.model().clone();
        m.params_mut().copy_from_slice(params);
        Some(m)
    }
    /// The best network as a greedy [`QNetwork`] (for evaluation), if any evaluation ran.
    pub fn best_q_network(&self) -> Option<QNet<AnyModel>> {
        let params = self.best_params.as_ref()?;
        let mut q = self.q.clone();
        q.regressor_mut().model_mut().params_mut().copy_from_slice(params);
        Some(q)
    }
    /// Save the best network ([`Dqn::best_model`]) like [`Dqn::save_network`]; `false` if no
    /// evaluation has run yet (nothing written).
    pub fn save_best_network(&self, path: &Path) -> Result<bool, DqnError> {
        match self.best_model() {
            Some(m) => {
                crate::approx::nn::save_net(path, &self.net_header(), &m)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// ε-greedy actions for all copies, as SB3's `DQN.predict`: one draw decides for the whole
    /// vector step whether every copy explores (uniform actions) or every copy acts greedily;
    /// uniform before `learning_starts`. A copy that ended last step is reset by this step and
    /// ignores its action; when all copies do, nothing is drawn.
    fn choose_actions(&mut self) {
        let d = self.spec.observation_space.flat_dim();
        let s = &mut self.s;
        if s.pending_reset.iter().all(|&p| p) {
            self.actions.iter_mut().for_each(|a| *a = Action::Discrete(0));
            return;
        }
        let explore = s.num_timesteps < self.cfg.learning_starts || s.rng_policy.random::<f64>() < s.epsilon;
        for (i, a) in self.actions.iter_mut().enumerate() {
            *a = if s.pending_reset[i] {
                Action::Discrete(0)
            } else if explore {
                Action::Discrete(s.rng_policy.random_range(0..self.n_actions))
            } else {
                Action::Discrete(self.q.greedy_action(&self.obs[i * d..(i + 1) * d]))
            };
        }
    }

    /// One vector step (n_envs transitions), and the target update and training round it triggers.
    pub fn step(&mut self, on_event: &mut dyn FnMut(DqnEvent)) -> Result<(), DqnError> {
        let n = self.cfg.n_envs;
        let d = self.spec.observation_space.flat_dim();
        self.choose_actions();
        self.envs.step(&self.actions)?;
        let mut real = 0u64;
        for i in 0..n {
            let next = &self.envs.observations()[i * d..(i + 1) * d];
            if self.s.pending_reset[i] || self.envs.autoreset_mask()[i] {
                // Final observation → reset observation: not a transition.
                self.s.pending_reset[i] = false;
                self.obs[i * d..(i + 1) * d].copy_from_slice(next);
                continue;
            }
            real += 1;
            let (r, te, tr) = (self.envs.rewards()[i], self.envs.terminated()[i], self.envs.truncated()[i]);
            let a = self.actions[i].as_discrete().unwrap_or(0);
            self.replay.push(&self.obs[i * d..(i + 1) * d], a, r, next, te, tr)?;
            self.obs[i * d..(i + 1) * d].copy_from_slice(next);
            self.s.ep_return[i] += r;
            self.s.ep_len[i] += 1;
            if te || tr {
                self.s.pending_reset[i] = true;
                self.s.episodes += 1;
                let e = EpisodeStats {
                    timestep: self.s.num_timesteps + real,
                    episode: self.s.episodes,
                    ret: self.s.ep_return[i],
                    length: self.s.ep_len[i],
                    env: i,
                    terminated: te,
                };
                if self.s.recent.len() == 100 {
                    self.s.recent.pop_front();
                }
                self.s.recent.push_back((e.ret, e.length));
                self.s.ep_return[i] = 0.0;
                self.s.ep_len[i] = 0;
                on_event(DqnEvent::Episode(e));
            }
        }
        if real == 0 {
            return Ok(());
        }
        self.s.num_timesteps += real;
        self.s.collected += 1;
        self.s.collected_transitions += real;
        // SB3 `_on_step`: target update every target_update_interval / n_envs calls, then ε.
        self.s.n_calls += 1;
        if self.s.n_calls % (self.cfg.target_update_interval / n as u64).max(1) == 0 {
            self.update_target();
        }
        self.s.epsilon = self.cfg.epsilon(self.s.num_timesteps);
        // SB3 `learn`: after each rollout of train_freq vector steps, once past learning_starts.
        if self.s.collected >= self.cfg.train_freq {
            let steps = if self.cfg.gradient_steps >= 0 {
                self.cfg.gradient_steps as u64
            } else {
                self.s.collected_transitions
            };
            self.s.collected = 0;
            self.s.collected_transitions = 0;
            if self.s.num_timesteps > self.cfg.learning_starts {
                for _ in 0..steps {
                    self.train_once()?;
                }
            }
        }
        if self.s.num_timesteps >= self.s.next_log {
            self.s.next_log += self.cfg.log_interval
                * ((self.s.num_timesteps - self.s.next_log) / self.cfg.log_interval + 1);
            let log = self.log_stats();
            self.s.last_log = Some(log);
            on_event(DqnEvent::Log(log));
        }
        if self.cfg.eval_freq > 0 && self.eval_env.is_some() && self.s.num_timesteps >= self.s.next_eval {
            self.s.next_eval +=
                self.cfg.eval_freq * ((self.s.num_timesteps - self.s.next_eval) / self.cfg.eval_freq + 1);
            let mut env = self.eval_env.take().expect("checked above");
            let r = self.evaluate(env.as_mut(), self.cfg.n_eval_episodes, Purpose::Select);
            self.eval_env = Some(env);
            let r = r?;
            // EvalCallback: `if mean_reward > self.best_mean_reward: save best_model`.
            if self.s.best.is_none_or(|b| r.mean_return > b.mean_return) {
                self.s.best = Some(BestEval { timestep: r.timestep, mean_return: r.mean_return });
                self.best_params = Some(self.q.model().params().to_vec());
            }
            self.s.evals.push(r.clone());
            on_event(DqnEvent::Eval(r));
        }
        Ok(())
    }

    fn log_stats(&mut self) -> LogStats {
        let (ls, qs, k) = std::mem::take(&mut self.s.log_loss);
        let now = Instant::now();
        let dt = now.duration_since(self.clock.0).as_secs_f64();
        let steps_per_sec = if dt > 0.0 { (self.s.num_timesteps - self.clock.1) as f64 / dt } else { 0.0 };
        self.clock = (now, self.s.num_timesteps);
        let m = self.s.recent.len() as f64;
        LogStats {
            timestep: self.s.num_timesteps,
            episodes: self.s.episodes,
            epsilon: self.s.epsilon,
            loss: (k > 0).then(|| (ls / k as f64) as f32),
            mean_q: (k > 0).then(|| (qs / k as f64) as f32),
            updates: self.s.n_updates,
            mean_return: (m > 0.0).then(|| self.s.recent.iter().map(|e| e.0).sum::<f64>() / m),
            mean_length: (m > 0.0).then(|| self.s.recent.iter().map(|e| e.1 as f64).sum::<f64>() / m),
            steps_per_sec,
        }
    }

    /// θ⁻ ← τθ + (1−τ)θ⁻ (a copy for τ = 1).
    fn update_target(&mut self) {
        let tau = self.cfg.tau;
        let online = self.q.model().params();
        let target = self.target.params_mut();
        if tau >= 1.0 {
            target.copy_from_slice(online);
        } else {
            for (t, &o) in target.iter_mut().zip(online) {
                *t = tau * o + (1.0 - tau) * *t;
            }
        }
    }

    /// One gradient step on a replay minibatch (SB3 `DQN.train`, one iteration).
    fn train_once(&mut self) -> Result<(), DqnError> {
        let b = self.cfg.batch_size;
        let na = self.n_actions;
        self.replay.sample(b, &mut self.s.rng_replay, &mut self.batch)?;
        // Target network on s' (batched): Q_θ⁻(s', ·).
        match self.q.encoder() {
            ObsEncoder::Identity { .. } => self.target.predict(&self.batch.next_obs, b, &mut self.next_q)?,
            enc @ ObsEncoder::OneHot { .. } => {
                enc.encode_batch(&self.batch.next_obs, b, &mut self.next_features)?;
                self.target.predict(&self.next_features, b, &mut self.next_q)?
            }
        }
        if self.cfg.double_dqn {
            self.q.q_values_batch(&self.batch.next_obs, b, &mut self.next_q_online)?;
        }
        // y = r + γ (1 − terminated) · max_a' Q_θ⁻(s', a')   (double: Q_θ⁻(s', argmax_a' Q_θ(s', a')))
        self.y.clear();
        for k in 0..b {
            let row = &self.next_q[k * na..(k + 1) * na];
            let next = if self.cfg.double_dqn {
                row[crate::numeric::argmax(&self.next_q_online[k * na..(k + 1) * na])]
            } else {
                row.iter().cloned().fold(f32::NEG_INFINITY, f32::max)
            };
            self.y.push(td_target(self.batch.rewards[k], self.cfg.gamma, self.batch.terminated[k], next));
        }
        // θ ← θ − lr ∇ mean ℓ(Q_θ(s, a) − y)
        let r = self.q.train_step(&self.batch.obs, b, &self.batch.actions, &self.y).map_err(|e| match e {
            e @ NnError::NonFinite { .. } => {
                DqnError::NonFinite { timestep: self.s.num_timesteps, update: self.s.n_updates, source: e }
            }
            e => DqnError::Nn(e),
        })?;
        self.s.n_updates += 1;
        self.s.log_loss.0 += r.loss as f64;
        self.s.log_loss.1 += r.mean_output as f64;
        self.s.log_loss.2 += 1;
        Ok(())
    }

    /// Run until `timesteps` env steps in total (or `total_timesteps`, whichever is first),
    /// reporting episodes, periodic logs and evaluations to `on_event`.
    pub fn train_until(
        &mut self,
        timesteps: u64,
        mut on_event: impl FnMut(DqnEvent),
    ) -> Result<(), DqnError> {
        let end = timesteps.min(self.cfg.total_timesteps);
        while self.s.num_timesteps < end {
            self.step(&mut on_event)?;
        }
        Ok(())
    }

    /// Run the whole `total_timesteps`, then finish the rollout in progress (as SB3's `learn`,
    /// whose last `train_freq` rollout may pass `total_timesteps`), training on it.
    pub fn train(&mut self, mut on_event: impl FnMut(DqnEvent)) -> Result<(), DqnError> {
        self.train_until(self.cfg.total_timesteps, &mut on_event)?;
        while self.s.collected > 0 {
            self.step(&mut on_event)?;
        }
        Ok(())
    }

    /// Greedy (ε = 0) evaluation of the current network on episodes `0..episodes` of `purpose`
    /// ([`Purpose::Select`]: the periodic evaluations; [`Purpose::Report`]: numbers to report).
    pub fn evaluate(
        &self,
        env: &mut dyn Env,
        episodes: usize,
        purpose: Purpose,
    ) -> Result<EvalStats, DqnError> {
        let ep = EvalEpisodes::of(&self.episode_seeds(), purpose, episodes)
            .map_err(|e| bad("episodes", e.to_string()))?;
        evaluate_greedy(&self.q, env, ep, self.s.num_timesteps)
    }

    /// The network file header for the online network.
    pub fn net_header(&self) -> NetHeader {
        let mut h = NetHeader::new(NetKind::QNetwork, self.q.model().spec(), self.q.encoder().clone())
            .with_env(&self.spec);
        h.loss = Some(self.cfg.loss);
        h.algorithm = Some("dqn".into());
        h
    }
    /// Save the online Q-network as a self-describing safetensors file.
    pub fn save_network(&self, path: &Path) -> Result<(), DqnError> {
        Ok(crate::approx::nn::save_net(path, &self.net_header(), self.q.model())?)
    }

    /// Everything needed to resume, as safetensors bytes.
    pub fn checkpoint(&self) -> Result<Vec<u8>, DqnError> {
        let snapshots = self.envs.envs().iter().map(|e| e.inner.snapshot()).collect();
        let header = CheckpointHeader {
            format: CKPT_FORMAT.into(),
            format_version: 1,
            mimic_version: env!("CARGO_PKG_VERSION").into(),
            env_id: self.spec.id.clone(),
            config: self.cfg.clone(),
            state: self.s.clone(),
            optimizer_step: self.q.regressor().optimizer().state().step,
            snapshots,
        };
        let mut w = TensorWriter::default();
        w.meta("mimic", serde_json::to_string(&header).map_err(|e| DqnError::Checkpoint(e.to_string()))?);
        put_model(&mut w, "online.", self.q.model());
        put_model(&mut w, "target.", &self.target);
        if let Some(p) = &self.best_params {
            w.f32("best", vec![p.len()], p);
        }
        let st = self.q.regressor().optimizer().state();
        w.f32("optim.m", vec![st.m.len()], &st.m);
        w.f32("optim.v", vec![st.v.len()], &st.v);
        w.f32("optim.g", vec![st.g.len()], &st.g);
        w.f32("obs", vec![self.obs.len()], &self.obs);
        self.replay.write(&mut w, "replay.");
        Ok(w.to_bytes().map_err(NnError::from)?)
    }

    /// Write the checkpoint to `dir/checkpoint.safetensors` atomically (a crash or a later error
    /// never leaves a half-written file in place of the last good one).
    pub fn save_checkpoint(&self, dir: &Path) -> Result<std::path::PathBuf, DqnError> {
        std::fs::create_dir_all(dir)
            .map_err(|source| NnError::Io { path: dir.display().to_string(), source })?;
        let path = dir.join("checkpoint.safetensors");
        write_atomic(&path, &self.checkpoint()?).map_err(NnError::from)?;
        Ok(path)
    }

    /// Continue from checkpoint bytes with fresh env copies (same id and count as saved); the run
    /// then continues exactly as if it had not stopped.
    pub fn resume(bytes: &[u8], envs: Vec<E>) -> Result<Self, DqnError> {
        fn ck(e: impl std::fmt::Display) -> DqnError {
            DqnError::Checkpoint(e.to_string())
        }
        let r = TensorReader::parse(bytes).map_err(ck)?;
        let h: CheckpointHeader = serde_json::from_str(r.meta("mimic").map_err(ck)?)
            .map_err(|e| DqnError::Checkpoint(format!("header is not a mimic DQN checkpoint: {e}")))?;
        if h.format != CKPT_FORMAT {
            return Err(DqnError::Checkpoint(format!("format is '{}', expected '{CKPT_FORMAT}'", h.format)));
        }
        if let Some(e) = envs.first() {
            if e.spec().id != h.env_id {
                return Err(DqnError::Checkpoint(format!(
                    "checkpoint was made on {}, but the env given is {}",
                    h.env_id,
                    e.spec().id
                )));
            }
        }
        if h.snapshots.len() != envs.len() {
            return Err(DqnError::Checkpoint(format!(
                "checkpoint has {} env copies, {} were given",
                h.snapshots.len(),
                envs.len()
            )));
        }
        let dim = envs.first().map(|e| e.spec().observation_space.flat_dim()).unwrap_or(0);
        let saved_obs = r.f32("obs", &[h.snapshots.len() * dim]).map_err(ck)?;
        if h.state.pending_reset.len() != h.snapshots.len() {
            return Err(DqnError::Checkpoint("state vectors do not match the env copies".into()));
        }
        let restore = h
            .snapshots
            .iter()
            .zip(saved_obs.chunks(dim.max(1)))
            .zip(&h.state.pending_reset)
            .map(|((s, o), &p)| (s.clone(), o.to_vec(), p))
            .collect();
        let mut d = Self::build(h.config, envs, Some(restore))?;
        get_model(&r, "online.", d.q.regressor_mut().model_mut()).map_err(ck)?;
        get_model(&r, "target.", &mut d.target).map_err(ck)?;
        if h.state.best.is_some() {
            d.best_params = Some(r.f32("best", &[d.q.model().params().len()]).map_err(ck)?);
        }
        let st = OptimizerState {
            step: h.optimizer_step,
            m: r.f32_any("optim.m").map_err(ck)?,
            v: r.f32_any("optim.v").map_err(ck)?,
            g: r.f32_any("optim.g").map_err(ck)?,
        };
        d.q.regressor_mut().optimizer_mut().set_state(st).map_err(ck)?;
        d.replay = ReplayBuffer::read(&r, "replay.").map_err(ck)?;
        if d.replay.obs_dim() != d.spec.observation_space.flat_dim()
            || d.replay.capacity() != d.cfg.buffer_size
        {
            return Err(DqnError::Checkpoint("replay buffer does not fit the env or config".into()));
        }
        // Put each copy back where it was: the VecEnv's reset restores the snapshots.
        d.envs.reset(Some(d.cfg.seed))?;
        d.obs.copy_from_slice(d.envs.observations());
        d.s = h.state;
        d.clock = (Instant::now(), d.s.num_timesteps);
        Ok(d)
    }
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

/// Greedy evaluation of any Q-network on `episodes` (see [`Dqn::evaluate`]), through the one
/// capped loop [`crate::eval::evaluate_q_network`]; `timestep` labels the result.
pub fn evaluate_greedy(
    q: &dyn QNetwork,
    env: &mut dyn Env,
    episodes: EvalEpisodes,
    timestep: u64,
) -> Result<EvalStats, DqnError> {
    let ev = crate::eval::evaluate_q_network(env, q, episodes).map_err(|e| match e {
        crate::eval::EvalError::Env(e) => DqnError::Env(e),
        other => DqnError::Eval(other.to_string()),
    })?;
    let returns = ev.returns();
    let n = returns.len().max(1) as f64;
    let m = returns.iter().sum::<f64>() / n;
    let var = returns.iter().map(|r| (r - m) * (r - m)).sum::<f64>() / n;
    Ok(EvalStats {
        timestep,
        episodes,
        capped: ev.count(crate::eval::EpisodeEnd::Capped),
        lengths: ev.lengths().into_iter().map(|l| l as u64).collect(),
        returns,
        mean_return: m,
        std_return: var.sqrt(),
    })
}

/// A Q-network for an env: an [`Mlp`](crate::approx::nn::Mlp) with hidden widths `net_arch`, or
/// with `net_arch = None` a [`LinearModel`](crate::approx::nn::LinearModel) starting at zero; the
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
