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
//! **The one evaluation loop.** Every number a run reports about a learned or saved policy
//! (DAgger's rounds and final report, BC's report, DQN's periodic and final evaluations, FQI,
//! online Q-iteration, the value runs' greedy episode, `mimic eval`) comes from
//! [`evaluate_with`] (or its wrappers [`evaluate`] and [`evaluate_q_network`]): episode `k` is
//! reset with seed [`EvalEpisodes::seed`]`(k)` (normally a purpose's range of
//! [`crate::seeds::EpisodeSeeds`], [`EvalEpisodes::of`]) and is cut at [`episode_step_cap`], a
//! cut recorded as [`EpisodeEnd::Capped`] (a truncation), so a greedy policy that loops on an env
//! without a time limit (CliffWalking) ends. The returned [`Evaluation`] records the seed of
//! every episode, so a caller can check which range it came from.
//!
//! Apart from the trajectory's `Vec`s growing, nothing is allocated per step.

use serde::{Deserialize, Serialize};

use crate::data::{Trajectory, TrajectoryBuilder, TrajectoryError};
use crate::env::{Action, Env, EnvError, Step};
use crate::env::Policy;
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
    /// The policy could not choose an action (e.g. a Q function that does not fit the env).
    #[error("the policy failed to act: {0}")]
    Act(String),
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

/// The episodes of one evaluation: episode `k` (from 0) of `episodes` resets with seed
/// `first_seed + k`.
///
/// ```
/// use mimic::eval::EvalEpisodes;
/// use mimic::seeds::{EpisodeSeeds, Purpose};
/// let seeds = EpisodeSeeds::new(3).unwrap();
/// let e = EvalEpisodes::of(&seeds, Purpose::Report, 10).unwrap();
/// assert_eq!(e.seed(4), seeds.seed(Purpose::Report, 4).unwrap());
/// assert_eq!(e.purpose(), Some(Purpose::Report));
/// assert!(EvalEpisodes::of(&seeds, Purpose::Select, 2_000_000).is_err());
/// assert_eq!(EvalEpisodes::from_seed(7, 2).seed(1), 8);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EvalEpisodes {
    /// Seed of episode 0.
    pub first_seed: u64,
    /// Number of episodes.
    pub episodes: usize,
}

impl EvalEpisodes {
    /// Episodes `0..episodes` of `purpose`'s range of the run's seeds (an error if a run has
    /// fewer episodes of a purpose than asked for).
    pub fn of(
        seeds: &crate::seeds::EpisodeSeeds,
        purpose: crate::seeds::Purpose,
        episodes: usize,
    ) -> Result<Self, crate::seeds::SeedError> {
        seeds.check_count(purpose, episodes as u64)?;
        Ok(Self { first_seed: seeds.first(purpose), episodes })
    }
    /// Explicit seeds `first_seed, first_seed + 1, …` (e.g. `mimic eval --seed S`).
    pub fn from_seed(first_seed: u64, episodes: usize) -> Self {
        Self { first_seed, episodes }
    }
    /// The seed of episode `k`.
    pub fn seed(&self, k: usize) -> u64 {
        self.first_seed.wrapping_add(k as u64)
    }
    /// The purpose whose range holds the first seed (see [`crate::seeds::EpisodeSeeds::purpose_of`]).
    pub fn purpose(&self) -> Option<crate::seeds::Purpose> {
        crate::seeds::EpisodeSeeds::purpose_of(self.first_seed)
    }
}

/// How an evaluation episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// The env reached a terminal state.
    Terminated,
    /// The env's time limit truncated it.
    Truncated,
    /// [`episode_step_cap`] cut it (an env without a time limit; a truncation too).
    Capped,
}

impl EpisodeEnd {
    /// `terminated`, `truncated` or `capped`.
    pub fn name(self) -> &'static str {
        match self {
            EpisodeEnd::Terminated => "terminated",
            EpisodeEnd::Truncated => "truncated",
            EpisodeEnd::Capped => "capped",
        }
    }
}

/// One evaluated episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// The seed it was reset with.
    pub seed: u64,
    /// Undiscounted return `Σ_t r_t`.
    pub ret: f64,
    /// Steps taken.
    pub length: usize,
    /// How it ended.
    pub end: EpisodeEnd,
}

/// The episodes of one evaluation, in order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// One entry per episode.
    pub episodes: Vec<EpisodeResult>,
}

