//! Rollouts and evaluation: run a policy in an environment and summarise the returns.
//!
//! [`rollout_episode`] resets the environment (with a seed, Gymnasium's `reset(seed=s)`), then
//! applies `a_t ~ π(·|o_t)` until the step is `terminated` or `truncated`, recording the
//! [`Trajectory`]. [`rollouts`] evaluates as Gymnasium-style scripts (and SB3's
//! `evaluate_policy` with a seeded env) do: episode `i` is reset with seed `first_seed + i`, so
//! the same seeds give the same episodes. [`ReturnStats`] summarises the undiscounted returns
//! `G = Σ_t r_t`: mean, population standard deviation (NumPy's default `ddof = 0`, as SB3's
//! `evaluate_policy` reports), mean length, min and max. [`replay_actions`] re-runs a recorded action
//! sequence, resetting with seeds `S, S+1, ...` at each episode end.
//!
//! Environments must end their episodes (built-in ones are wrapped in a time limit); a rollout
//! has no step cap of its own. Apart from the trajectory's `Vec`s growing, nothing is allocated
//! per step.

use serde::{Deserialize, Serialize};

use crate::data::{Trajectory, TrajectoryBuilder, TrajectoryError};
use crate::env::{Action, Env, EnvError, Step};
use crate::policy::Policy;
use crate::rng::Rng;

/// How many steps an episode may take when a learned or saved policy acts: the env's time limit,
/// else (an env without one, e.g. CliffWalking) 4 × the number of states for a tabular env (a
/// deterministic policy that has not reached a terminal state by then loops), else 10,000.
///
/// ```
/// let env = mimic::envs::make("CliffWalking-v0").unwrap();
/// assert_eq!(mimic::eval::episode_step_cap(env.spec(), env.tabular()), 4 * 48);
/// let env = mimic::envs::make("CartPole-v1").unwrap();
/// assert_eq!(mimic::eval::episode_step_cap(env.spec(), env.tabular()), 500);
/// ```
pub fn episode_step_cap(spec: &crate::env::EnvSpec, mdp: Option<&crate::env::tabular::TabularMdp>) -> usize {
    spec.max_episode_steps.unwrap_or_else(|| mdp.map(|m| 4 * m.n_states()).unwrap_or(10_000))
}

/// Why a rollout failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The environment refused a reset or a step (e.g. an action outside its space).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The recorded episode broke a trajectory invariant (e.g. a NaN observation or reward).
    /// (The broken invariant is part of the message, not a `source`: chains print it once.)
    #[error("{env}: cannot record the episode: {invariant}")]
    Record {
        /// env id
        env: String,
        /// the invariant broken
        invariant: TrajectoryError,
    },
}

fn record_err(env: &dyn Env) -> impl Fn(TrajectoryError) -> EvalError + '_ {
    move |invariant| EvalError::Record { env: env.spec().id.clone(), invariant }
}

/// Run one episode of `policy` in `env`, reset with `seed`, until `terminated` or `truncated`.
pub fn rollout_episode(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    seed: Option<u64>,
    rng: &mut Rng,
) -> Result<Trajectory, EvalError> {
    rollout_episode_observed(env, policy, seed, None, rng, |_, _| {})
}

/// [`rollout_episode`], calling `observe(env, None)` after the reset and
/// `observe(env, Some((action, step)))` after every step (the action as executed, clipped into a
/// Box), e.g. to draw each frame with [`Env::render_text`]. The episode is the same as without
/// an observer. With `max_steps = Some(n)` the episode is cut after `n` steps, recorded as
/// truncated (what a time limit does), for envs without a time limit of their own (CliffWalking)
/// and policies that may loop; the observer's last step then has both flags false.
pub fn rollout_episode_observed(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    seed: Option<u64>,
    max_steps: Option<usize>,
    rng: &mut Rng,
    mut observe: impl FnMut(&dyn Env, Option<(&Action, &Step)>),
) -> Result<Trajectory, EvalError> {
    let spec = env.spec();
    let mut builder = TrajectoryBuilder::new(&spec.observation_space, &spec.action_space);
    let mut obs = vec![0.0f32; spec.observation_space.flat_dim()];
    let space = spec.action_space.clone();
    policy.reset();
    env.reset(seed, &mut obs)?;
    builder.start(&obs, seed).map_err(record_err(env))?;
    observe(&*env, None);
    let mut t = 0;
    loop {
        // a_t ~ π(·|o_t); (r_t, o_{t+1}, terminated, truncated) = env.step(a_t)
        let action = policy.act(&obs, rng);
        let step = env.step(&action, &mut obs)?;
        // Record the action as executed (clipped into a Box, as Pendulum does).
        let executed = space.clip(&action);
        builder.push(&executed, step.reward, &obs).map_err(record_err(env))?;
        observe(&*env, Some((&executed, &step)));
        t += 1;
        let capped = max_steps.is_some_and(|n| t >= n);
        if step.done() || capped {
            return builder
                .finish(step.terminated, step.truncated || (capped && !step.terminated))
                .map_err(record_err(env));
        }
    }
}

/// Run `episodes` episodes, episode `i` reset with seed `first_seed + i` (wrapping).
pub fn rollouts(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: usize,
    first_seed: u64,
    rng: &mut Rng,
) -> Result<Vec<Trajectory>, EvalError> {
    (0..episodes)
        .map(|i| rollout_episode(env, policy, Some(first_seed.wrapping_add(i as u64)), rng))
        .collect()
}

