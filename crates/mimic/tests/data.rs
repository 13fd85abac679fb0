//! Trajectories, datasets, Minari Parquet storage and evaluation helpers.
//!
//! The environments here are tiny test-only ones, so these tests do not depend on the built-in
//! environments. Set `MIMIC_KEEP_SAMPLE=<dir>` to keep the sample datasets that
//! `sample_datasets_for_python` writes (checked by hand with `scripts/check_parquet.py`).

use std::path::Path;

use mimic::data::{
    read_dataset, write_dataset, ActionRef, Actions, DataError, Dataset, DatasetMeta, Trajectory,
    TrajectoryBuilder, TrajectoryError,
};
use mimic::env::{Action, BoxSpace, Env, EnvError, EnvSpec, Space, Step};
use mimic::eval::{replay_actions, rollout_episode, rollouts, ReturnStats};
use mimic::policy::{FnPolicy, Policy, RandomPolicy};
use mimic::rng::{split, Rng};

// ---------------------------------------------------------------------------------------------
// Test-only environments

/// A chain of 5 states; action 1 moves right, 0 left; reaching state 4 terminates (+1 reward,
/// else 0); 6 steps truncate. Reset puts the agent at `seed % 2`.
struct Chain {
    spec: EnvSpec,
    state: usize,
    t: usize,
    started: bool,
}

impl Chain {
    fn new() -> Self {
        Self {
            spec: EnvSpec {
                id: "Chain-v0".into(),
                observation_space: Space::discrete(5),
                action_space: Space::discrete(2),
                max_episode_steps: Some(6),
                reward_threshold: None,
            },
            state: 0,
            t: 0,
            started: false,
        }
    }
}

impl Env for Chain {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.state = seed.map_or(0, |s| (s % 2) as usize);
        self.t = 0;
        self.started = true;
        obs[0] = self.state as f32;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        mimic::env::check_action(&self.spec, action)?;
        if !self.started {
            return Err(EnvError::NeedsReset { env: self.spec.id.clone(), what: "step before reset" });
        }
        self.state =
            if action.as_discrete() == Some(1) { self.state + 1 } else { self.state.saturating_sub(1) };
        self.t += 1;
        obs[0] = self.state as f32;
        let terminated = self.state == 4;
        let truncated = !terminated && self.t >= 6;
        self.started = !(terminated || truncated);
        Ok(Step { reward: if terminated { 1.0 } else { 0.0 }, terminated, truncated })
    }
}

/// A point on a line with velocity: obs `[x, v]`, action `[a]` in `[-1, 1]`; `v += a`, `x += v`;
/// reward `-|x|`; `|x| > 3` terminates, 5 steps truncate. Reset: `x = (seed % 10) / 10`.
struct Drift {
    spec: EnvSpec,
    x: f32,
    v: f32,
    t: usize,
}

impl Drift {
    fn new() -> Self {
        Self {
            spec: EnvSpec {
                id: "Drift-v0".into(),
                observation_space: Space::flat_box(vec![-10.0, f32::NEG_INFINITY], vec![10.0, f32::INFINITY]),
                action_space: Space::flat_box(vec![-1.0], vec![1.0]),
                max_episode_steps: Some(5),
                reward_threshold: None,
            },
            x: 0.0,
            v: 0.0,
            t: 0,
        }
    }
}

impl Env for Drift {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.x = seed.map_or(0.0, |s| (s % 10) as f32 / 10.0);
        self.v = 0.0;
        self.t = 0;
        obs.copy_from_slice(&[self.x, self.v]);
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        mimic::env::check_action(&self.spec, action)?;
        let a = action.as_continuous().unwrap()[0];
        self.v += a;
        self.x += self.v;
        self.t += 1;
        obs.copy_from_slice(&[self.x, self.v]);
        let terminated = self.x.abs() > 3.0;
        Ok(Step { reward: -(self.x.abs() as f64), terminated, truncated: !terminated && self.t >= 5 })
    }
}

// ---------------------------------------------------------------------------------------------
// Helpers

fn chain_dataset(episodes: usize, seed: u64) -> Dataset {
    let mut env = Chain::new();
    let mut policy = RandomPolicy::new(Space::discrete(2));
    let mut rng = split(seed, "policy");
    let trajs = rollouts(&mut env, &mut policy, episodes, 100, &mut rng).unwrap();
    let meta = DatasetMeta::new("test/chain-random-v0", env.spec())
        .with_algorithm("random")
        .with_author("mimic tests");
    Dataset::new(meta, trajs).unwrap()
}

fn drift_dataset(episodes: usize, seed: u64) -> Dataset {
    let mut env = Drift::new();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let mut rng = split(seed, "policy");
    let trajs = rollouts(&mut env, &mut policy, episodes, 0, &mut rng).unwrap();
    Dataset::new(DatasetMeta::new("drift-random-v1", env.spec()), trajs).unwrap()
}

fn names_file(err: &DataError, path: &Path) -> bool {
    err.to_string().contains(&path.display().to_string())
}

fn discrete_traj(
    obs: Vec<f32>,
    acts: Vec<i64>,
    rews: Vec<f64>,
    term: bool,
    trunc: bool,
) -> Result<Trajectory, TrajectoryError> {
    Trajectory::new(1, obs, Actions::Discrete(acts), rews, term, trunc, None)
}

// ---------------------------------------------------------------------------------------------
// Trajectory invariants

#[test]
fn trajectory_accessors() {
    let t = Trajectory::new(
        2,
        vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
        Actions::Continuous { dim: 1, data: vec![0.5, -0.5] },
        vec![1.0, 2.5],
        false,
        true,
        Some(9),
    )
    .unwrap();
    assert_eq!(t.len(), 2);
    assert_eq!(t.obs_dim(), 2);
    assert_eq!(t.obs(1), &[2.0, 3.0]);
    assert_eq!(t.final_obs(), &[4.0, 5.0]);
    assert_eq!(t.action(1), Action::continuous(&[-0.5]));
    assert_eq!(t.action_ref(0), ActionRef::Continuous(&[0.5]));
    assert_eq!(t.total_reward(), 3.5);
    assert!(t.truncated() && !t.terminated() && t.is_finished());
    assert_eq!(t.seed(), Some(9));
}