impl Evaluation {
    /// The returns, in episode order.
    pub fn returns(&self) -> Vec<f64> {
        self.episodes.iter().map(|e| e.ret).collect()
    }
    /// The lengths, in episode order.
    pub fn lengths(&self) -> Vec<usize> {
        self.episodes.iter().map(|e| e.length).collect()
    }
    /// The reset seeds, in episode order.
    pub fn seeds(&self) -> Vec<u64> {
        self.episodes.iter().map(|e| e.seed).collect()
    }
    /// Mean return (`None` without episodes).
    pub fn mean_return(&self) -> Option<f64> {
        let n = self.episodes.len();
        (n > 0).then(|| self.episodes.iter().map(|e| e.ret).sum::<f64>() / n as f64)
    }
    /// Summary statistics (`None` without episodes).
    pub fn stats(&self) -> Option<ReturnStats> {
        let lengths: Vec<f64> = self.episodes.iter().map(|e| e.length as f64).collect();
        ReturnStats::from_returns(&self.returns(), &lengths)
    }
    /// How many episodes ended as `end`.
    pub fn count(&self, end: EpisodeEnd) -> usize {
        self.episodes.iter().filter(|e| e.end == end).count()
    }
}

/// What [`evaluate_with`] shows its observer (e.g. to draw frames with [`Env::render_text`]).
pub enum EvalEvent<'a> {
    /// Episode `episode` was reset with `seed`; `obs` is the reset observation.
    Reset {
        /// episode index, from 0
        episode: usize,
        /// its reset seed
        seed: u64,
        /// the env after the reset
        env: &'a dyn Env,
        /// the observation
        obs: &'a [f32],
    },
    /// A step of episode `episode`.
    Step {
        /// episode index
        episode: usize,
        /// the env after the step
        env: &'a dyn Env,
        /// the action as chosen
        action: &'a Action,
        /// the step's reward and flags
        step: &'a Step,
        /// the observation after it
        obs: &'a [f32],
    },
    /// Episode `episode` ended.
    End {
        /// episode index
        episode: usize,
        /// what it measured
        result: &'a EpisodeResult,
    },
}

