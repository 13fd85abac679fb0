//! Datasets: trajectories of one environment with their metadata, as Minari describes them.
//!
//! A [`Dataset`] holds [`Trajectory`]s and a [`DatasetMeta`] (Minari's `dataset_id`, the env id,
//! the observation and action spaces, the algorithm or expert that made the data, an author).
//! [`Dataset::new`] checks once that every trajectory matches the spaces: observation dimension,
//! action kind and dimension, and every observation and action inside its space. Totals are
//! computed, never stored separately.
//!
//! Learners read transitions `(o_t, a_t, r_t, o_{t+1}, terminated_t, truncated_t)`, either
//! borrowed ([`Dataset::transitions`]) or as flat arrays ([`Dataset::to_transitions`], the
//! layout of imitation's `Transitions` and D4RL's `terminals`/`timeouts`). Only the last transition
//! of an episode carries the episode's flags, and they stay distinct: the last step of a
//! time-limited episode is `truncated` (bootstrap through it), not `terminated`. Both may be true
//! (a terminal state reached on the time limit's last step, as Gymnasium reports it); then
//! `terminated` decides and nothing bootstraps ([`Transitions::bootstraps`]).

use serde::{Deserialize, Serialize};

use super::trajectory::{ActionRef, Actions, Trajectory};
use super::DataError;
use crate::env::{EnvSpec, Space};

/// What a dataset is: Minari's required and common optional metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetMeta {
    /// Minari dataset id `(namespace/)name-vN`, e.g. `cartpole/expert-v0`
    /// (Minari's `DATASET_ID_RE`; the version is required).
    pub dataset_id: String,
    /// Id of the environment that produced the data, e.g. `CartPole-v1`.
    pub env_id: String,
    /// The time limit the episodes ran under (Gymnasium's `max_episode_steps`), if any.
    pub max_episode_steps: Option<usize>,
    /// Observation space of every trajectory.
    pub observation_space: Space,
    /// Action space of every trajectory.
    pub action_space: Space,
    /// Algorithm or expert that chose the actions (Minari's `algorithm_name`), e.g. `expert:pid`.
    pub algorithm_name: Option<String>,
    /// Who made the dataset (Minari's `author`), if given.
    pub author: Option<String>,
    /// The kwargs the env was made with (`gym.make(id, **kwargs)`; mimic's `--env-kwargs`), as
    /// `key=value` pairs sorted by key and joined by commas; empty when there were none. Stored
    /// in the env spec's `kwargs` (Minari's layout), so `recover_environment()` makes the same
    /// env.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub env_kwargs: String,
}

impl DatasetMeta {
    /// Metadata for data from the environment described by `spec`; no algorithm, no author.
    pub fn new(dataset_id: impl Into<String>, spec: &EnvSpec) -> Self {
        Self {
            dataset_id: dataset_id.into(),
            env_id: spec.id.clone(),
            max_episode_steps: spec.max_episode_steps,
            observation_space: spec.observation_space.clone(),
            action_space: spec.action_space.clone(),
            algorithm_name: None,
            author: None,
            env_kwargs: String::new(),
        }
    }

    /// The same metadata recording the env's kwargs (`key=value,...`, as `--env-kwargs` takes
    /// them): stored sorted by key, so equal kwargs give equal metadata whatever their order.
    /// An error if `kwargs` is not `key=value` pairs.
    ///
    /// ```
    /// use mimic::data::DatasetMeta;
    /// let env = mimic::envs::make("CartPole-v1").unwrap();
    /// let m = DatasetMeta::new("cartpole/x-v0", env.spec()).with_env_kwargs("track=oval, obs=lidar").unwrap();
    /// assert_eq!(m.env_kwargs, "obs=lidar,track=oval");
    /// assert!(DatasetMeta::new("cartpole/x-v0", env.spec()).with_env_kwargs("track").is_err());
    /// ```
    pub fn with_env_kwargs(mut self, kwargs: &str) -> Result<Self, DataError> {
        let mut pairs = Vec::new();
        for item in kwargs.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (k, v) = item.split_once('=').filter(|(k, _)| !k.trim().is_empty()).ok_or_else(|| {
                DataError::Invalid(format!("env kwargs {kwargs:?}: {item:?} is not key=value"))
            })?;
            pairs.push(format!("{}={}", k.trim(), v.trim()));
        }
        pairs.sort();
        self.env_kwargs = pairs.join(",");
        Ok(self)
    }

    /// The env kwargs as `(key, value)` pairs.
    pub fn env_kwarg_pairs(&self) -> impl Iterator<Item = (&str, &str)> {
        self.env_kwargs.split(',').filter(|i| !i.is_empty()).filter_map(|i| i.split_once('='))
    }

    /// The same metadata naming the algorithm or expert.
    pub fn with_algorithm(mut self, name: impl Into<String>) -> Self {
        self.algorithm_name = Some(name.into());
        self
    }

    /// The same metadata naming the author.
    pub fn with_author(mut self, author: impl Into<String>) -> Self {
        self.author = Some(author.into());
        self
    }
}

