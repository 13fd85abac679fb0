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
//! run's training seed `i` ([`Purpose::Train`](crate::seeds::Purpose::Train)); every periodic evaluation runs the selection
//! episodes `0..n_eval_episodes` ([`Purpose::Select`](crate::seeds::Purpose::Select), the same ones each time, so the best network
//! is chosen on equal terms); reported numbers ([`Dqn::evaluate`] with [`Purpose::Report`](crate::seeds::Purpose::Report), as
//! `mimic train dqn` does for both networks) come from the report range, which no evaluation that
//! chose anything used. All evaluations run [`crate::eval::evaluate_with`], capped at
//! [`crate::eval::episode_step_cap`].
//!
//! A [`Dqn`] trainer is resumable: [`Dqn::checkpoint`] captures weights, target weights, optimizer
//! moments, the replay buffer, generator states, env snapshots, counters and the best network; [`Dqn::resume`]
//! continues bit-identically to an uninterrupted run.
//!
//! The files of this folder, in the order of CleanRL's `dqn.py`: `config.rs` (settings and
//! presets), this file (the trainer's data), `train.rs` (set-up and the training loop: act, step,
//! store, update the target, train), `eval.rs` (greedy evaluation and the periodic-evaluation
//! callback that keeps the best network) and `checkpoint.rs` (saved networks, checkpoint and
//! resume). The error type, the Q-network factory, the TD target and the ε schedule, which FQI and
//! online Q-iteration share, are in [`crate::algos::q_family`] and re-exported here.

use std::collections::VecDeque;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::nn::{AnyModel, QNet};
use crate::data::replay::{ReplayBatch, ReplayBuffer};
use crate::env::vector::VecEnv;
use crate::env::{Action, Env, EnvSpec, Simulator};
use crate::rng::Rng;

mod checkpoint;
mod config;
mod eval;
mod train;

pub use crate::algos::q_family::{linear_epsilon, max_q, q_network_for, td_target, DqnEpisode, DqnError};
pub use config::{DqnConfig, DQN_PRESETS};
pub use eval::{evaluate_greedy, BestEval, EvalStats};
pub use train::{DqnEvent, LogStats};

use checkpoint::Resumable;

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
