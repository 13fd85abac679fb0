//! BC vs DAgger on `Racing-v0` at the same label budget (issue 12 §5): the lecture's AutoRally
//! example (Pan et al., RSS 2018). The `mppi-race` expert plans on the privileged state; the
//! learner maps lidar (plus speeds) to [steer, throttle] with an MLP.
//!
//! Pan et al.'s protocol is the preset: round `i` rolls out the mixture that executes the
//! expert's action with probability `β_i = β_0^i` (β_0 = 0.6, so round 0 is the expert alone),
//! one rollout per round of `labels_per_round` steps, every visited state labelled by the expert;
//! a rollout about to crash (normalised offset past `safety_offset`) is stopped by the safety
//! check, the crash counted, and the rollout restarts from a fresh reset. BC gets the expert's own
//! laps, the same number of labels as DAgger has used after each round (the first `n` pairs of
//! one long expert collection, so BC's round 0 is DAgger's round 0 data). Training episodes use
//! [`Purpose::Train`] seeds; the reported numbers come from [`Purpose::Report`] episodes.
//!
//! Report metrics per learner and round, over report episodes of up to `eval_laps` laps (an
//! episode ends at a crash: the centre leaves the track): completion (fraction of the first lap
//! driven before a crash, capped at 1), crashes per lap and per km (crashes over the distance
//! driven), lap time (mean over the episodes that finished a lap), mean speed, and disagreement
//! with the expert on the learner's own states (mean |a − a*| over both normalised controls, on
//! every `disagreement_every`-th state of the first report episode). An episode counts at least
//! one metre driven, so a learner that crashes at once has crashes per lap = length / 1 m, not ∞.

use serde::{Deserialize, Serialize};

use crate::algos::bc::{self, BcConfig, Demos};
use crate::policy::{LearnedPolicy, PolicyClass};
use crate::env::{Action, Simulator};
use crate::envs::racing::{racing_env, RaceInfo};
use crate::envs::EnvKwargs;
use crate::experiments::{mean_std, ExperimentError};
use crate::experts::{Expert, RacingMppiConfig, RacingMppiExpert};
use crate::rng::{split, Rng};
use crate::seeds::{EpisodeSeeds, Purpose};
use rand::Rng as _;

/// Settings of the racing comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RacingConfig {
    /// `Racing-v0` kwargs (`docs/racing.md`). Default `track=circuit,obs=lidar,speed=6`: on the
    /// oval at the default 5 m/s (and at 7 m/s with 8 beams) BC laps from 600 labels on, so the
    /// lecture's effect does not show; the twisty circuit at a 6 m/s target is where it does
    /// (docs/racing.md has the probe numbers).
    pub env_kwargs: String,
    /// Independent seeds (run seeds `seed, seed + 1, ...`). Default 5 (the issue's ≥ 5).
    pub seeds: usize,
    /// First run seed. Default 0.
    pub seed: u64,
    /// DAgger rounds (round 0 is the expert alone). Default 4.
    pub rounds: usize,
    /// Expert labels per round (control steps at 20 Hz). Default 200 (10 s of driving).
    pub labels_per_round: usize,
    /// β_0 of Pan et al.'s schedule `β_i = β_0^i`. Default 0.6 (Pan et al.).
    pub beta0: f64,
    /// Normalised offset (fraction of the half-width) at which the safety check stops a training
    /// rollout and counts a crash. Default 0.9.
    pub safety_offset: f64,
    /// Report episodes per learner and round. Default 50: a learner's completion varies from 0 to
    /// 1 between episodes (per-episode std about 0.3), so 2 episodes (the old default) left a
    /// standard error near 0.2, as large as the BC–DAgger gap; 50 bring it to about 0.04. Only the
    /// first episode is labelled for the disagreement, so the others cost the learner's steps
    /// alone (about 10 ms an episode).
    pub eval_episodes: usize,
    /// Laps a report episode drives at most. Default 2.
    pub eval_laps: u32,
    /// Label every this many states of the first report episode to measure disagreement; 0 does
    /// not measure it (the column is then NaN, "–" in the tables). Default 4. The expert's labels
    /// of these states cost as much as a training label each (about 190 a learner and round at 2
    /// laps), and they change nothing the learners do: the report episodes' seeds and the
    /// learners' actions do not depend on them.
    pub disagreement_every: usize,
    /// Sampled control sequences of the MPPI expert. Default 1,000 (AutoRally's scale).
    pub expert_samples: usize,
    /// Smooth the expert's plan (AutoRally's Savitzky–Golay filter, [`RacingMppiConfig::smooth`]).
    /// Default true; false gives the raw MPPI plan, whose labels are mostly sampling noise
    /// (docs/racing.md, "The expert's labels").
    pub expert_smooth: bool,
    /// Evaluate the expert itself (the expert row) in the last round. Default true.
    pub expert_row: bool,
    /// Report episodes of the expert row. Default 2: the expert costs a label every step (up to
    /// 800 a 2-lap episode) and never crashed in them, so it needs fewer than the learners.
    pub expert_episodes: usize,
    /// The learner and its training (MSE on continuous controls). Default: MLP 32×32, at most
    /// 100 epochs, lr 3e-3, batch 64, early stopping on a random 20% of the pairs held out
    /// (patience 10 epochs, the best epoch's weights kept), [`BcConfig`]'s default init (SB3's
    /// orthogonal actor init: with PyTorch's `nn.Linear` init BC and DAgger tied, docs/racing.md).
    /// Without the held-out stop the learner overfits the few hundred labels: 400 epochs gave
    /// 15.6 (BC) and 7.1 (DAgger) crashes per lap where 100 gave 3.3 and 2.4 (docs/racing.md,
    /// "Ablation").
    pub bc: BcConfig,
    /// Start each round's training from the learner's policy of the previous round (DAgger's from
    /// DAgger's, BC's from BC's), as `imitation`'s DAgger trainer keeps training one policy on
    /// the growing aggregate; `false` trains a fresh policy each round. Default true: over run
    /// seeds 0–9 it took DAgger's last round from 1.26 to 0.69 crashes per lap and BC's from 3.70
    /// to 2.35 (docs/racing.md).
    pub warm_start: bool,
}

