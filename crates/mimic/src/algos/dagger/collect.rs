//! Expert demonstrations for behavior cloning: run the expert (β = 1) and keep its labelled
//! states, as a `Demos` set or a trajectory dataset.

use super::bc::Demos;
use super::*;
use crate::env::Simulator;
use crate::experts::Expert;
use crate::rng::Rng;

/// Expert demonstrations for behavior cloning: `episodes` episodes of the expert acting alone
/// (β = 1), episode k reset with seed `seed + k` (a run's training episodes: pass
/// [`EpisodeSeeds::first`]`(Purpose::Train)`), every visited state labelled. Returns the pairs
/// and the episode returns. A `max_labels` budget stops collection mid-episode.
pub fn collect_demos(
    env: &mut dyn Simulator,
    expert: &mut dyn Expert,
    episodes: usize,
    seed: u64,
    max_labels: Option<usize>,
    rng: &mut Rng,
) -> Result<(Demos, Vec<f64>), DaggerError> {
    let mut demos = Demos::for_spec(env.spec());
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let mut returns = Vec::new();
    let cap = crate::eval::episode_step_cap(env.spec(), env.tabular());
    'episodes: for k in 0..episodes {
        env.reset(Some(seed.wrapping_add(k as u64)), &mut obs)?;
        expert.reset();
        let mut ret = 0.0;
        for _ in 0..cap {
            if max_labels.is_some_and(|m| demos.len() >= m) {
                break 'episodes;
            }
            let a = expert.label(&*env, &obs, rng)?;
            demos.push(&obs, &a)?;
            let s = env.step(&a, &mut obs)?;
            ret += s.reward;
            if s.done() {
                break;
            }
        }
        returns.push(ret);
    }
    Ok((demos, returns))
}

/// Expert rollouts recorded as a [`Dataset`](crate::data::Dataset) (for `mimic collect`):
/// `episodes` episodes of the expert acting alone, episode k reset with seed `seed + k` (a run's
/// training episodes: pass [`EpisodeSeeds::first`]`(Purpose::Train)`), stored
/// with the env's spaces and `algorithm_name` = the expert's name.
pub fn collect_dataset(
    env: &mut dyn Simulator,
    expert: &mut dyn Expert,
    dataset_id: &str,
    episodes: usize,
    seed: u64,
    rng: &mut Rng,
) -> Result<crate::data::Dataset, DaggerError> {
    use crate::data::{Dataset, DatasetMeta, TrajectoryBuilder};
    let spec = env.spec().clone();
    let data_err =
        |e: &dyn std::fmt::Display| DaggerError::Io { path: dataset_id.into(), why: e.to_string() };
    let mut builder = TrajectoryBuilder::new(&spec.observation_space, &spec.action_space);
    let mut obs = vec![0.0f32; spec.observation_space.flat_dim()];
    let mut trajectories = Vec::with_capacity(episodes);
    let cap = crate::eval::episode_step_cap(&spec, env.tabular());
    for k in 0..episodes {
        let s = seed.wrapping_add(k as u64);
        env.reset(Some(s), &mut obs)?;
        expert.reset();
        builder.start(&obs, Some(s)).map_err(|e| data_err(&e))?;
        for t in 1..=cap {
            let a = expert.label(&*env, &obs, rng)?;
            let step = env.step(&a, &mut obs)?;
            builder.push(&a, step.reward, &obs).map_err(|e| data_err(&e))?;
            // At the step cap (envs without a time limit) the episode is recorded as truncated.
            if step.done() || t == cap {
                let truncated = step.truncated || !step.terminated;
                trajectories.push(builder.finish(step.terminated, truncated).map_err(|e| data_err(&e))?);
                break;
            }
        }
    }
    let meta = DatasetMeta::new(dataset_id, &spec).with_algorithm(expert.name());
    Dataset::new(meta, trajectories).map_err(|e| data_err(&e))
}