/// **The** evaluation loop: for each episode `k` of `episodes`, reset `env` with
/// `episodes.seed(k)`, call `reset_policy()`, then act with `act(obs, rng)` until the step is
/// terminated or truncated or [`episode_step_cap`] steps were taken (recorded as
/// [`EpisodeEnd::Capped`]). `observe` sees the reset, every step and every end. One observation
/// buffer serves all episodes; nothing is allocated per step.
pub fn evaluate_with(
    env: &mut dyn Env,
    episodes: EvalEpisodes,
    rng: &mut Rng,
    mut reset_policy: impl FnMut(),
    mut act: impl FnMut(&[f32], &mut Rng) -> Result<Action, EvalError>,
    mut observe: impl FnMut(EvalEvent<'_>),
) -> Result<Evaluation, EvalError> {
    let cap = episode_step_cap(env.spec(), env.tabular());
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let mut out = Vec::with_capacity(episodes.episodes);
    for k in 0..episodes.episodes {
        let seed = episodes.seed(k);
        env.reset(Some(seed), &mut obs)?;
        reset_policy();
        observe(EvalEvent::Reset { episode: k, seed, env: &*env, obs: &obs });
        let (mut ret, mut length) = (0.0, 0usize);
        let end = loop {
            if length >= cap {
                break EpisodeEnd::Capped;
            }
            // a_t = π(o_t); (r_t, o_{t+1}, terminated, truncated) = env.step(a_t)
            let action = act(&obs, rng)?;
            let step = env.step(&action, &mut obs)?;
            ret += step.reward;
            length += 1;
            observe(EvalEvent::Step { episode: k, env: &*env, action: &action, step: &step, obs: &obs });
            if step.terminated {
                break EpisodeEnd::Terminated;
            }
            if step.truncated {
                break EpisodeEnd::Truncated;
            }
        };
        let result = EpisodeResult { seed, ret, length, end };
        observe(EvalEvent::End { episode: k, result: &result });
        out.push(result);
    }
    Ok(Evaluation { episodes: out })
}

/// [`evaluate_with`] for a [`Policy`] (BC/DAgger policies act by their mode when deterministic;
/// `rng` serves stochastic ones).
pub fn evaluate(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: EvalEpisodes,
    rng: &mut Rng,
) -> Result<Evaluation, EvalError> {
    evaluate_policy_observed(env, policy, episodes, rng, |_| {})
}

/// [`evaluate`] with an observer (see [`EvalEvent`]).
pub fn evaluate_policy_observed(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: EvalEpisodes,
    rng: &mut Rng,
    observe: impl FnMut(EvalEvent<'_>),
) -> Result<Evaluation, EvalError> {
    let policy = std::cell::RefCell::new(policy);
    evaluate_with(
        env,
        episodes,
        rng,
        || policy.borrow_mut().reset(),
        |obs, rng| Ok(policy.borrow_mut().act(obs, rng)),
        observe,
    )
}

/// Greedy (ε = 0) evaluation of a Q-network: `a = argmax_a Q(o, a)` (first maximum on ties).
pub fn evaluate_q_network(
    env: &mut dyn Env,
    q: &dyn crate::nn::QNetwork,
    episodes: EvalEpisodes,
) -> Result<Evaluation, EvalError> {
    // Greedy actions draw nothing; the generator is never used.
    let mut rng = crate::rng::split(episodes.first_seed, "evaluate/greedy");
    evaluate_with(env, episodes, &mut rng, || {}, |obs, _| Ok(Action::Discrete(q.greedy_action(obs))), |_| {})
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
    use crate::env::RandomPolicy;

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

    /// A Q-network whose greedy action never reaches the goal: a zero linear Q-function picks
    /// action 0 (up) everywhere, so on CliffWalking (no time limit) the agent walks to the top row
    /// and stays. Before the cap this evaluation never returned (issue 10 §2.1).
    #[test]
    fn greedy_evaluation_of_a_looping_q_network_on_cliffwalking_ends_at_the_cap() {
        use crate::nn::{Activation, Loss, OptimizerConfig};
        use crate::seeds::{EpisodeSeeds, Purpose};
        let mut env = crate::envs::make("CliffWalking-v0").unwrap();
        assert_eq!(env.spec().max_episode_steps, None, "the test needs an env without a time limit");
        let q = crate::algos::dqn::q_network_for(
            "DQN",
            env.spec(),
            None,
            Activation::Relu,
            Loss::Huber,
            OptimizerConfig::adam(),
            1e-3,
            &mut crate::rng::split(0, "test"),
        )
        .unwrap();
        let seeds = EpisodeSeeds::new(4).unwrap();
        let episodes = EvalEpisodes::of(&seeds, Purpose::Report, 3).unwrap();
        let ev = evaluate_q_network(&mut *env, &q, episodes).unwrap();
        assert_eq!(ev.episodes.len(), 3);
        for (k, e) in ev.episodes.iter().enumerate() {
            assert_eq!(e.end, EpisodeEnd::Capped, "{e:?}");
            assert_eq!(e.length, 4 * 48);
            // −1 per step, never the cliff (−100) nor the goal.
            assert_eq!(e.ret, -(4.0 * 48.0));
            assert_eq!(e.seed, seeds.seed(Purpose::Report, k as u64).unwrap());
        }
        assert_eq!(ev.count(EpisodeEnd::Capped), 3);
        assert_eq!(ev.mean_return(), Some(-192.0));
    }

    #[test]
    fn evaluation_resets_episode_k_with_its_seed_and_reports_ends() {
        let mut env = crate::envs::make("CartPole-v1").unwrap();
        let space = env.spec().action_space.clone();
        let mut policy = RandomPolicy::new(space);
        let ep = EvalEpisodes::from_seed(10, 4);
        let (mut resets, mut steps, mut ends) = (Vec::new(), 0usize, 0usize);
        let ev =
            evaluate_policy_observed(
                &mut *env,
                &mut policy,
                ep,
                &mut crate::rng::split(1, "t"),
                |e| match e {
                    EvalEvent::Reset { seed, .. } => resets.push(seed),
                    EvalEvent::Step { .. } => steps += 1,
                    EvalEvent::End { .. } => ends += 1,
                },
            )
            .unwrap();
        assert_eq!(resets, [10, 11, 12, 13]);
        assert_eq!(ev.seeds(), resets);
        assert_eq!(ends, 4);
        assert_eq!(steps, ev.lengths().iter().sum::<usize>());
        // The same episodes as plain rollouts with the same seeds and generator.
        let plain = rollouts(&mut *env, &mut policy, 4, 10, &mut crate::rng::split(1, "t")).unwrap();
        assert_eq!(ev.returns(), plain.iter().map(Trajectory::total_reward).collect::<Vec<_>>());
        for (e, t) in ev.episodes.iter().zip(&plain) {
            assert_eq!(e.end == EpisodeEnd::Terminated, t.terminated());
        }
    }
}