impl Default for RacingConfig {
    fn default() -> Self {
        Self {
            env_kwargs: "track=circuit,obs=lidar,speed=6".into(),
            seeds: 5,
            seed: 0,
            rounds: 4,
            labels_per_round: 200,
            beta0: 0.6,
            safety_offset: 0.9,
            eval_episodes: 50,
            eval_laps: 2,
            disagreement_every: 4,
            expert_samples: 1000,
            expert_smooth: true,
            expert_row: true,
            expert_episodes: 2,
            bc: BcConfig {
                epochs: 100,
                lr: 3e-3,
                batch_size: 64,
                patience: Some(10),
                validation_fraction: 0.2,
                ..BcConfig::default()
            },
            warm_start: true,
        }
    }
}

impl RacingConfig {
    /// The demo's setting: 8 rounds (1,600 labels each at the end) on 3 seeds, disagreement on
    /// every 16th state and one expert episode, the defaults otherwise. At 8 rounds DAgger laps on
    /// every seed 0–4 from round 5 on (last round 0.00 ± 0.01 crashes per lap, completion 1.00)
    /// while BC crashes 1.16 ± 1.31 times a lap (docs/racing.md, "More rounds"). The sparser
    /// disagreement (about 48 labels a learner and round instead of 190) and the single expert
    /// episode (the expert laps in every report episode) take the demo's expert labels from about
    /// 7,400 to 4,500 a seed; the learners' numbers are the same as with the defaults.
    pub fn demo() -> Self {
        Self { seeds: 3, rounds: 8, disagreement_every: 16, expert_episodes: 1, ..Self::default() }
    }

    /// The camera learner (Pan et al.'s cheap sensor): `track=circuit,obs=camera,speed=6` (a
    /// 32×32 road image plus speeds) and the CNN of [`PolicyClass::camera_cnn`]; the rest as the
    /// default.
    pub fn camera() -> Self {
        Self::default().with_env_kwargs("track=circuit,obs=camera,speed=6").expect("valid kwargs")
    }