#[test]
fn trajectory_constructor_rejects_broken_invariants() {
    use TrajectoryError as E;
    // T + 1 observations for T rewards.
    assert!(matches!(discrete_traj(vec![0.0], vec![0], vec![0.0], false, false), Err(E::ObsLength { .. })));
    // T actions.
    assert!(matches!(discrete_traj(vec![0.0, 1.0], vec![], vec![0.0], false, false), Err(E::Length { .. })));
    assert!(matches!(
        discrete_traj(vec![0.0, 1.0], vec![-1], vec![0.0], false, false),
        Err(E::NegativeAction { .. })
    ));
    assert!(matches!(
        discrete_traj(vec![0.0, f32::NAN], vec![0], vec![0.0], false, false),
        Err(E::NotFinite { step: 1, .. })
    ));
    assert!(matches!(
        discrete_traj(vec![0.0, 1.0], vec![0], vec![f64::INFINITY], false, false),
        Err(E::NotFinite { .. })
    ));
    // Both flags are allowed (Gymnasium: a terminal state on the time limit's last step).
    assert!(discrete_traj(vec![0.0, 1.0], vec![0], vec![0.0], true, true).is_ok());
    assert!(matches!(discrete_traj(vec![0.0], vec![], vec![], true, false), Err(E::FlagWithoutSteps)));
    assert!(matches!(
        Trajectory::new(0, vec![], Actions::Discrete(vec![]), vec![], false, false, None),
        Err(E::ZeroDim { .. })
    ));
    assert!(matches!(
        Trajectory::new(
            1,
            vec![0.0, 1.0],
            Actions::Continuous { dim: 0, data: vec![] },
            vec![0.0],
            false,
            false,
            None
        ),
        Err(E::ZeroDim { .. })
    ));
    assert!(matches!(
        Trajectory::new(
            1,
            vec![0.0, 1.0],
            Actions::Continuous { dim: 2, data: vec![0.0] },
            vec![0.0],
            false,
            false,
            None
        ),
        Err(E::Length { .. })
    ));
    assert!(matches!(
        Trajectory::new(
            1,
            vec![0.0, 1.0],
            Actions::Continuous { dim: 1, data: vec![f32::NAN] },
            vec![0.0],
            false,
            false,
            None
        ),
        Err(E::NotFinite { .. })
    ));
    // An episode without steps and without flags is allowed: the reset observation alone.
    assert!(discrete_traj(vec![3.0], vec![], vec![], false, false).unwrap().is_empty());
}

#[test]
fn builder_records_and_checks_steps() {
    let mut b = TrajectoryBuilder::with_capacity(
        &Space::flat_box(vec![-1.0; 2], vec![1.0; 2]),
        &Space::discrete(3),
        4,
    );
    assert!(b.push(&Action::Discrete(0), 0.0, &[0.0, 0.0]).is_err(), "push before start");
    assert!(b.start(&[0.0], None).is_err(), "wrong obs length");
    b.start(&[0.0, 0.1], Some(1)).unwrap();
    b.push(&Action::Discrete(2), 1.0, &[0.2, 0.3]).unwrap();
    assert!(matches!(
        b.push(&Action::continuous(&[1.0]), 0.0, &[0.0, 0.0]),
        Err(TrajectoryError::ActionKind { .. })
    ));
    assert!(matches!(b.push(&Action::Discrete(1), 0.0, &[0.0]), Err(TrajectoryError::ObsDim { .. })));
    b.push(&Action::Discrete(1), 2.0, &[0.4, 0.5]).unwrap();
    assert_eq!(b.len(), 2);
    let t = b.finish(true, false).unwrap();
    assert_eq!(t.observations(), &[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]);
    assert_eq!(t.actions(), &Actions::Discrete(vec![2, 1]));
    assert_eq!(t.rewards(), &[1.0, 2.0]);
    assert_eq!(t.seed(), Some(1));
    // Reusable after finish; a second finish without start is an error.
    assert!(b.finish(false, false).is_err());
    b.start(&[1.0, 1.0], None).unwrap();
    assert_eq!(b.finish(false, false).unwrap().len(), 0);
}

// ---------------------------------------------------------------------------------------------
// Dataset

#[test]
fn dataset_validates_against_spaces() {
    let spec = Chain::new().spec;
    let meta = DatasetMeta::new("chain-v0", &spec);
    let ok = discrete_traj(vec![0.0, 1.0], vec![1], vec![0.0], false, true).unwrap();
    assert!(Dataset::new(meta.clone(), vec![ok.clone()]).is_ok());
    // Observation 5 is outside Discrete(5).
    let bad_obs = discrete_traj(vec![0.0, 5.0], vec![1], vec![0.0], false, false).unwrap();
    let e = Dataset::new(meta.clone(), vec![ok.clone(), bad_obs]).unwrap_err();
    assert!(e.to_string().contains("episode 1 step 1"), "{e}");
    // Action 2 is outside Discrete(2).
    let bad_act = discrete_traj(vec![0.0, 1.0], vec![2], vec![0.0], false, false).unwrap();
    assert!(Dataset::new(meta.clone(), vec![bad_act]).unwrap_err().to_string().contains("action"));
    // Continuous actions for a discrete space.
    let cont = Trajectory::new(
        1,
        vec![0.0, 1.0],
        Actions::Continuous { dim: 1, data: vec![0.0] },
        vec![0.0],
        false,
        false,
        None,
    )
    .unwrap();
    assert!(Dataset::new(meta.clone(), vec![cont]).is_err());
    // Observation dimension.
    let wide =
        Trajectory::new(2, vec![0.0; 4], Actions::Discrete(vec![0]), vec![0.0], false, false, None).unwrap();
    assert!(Dataset::new(meta.clone(), vec![wide]).is_err());
    // Dataset ids follow Minari's (namespace/)name-vN.
    for id in ["chain", "chain-vx", "/chain-v0", "a//b-v1", "bad id-v0", ""] {
        let m = DatasetMeta { dataset_id: id.into(), ..meta.clone() };
        assert!(Dataset::new(m, vec![]).is_err(), "{id:?} accepted");
    }
    for id in ["chain-v0", "ns/chain-v12", "ns/env/expert_data-v3"] {
        let m = DatasetMeta { dataset_id: id.into(), ..meta.clone() };
        assert!(Dataset::new(m, vec![]).is_ok(), "{id:?} rejected");
    }
    let mut ds = Dataset::new(meta, vec![]).unwrap();
    ds.push(ok).unwrap();
    assert_eq!((ds.total_episodes(), ds.total_steps()), (1, 1));
    assert!(ds.push(discrete_traj(vec![0.0, 7.0], vec![0], vec![0.0], false, false).unwrap()).is_err());
}

