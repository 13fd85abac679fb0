//! The environment contract checker: what every environment must satisfy, as a function.
//!
//! [`check_env`] drives an environment with uniformly random actions (from an explicit seed) and
//! checks Gymnasium's contract as mimic states it:
//! 1. `step` before `reset` and `reset(None)` before any seed are errors, not panics;
//! 2. every observation (after reset and after each step) is in the observation space and has the
//!    space's flat length;
//! 3. the same seed and the same actions give the same trajectory (observations, rewards, flags),
//!    compared bit for bit between two fresh copies;
//! 4. the time limit: no episode is longer than `max_episode_steps`, an episode that reaches it is
//!    `truncated` there, and an extra, shorter [`TimeLimit`] truncates (and only truncates) at its
//!    limit;
//! 5. a restored [`Snapshot`](super::Snapshot) replays the same future as the original, and the
//!    [`Simulator::state`] after restore equals the state at the snapshot;
//! 6. an action outside the action space is an error.
//!
//! Its resets use `cfg.seed`, `cfg.seed + 1`, … directly, not [`crate::seeds`]: the checker is not
//! a run (it trains, selects and reports nothing), and the contract must hold for every seed, so
//! any seed is as good a probe as another.

use super::{Action, Env, Simulator, Space, TimeLimit};
use crate::rng::{split, Rng};

/// What [`check_env`] found wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{env}: {what}")]
pub struct CheckError {
    /// env id
    pub env: String,
    /// which check failed and how
    pub what: String,
}

/// Settings of the checker.
#[derive(Debug, Clone)]
pub struct CheckConfig {
    /// Seed of the action generator and of the environment resets.
    pub seed: u64,
    /// Total random steps for the determinism and space checks.
    pub steps: usize,
    /// The shorter time limit wrapped around the env for check 4.
    pub short_limit: usize,
}

impl Default for CheckConfig {
    fn default() -> Self {
        Self { seed: 0, steps: 2_000, short_limit: 7 }
    }
}

/// What [`check_env`] saw, for reports.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Episodes completed during the random run.
    pub episodes: usize,
    /// Of those, how many ended `terminated`.
    pub terminated: usize,
    /// Of those, how many ended `truncated`.
    pub truncated: usize,
}

fn fail(env: &str, what: impl Into<String>) -> CheckError {
    CheckError { env: env.to_string(), what: what.into() }
}

fn sample_actions(space: &Space, n: usize, rng: &mut Rng) -> Vec<Action> {
    (0..n).map(|_| space.sample(rng)).collect()
}

/// One observation, reward and flags per step, for comparing runs.
type Trace = Vec<(Vec<f32>, f64, bool, bool)>;

/// Run `actions` from `reset(seed)`, resetting with `seed + k` when an episode ends.
fn trace(env: &mut dyn Env, seed: u64, actions: &[Action]) -> Result<Trace, CheckError> {
    let id = env.spec().id.clone();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let mut out = Vec::with_capacity(actions.len() + 1);
    let mut episode = 0u64;
    env.reset(Some(seed), &mut obs).map_err(|e| fail(&id, format!("reset failed: {e}")))?;
    out.push((obs.clone(), 0.0, false, false));
    for a in actions {
        let s = env.step(a, &mut obs).map_err(|e| fail(&id, format!("step failed: {e}")))?;
        out.push((obs.clone(), s.reward, s.terminated, s.truncated));
        if s.done() {
            episode += 1;
            env.reset(Some(seed + episode), &mut obs).map_err(|e| fail(&id, format!("reset failed: {e}")))?;
            out.push((obs.clone(), 0.0, false, false));
        }
    }
    Ok(out)
}