    /// These `Racing-v0` kwargs and the learner that fits their observation: for `obs=camera` and
    /// `obs=camera_fwd` the CNN of [`PolicyClass::image_cnn`] on the image's shape (an MLP on
    /// 1,024+ raw pixels is not the learner of the lecture's example), or, when `bc.policy` is
    /// already a CNN, that CNN with its image shape set to the observation's; the lidar and state
    /// observations keep `bc.policy`.
    pub fn with_env_kwargs(mut self, kwargs: &str) -> Result<Self, ExperimentError> {
        // Merged with the config's own kwargs: `obs=state` keeps the default track and speed.
        let base: EnvKwargs = self.env_kwargs.parse()?;
        let kw = base.merged(&kwargs.parse()?);
        let env_cfg = crate::envs::racing::RacingConfig::from_kwargs(&kw)?;
        use crate::envs::racing::ObsKind;
        let shape = match env_cfg.obs {
            ObsKind::Camera => Some([1, env_cfg.camera, env_cfg.camera]),
            ObsKind::CameraFwd => Some([1, env_cfg.camera_fwd.height_px, env_cfg.camera_fwd.width]),
            ObsKind::Lidar | ObsKind::State => None,
        };
        if let Some(shape) = shape {
            match &mut self.bc.policy {
                PolicyClass::Cnn { image, .. } => *image = shape,
                other => *other = PolicyClass::image_cnn(shape),
            }
        }
        self.env_kwargs = kw.to_string();
        Ok(self)
    }

    /// Reject settings out of range.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let bad = |m: String| Err(ExperimentError::Config(m));
        if self.seeds == 0
            || self.rounds == 0
            || self.labels_per_round == 0
            || self.eval_episodes == 0
            || self.expert_episodes == 0
        {
            return bad(
                "seeds, rounds, labels_per_round, eval_episodes and expert_episodes must be at least 1"
                    .into(),
            );
        }
        if !(0.0..=1.0).contains(&self.beta0) {
            return bad(format!("beta0 must be in [0, 1], got {}", self.beta0));
        }
        if !(self.safety_offset > 0.0 && self.safety_offset <= 1.0) {
            return bad(format!("safety_offset must be in (0, 1], got {}", self.safety_offset));
        }
        if self.eval_laps == 0 || self.expert_samples == 0 {
            return bad("eval_laps and expert_samples must be at least 1".into());
        }
        self.bc.validate().map_err(|e| ExperimentError::Config(format!("bc: {e}")))?;
        // The env the kwargs make and a learner of the configured class on its spaces: a bad kwarg
        // or a network too large is refused here, before any run folder or expert exists.
        let kw: EnvKwargs = self.env_kwargs.parse()?;
        let env = env_for(&kw)?;
        let spec = env.spec();
        crate::policy::LearnedPolicy::new_with_init(
            self.bc.policy.clone(),
            self.bc.loss_for(&spec.action_space),
            &spec.observation_space,
            &spec.action_space,
            self.bc.init,
            &mut split(0, "racing/validate"),
        )
        .map_err(|e| ExperimentError::Config(format!("bc.policy: {e}")))?;
        Ok(())
    }
}

/// What the report episodes of one policy measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveStats {
    /// Mean over episodes of the fraction of the first lap driven before a crash (≤ 1).
    pub completion: f64,
    /// Crashes over laps driven (distance / track length).
    pub crashes_per_lap: f64,
    /// Crashes per km driven.
    pub crashes_per_km: f64,
    /// Mean time of the first lap over the episodes that finished one (s; NaN: none did).
    pub lap_time: f64,
    /// Distance over time (m/s).
    pub mean_speed: f64,
    /// Crashes over the episodes.
    pub crashes: usize,
    /// Distance driven (m).
    pub distance: f64,
    /// Mean |a − a*| over the controls on the learner's states (NaN: not measured).
    pub disagreement: f64,
    /// Cones reached (`obstacles=`): passed (arc length beyond the cone's plus the hit radius)
    /// or hit. 0 without cones.
    #[serde(default)]
    pub cones_reached: usize,
    /// Crashes that were cones.
    #[serde(default)]
    pub cone_hits: usize,
    /// Middle-lane cones passed (not hit).
    #[serde(default)]
    pub middle_passed: usize,
    /// Middle-lane cones passed on the left.
    #[serde(default)]
    pub middle_left: usize,
}

/// One learner in one round of one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundStats {
    /// Round (0-based).
    pub round: usize,
    /// β of the round (DAgger; 1 for BC).
    pub beta: f64,
    /// Labels the learner was trained on.
    pub labels: usize,
    /// Crashes the safety check counted in the round's training rollout (DAgger; 0 for BC).
    pub training_crashes: usize,
    /// The report episodes.
    pub drive: DriveStats,
}

/// A path of a report episode, for the pictures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Positions (m), one per control step.
    pub xy: Vec<[f64; 2]>,
    /// Heading (rad), one per control step (what a camera frame is rendered from).
    #[serde(default)]
    pub yaw: Vec<f64>,
    /// Where it crashed, if it did.
    pub crash: Option<[f64; 2]>,
}

