//! Q-learning: off-policy one-step TD control (Watkins 1989; Sutton & Barto 2018, §6.5, eq. 6.8),
//! with any [`QFunction`] (tabular or linear semi-gradient, §10.1).
//!
//! ```text
//! Q(S,A) ← Q(S,A) + α [R + γ max_a Q(S',a) − Q(S,A)]
//! ```
//!
//! The behaviour policy is ε-greedy in Q. Bootstrapping stops only when the episode
//! **terminated**; on truncation (time limit) the target still includes `γ max_a Q(S',a)`.

use crate::algos::common::{
    discrete_actions, epsilon_greedy, rates, train_seed, train_seeds, ControlConfig, TrainLog, ValueEpisode,
};
use crate::algos::AlgoError;
use crate::value::QFunction;
use crate::env::{Action, Env};
use crate::rng::Rng;

/// Q-learning's configuration (shared with Sarsa and Expected Sarsa).
pub type QLearningConfig = ControlConfig;

/// Run `cfg.episodes` episodes of Q-learning on `env`, learning `q` in place. `rng` drives
/// exploration; `on_episode` sees each finished episode.
pub fn train(
    cfg: &QLearningConfig,
    env: &mut dyn Env,
    q: &mut dyn QFunction,
    rng: &mut Rng,
    mut on_episode: impl FnMut(&ValueEpisode),
) -> Result<TrainLog, AlgoError> {
    cfg.validate()?;
    let seeds = train_seeds(cfg.seed, cfg.episodes)?;
    let n_actions = discrete_actions(env, q)?;
    let dim = env.spec().observation_space.flat_dim();
    let (mut obs, mut next_obs) = (vec![0.0f32; dim], vec![0.0f32; dim]);
    let mut q_next = vec![0.0f64; n_actions];
    let mut log = TrainLog::default();

    for episode in 0..cfg.episodes {
        // Initialize S
        env.reset(Some(train_seed(&seeds, episode)?), &mut obs)?;
        let (mut ret, mut length) = (0.0, 0);
        loop {
            let (alpha, eps) = rates(cfg, log.steps, episode)?;
            // Choose A from S using the policy derived from Q (ε-greedy)
            let a = epsilon_greedy(q, &obs, eps, rng)?;
            // Take action A, observe R, S'
            let step = env.step(&Action::Discrete(a), &mut next_obs)?;
            log.steps += 1;
            ret += step.reward;
            length += 1;
            // Target R + γ max_a Q(S',a); the value beyond a terminal state is 0.
            let target = if step.terminated {
                step.reward
            } else {
                q.q_values(&next_obs, &mut q_next)?;
                let max_next = q_next.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                step.reward + cfg.gamma * max_next
            };
            // Q(S,A) ← Q(S,A) + α [target − Q(S,A)]
            q.update(&obs, a, target, alpha)?;
            if step.done() {
                let stats =
                    ValueEpisode { episode, ret, length, terminated: step.terminated, epsilon: eps, alpha };
                log.push(&stats);
                on_episode(&stats);
                break;
            }
            // S ← S'
            std::mem::swap(&mut obs, &mut next_obs);
        }
    }
    Ok(log)
}
