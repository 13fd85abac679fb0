//! Sarsa: on-policy one-step TD control (Rummery & Niranjan 1994; Sutton & Barto 2018, §6.4,
//! eq. 6.7; episodic semi-gradient Sarsa, §10.1), with any [`QFunction`].
//!
//! ```text
//! Q(S,A) ← Q(S,A) + α [R + γ Q(S',A') − Q(S,A)],   A' ε-greedy in Q at S'
//! ```
//!
//! Bootstrapping stops only when the episode **terminated** (target `R`); on truncation
//! (time limit) the target is still `R + γ Q(S',A')`, with `A'` drawn as usual.

use crate::algos::common::{
    discrete_actions, epsilon_greedy, rates, train_seed, train_seeds, ControlConfig, TrainLog, ValueEpisode,
};
use crate::algos::AlgoError;
use crate::value::QFunction;
use crate::env::{Action, Env};
use crate::rng::Rng;

/// Sarsa's configuration (shared with Q-learning and Expected Sarsa).
pub type SarsaConfig = ControlConfig;

/// Run `cfg.episodes` episodes of Sarsa on `env`, learning `q` in place. `rng` drives
/// exploration; `on_episode` sees each finished episode.
pub fn train(
    cfg: &SarsaConfig,
    env: &mut dyn Env,
    q: &mut dyn QFunction,
    rng: &mut Rng,
    mut on_episode: impl FnMut(&ValueEpisode),
) -> Result<TrainLog, AlgoError> {
    cfg.validate()?;
    let seeds = train_seeds(cfg.seed, cfg.episodes)?;
    discrete_actions(env, q)?;
    let dim = env.spec().observation_space.flat_dim();
    let (mut obs, mut next_obs) = (vec![0.0f32; dim], vec![0.0f32; dim]);
    let mut log = TrainLog::default();

    for episode in 0..cfg.episodes {
        // Initialize S; choose A from S using the policy derived from Q (ε-greedy)
        env.reset(Some(train_seed(&seeds, episode)?), &mut obs)?;
        let (_, eps) = rates(cfg, log.steps, episode)?;
        let mut a = epsilon_greedy(q, &obs, eps, rng)?;
        let (mut ret, mut length) = (0.0, 0);
        loop {
            let (alpha, eps) = rates(cfg, log.steps, episode)?;
            // Take action A, observe R, S'
            let step = env.step(&Action::Discrete(a), &mut next_obs)?;
            log.steps += 1;
            ret += step.reward;
            length += 1;
            if step.terminated {
                // S' is terminal: Q(S,A) ← Q(S,A) + α [R − Q(S,A)]
                q.update(&obs, a, step.reward, alpha)?;
            } else {
                // Choose A' from S' (ε-greedy, with the rate for the next step)
                let (_, eps_next) = rates(cfg, log.steps, episode)?;
                let a_next = epsilon_greedy(q, &next_obs, eps_next, rng)?;
                // Q(S,A) ← Q(S,A) + α [R + γ Q(S',A') − Q(S,A)]
                let target = step.reward + cfg.gamma * q.q(&next_obs, a_next)?;
                q.update(&obs, a, target, alpha)?;
                a = a_next;
            }
            if step.done() {
                let stats =
                    ValueEpisode { episode, ret, length, terminated: step.terminated, epsilon: eps, alpha };
                log.push(&stats);
                on_episode(&stats);
                break;
            }
            // S ← S'; A ← A'
            std::mem::swap(&mut obs, &mut next_obs);
        }
    }
    Ok(log)
}