/// One seed's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeedResult {
    /// The run seed.
    pub seed: u64,
    /// BC per round.
    pub bc: Vec<RoundStats>,
    /// DAgger per round.
    pub dagger: Vec<RoundStats>,
    /// The expert's own report episodes (if `expert_row`).
    pub expert: Option<DriveStats>,
    /// First report episode of BC, DAgger (last round) and the expert.
    pub paths: [Path; 3],
    /// Mean seconds per expert label.
    pub expert_secs_per_label: f64,
}

/// Mean ± std over seeds of one metric of one learner per round.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `bc`, `dagger` or `expert`.
    pub learner: String,
    /// Round.
    pub round: usize,
    /// Labels.
    pub labels: usize,
    /// (mean, std) of completion.
    pub completion: (f64, f64),
    /// (mean, std) of crashes per lap.
    pub crashes_per_lap: (f64, f64),
    /// (mean, std) of crashes per km.
    pub crashes_per_km: (f64, f64),
    /// (mean, std) of lap time over the seeds with one (NaN: none).
    pub lap_time: (f64, f64),
    /// (mean, std) of mean speed.
    pub mean_speed: (f64, f64),
    /// (mean, std) of disagreement.
    pub disagreement: (f64, f64),
}

/// The whole experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RacingResult {
    /// The config that ran.
    pub config: RacingConfig,
    /// Per seed.
    pub seeds: Vec<SeedResult>,
    /// Per learner and round over seeds (BC rounds, DAgger rounds, then the expert).
    pub summary: Vec<Summary>,
    /// Track centreline and its left and right edges (m), for the pictures.
    pub track: [Vec<[f64; 2]>; 3],
    /// Track length (m).
    pub track_length: f64,
}

impl RacingResult {
    /// The summary row of `learner` in `round` (the expert has one row, round = last).
    pub fn row(&self, learner: &str, round: usize) -> Option<&Summary> {
        self.summary.iter().find(|s| s.learner == learner && s.round == round)
    }
    /// Mean crashes per lap of `learner` in the last round.
    pub fn last_crashes_per_lap(&self, learner: &str) -> f64 {
        self.row(learner, self.config.rounds - 1).map_or(f64::NAN, |s| s.crashes_per_lap.0)
    }
}

fn env_for(kw: &EnvKwargs) -> Result<Box<dyn Simulator>, ExperimentError> {
    Ok(crate::envs::make_with(crate::envs::racing::ID, kw)?)
}

fn info(env: &dyn Simulator) -> RaceInfo {
    racing_env(env).expect("Racing-v0").info()
}

/// Normalised offset |offset| / half-width on the side the car is.
fn norm_offset(env: &dyn Simulator) -> f64 {
    let r = racing_env(env).expect("Racing-v0");
    let i = r.info();
    let p = r.track().project_global(i.x, i.y);
    p.normalised_offset().abs()
}

fn label(
    expert: &mut dyn Expert,
    env: &dyn Simulator,
    obs: &[f32],
    rng: &mut Rng,
) -> Result<Action, ExperimentError> {
    expert.label(env, obs, rng).map_err(|e| ExperimentError::Dagger(e.to_string()))
}

/// Distance (m) an episode counts at least (see `drive`).
const MIN_DISTANCE: f64 = 1.0;

/// Disagreement of one state: mean |a − a*| over the controls (normalised units, 0..2) for
/// continuous actions, 0/1 for discrete ones.
fn differs(a: &Action, b: &Action) -> f64 {
    match (a, b) {
        (Action::Continuous(x), Action::Continuous(y)) => {
            x.iter().zip(y).map(|(p, q)| (p - q).abs() as f64).sum::<f64>() / x.len().max(1) as f64
        }
        _ => (a != b) as u8 as f64,
    }
}

/// A policy the report loop drives: the learner (mode) or the expert.
enum Driver<'a> {
    Learner(&'a mut LearnedPolicy),
    Expert,
}

