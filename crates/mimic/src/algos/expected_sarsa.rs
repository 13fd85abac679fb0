//! Expected Sarsa (van Seijen et al. 2009; Sutton & Barto 2018, §6.6, eq. 6.9), with any
//! [`QFunction`], the target policy being the ε-greedy behaviour policy itself:
//!
//! ```text
//! Q(S,A) ← Q(S,A) + α [R + γ Σ_a π(a|S') Q(S',a) − Q(S,A)]
//! π(a|s) = ε/|A| + (1 − ε)·[a = argmax_b Q(s,b)]   (lowest index among ties)
//! ```
//!
//! ε in the expectation is the rate of the step at which `A'` would be chosen. Bootstrapping
//! stops only when the episode **terminated**; on truncation the expectation is still added.

use crate::algos::common::{
    discrete_actions, epsilon_greedy, rates, train_seed, train_seeds, ControlConfig, TrainLog, ValueEpisode,
};
use crate::algos::AlgoError;
use crate::value::QFunction;
use crate::env::{Action, Env};
use crate::numeric::argmax;
use crate::rng::Rng;

/// Expected Sarsa's configuration (shared with Sarsa and Q-learning).
pub type ExpectedSarsaConfig = ControlConfig;

/// `Σ_a π(a|s) q(a)` for the ε-greedy policy over the action values `q`.
pub fn epsilon_greedy_expectation(q: &[f64], epsilon: f64) -> f64 {
    let n = q.len() as f64;
    let greedy = argmax(q);
    let mean: f64 = q.iter().sum::<f64>() / n;
    epsilon * mean + (1.0 - epsilon) * q[greedy]
}

/// Run `cfg.episodes` episodes of Expected Sarsa on `env`, learning `q` in place. `rng` drives
/// exploration; `on_episode` sees each finished episode.
pub fn train(
    cfg: &ExpectedSarsaConfig,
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
            // Target R + γ Σ_a π(a|S') Q(S',a); zero beyond a terminal state.
            let target = if step.terminated {
                step.reward
            } else {
                let (_, eps_next) = rates(cfg, log.steps, episode)?;
                q.q_values(&next_obs, &mut q_next)?;
                step.reward + cfg.gamma * epsilon_greedy_expectation(&q_next, eps_next)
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