/// Check the contract (module docs) on environments made by `make`.
pub fn check_env(
    make: &dyn Fn() -> Box<dyn Simulator>,
    cfg: &CheckConfig,
) -> Result<CheckReport, CheckError> {
    let mut env = make();
    let spec = env.spec().clone();
    let id = spec.id.as_str();
    let dim = spec.observation_space.flat_dim();
    let mut obs = vec![0.0f32; dim];
    let mut rng = split(cfg.seed, "check_env");

    // 1. Order of calls.
    let a0 = spec.action_space.sample(&mut rng);
    if env.step(&a0, &mut obs).is_ok() {
        return Err(fail(id, "step() before reset() must be an error"));
    }
    if env.reset(None, &mut obs).is_ok() {
        return Err(fail(id, "reset(None) before any seed must be an error"));
    }

    // 2 and 4. Spaces and time limit over a random run.
    let mut report = CheckReport { episodes: 0, terminated: 0, truncated: 0 };
    env.reset(Some(cfg.seed), &mut obs).map_err(|e| fail(id, e.to_string()))?;
    if !spec.observation_space.contains_obs(&obs) {
        return Err(fail(id, format!("reset observation {obs:?} not in {}", spec.observation_space)));
    }
    let mut t = 0usize;
    for _ in 0..cfg.steps {
        let a = spec.action_space.sample(&mut rng);
        let s = env.step(&a, &mut obs).map_err(|e| fail(id, e.to_string()))?;
        t += 1;
        if !spec.observation_space.contains_obs(&obs) {
            return Err(fail(id, format!("step observation {obs:?} not in {}", spec.observation_space)));
        }
        if !s.reward.is_finite() {
            return Err(fail(id, format!("reward {} is not finite", s.reward)));
        }
        if let Some(max) = spec.max_episode_steps {
            if t > max {
                return Err(fail(id, format!("episode ran {t} steps, past max_episode_steps {max}")));
            }
            if t == max && !s.done() {
                return Err(fail(id, format!("episode reached max_episode_steps {max} without truncated")));
            }
            if s.truncated && t != max {
                return Err(fail(id, format!("truncated at step {t}, not at the time limit {max}")));
            }
        }
        if s.done() {
            report.episodes += 1;
            report.terminated += s.terminated as usize;
            report.truncated += s.truncated as usize;
            env.reset(None, &mut obs).map_err(|e| fail(id, e.to_string()))?;
            t = 0;
        }
    }
    let mut short = TimeLimit::new(make(), cfg.short_limit);
    short.reset(Some(cfg.seed), &mut obs).map_err(|e| fail(id, e.to_string()))?;
    for k in 1..=cfg.short_limit {
        let a = spec.action_space.sample(&mut rng);
        let s = short.step(&a, &mut obs).map_err(|e| fail(id, e.to_string()))?;
        if s.terminated {
            break;
        }
        if s.truncated != (k == cfg.short_limit) {
            return Err(fail(
                id,
                format!("TimeLimit({}) gave truncated={} at step {k}", cfg.short_limit, s.truncated),
            ));
        }
    }

    // 3. Determinism: two fresh copies, same seed, same actions.
    let actions = sample_actions(&spec.action_space, cfg.steps.min(500), &mut rng);
    let (mut e1, mut e2) = (make(), make());
    let (t1, t2) = (trace(&mut *e1, cfg.seed + 1, &actions)?, trace(&mut *e2, cfg.seed + 1, &actions)?);
    if let Some(k) = t1.iter().zip(&t2).position(|(a, b)| a != b) {
        return Err(fail(
            id,
            format!("same seed and actions diverged at record {k}: {:?} vs {:?}", t1[k], t2[k]),
        ));
    }

    // 5. Snapshot and restore replay the same future.
    env.reset(Some(cfg.seed + 2), &mut obs).map_err(|e| fail(id, e.to_string()))?;
    for a in actions.iter().take(3) {
        if env.step(a, &mut obs).map_err(|e| fail(id, e.to_string()))?.done() {
            env.reset(None, &mut obs).map_err(|e| fail(id, e.to_string()))?;
        }
    }
    let snap = env.snapshot();
    let state_at_snap = env.state().to_vec();
    let future = &actions[3..actions.len().min(60)];
    let run = |env: &mut dyn Simulator| -> Result<Trace, CheckError> {
        let mut o = vec![0.0f32; dim];
        let mut out = Vec::new();
        for a in future {
            let s = env.step(a, &mut o).map_err(|e| fail(id, e.to_string()))?;
            out.push((o.clone(), s.reward, s.terminated, s.truncated));
            if s.done() {
                env.reset(None, &mut o).map_err(|e| fail(id, e.to_string()))?;
                out.push((o.clone(), 0.0, false, false));
            }
        }
        Ok(out)
    };
    let first = run(&mut *env)?;
    env.restore(&snap).map_err(|e| fail(id, format!("restore failed: {e}")))?;
    if env.state() != state_at_snap.as_slice() {
        return Err(fail(id, "state() after restore differs from the state at the snapshot"));
    }
    let second = run(&mut *env)?;
    if first != second {
        return Err(fail(id, "a restored snapshot did not replay the same future"));
    }
    let mut copy = env.boxed_clone();
    copy.restore(&snap).map_err(|e| fail(id, format!("restore into a clone failed: {e}")))?;
    if run(&mut *copy)? != first {
        return Err(fail(id, "a clone restored from the snapshot did not replay the same future"));
    }

    // 6. Invalid actions.
    let bad = match &spec.action_space {
        Space::Discrete(d) => Action::Discrete(d.n()),
        Space::Box(b) => Action::continuous(&vec![f32::NAN; b.dim()]),
    };
    if env.step(&bad, &mut obs).is_ok() {
        return Err(fail(id, format!("action {bad:?} outside {} was accepted", spec.action_space)));
    }
    let wrong_kind = match &spec.action_space {
        Space::Discrete(_) => Action::continuous(&[0.0]),
        Space::Box(_) => Action::Discrete(0),
    };
    if env.step(&wrong_kind, &mut obs).is_ok() {
        return Err(fail(id, format!("action {wrong_kind:?} of the wrong kind was accepted")));
    }
    Ok(report)
}