#[test]
fn transitions_keep_truncated_apart_from_terminated() {
    let spec = Chain::new().spec;
    let meta = DatasetMeta::new("chain-v0", &spec);
    let terminal = discrete_traj(vec![2.0, 3.0, 4.0], vec![1, 1], vec![0.0, 1.0], true, false).unwrap();
    let timeout = discrete_traj(vec![0.0, 1.0, 0.0], vec![1, 0], vec![0.0, 0.0], false, true).unwrap();
    let empty = discrete_traj(vec![1.0], vec![], vec![], false, false).unwrap();
    let ds = Dataset::new(meta, vec![terminal, empty, timeout]).unwrap();
    let tr: Vec<_> = ds.transitions().collect();
    assert_eq!(tr.len(), 4);
    assert_eq!(tr.iter().map(|t| t.terminated).collect::<Vec<_>>(), [false, true, false, false]);
    assert_eq!(tr.iter().map(|t| t.truncated).collect::<Vec<_>>(), [false, false, false, true]);
    assert_eq!((tr[3].episode, tr[3].step), (2, 1));
    assert_eq!((tr[1].obs, tr[1].next_obs, tr[1].reward), (&[3.0f32][..], &[4.0f32][..], 1.0));
    assert_eq!(tr[2].action, ActionRef::Discrete(1));

    let flat = ds.to_transitions();
    assert_eq!(flat.len(), 4);
    assert_eq!(flat.terminated(), &[false, true, false, false]);
    assert_eq!(flat.truncated(), &[false, false, false, true]);
    assert_eq!(flat.obs_flat(), &[2.0, 3.0, 0.0, 1.0]);
    assert_eq!(flat.next_obs_flat(), &[3.0, 4.0, 1.0, 0.0]);
    assert_eq!(flat.actions(), &Actions::Discrete(vec![1, 1, 1, 0]));
    for (i, t) in tr.iter().enumerate() {
        assert_eq!(
            (flat.obs(i), flat.next_obs(i), flat.action(i), flat.rewards()[i]),
            (t.obs, t.next_obs, t.action, t.reward)
        );
    }

    let stats = ds.episode_stats();
    assert_eq!(stats[0].length, 2);
    assert_eq!(
        (stats[0].total_reward, stats[0].reward_mean, stats[0].reward_std),
        (1.0, Some(0.5), Some(0.5))
    );
    assert_eq!((stats[0].reward_min, stats[0].reward_max), (Some(0.0), Some(1.0)));
    assert_eq!((stats[1].length, stats[1].reward_mean), (0, None));
    assert!(stats[2].truncated && !stats[2].terminated);
}

// ---------------------------------------------------------------------------------------------
// Parquet round trips

fn round_trip(ds: &Dataset, dir: &Path) {
    for name in ["single.parquet", "as_dir"] {
        let p = dir.join(name);
        write_dataset(&p, ds, false).unwrap();
        let back = read_dataset(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(&back, ds, "{name}");
    }
    // A Minari data/ folder reads too.
    assert_eq!(&read_dataset(dir.join("as_dir").join("data")).unwrap(), ds);
    // Nothing temporary left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn round_trip_discrete_observations_and_actions() {
    let ds = chain_dataset(6, 1);
    assert!(
        ds.trajectories().iter().any(|t| t.terminated()) && ds.trajectories().iter().any(|t| t.truncated())
    );
    let tmp = tempfile::tempdir().unwrap();
    round_trip(&ds, tmp.path());
    let back = read_dataset(tmp.path().join("single.parquet")).unwrap();
    assert_eq!(back.meta().algorithm_name.as_deref(), Some("random"));
    assert_eq!(back.meta().author.as_deref(), Some("mimic tests"));
    assert_eq!(back.meta().max_episode_steps, Some(6));
    assert_eq!(back.trajectories()[3].seed(), Some(103));
}

#[test]
fn round_trip_continuous_with_infinite_bounds() {
    let ds = drift_dataset(5, 2);
    assert!(matches!(ds.trajectories()[0].actions(), Actions::Continuous { dim: 1, .. }));
    let tmp = tempfile::tempdir().unwrap();
    round_trip(&ds, tmp.path());
}

#[test]
fn round_trip_multidimensional_box_and_wide_actions() {
    // obs shape [2, 3], actions of dimension 6 (more than SmallVec's inline 4).
    let obs_space = Space::Box(BoxSpace::new(vec![-1.0; 6], vec![1.0; 6], vec![2, 3]).unwrap());
    let act_space = Space::flat_box(vec![-2.0; 6], vec![2.0; 6]);
    let spec = EnvSpec {
        id: "Grid-v0".into(),
        observation_space: obs_space.clone(),
        action_space: act_space.clone(),
        max_episode_steps: None,
        reward_threshold: None,
    };
    let mut b = TrajectoryBuilder::new(&obs_space, &act_space);
    b.start(&[0.1, 0.2, 0.3, -0.4, -0.5, -0.6], None).unwrap();
    for k in 0..3 {
        let a: Vec<f32> = (0..6).map(|i| (i as f32 - k as f32) / 3.0).collect();
        b.push(&Action::continuous(&a), k as f64 * 0.25 - 1e-9, &[k as f32 / 10.0; 6]).unwrap();
    }
    let ds = Dataset::new(DatasetMeta::new("grid-v0", &spec), vec![b.finish(false, false).unwrap()]).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    round_trip(&ds, tmp.path());
}

#[test]
fn round_trip_empty_dataset_and_empty_episode() {
    let spec = Chain::new().spec;
    let tmp = tempfile::tempdir().unwrap();
    let none = Dataset::new(DatasetMeta::new("chain-v0", &spec), vec![]).unwrap();
    round_trip(&none, &tmp.path().join("none"));
    let reset_only = discrete_traj(vec![1.0], vec![], vec![], false, false).unwrap();
    let one = discrete_traj(vec![1.0, 2.0], vec![1], vec![0.0], false, true).unwrap();
    let ds = Dataset::new(DatasetMeta::new("chain-v0", &spec), vec![reset_only, one]).unwrap();
    round_trip(&ds, &tmp.path().join("some"));
}

#[test]
fn overwrite_needs_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let a = chain_dataset(2, 3);
    let b = chain_dataset(4, 4);
    for name in ["x.parquet", "x_dir"] {
        let p = tmp.path().join(name);
        write_dataset(&p, &a, false).unwrap();
        let e = write_dataset(&p, &b, false).unwrap_err();
        assert!(matches!(e, DataError::Exists { .. }) && names_file(&e, &p), "{e}");
        assert_eq!(read_dataset(&p).unwrap(), a, "a failed write must leave the old data");
        write_dataset(&p, &b, true).unwrap();
        assert_eq!(read_dataset(&p).unwrap(), b);
    }
    // A directory that is not a dataset is never replaced.
    let other = tmp.path().join("precious");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "keep me").unwrap();
    let e = write_dataset(&other, &a, true).unwrap_err();
    assert!(matches!(e, DataError::BadPath { .. }), "{e}");
    assert!(other.join("notes.txt").exists());
    // Parent folders are created.
    write_dataset(tmp.path().join("ns/deep/d.parquet"), &a, false).unwrap();
}