/// Check a dataset id against Minari's `(namespace/)name-vN` grammar
/// (`[-_\w]` characters, `/`-separated namespace, a numeric version).
fn check_dataset_id(id: &str) -> Result<(), DataError> {
    let bad = |why: &str| {
        Err(DataError::Invalid(format!("dataset_id {id:?}: {why} (expected (namespace/)name-vN)")))
    };
    let Some((body, version)) = id.rsplit_once("-v") else {
        return bad("no -vN version suffix");
    };
    if version.is_empty() || !version.bytes().all(|b| b.is_ascii_digit()) {
        return bad("the version after -v is not a number");
    }
    let word = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_alphanumeric() || c == '_' || c == '-');
    if !body.split('/').all(word) {
        return bad("names must be non-empty and use letters, digits, '_' and '-'");
    }
    Ok(())
}

/// Statistics of one stored trajectory (Minari's episode metadata `rewards_{sum,mean,std,max,min}`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryStats {
    /// Steps `T`.
    pub length: usize,
    /// Undiscounted return `Σ r_t` (`rewards_sum`).
    pub total_reward: f64,
    /// Mean reward per step; `None` for an episode without steps.
    pub reward_mean: Option<f64>,
    /// Population standard deviation of the rewards (NumPy's default `ddof=0`); `None` without steps.
    pub reward_std: Option<f64>,
    /// Smallest reward; `None` without steps.
    pub reward_min: Option<f64>,
    /// Largest reward; `None` without steps.
    pub reward_max: Option<f64>,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode was cut short.
    pub truncated: bool,
    /// Reset seed, if recorded.
    pub seed: Option<u64>,
}

impl TrajectoryStats {
    /// Statistics of one trajectory.
    pub fn of(t: &Trajectory) -> Self {
        let r = t.rewards();
        let n = r.len();
        let total: f64 = r.iter().sum();
        let (mean, std, min, max) = if n == 0 {
            (None, None, None, None)
        } else {
            let mean = total / n as f64;
            let var = r.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
            let min = r.iter().copied().fold(f64::INFINITY, f64::min);
            let max = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (Some(mean), Some(var.sqrt()), Some(min), Some(max))
        };
        Self {
            length: n,
            total_reward: total,
            reward_mean: mean,
            reward_std: std,
            reward_min: min,
            reward_max: max,
            terminated: t.terminated(),
            truncated: t.truncated(),
            seed: t.seed(),
        }
    }
}

/// One transition, borrowed from a dataset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition<'a> {
    /// Index of the episode in the dataset.
    pub episode: usize,
    /// Step within the episode.
    pub step: usize,
    /// `o_t`.
    pub obs: &'a [f32],
    /// `a_t`.
    pub action: ActionRef<'a>,
    /// `r_t`.
    pub reward: f64,
    /// `o_{t+1}`.
    pub next_obs: &'a [f32],
    /// `o_{t+1}` is terminal: do not bootstrap.
    pub terminated: bool,
    /// The episode was cut short after this step: bootstrap, unless `terminated` is also true.
    pub truncated: bool,
}

/// All transitions of a dataset as flat arrays (imitation's `TransitionsWithRew`, with D4RL's
/// `terminals` and `timeouts` as `terminated` and `truncated`).
#[derive(Clone, Debug, PartialEq)]
pub struct Transitions {
    obs_dim: usize,
    obs: Vec<f32>,
    actions: Actions,
    rewards: Vec<f64>,
    next_obs: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    /// Numbers per observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// All `o_t`, flat (`len() * obs_dim` numbers).
    pub fn obs_flat(&self) -> &[f32] {
        &self.obs
    }
    /// All `o_{t+1}`, flat.
    pub fn next_obs_flat(&self) -> &[f32] {
        &self.next_obs
    }
    /// `o_t` of transition `i`. Panics past the end.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// `o_{t+1}` of transition `i`. Panics past the end.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        &self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// All actions.
    pub fn actions(&self) -> &Actions {
        &self.actions
    }
    /// Action of transition `i`. Panics past the end.
    pub fn action(&self, i: usize) -> ActionRef<'_> {
        self.actions.get_ref(i).unwrap_or_else(|| panic!("transition {i} out of range for {}", self.len()))
    }
    /// All rewards.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    /// Per transition: `o_{t+1}` is terminal.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    /// Per transition: the episode was cut short after it (may be true together with
    /// [`terminated`](Self::terminated)).
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    /// Whether a TD target for transition `i` bootstraps from `o_{t+1}`: `!terminated[i]`.
    /// Truncation alone never stops it, and a transition that is both terminated and truncated
    /// does not bootstrap. Panics past the end.
    pub fn bootstraps(&self, i: usize) -> bool {
        !self.terminated[i]
    }
}

/// Trajectories of one environment with their metadata (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    meta: DatasetMeta,
    trajectories: Vec<Trajectory>,
    total_steps: usize,
}