/// Report episodes of one driver: the stats, and the first episode's path.
#[allow(clippy::too_many_arguments)]
fn drive(
    cfg: &RacingConfig,
    env: &mut dyn Simulator,
    expert: &mut dyn Expert,
    mut driver: Driver<'_>,
    episodes: usize,
    seeds: &EpisodeSeeds,
    rng: &mut Rng,
    measure_disagreement: bool,
    secs: &mut (f64, usize),
) -> Result<(DriveStats, Path), ExperimentError> {
    let length = racing_env(env).expect("Racing-v0").track().length();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let (mut completion, mut crashes, mut distance, mut time) = (0.0, 0usize, 0.0, 0.0);
    let (mut lap_times, mut n_lab, mut n_diff) = (Vec::new(), 0usize, 0.0f64);
    let mut path = Path::default();
    let (mut reached, mut hits, mut mid, mut mid_left) = (0usize, 0usize, 0usize, 0usize);
    let mut cones = Vec::new();
    for k in 0..episodes {
        let seed =
            seeds.seed(Purpose::Report, k as u64).map_err(|e| ExperimentError::Config(e.to_string()))?;
        env.reset(Some(seed), &mut obs)?;
        expert.reset();
        // Each cone's next pass point (arc length travelled; a lap later once passed).
        let r = racing_env(env).expect("Racing-v0");
        let hit_r = r.hit_radius();
        cones.clear();
        cones.extend(r.obstacles().iter().map(|c| (c.s + hit_r, c.lane)));
        let mut first_lap: Option<f64> = None;
        let mut t = 0usize;
        loop {
            let a = match &mut driver {
                Driver::Learner(p) => {
                    let a = p.act_mode(&obs);
                    if measure_disagreement
                        && k == 0
                        && cfg.disagreement_every > 0
                        && t % cfg.disagreement_every == 0
                    {
                        let t0 = std::time::Instant::now();
                        let star = label(expert, &*env, &obs, rng)?;
                        secs.0 += t0.elapsed().as_secs_f64();
                        secs.1 += 1;
                        n_lab += 1;
                        n_diff += differs(&a, &star);
                    }
                    a
                }
                Driver::Expert => {
                    let t0 = std::time::Instant::now();
                    let a = label(expert, &*env, &obs, rng)?;
                    secs.0 += t0.elapsed().as_secs_f64();
                    secs.1 += 1;
                    a
                }
            };
            let step = env.step(&a, &mut obs)?;
            t += 1;
            let i = info(&*env);
            for (next, lane) in cones.iter_mut() {
                if i.progress >= *next && !i.hit_obstacle {
                    *next += length;
                    reached += 1;
                    if *lane == 0 {
                        mid += 1;
                        mid_left += (i.offset > 0.0) as usize;
                    }
                }
            }
            if i.hit_obstacle {
                hits += 1;
                reached += 1;
            }
            if k == 0 {
                path.xy.push([i.x, i.y]);
                path.yaw.push(racing_env(&*env).expect("Racing-v0").car().yaw);
            }
            if i.lap >= 1 && first_lap.is_none() {
                first_lap = Some(i.last_lap_time.unwrap_or(i.time));
            }
            let finished = i.lap >= cfg.eval_laps;
            if step.done() || finished {
                if i.crashed {
                    crashes += 1;
                    if k == 0 {
                        path.crash = Some([i.x, i.y]);
                    }
                }
                completion += (i.progress.max(0.0) / length).min(1.0);
                // A crash within the first metre counts as one metre driven, so that crashes
                // per lap stay finite (at most one per metre) for a learner that crashes at once.
                distance += i.progress.max(MIN_DISTANCE);
                time += i.time;
                lap_times.extend(first_lap);
                break;
            }
        }
    }
    let n = episodes as f64;
    let laps = distance / length;
    let stats = DriveStats {
        completion: completion / n,
        crashes_per_lap: crashes as f64 / laps.max(1e-9),
        crashes_per_km: crashes as f64 / (distance / 1000.0).max(1e-9),
        lap_time: if lap_times.is_empty() {
            f64::NAN
        } else {
            lap_times.iter().sum::<f64>() / lap_times.len() as f64
        },
        mean_speed: distance / time.max(1e-9),
        crashes,
        distance,
        disagreement: if n_lab == 0 { f64::NAN } else { n_diff / n_lab as f64 },
        cones_reached: reached,
        cone_hits: hits,
        middle_passed: mid,
        middle_left: mid_left,
    };
    Ok((stats, path))
}