/// Replay `actions` from `reset(seed)`: when an episode ends and actions remain, reset with the
/// next seed (`seed + 1`, `seed + 2`, ...). The last episode, if the actions run out before it
/// ends, is kept with both flags false (with no actions at all, it is the reset observation alone).
pub fn replay_actions(
    env: &mut dyn Env,
    actions: &[Action],
    seed: u64,
) -> Result<Vec<Trajectory>, EvalError> {
    let spec = env.spec();
    let mut builder = TrajectoryBuilder::new(&spec.observation_space, &spec.action_space);
    let mut obs = vec![0.0f32; spec.observation_space.flat_dim()];
    let space = spec.action_space.clone();
    let mut out = Vec::new();
    let mut next_seed = seed;
    let mut in_episode = false;
    for action in actions {
        if !in_episode {
            env.reset(Some(next_seed), &mut obs)?;
            builder.start(&obs, Some(next_seed)).map_err(record_err(env))?;
            next_seed = next_seed.wrapping_add(1);
            in_episode = true;
        }
        let step = env.step(action, &mut obs)?;
        // Record the action as executed (clipped into a Box, as Pendulum does).
        builder.push(&space.clip(action), step.reward, &obs).map_err(record_err(env))?;
        if step.done() {
            out.push(builder.finish(step.terminated, step.truncated).map_err(record_err(env))?);
            in_episode = false;
        }
    }
    if actions.is_empty() {
        env.reset(Some(next_seed), &mut obs)?;
        builder.start(&obs, Some(next_seed)).map_err(record_err(env))?;
        in_episode = true;
    }
    if in_episode {
        out.push(builder.finish(false, false).map_err(record_err(env))?);
    }
    Ok(out)
}

/// Summary of the undiscounted returns of some episodes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReturnStats {
    /// Number of episodes.
    pub episodes: usize,
    /// Mean return `(1/n) Σ G_i`.
    pub mean_return: f64,
    /// Population standard deviation `sqrt((1/n) Σ (G_i − mean)²)` (NumPy's `np.std` default).
    pub std_return: f64,
    /// Mean episode length in steps.
    pub mean_length: f64,
    /// Smallest return.
    pub min_return: f64,
    /// Largest return.
    pub max_return: f64,
}

impl ReturnStats {
    /// Statistics of `trajectories`; `None` when there are none.
    ///
    /// ```
    /// use mimic::data::{Actions, Trajectory};
    /// use mimic::eval::ReturnStats;
    /// let ep = |r: Vec<f64>| {
    ///     let n = r.len();
    ///     Trajectory::new(1, vec![0.0; n + 1], Actions::Discrete(vec![0; n]), r, true, false, None).unwrap()
    /// };
    /// let s = ReturnStats::from_trajectories(&[ep(vec![1.0, 1.0]), ep(vec![4.0, 0.0, 0.0, 0.0])]).unwrap();
    /// assert_eq!((s.mean_return, s.std_return, s.mean_length), (3.0, 1.0, 3.0));
    /// assert_eq!((s.min_return, s.max_return), (2.0, 4.0));
    /// ```
    pub fn from_trajectories(trajectories: &[Trajectory]) -> Option<Self> {
        let returns: Vec<f64> = trajectories.iter().map(Trajectory::total_reward).collect();
        let lengths: Vec<f64> = trajectories.iter().map(|t| t.len() as f64).collect();
        Self::from_returns(&returns, &lengths)
    }

    /// Statistics of given returns and lengths (same length); `None` when empty or mismatched.
    pub fn from_returns(returns: &[f64], lengths: &[f64]) -> Option<Self> {
        let n = returns.len();
        if n == 0 || lengths.len() != n {
            return None;
        }
        let mean = returns.iter().sum::<f64>() / n as f64;
        let var = returns.iter().map(|g| (g - mean) * (g - mean)).sum::<f64>() / n as f64;
        Some(Self {
            episodes: n,
            mean_return: mean,
            std_return: var.sqrt(),
            mean_length: lengths.iter().sum::<f64>() / n as f64,
            min_return: returns.iter().copied().fold(f64::INFINITY, f64::min),
            max_return: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::RandomPolicy;

    #[test]
    fn the_observer_sees_the_reset_and_every_step_of_the_same_episode() {
        let mut env = crate::envs::make("CartPole-v1").unwrap();
        let space = env.spec().action_space.clone();
        let mut policy = RandomPolicy::new(space);
        let plain =
            rollout_episode(&mut *env, &mut policy, Some(3), &mut crate::rng::split(1, "test")).unwrap();
        let (mut frames, mut actions, mut ret) = (Vec::new(), Vec::new(), 0.0);
        let observed = rollout_episode_observed(
            &mut *env,
            &mut policy,
            Some(3),
            None,
            &mut crate::rng::split(1, "test"),
            |env, step| {
                frames.push(env.render_text());
                if let Some((a, s)) = step {
                    actions.push(a.clone());
                    ret += s.reward;
                }
            },
        )
        .unwrap();
        assert_eq!(observed, plain, "observing does not change the episode");
        assert_eq!(frames.len(), plain.len() + 1, "one frame for the reset and one per step");
        assert!(frames.iter().all(|f| f.contains("x=")), "{frames:?}");
        assert_eq!(actions.len(), plain.len());
        assert_eq!(ret, plain.rewards().iter().sum::<f64>());
        // A step cap cuts the same episode short, as a truncation.
        let n = plain.len() / 2;
        let cut = rollout_episode_observed(
            &mut *env,
            &mut policy,
            Some(3),
            Some(n),
            &mut crate::rng::split(1, "test"),
            |_, _| {},
        )
        .unwrap();
        assert_eq!(cut.len(), n);
        assert!(cut.truncated() && !cut.terminated());
        assert_eq!(cut.rewards(), &plain.rewards()[..n]);
    }
}