// ---------------------------------------------------------------------------------------------
// Parquet errors

#[test]
fn errors_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing.parquet");
    let e = read_dataset(&missing).unwrap_err();
    assert!(matches!(e, DataError::NotFound { .. }) && names_file(&e, &missing), "{e}");

    let garbage = tmp.path().join("garbage.parquet");
    std::fs::write(&garbage, "this is not parquet at all").unwrap();
    let e = read_dataset(&garbage).unwrap_err();
    assert!(matches!(e, DataError::NotParquet { .. }) && names_file(&e, &garbage), "{e}");

    let good = tmp.path().join("good.parquet");
    write_dataset(&good, &chain_dataset(3, 5), false).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let cut = tmp.path().join("cut.parquet");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_dataset(&cut).unwrap_err();
    assert!(matches!(e, DataError::Truncated { .. }) && names_file(&e, &cut), "{e}");

    // Right magic at both ends, rubbish between.
    let mangled = tmp.path().join("mangled.parquet");
    let mut m = bytes.clone();
    let n = m.len();
    for b in &mut m[n - 40..n - 8] {
        *b = 0xff;
    }
    std::fs::write(&mangled, &m).unwrap();
    let e = read_dataset(&mangled).unwrap_err();
    assert!(names_file(&e, &mangled), "{e}");

    // Not a dataset directory.
    let empty_dir = tmp.path().join("empty");
    std::fs::create_dir(&empty_dir).unwrap();
    let e = read_dataset(&empty_dir).unwrap_err();
    assert!(matches!(e, DataError::Metadata { .. }) && names_file(&e, &empty_dir), "{e}");
}

/// A column of equal values for [`write_raw`].
#[derive(Clone, Copy)]
enum Raw {
    I64(i64),
    F64(f64),
    Bool(bool),
}

/// Write a Parquet file of `n` rows with arbitrary (required, flat) columns and key-value
/// metadata, with Parquet's own column writers.
fn write_raw(path: &Path, n: usize, cols: &[(&str, Raw)], kv: Vec<(String, String)>) {
    use parquet::column::writer::ColumnWriter as C;
    use parquet::file::metadata::KeyValue;
    use std::sync::Arc;
    let fields: String = cols
        .iter()
        .map(|(name, r)| {
            let t = match r {
                Raw::I64(_) => "int64",
                Raw::F64(_) => "double",
                Raw::Bool(_) => "boolean",
            };
            format!("required {t} {name}; ")
        })
        .collect();
    let schema = parquet::schema::parser::parse_message_type(&format!("message m {{ {fields}}}")).unwrap();
    let props = parquet::file::properties::WriterProperties::builder()
        .set_key_value_metadata(Some(kv.into_iter().map(|(k, v)| KeyValue::new(k, v)).collect()))
        .build();
    let file = std::fs::File::create(path).unwrap();
    let mut w =
        parquet::file::writer::SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props)).unwrap();
    let mut rg = w.next_row_group().unwrap();
    for (_, r) in cols {
        let mut c = rg.next_column().unwrap().unwrap();
        match (c.untyped(), *r) {
            (C::Int64ColumnWriter(w), Raw::I64(v)) => w.write_batch(&vec![v; n], None, None),
            (C::DoubleColumnWriter(w), Raw::F64(v)) => w.write_batch(&vec![v; n], None, None),
            (C::BoolColumnWriter(w), Raw::Bool(v)) => w.write_batch(&vec![v; n], None, None),
            _ => unreachable!(),
        }
        .unwrap();
        c.close().unwrap();
    }
    rg.close().unwrap();
    w.close().unwrap();
}

fn kv_of(path: &Path) -> Vec<(String, String)> {
    let r = parquet::file::serialized_reader::SerializedFileReader::new(std::fs::File::open(path).unwrap())
        .unwrap();
    use parquet::file::reader::FileReader;
    r.metadata()
        .file_metadata()
        .key_value_metadata()
        .unwrap()
        .iter()
        .filter(|k| k.key != "ARROW:schema")
        .map(|k| (k.key.clone(), k.value.clone().unwrap()))
        .collect()
}

#[test]
fn wrong_columns_and_missing_metadata_are_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good.parquet");
    write_dataset(&good, &chain_dataset(1, 6), false).unwrap();
    let kv = kv_of(&good);
    assert!(kv.iter().any(|(k, _)| k == "minari_metadata") && kv.iter().any(|(k, _)| k == "mimic_version"));

    let n = read_dataset(&good).unwrap().total_steps() + 1;

    // Observations stored as float64 instead of int64 for a Discrete space.
    let p = tmp.path().join("wrong_type.parquet");
    write_raw(
        &p,
        n,
        &[
            ("episode_id", Raw::I64(0)),
            ("observations", Raw::F64(0.0)),
            ("actions", Raw::I64(0)),
            ("rewards", Raw::F64(0.0)),
            ("terminations", Raw::Bool(false)),
            ("truncations", Raw::Bool(false)),
        ],
        kv.clone(),
    );
    let e = read_dataset(&p).unwrap_err();
    assert!(
        matches!(&e, DataError::Schema { column, .. } if column == "observations") && names_file(&e, &p),
        "{e}"
    );

    // A missing column.
    let p = tmp.path().join("no_rewards.parquet");
    write_raw(
        &p,
        n,
        &[
            ("episode_id", Raw::I64(0)),
            ("observations", Raw::I64(0)),
            ("actions", Raw::I64(0)),
            ("terminations", Raw::Bool(false)),
            ("truncations", Raw::Bool(false)),
        ],
        kv.clone(),
    );
    let e = read_dataset(&p).unwrap_err();
    assert!(
        matches!(&e, DataError::Schema { column, .. } if column == "rewards") && names_file(&e, &p),
        "{e}"
    );

    // No minari_metadata key.
    let p = tmp.path().join("no_meta.parquet");
    write_raw(
        &p,
        n,
        &[
            ("episode_id", Raw::I64(0)),
            ("observations", Raw::I64(0)),
            ("actions", Raw::I64(0)),
            ("rewards", Raw::F64(0.0)),
            ("terminations", Raw::Bool(false)),
            ("truncations", Raw::Bool(false)),
        ],
        vec![("other".into(), "x".into())],
    );
    let e = read_dataset(&p).unwrap_err();
    assert!(matches!(e, DataError::Metadata { .. }) && names_file(&e, &p), "{e}");

    // Data outside the observation space: state 9 in Discrete(5).
    let p = tmp.path().join("outside.parquet");
    write_raw(
        &p,
        n,
        &[
            ("episode_id", Raw::I64(0)),
            ("observations", Raw::I64(9)),
            ("actions", Raw::I64(0)),
            ("rewards", Raw::F64(0.0)),
            ("terminations", Raw::Bool(false)),
            ("truncations", Raw::Bool(false)),
        ],
        kv.clone(),
    );
    let e = read_dataset(&p).unwrap_err();
    assert!(matches!(e, DataError::SpaceMismatch { .. }) && names_file(&e, &p), "{e}");
}