fn fit(
    cfg: &RacingConfig,
    demos: &Demos,
    seed: u64,
    round: usize,
    who: &str,
    previous: Option<&LearnedPolicy>,
) -> Result<LearnedPolicy, ExperimentError> {
    let mut rng = split(seed, &format!("racing/{who}/fit/{round}"));
    let init = previous.filter(|_| cfg.warm_start).cloned();
    let (p, _) = bc::train(&cfg.bc, demos, init, &mut rng, |_| {})
        .map_err(|e| ExperimentError::Dagger(format!("{who} round {round}: {e}")))?;
    Ok(p)
}

fn prefix(demos: &Demos, n: usize) -> Result<Demos, ExperimentError> {
    let n = n.min(demos.len());
    let d = demos.obs().len() / demos.len().max(1);
    let idx: Vec<usize> = (0..n).collect();
    Demos::from_arrays(
        demos.observation_space(),
        demos.action_space(),
        demos.obs()[..n * d].to_vec(),
        demos.labels().select(&idx),
    )
    .map_err(|e| ExperimentError::Dagger(e.to_string()))
}

/// One seed of the comparison. `progress(done, total)` counts rounds.
pub fn run_seed(
    cfg: &RacingConfig,
    seed: u64,
    mut progress: impl FnMut(&str, &RoundStats, &RoundStats),
) -> Result<SeedResult, ExperimentError> {
    cfg.validate()?;
    let kw: EnvKwargs = cfg.env_kwargs.parse()?;
    let mut env = env_for(&kw)?;
    let expert_cfg = RacingMppiConfig {
        samples: cfg.expert_samples,
        smooth: cfg.expert_smooth,
        ..RacingMppiConfig::default()
    };
    let mut expert = RacingMppiExpert::new(expert_cfg.clone(), &*env)
        .map_err(|e| ExperimentError::Dagger(e.to_string()))?;
    let seeds = EpisodeSeeds::new(seed).map_err(|e| ExperimentError::Config(e.to_string()))?;
    let budget = cfg.rounds * cfg.labels_per_round;
    let mut secs = (0.0f64, 0usize);
    let mut label_rng = split(seed, "racing/expert");
    let mut train_k = 0u64;
    let next_train_seed = |k: &mut u64| {
        let s = seeds.seed(Purpose::Train, *k);
        *k += 1;
        s.map_err(|e| ExperimentError::Config(e.to_string()))
    };

    // BC's data: the expert driving alone, `budget` labels (episodes restart at a crash or limit).
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let mut expert_demos = Demos::for_spec(env.spec());
    while expert_demos.len() < budget {
        env.reset(Some(next_train_seed(&mut train_k)?), &mut obs)?;
        expert.reset();
        while expert_demos.len() < budget {
            let t0 = std::time::Instant::now();
            let a = label(&mut expert, &*env, &obs, &mut label_rng)?;
            secs.0 += t0.elapsed().as_secs_f64();
            secs.1 += 1;
            expert_demos.push(&obs, &a).map_err(|e| ExperimentError::Dagger(e.to_string()))?;
            if env.step(&a, &mut obs)?.done() {
                break;
            }
        }
    }

    let mut bc_rows = Vec::new();
    let mut dagger_rows = Vec::new();
    let mut data = prefix(&expert_demos, cfg.labels_per_round)?;
    let mut mix_rng = split(seed, "racing/dagger/mixture");
    let mut eval_rng = split(seed, "racing/report");
    let mut paths = [Path::default(), Path::default(), Path::default()];
    let mut dagger_pi = fit(cfg, &data, seed, 0, "dagger", None)?;
    let mut bc_prev = dagger_pi.clone();
    let mut expert_stats = None;
    // DAgger's training rollouts are one driving session that carries on across rounds, with its
    // own env and expert (the report episodes reset `env`): round i's labels continue from where
    // round i − 1 stopped, as the car in Pan et al. keeps lapping while the policy is updated.
    // Restarting at the line each round labelled only the first half-lap (200 labels are 10 s,
    // a circuit lap about 19 s), while BC's expert laps cover the whole track.
    let mut roll_env = env_for(&kw)?;
    let mut roll_expert =
        RacingMppiExpert::new(expert_cfg, &*roll_env).map_err(|e| ExperimentError::Dagger(e.to_string()))?;
    let mut roll_obs = vec![0.0f32; obs.len()];
    let mut started = false;
    for round in 0..cfg.rounds {
        let beta = cfg.beta0.powi(round as i32);
        let mut training_crashes = 0;
        if round > 0 {
            // One rollout of the mixture, every state labelled; the safety check stops it.
            let target = data.len() + cfg.labels_per_round;
            while data.len() < target {
                if !started {
                    roll_env.reset(Some(next_train_seed(&mut train_k)?), &mut roll_obs)?;
                    roll_expert.reset();
                    started = true;
                }
                let t0 = std::time::Instant::now();
                let star = label(&mut roll_expert, &*roll_env, &roll_obs, &mut label_rng)?;
                secs.0 += t0.elapsed().as_secs_f64();
                secs.1 += 1;
                // Ross 2011 Alg. 3.1: D_i = {(s, π*(s))} on the states π_i = β_i π* + (1 − β_i) π̂_i visits.
                data.push(&roll_obs, &star).map_err(|e| ExperimentError::Dagger(e.to_string()))?;
                let a = if mix_rng.random::<f64>() < beta { star } else { dagger_pi.act_mode(&roll_obs) };
                let step = roll_env.step(&a, &mut roll_obs)?;
                let unsafe_now = norm_offset(&*roll_env) >= cfg.safety_offset;
                if unsafe_now || info(&*roll_env).crashed {
                    training_crashes += 1;
                    started = false;
                } else if step.done() {
                    started = false;
                }
            }
            dagger_pi = fit(cfg, &data, seed, round, "dagger", Some(&dagger_pi))?;
        }
        let labels = data.len();
        let mut bc_pi = if round == 0 {
            dagger_pi.clone()
        } else {
            fit(cfg, &prefix(&expert_demos, labels)?, seed, round, "bc", Some(&bc_prev))?
        };
        bc_prev = bc_pi.clone();
        let (bc_drive, bc_path) = drive(
            cfg,
            &mut *env,
            &mut expert,
            Driver::Learner(&mut bc_pi),
            cfg.eval_episodes,
            &seeds,
            &mut eval_rng,
            true,
            &mut secs,
        )?;
        let (dg_drive, dg_path) = if round == 0 {
            (bc_drive.clone(), bc_path.clone())
        } else {
            drive(
                cfg,
                &mut *env,
                &mut expert,
                Driver::Learner(&mut dagger_pi),
                cfg.eval_episodes,
                &seeds,
                &mut eval_rng,
                true,
                &mut secs,
            )?
        };
        let bc_row = RoundStats { round, beta: 1.0, labels, training_crashes: 0, drive: bc_drive };
        let dg_row = RoundStats { round, beta, labels, training_crashes, drive: dg_drive };
        progress("round", &bc_row, &dg_row);
        bc_rows.push(bc_row);
        dagger_rows.push(dg_row);
        if round + 1 == cfg.rounds {
            paths[0] = bc_path;
            paths[1] = dg_path;
            if cfg.expert_row {
                let (e, p) = drive(
                    cfg,
                    &mut *env,
                    &mut expert,
                    Driver::Expert,
                    cfg.expert_episodes,
                    &seeds,
                    &mut eval_rng,
                    false,
                    &mut secs,
                )?;
                expert_stats = Some(e);
                paths[2] = p;
            }
        }
    }
    Ok(SeedResult {
        seed,
        bc: bc_rows,
        dagger: dagger_rows,
        expert: expert_stats,
        paths,
        expert_secs_per_label: secs.0 / secs.1.max(1) as f64,
    })
}