impl Dataset {
    /// A dataset, checking the id and that every trajectory matches the spaces.
    pub fn new(meta: DatasetMeta, trajectories: Vec<Trajectory>) -> Result<Self, DataError> {
        check_dataset_id(&meta.dataset_id)?;
        if meta.env_id.is_empty() {
            return Err(DataError::Invalid("env_id is empty".into()));
        }
        for (i, t) in trajectories.iter().enumerate() {
            check_trajectory(&meta, i, t)?;
        }
        let total_steps = trajectories.iter().map(Trajectory::len).sum();
        Ok(Self { meta, trajectories, total_steps })
    }

    /// Append a trajectory (e.g. a DAgger round's new data), checked against the spaces.
    pub fn push(&mut self, t: Trajectory) -> Result<(), DataError> {
        check_trajectory(&self.meta, self.trajectories.len(), &t)?;
        self.total_steps += t.len();
        self.trajectories.push(t);
        Ok(())
    }

    /// The metadata.
    pub fn meta(&self) -> &DatasetMeta {
        &self.meta
    }
    /// The trajectories, in order.
    pub fn trajectories(&self) -> &[Trajectory] {
        &self.trajectories
    }
    /// The trajectories, by value.
    pub fn into_trajectories(self) -> Vec<Trajectory> {
        self.trajectories
    }
    /// Number of episodes (Minari's `total_episodes`).
    pub fn total_episodes(&self) -> usize {
        self.trajectories.len()
    }
    /// Number of steps over all episodes (Minari's `total_steps`).
    pub fn total_steps(&self) -> usize {
        self.total_steps
    }
    /// Statistics of each episode, in order.
    pub fn episode_stats(&self) -> Vec<TrajectoryStats> {
        self.trajectories.iter().map(TrajectoryStats::of).collect()
    }

    /// Every transition in episode and step order, borrowed (no allocation per transition).
    pub fn transitions(&self) -> impl Iterator<Item = Transition<'_>> + '_ {
        self.trajectories.iter().enumerate().flat_map(|(episode, t)| {
            let last = t.len().wrapping_sub(1);
            (0..t.len()).map(move |step| Transition {
                episode,
                step,
                obs: t.obs(step),
                action: t.action_ref(step),
                reward: t.rewards()[step],
                next_obs: t.obs(step + 1),
                terminated: step == last && t.terminated(),
                truncated: step == last && t.truncated(),
            })
        })
    }

    /// Every transition as flat arrays (copies the data once).
    pub fn to_transitions(&self) -> Transitions {
        let n = self.total_steps;
        let d = self.meta.observation_space.flat_dim();
        let mut out = Transitions {
            obs_dim: d,
            obs: Vec::with_capacity(n * d),
            actions: Actions::with_capacity(&self.meta.action_space, n),
            rewards: Vec::with_capacity(n),
            next_obs: Vec::with_capacity(n * d),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
        };
        for t in &self.trajectories {
            let steps = t.len();
            if steps == 0 {
                continue;
            }
            out.obs.extend_from_slice(&t.observations()[..steps * d]);
            out.next_obs.extend_from_slice(&t.observations()[d..]);
            match (&mut out.actions, t.actions()) {
                (Actions::Discrete(dst), Actions::Discrete(src)) => dst.extend_from_slice(src),
                (Actions::Continuous { data: dst, .. }, Actions::Continuous { data: src, .. }) => {
                    dst.extend_from_slice(src)
                }
                _ => unreachable!("Dataset::new checked the action kind of every trajectory"),
            }
            out.rewards.extend_from_slice(t.rewards());
            out.terminated.extend(std::iter::repeat_n(false, steps - 1));
            out.terminated.push(t.terminated());
            out.truncated.extend(std::iter::repeat_n(false, steps - 1));
            out.truncated.push(t.truncated());
        }
        out
    }
}

/// Does trajectory `i` match the spaces of `meta`?
fn check_trajectory(meta: &DatasetMeta, i: usize, t: &Trajectory) -> Result<(), DataError> {
    let (os, acts) = (&meta.observation_space, &meta.action_space);
    if t.obs_dim() != os.flat_dim() {
        return Err(DataError::Invalid(format!(
            "episode {i}: observations have {} numbers, the observation space {os} has {}",
            t.obs_dim(),
            os.flat_dim()
        )));
    }
    if !t.actions().fits(acts) {
        return Err(DataError::Invalid(format!(
            "episode {i}: actions are {}, the action space is {acts}",
            match t.actions() {
                Actions::Discrete(_) => "discrete".to_string(),
                Actions::Continuous { dim, .. } => format!("continuous of dimension {dim}"),
            }
        )));
    }
    for s in 0..=t.len() {
        if !os.contains_obs(t.obs(s)) {
            return Err(DataError::Invalid(format!(
                "episode {i} step {s}: observation {:?} is not in the observation space {os}",
                t.obs(s)
            )));
        }
    }
    for s in 0..t.len() {
        let ok = match (t.action_ref(s), acts) {
            (ActionRef::Discrete(a), Space::Discrete(d)) => a < d.n(),
            (ActionRef::Continuous(v), Space::Box(_)) => acts.contains_obs(v),
            _ => false,
        };
        if !ok {
            return Err(DataError::Invalid(format!(
                "episode {i} step {s}: action {:?} is not in the action space {acts}",
                t.action_ref(s)
            )));
        }
    }
    Ok(())
}