#[test]
fn directory_metadata_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("ds");
    write_dataset(&d, &drift_dataset(2, 7), false).unwrap();
    let meta_path = d.join("data").join("metadata.json");
    let original = std::fs::read_to_string(&meta_path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();

    // The observation space says 3 numbers; the data holds 2.
    v["observation_space"] = serde_json::json!(
        r#"{"type": "Box", "dtype": "float32", "shape": [3], "low": [-1.0, -1.0, -1.0], "high": [1.0, 1.0, 1.0]}"#
    );
    std::fs::write(&meta_path, v.to_string()).unwrap();
    let e = read_dataset(&d).unwrap_err();
    assert!(matches!(e, DataError::SpaceMismatch { .. }) && e.to_string().contains("part-0.parquet"), "{e}");

    // Totals disagree with the data.
    let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
    v["total_steps"] = serde_json::json!(1);
    std::fs::write(&meta_path, v.to_string()).unwrap();
    let e = read_dataset(&d).unwrap_err();
    assert!(matches!(e, DataError::Metadata { .. }) && names_file(&e, &meta_path), "{e}");

    // A missing required key.
    let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
    v.as_object_mut().unwrap().remove("action_space");
    std::fs::write(&meta_path, v.to_string()).unwrap();
    let e = read_dataset(&d).unwrap_err();
    assert!(matches!(e, DataError::Metadata { .. }) && e.to_string().contains("action_space"), "{e}");

    // Another storage format.
    let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
    v["data_format"] = serde_json::json!("hdf5");
    std::fs::write(&meta_path, v.to_string()).unwrap();
    assert!(matches!(read_dataset(&d).unwrap_err(), DataError::Metadata { .. }));

    // A missing episode file.
    std::fs::write(&meta_path, &original).unwrap();
    std::fs::remove_file(d.join("data/1/part-0.parquet")).unwrap();
    let e = read_dataset(&d).unwrap_err();
    assert!(matches!(e, DataError::NotFound { .. }) && e.to_string().contains("data/1"), "{e}");
}

/// Minari's `recover_environment()` is `gymnasium.make(EnvSpec.from_json(env_spec))`: the spec
/// must carry the entry point and kwargs that Gymnasium registers (before, `entry_point` was null
/// and Minari failed with "CartPole-v1 registered but entry_point is not specified"); mimic's own
/// envs name the Python package's `mimic:MimicEnv`.
#[test]
fn env_spec_carries_the_entry_point_that_minari_makes() {
    let tmp = tempfile::tempdir().unwrap();
    let spec_of = |ds: &Dataset, name: &str| -> serde_json::Value {
        let d = tmp.path().join(name);
        write_dataset(&d, ds, false).unwrap();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("data/metadata.json")).unwrap()).unwrap();
        serde_json::from_str(meta["env_spec"].as_str().unwrap()).unwrap()
    };
    let empty = |id: &str| {
        let env = mimic::envs::make(id).unwrap();
        Dataset::new(DatasetMeta::new("test/empty-v0", env.spec()), vec![]).unwrap()
    };
    // Exactly gymnasium.spec("CartPole-v1").to_json() of Gymnasium 1.4.0.
    assert_eq!(
        spec_of(&empty("CartPole-v1"), "cartpole"),
        serde_json::json!({"id": "CartPole-v1", "entry_point": "gymnasium.envs.classic_control.cartpole:CartPoleEnv",
            "reward_threshold": 475.0, "nondeterministic": false, "max_episode_steps": 500, "order_enforce": true,
            "disable_env_checker": false, "kwargs": {}, "additional_wrappers": [],
            "vector_entry_point": "gymnasium.envs.classic_control.cartpole:CartPoleVectorEnv"})
    );
    let fl = spec_of(&empty("FrozenLake8x8-v1"), "frozenlake");
    assert_eq!(fl["entry_point"], "gymnasium.envs.toy_text.frozen_lake:FrozenLakeEnv");
    assert_eq!(
        (fl["kwargs"].clone(), fl["max_episode_steps"].as_u64()),
        (serde_json::json!({"map_name": "8x8"}), Some(200))
    );
    let ns = spec_of(&empty("FrozenLakeNotSlippery-v1"), "notslippery");
    assert_eq!(ns["kwargs"], serde_json::json!({"map_name": "4x4", "is_slippery": false}));
    for id in ["MountainCar-v0", "MountainCarContinuous-v0", "Acrobot-v1", "Pendulum-v1", "CliffWalking-v1"] {
        let s = spec_of(&empty(id), id);
        assert!(s["entry_point"].as_str().unwrap().starts_with("gymnasium.envs."), "{id}: {s}");
    }
    // mimic's own envs resolve through the Python package.
    let own = spec_of(&chain_dataset(1, 0), "chain");
    assert_eq!(
        (own["entry_point"].as_str(), own["kwargs"].clone()),
        (Some("mimic:MimicEnv"), serde_json::json!({"id": "Chain-v0"}))
    );
    assert_eq!(own["max_episode_steps"].as_u64(), Some(6));
    // And mimic still reads its own files back.
    let d = tmp.path().join("cartpole");
    assert_eq!(read_dataset(&d).unwrap().meta().env_id, "CartPole-v1");
    // An env made with kwargs (`--env-kwargs`) records them in the spec's kwargs, as strings
    // beside `id`, and reads them back sorted by key, in a folder and in a single file alike.
    let racing = mimic::envs::make_with("Racing-v0", &"track=circuit,beams=8".parse().unwrap()).unwrap();
    let meta =
        DatasetMeta::new("test/racing-v0", racing.spec()).with_env_kwargs("track=circuit,beams=8").unwrap();
    let ds = Dataset::new(meta, vec![]).unwrap();
    let s = spec_of(&ds, "racing");
    assert_eq!(
        (s["entry_point"].as_str(), s["kwargs"].clone()),
        (Some("mimic:MimicEnv"), serde_json::json!({"id": "Racing-v0", "beams": "8", "track": "circuit"}))
    );
    assert_eq!(read_dataset(&tmp.path().join("racing")).unwrap().meta().env_kwargs, "beams=8,track=circuit");
    let file = tmp.path().join("racing.parquet");
    write_dataset(&file, &ds, false).unwrap();
    assert_eq!(read_dataset(&file).unwrap().meta(), ds.meta());
    // Datasets without kwargs keep the metadata they had.
    assert_eq!(read_dataset(&d).unwrap().meta().env_kwargs, "");
}

