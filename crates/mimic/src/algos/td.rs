//! TD(0) prediction: estimate `v_π` of a fixed policy from experience (Sutton 1988; Sutton &
//! Barto 2018, §6.1 tabular TD(0), eq. 6.2, and §9.3 semi-gradient TD(0)), with any
//! [`ValueFunction`]:
//!
//! ```text
//! w ← w + α [R + γ v̂(S',w) − v̂(S,w)] ∇v̂(S,w)      (tabular: V(S) ← V(S) + α [R + γV(S') − V(S)])
//! ```
//!
//! Bootstrapping stops only when the episode **terminated** (target `R`); on truncation the target
//! is `R + γ v̂(S')` of the last observation.

use serde::{Deserialize, Serialize};

use crate::algos::common::{check_gamma, train_seed, train_seeds, Clock, TrainLog, ValueEpisode};
use crate::algos::AlgoError;
use crate::value::ValueFunction;
use crate::env::Env;
use crate::env::Policy;
use crate::rng::Rng;
use crate::schedule::{Schedule, ScheduleConfig};

/// TD(0) prediction's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TdConfig {
    /// Episodes to run. Default 100 (S&B Example 6.2 plots up to 100).
    pub episodes: usize,
    /// Discount γ ∈ [0, 1]. Default 1 (episodic prediction, S&B Example 6.2).
    pub gamma: f64,
    /// Step size α as a schedule. Default `const:0.1` (one of S&B Example 6.2's rates).
    pub alpha: ScheduleConfig,
    /// What the α schedule counts. Default `steps`.
    pub clock: Clock,
    /// Run seed (below 10¹²): episode `k` is reset with the run's training episode seed `k`
    /// (`seed · 10⁶ + k`, [`crate::seeds`]). Default 0.
    pub seed: u64,
}

impl Default for TdConfig {
    fn default() -> Self {
        Self { episodes: 100, gamma: 1.0, alpha: ScheduleConfig::constant(0.1), clock: Clock::Steps, seed: 0 }
    }
}

/// Evaluate `policy` on `env` for `cfg.episodes` episodes, learning `v` in place. `rng` is the
/// policy's generator; `on_episode` sees each finished episode.
pub fn predict(
    cfg: &TdConfig,
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    v: &mut dyn ValueFunction,
    rng: &mut Rng,
    mut on_episode: impl FnMut(&ValueEpisode),
) -> Result<TrainLog, AlgoError> {
    check_gamma(cfg.gamma)?;
    let seeds = train_seeds(cfg.seed, cfg.episodes)?;
    cfg.alpha.validate()?;
    let dim = env.spec().observation_space.flat_dim();
    let (mut obs, mut next_obs) = (vec![0.0f32; dim], vec![0.0f32; dim]);
    let mut log = TrainLog::default();

    for episode in 0..cfg.episodes {
        // Initialize S
        env.reset(Some(train_seed(&seeds, episode)?), &mut obs)?;
        policy.reset();
        let (mut ret, mut length) = (0.0, 0);
        loop {
            let alpha = cfg.alpha.value(cfg.clock.tick(log.steps, episode));
            // A ← action given by π for S; take action A, observe R, S'
            let action = policy.act(&obs, rng);
            let step = env.step(&action, &mut next_obs)?;
            log.steps += 1;
            ret += step.reward;
            length += 1;
            // V(S) ← V(S) + α [R + γ V(S') − V(S)], with V(terminal) = 0
            let target =
                if step.terminated { step.reward } else { step.reward + cfg.gamma * v.value(&next_obs)? };
            v.update(&obs, target, alpha)?;
            if step.done() {
                let stats =
                    ValueEpisode { episode, ret, length, terminated: step.terminated, epsilon: 0.0, alpha };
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
