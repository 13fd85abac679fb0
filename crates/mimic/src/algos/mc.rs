//! Monte-Carlo prediction: estimate `v_π` from complete episodes' returns (Sutton & Barto 2018,
//! §5.1 first-visit and every-visit MC; §9.3 gradient Monte-Carlo), with any [`ValueFunction`].
//!
//! After each episode the returns are computed backwards, `G ← γG + R_{t+1}`, and each visited
//! `S_t` moves towards its return:
//!
//! ```text
//! w ← w + α [G_t − v̂(S_t,w)] ∇v̂(S_t,w)
//! ```
//!
//! **First-visit** MC updates only at the first time step an observation occurs in the episode
//! (observations compared bit for bit); **every-visit** MC at every step. Updates are applied
//! from the last step backwards, as S&B's pseudo-code does. With `alpha = None` the step size is
//! `1/N(S_t)` (the number of updates `S_t` has had, this one included): exactly the sample average
//! of the returns, S&B's `V(S_t) ← average(Returns(S_t))`; that needs a `Discrete` observation
//! space.
//!
//! Monte-Carlo does not bootstrap, so it needs episodes that **terminate**: a truncated episode's
//! tail is missing and its returns would be biased. Truncated episodes are therefore skipped (not
//! learned from) and reported with `terminated: false`.

use serde::{Deserialize, Serialize};

use crate::algos::common::{check_gamma, train_seed, train_seeds, Clock, TrainLog, ValueEpisode};
use crate::algos::AlgoError;
use crate::value::{discrete_index, ValueFunction};
use crate::env::Env;
use crate::env::Policy;
use crate::rng::Rng;
use crate::schedule::{Schedule, ScheduleConfig};

/// Monte-Carlo prediction's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct McConfig {
    /// Episodes to run. Default 100.
    pub episodes: usize,
    /// Discount γ ∈ [0, 1]. Default 1 (episodic prediction).
    pub gamma: f64,
    /// Step size α as a schedule, or `None` for sample averages `1/N(s)` (Discrete observations
    /// only). Default `None` (S&B §5.1).
    pub alpha: Option<ScheduleConfig>,
    /// First-visit (true) or every-visit (false) MC. Default true (S&B §5.1's boxed algorithm).
    pub first_visit: bool,
    /// What the α schedule counts. Default `episodes` (updates happen at episode ends).
    pub clock: Clock,
    /// Run seed (below 10¹²): episode `k` is reset with the run's training episode seed `k`
    /// (`seed · 10⁶ + k`, [`crate::seeds`]). Default 0.
    pub seed: u64,
}

impl Default for McConfig {
    fn default() -> Self {
        Self { episodes: 100, gamma: 1.0, alpha: None, first_visit: true, clock: Clock::Episodes, seed: 0 }
    }
}

/// Evaluate `policy` on `env` for `cfg.episodes` episodes, learning `v` in place. `rng` is the
/// policy's generator; `on_episode` sees each finished episode.
pub fn predict(
    cfg: &McConfig,
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    v: &mut dyn ValueFunction,
    rng: &mut Rng,
    mut on_episode: impl FnMut(&ValueEpisode),
) -> Result<TrainLog, AlgoError> {
    check_gamma(cfg.gamma)?;
    let seeds = train_seeds(cfg.seed, cfg.episodes)?;
    if let Some(a) = &cfg.alpha {
        a.validate()?;
    }
    let space = env.spec().observation_space.clone();
    // N(s) for sample averages
    let mut counts: Vec<u64> = match (&cfg.alpha, space.n()) {
        (Some(_), _) => Vec::new(),
        (None, Some(n)) => vec![0; n],
        (None, None) => {
            return Err(AlgoError::Config(format!(
                "sample-average Monte-Carlo (alpha = None) needs a Discrete observation space, \
                 not {space}; give an alpha schedule"
            )))
        }
    };
    let dim = space.flat_dim();
    // The episode, reused across episodes: observations S_0..S_{T-1} (flat), rewards R_1..R_T.
    let mut observations: Vec<f32> = Vec::new();
    let mut rewards: Vec<f64> = Vec::new();
    let mut first: Vec<bool> = Vec::new();
    let mut order: Vec<usize> = Vec::new();
    let mut obs = vec![0.0f32; dim];
    let mut log = TrainLog::default();

    for episode in 0..cfg.episodes {
        // Generate an episode following π: S_0, A_0, R_1, ..., S_{T-1}, A_{T-1}, R_T
        env.reset(Some(train_seed(&seeds, episode)?), &mut obs)?;
        policy.reset();
        observations.clear();
        rewards.clear();
        let terminated = loop {
            observations.extend_from_slice(&obs);
            let action = policy.act(&obs, rng);
            let step = env.step(&action, &mut obs)?;
            log.steps += 1;
            rewards.push(step.reward);
            if step.done() {
                break step.terminated;
            }
        };
        let len = rewards.len();
        let alpha_now = cfg.alpha.as_ref().map(|a| a.value(cfg.clock.tick(log.steps, episode)));

        if terminated {
            // First visits: sort the time steps by observation (bits), the earliest of each
            // group of equal observations is its first visit.
            first.clear();
            first.resize(len, !cfg.first_visit);
            if cfg.first_visit {
                let key = |t: usize| &observations[t * dim..(t + 1) * dim];
                order.clear();
                order.extend(0..len);
                order.sort_unstable_by(|&i, &j| {
                    let (a, b) = (key(i), key(j));
                    a.iter().map(|x| x.to_bits()).cmp(b.iter().map(|x| x.to_bits())).then(i.cmp(&j))
                });
                for (k, &t) in order.iter().enumerate() {
                    let same_as_prev = k > 0
                        && key(order[k - 1])
                            .iter()
                            .map(|x| x.to_bits())
                            .eq(key(t).iter().map(|x| x.to_bits()));
                    first[t] = !same_as_prev;
                }
            }
            // G ← 0; loop for t = T−1, T−2, ..., 0: G ← γG + R_{t+1}
            let mut g = 0.0;
            for t in (0..len).rev() {
                g = cfg.gamma * g + rewards[t];
                // Unless S_t appears in S_0..S_{t−1} (first-visit): update towards G
                if first[t] {
                    let s = &observations[t * dim..(t + 1) * dim];
                    let alpha = match alpha_now {
                        Some(a) => a,
                        None => {
                            let i = discrete_index(s, counts.len())?;
                            counts[i] += 1;
                            1.0 / counts[i] as f64
                        }
                    };
                    v.update(s, g, alpha)?;
                }
            }
        }
        let stats = ValueEpisode {
            episode,
            ret: rewards.iter().sum(),
            length: len,
            terminated,
            epsilon: 0.0,
            alpha: alpha_now.unwrap_or(f64::NAN),
        };
        log.push(&stats);
        on_episode(&stats);
    }
    Ok(log)
}