/// The Minari layout, checked from Rust: file names, metadata keys, padding rows.
#[test]
fn directory_layout_is_minari_s() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("ds");
    let ds = chain_dataset(3, 8);
    write_dataset(&d, &ds, false).unwrap();
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("data/metadata.json")).unwrap()).unwrap();
    assert_eq!(meta["dataset_id"], "test/chain-random-v0");
    assert_eq!(meta["data_format"], "parquet");
    assert_eq!(meta["total_episodes"], 3);
    assert_eq!(meta["total_steps"], ds.total_steps());
    assert_eq!(meta["action_space"], r#"{"type": "Discrete", "dtype": "int64", "start": 0, "n": 2}"#);
    assert_eq!(meta["author"], serde_json::json!(["mimic tests"]));
    let env_spec: serde_json::Value = serde_json::from_str(meta["env_spec"].as_str().unwrap()).unwrap();
    assert_eq!(
        (env_spec["id"].as_str(), env_spec["max_episode_steps"].as_u64()),
        (Some("Chain-v0"), Some(6))
    );
    for (i, t) in ds.trajectories().iter().enumerate() {
        let ep: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join(format!("data/{i}/metadata.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!((ep["id"].as_u64(), ep["total_steps"].as_u64()), (Some(i as u64), Some(t.len() as u64)));
        assert_eq!(ep["seed"].as_u64(), t.seed());
        // The padding row: actions 0, reward 0, both flags false; T + 1 rows.
        let f = std::fs::File::open(d.join(format!("data/{i}/part-0.parquet"))).unwrap();
        use parquet::file::reader::FileReader;
        use parquet::record::Field;
        let rd = parquet::file::serialized_reader::SerializedFileReader::new(f).unwrap();
        let rows: Vec<_> = rd.get_row_iter(None).unwrap().map(|r| r.unwrap()).collect();
        assert_eq!(rows.len(), t.len() + 1);
        let last: Vec<(String, Field)> =
            rows[t.len()].get_column_iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        let get = |name: &str| last.iter().find(|(k, _)| k == name).map(|(_, v)| v.clone());
        assert!(get("episode_id").is_none(), "the folder is the partition key");
        assert_eq!(get("actions"), Some(Field::Long(0)));
        assert_eq!(get("rewards"), Some(Field::Double(0.0)));
        assert_eq!(get("terminations"), Some(Field::Bool(false)));
        assert_eq!(get("truncations"), Some(Field::Bool(false)));
    }
}

/// Writes the sample datasets that `scripts/check_parquet.py` is run on by hand.
#[test]
fn sample_datasets_for_python() {
    let keep = std::env::var_os("MIMIC_KEEP_SAMPLE");
    let tmp = tempfile::tempdir().unwrap();
    let root = keep.map(std::path::PathBuf::from).unwrap_or_else(|| tmp.path().to_path_buf());
    let spec = Chain::new().spec;
    let edge = Dataset::new(
        DatasetMeta::new("edge-v0", &spec),
        vec![
            discrete_traj(vec![1.0], vec![], vec![], false, false).unwrap(),
            discrete_traj(vec![3.0, 4.0], vec![1], vec![1.0], true, false).unwrap(),
        ],
    )
    .unwrap();
    let none = Dataset::new(DatasetMeta::new("none-v0", &spec), vec![]).unwrap();
    for (name, ds) in
        [("chain", chain_dataset(4, 9)), ("drift", drift_dataset(3, 9)), ("edge", edge), ("none", none)]
    {
        write_dataset(root.join(format!("{name}.parquet")), &ds, true).unwrap();
        write_dataset(root.join(name), &ds, true).unwrap();
        assert_eq!(read_dataset(root.join(name)).unwrap(), ds);
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation

#[test]
fn rollout_records_the_episode() {
    let mut env = Chain::new();
    let mut right = FnPolicy::new("right", |_: &[f32]| Action::Discrete(1));
    let mut rng = split(0, "policy");
    let t = rollout_episode(&mut env, &mut right, Some(1), &mut rng).unwrap();
    // From state 1, three steps right reach the terminal state 4.
    assert_eq!(t.observations(), &[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(t.rewards(), &[0.0, 0.0, 1.0]);
    assert!(t.terminated() && !t.truncated());
    assert_eq!(t.seed(), Some(1));
    let mut left = FnPolicy::new("left", |_: &[f32]| Action::Discrete(0));
    let t = rollout_episode(&mut env, &mut left, Some(0), &mut rng).unwrap();
    assert_eq!((t.len(), t.truncated(), t.terminated()), (6, true, false));
    // An action outside the space is the env's error.
    let mut bad = FnPolicy::new("bad", |_: &[f32]| Action::Discrete(7));
    assert!(rollout_episode(&mut env, &mut bad, Some(0), &mut rng).is_err());
}

#[test]
fn rollouts_are_seeded_and_reproducible() {
    let run = |seed: u64| {
        let mut env = Drift::new();
        let mut p = RandomPolicy::new(env.spec().action_space.clone());
        let mut rng: Rng = split(seed, "policy");
        rollouts(&mut env, &mut p, 4, 10, &mut rng).unwrap()
    };
    let (a, b, c) = (run(1), run(1), run(2));
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(a.iter().map(|t| t.seed()).collect::<Vec<_>>(), [Some(10), Some(11), Some(12), Some(13)]);
    // Reset seeds 10..13 give x0 = 0.0, 0.1, 0.2, 0.3.
    assert_eq!(a.iter().map(|t| t.obs(0)[0]).collect::<Vec<_>>(), [0.0, 0.1, 0.2, 0.3]);
}

#[test]
fn return_stats_known_answer() {
    // Returns 1, 2, 6 and lengths 1, 2, 3: numpy gives mean 3.0, std sqrt(14/3) = 2.160246899469287.
    let ep = |r: Vec<f64>| discrete_traj(vec![0.0; r.len() + 1], vec![0; r.len()], r, false, true).unwrap();
    let s = ReturnStats::from_trajectories(&[ep(vec![1.0]), ep(vec![1.0, 1.0]), ep(vec![2.0, 2.0, 2.0])])
        .unwrap();
    assert_eq!(s.episodes, 3);
    assert_eq!(s.mean_return, 3.0);
    assert!((s.std_return - 2.160246899469287).abs() < 1e-15, "{}", s.std_return);
    assert_eq!((s.mean_length, s.min_return, s.max_return), (2.0, 1.0, 6.0));
    assert!(ReturnStats::from_trajectories(&[]).is_none());
}

#[test]
fn replay_reproduces_rollouts() {
    let mut env = Chain::new();
    let mut p = RandomPolicy::new(Space::discrete(2));
    let mut rng = split(3, "policy");
    let recorded = rollouts(&mut env, &mut p, 3, 20, &mut rng).unwrap();
    let actions: Vec<Action> = recorded.iter().flat_map(|t| (0..t.len()).map(|i| t.action(i))).collect();
    // All actions: the same three episodes, reset with seeds 20, 21, 22.
    assert_eq!(replay_actions(&mut env, &actions, 20).unwrap(), recorded);
    // Drop the last action: the third episode is unfinished, both flags false.
    let part = replay_actions(&mut env, &actions[..actions.len() - 1], 20).unwrap();
    assert_eq!(part.len(), 3);
    assert_eq!(&part[..2], &recorded[..2]);
    let last = &part[2];
    assert_eq!(last.len(), recorded[2].len() - 1);
    assert!(!last.terminated() && !last.truncated());
    assert_eq!(last.observations(), &recorded[2].observations()[..last.len() + 1]);
    // No actions: the reset observation alone.
    let none = replay_actions(&mut env, &[], 5).unwrap();
    assert_eq!((none.len(), none[0].len(), none[0].obs(0)), (1, 0, &[1.0f32][..]));
}

#[test]
fn policy_reset_is_called_each_episode() {
    struct Counting(usize);
    impl Policy for Counting {
        fn act(&mut self, _: &[f32], _: &mut Rng) -> Action {
            Action::Discrete(1)
        }
        fn reset(&mut self) {
            self.0 += 1;
        }
        fn name(&self) -> String {
            "counting".into()
        }
    }
    let mut p = Counting(0);
    let mut rng = split(0, "policy");
    rollouts(&mut Chain::new(), &mut p, 5, 0, &mut rng).unwrap();
    assert_eq!(p.0, 5);
}

// ---------------------------------------------------------------------------------------------
// Reading what Minari itself wrote

/// `tests/fixtures/minari-0.5.4-cartpole` was written by Minari 0.5.4
/// (`python3 scripts/check_parquet.py --make-minari-fixture crates/mimic/tests/fixtures/minari-0.5.4-cartpole`):
/// Gymnasium 1.4 CartPole-v1, max_episode_steps 5, seeds 0 and 1, action `i % 2` at step `i`.
#[test]
fn reads_a_dataset_written_by_minari() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/minari-0.5.4-cartpole");
    let ds = read_dataset(&root).unwrap_or_else(|e| panic!("{e}"));
    let m = ds.meta();
    assert_eq!(
        (m.dataset_id.as_str(), m.env_id.as_str(), m.max_episode_steps),
        ("cartpole/fixture-v0", "CartPole-v1", Some(5))
    );
    assert_eq!(
        (m.algorithm_name.as_deref(), m.author.as_deref()),
        (Some("alternate"), Some("check_parquet.py"))
    );
    assert_eq!(m.action_space, Space::discrete(2));
    let Space::Box(b) = &m.observation_space else { panic!("{}", m.observation_space) };
    assert_eq!(b.low(), &[-4.8, f32::NEG_INFINITY, -0.41887903, f32::NEG_INFINITY]);
    assert_eq!((ds.total_episodes(), ds.total_steps()), (2, 10));
    let (e0, e1) = (&ds.trajectories()[0], &ds.trajectories()[1]);
    // Gymnasium's CartPole-v1 reset(seed=0) observation, as float32.
    let first: Vec<f32> =
        [0.013696168549358845f64, -0.023021329194307327, -0.04590264707803726, -0.04834723472595215]
            .iter()
            .map(|&x| x as f32)
            .collect();
    assert_eq!(e0.obs(0), &first[..]);
    let last: Vec<f32> =
        [-0.002023002365604043f64, -0.1479567289352417, -0.021482015028595924, 0.2908644676208496]
            .iter()
            .map(|&x| x as f32)
            .collect();
    assert_eq!(e1.final_obs(), &last[..]);
    for e in [e0, e1] {
        assert_eq!(e.actions(), &Actions::Discrete(vec![0, 1, 0, 1, 0]));
        assert_eq!(e.rewards(), &[1.0; 5]);
        assert!(e.truncated() && !e.terminated());
    }
    assert_eq!((e0.seed(), e1.seed()), (Some(0), Some(1)));
    // And mimic writes it back in both forms without loss.
    let tmp = tempfile::tempdir().unwrap();
    let ds = Dataset::new(
        DatasetMeta { dataset_id: "cartpole/copy-v0".into(), ..m.clone() },
        ds.trajectories().to_vec(),
    )
    .unwrap();
    round_trip(&ds, tmp.path());
}

/// `tests/fixtures/minari-0.5.4-cartpole-arrow` is the same two episodes written by Minari 0.5.4
/// in its `data_format: "arrow"` (Arrow IPC files: `python3 scripts/check_parquet.py
/// --make-minari-fixture crates/mimic/tests/fixtures/minari-0.5.4-cartpole-arrow arrow`): mimic
/// reads the same episodes from it as from the Parquet one.
#[test]
fn reads_minari_s_arrow_format_as_its_parquet_format() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let parquet = read_dataset(fixtures.join("minari-0.5.4-cartpole")).unwrap_or_else(|e| panic!("{e}"));
    let arrow = read_dataset(fixtures.join("minari-0.5.4-cartpole-arrow")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(arrow.trajectories(), parquet.trajectories());
    assert_eq!(arrow.meta().observation_space, parquet.meta().observation_space);
    assert_eq!((arrow.total_episodes(), arrow.total_steps()), (2, 10));
    // An episode file that is not Arrow IPC is named.
    let tmp = tempfile::tempdir().unwrap();
    copy_dir(&fixtures.join("minari-0.5.4-cartpole-arrow"), tmp.path());
    std::fs::write(tmp.path().join("data/1/part-0.arrow"), b"PAR1 not arrow").unwrap();
    let e = read_dataset(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("data/1/part-0.arrow") && e.contains("not an Arrow IPC file"), "{e}");
    // Minari's hdf5 format is refused with what to do instead.
    let meta = tmp.path().join("data/metadata.json");
    let text = std::fs::read_to_string(&meta).unwrap().replace("\"arrow\"", "\"hdf5\"");
    std::fs::write(&meta, text).unwrap();
    let e = read_dataset(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("hdf5") && e.contains("mimic.read_dataset"), "{e}");
}

fn copy_dir(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let dest = to.join(entry.file_name());
        if entry.path().is_dir() {
            std::fs::create_dir_all(&dest).unwrap();
            copy_dir(&entry.path(), &dest);
        } else {
            std::fs::copy(entry.path(), dest).unwrap();
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Terminated and truncated together (issue 10 §2.3), and collections that keep their episodes

/// CartPole reset with seed 0 and pushed left always falls after `n` steps; under a time limit of
/// exactly `n` steps that last step is both terminated and truncated, as Gymnasium's `TimeLimit`
/// reports it.
fn cartpole_falling_on_the_last_step() -> (mimic::env::TimeLimit<mimic::envs::classic::CartPole>, usize) {
    let mut probe = mimic::envs::classic::CartPole::new();
    let mut obs = [0.0f32; 4];
    probe.reset(Some(0), &mut obs).unwrap();
    let mut n = 0;
    loop {
        n += 1;
        if probe.step(&Action::Discrete(0), &mut obs).unwrap().terminated {
            break;
        }
    }
    (mimic::env::TimeLimit::new(mimic::envs::classic::CartPole::new(), n), n)
}

#[test]
fn an_episode_both_terminated_and_truncated_survives_every_representation() {
    let (mut env, n) = cartpole_falling_on_the_last_step();
    // The env really reports both on the last step.
    let mut obs = [0.0f32; 4];
    env.reset(Some(0), &mut obs).unwrap();
    let last = (0..n).map(|_| env.step(&Action::Discrete(0), &mut obs).unwrap()).last().unwrap();
    assert!(last.terminated && last.truncated, "{last:?}");

    let meta = DatasetMeta::new("cartpole/left-v0", env.spec());
    let c = mimic::data::collect_episodes(&mut env, meta, 1, 0, n, |_, _, _| {
        Ok::<_, String>(Action::Discrete(0))
    })
    .unwrap();
    assert!(c.error.is_none(), "{:?}", c.error);
    let ds = c.dataset;
    let t = &ds.trajectories()[0];
    assert_eq!(t.len(), n);
    assert!(t.terminated() && t.truncated() && t.is_finished() && !t.bootstraps());
    let stats = &ds.episode_stats()[0];
    assert!(stats.terminated && stats.truncated);

    // Transitions: only the last carries the flags, both; it does not bootstrap.
    let flat = ds.to_transitions();
    assert!(flat.terminated()[n - 1] && flat.truncated()[n - 1]);
    assert!(!flat.bootstraps(n - 1) && flat.bootstraps(n - 2));
    assert!(flat.terminated()[..n - 1].iter().chain(&flat.truncated()[..n - 1]).all(|&f| !f));
    let borrowed: Vec<_> = ds.transitions().collect();
    assert!(borrowed[n - 1].terminated && borrowed[n - 1].truncated);

    // Parquet, one file and a Minari folder: both flags come back.
    let dir = tempfile::tempdir().unwrap();
    for out in [dir.path().join("both.parquet"), dir.path().join("both")] {
        write_dataset(&out, &ds, false).unwrap();
        let back = read_dataset(&out).unwrap();
        assert_eq!(back, ds, "{}", out.display());
        assert!(back.trajectories()[0].terminated() && back.trajectories()[0].truncated());
    }

    // The builder records it too.
    let mut b = TrajectoryBuilder::new(&Space::discrete(2), &Space::discrete(2));
    b.start(&[0.0], None).unwrap();
    b.push(&Action::Discrete(1), 1.0, &[1.0]).unwrap();
    let t = b.finish(true, true).unwrap();
    assert!(t.terminated() && t.truncated());
}

#[test]
fn a_failing_step_keeps_the_episodes_before_it_and_names_episode_and_step() {
    let mut env = mimic::envs::make("CartPole-v1").unwrap();
    // The labeller gives up at step 6 of episode 2 (its sixth call after the third reset).
    let (mut resets, mut calls) = (0usize, 0usize);
    let meta = DatasetMeta::new("cartpole/flaky-v0", env.spec());
    let c = mimic::data::collect_episodes(&mut *env, meta, 5, 10, 500, |_, _, t| {
        if t == 0 {
            resets += 1;
        }
        calls += 1;
        if resets == 3 && t == 5 {
            Err("the expert gave up".to_string())
        } else {
            Ok(Action::Discrete(calls % 2))
        }
    })
    .unwrap();
    assert_eq!(c.dataset.total_episodes(), 2);
    assert_eq!(c.dataset.trajectories()[1].seed(), Some(11));
    let e = c.error.expect("the collection stopped");
    assert_eq!((e.episode, e.seed, e.step), (2, 12, 6));
    let m = e.to_string();
    assert!(m.contains("episode 2") && m.contains("step 6") && m.contains("gave up"), "{m}");

    // An action outside the space at step 4 of episode 1: the env refuses it, episode 0 is kept.
    let meta = DatasetMeta::new("cartpole/bad-v0", env.spec());
    let mut episode = 0;
    let c = mimic::data::collect_episodes(&mut *env, meta, 3, 0, 500, |_, _, t| {
        if t == 0 {
            episode += 1;
        }
        Ok::<_, String>(Action::Discrete(if episode == 2 && t == 3 { 7 } else { t % 2 }))
    })
    .unwrap();
    assert_eq!(c.dataset.total_episodes(), 1);
    let e = c.error.unwrap();
    assert_eq!((e.episode, e.step), (1, 4), "{e}");

    // Bad metadata fails before the first reset: the labeller is never called.
    let mut called = false;
    let meta = DatasetMeta::new("no version", env.spec());
    let r = mimic::data::collect_episodes(&mut *env, meta, 3, 0, 500, |_, _, _| {
        called = true;
        Ok::<_, String>(Action::Discrete(0))
    });
    assert!(r.is_err() && !called);
}