fn summarise(learner: &str, round: usize, labels: usize, rows: &[&DriveStats]) -> Summary {
    let ms = |f: &dyn Fn(&DriveStats) -> f64| {
        let xs: Vec<f64> = rows.iter().map(|r| f(r)).filter(|x| !x.is_nan()).collect();
        mean_std(&xs)
    };
    Summary {
        learner: learner.into(),
        round,
        labels,
        completion: ms(&|d: &DriveStats| d.completion),
        crashes_per_lap: ms(&|d: &DriveStats| d.crashes_per_lap),
        crashes_per_km: ms(&|d: &DriveStats| d.crashes_per_km),
        lap_time: ms(&|d: &DriveStats| d.lap_time),
        mean_speed: ms(&|d: &DriveStats| d.mean_speed),
        disagreement: ms(&|d: &DriveStats| d.disagreement),
    }
}

/// The comparison over `cfg.seeds` seeds. `on_round(seed, bc, dagger)` after each round.
pub fn run(
    cfg: &RacingConfig,
    mut on_round: impl FnMut(u64, &RoundStats, &RoundStats),
) -> Result<RacingResult, ExperimentError> {
    cfg.validate()?;
    // Seeds one after the other: the expert's MPPI already spreads each label over the cores
    // (running the seeds in parallel as well took the demo from 113-120 s to 121 s on 2 cores).
    let mut seeds = Vec::new();
    for k in 0..cfg.seeds {
        let seed = cfg.seed + k as u64;
        seeds.push(run_seed(cfg, seed, |_, b, d| on_round(seed, b, d))?);
    }
    let mut summary = Vec::new();
    for (name, pick) in [("bc", 0), ("dagger", 1)] {
        for round in 0..cfg.rounds {
            let rows: Vec<&DriveStats> = seeds
                .iter()
                .map(|s| if pick == 0 { &s.bc[round].drive } else { &s.dagger[round].drive })
                .collect();
            summary.push(summarise(name, round, seeds[0].bc[round].labels, &rows));
        }
    }
    let ex: Vec<&DriveStats> = seeds.iter().filter_map(|s| s.expert.as_ref()).collect();
    if !ex.is_empty() {
        summary.push(summarise("expert", cfg.rounds - 1, 0, &ex));
    }
    let env = env_for(&cfg.env_kwargs.parse()?)?;
    let track = racing_env(&*env).expect("Racing-v0").track().clone();
    let (mut c, mut l, mut r) = (Vec::new(), Vec::new(), Vec::new());
    let n = (track.length() / 0.2).ceil() as usize;
    for k in 0..=n {
        let s = track.length() * k as f64 / n as f64;
        let ([x, y], h) = track.at(s);
        let p = track.project_global(x, y);
        let (nx, ny) = (-h.sin(), h.cos());
        c.push([x, y]);
        l.push([x + nx * p.w_left, y + ny * p.w_left]);
        r.push([x - nx * p.w_right, y - ny * p.w_right]);
    }
    Ok(RacingResult { config: cfg.clone(), seeds, summary, track: [c, l, r], track_length: track.length() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_kwargs_merge_with_the_defaults_and_bad_learners_are_refused_up_front() {
        // `obs=state` changes the observation only: the default track and speed stay (issue 26).
        let cfg = RacingConfig::default().with_env_kwargs("obs=state").unwrap();
        assert_eq!(cfg.env_kwargs, "track=circuit,obs=state,speed=6");
        assert_eq!(RacingConfig::camera().env_kwargs, "track=circuit,obs=camera,speed=6");
        cfg.validate().unwrap();
        // A learner too large for the stack is a config error before anything runs.
        let mut big = RacingConfig::default();
        big.bc.policy = PolicyClass::Mlp { hidden: vec![100_000_000] };
        let e = big.validate().unwrap_err().to_string();
        assert!(e.contains("bc.policy") && e.contains("at most 50,000,000 parameters"), "{e}");
        let bad = RacingConfig { env_kwargs: "track=circuit,scale=2".into(), ..RacingConfig::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("scale applies to a .csv track"));
    }

    /// The demo preset and the tests turn the disagreement labels down or off: what the learners
    /// do must not depend on them. A small run (1 seed, 2 rounds of 60 labels, 100 MPPI samples,
    /// 3 report episodes of a lap) with disagreement on every state and off gives the same rows
    /// but for the disagreement column.
    #[test]
    fn the_learners_numbers_do_not_depend_on_the_disagreement_labels() {
        let small = RacingConfig {
            seeds: 1,
            rounds: 2,
            labels_per_round: 60,
            eval_episodes: 3,
            eval_laps: 1,
            expert_samples: 100,
            expert_row: false,
            disagreement_every: 1,
            ..RacingConfig::default()
        };
        let on = run(&small, |_, _, _| {}).unwrap();
        let off = run(&RacingConfig { disagreement_every: 0, ..small.clone() }, |_, _, _| {}).unwrap();
        let (a, b) = (&on.seeds[0], &off.seeds[0]);
        for (x, y) in a.bc.iter().chain(&a.dagger).zip(b.bc.iter().chain(&b.dagger)) {
            assert!(x.drive.disagreement.is_finite() && y.drive.disagreement.is_nan());
            // Debug strings, so that a NaN lap time (no lap finished) compares equal.
            let same = |d: &DriveStats| format!("{:?}", DriveStats { disagreement: 0.0, ..d.clone() });
            assert_eq!(same(&x.drive), same(&y.drive), "round {}", x.round);
            assert_eq!((x.labels, x.training_crashes), (y.labels, y.training_crashes));
        }
    }
}
