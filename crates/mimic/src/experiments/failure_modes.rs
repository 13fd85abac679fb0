//! When imitation fails (issue 13 §1, §2, §5): multimodal and non-Markovian experts, and gated
//! DAgger against plain DAgger.
//!
//! Three parts, each over `seeds` (mean ± std over seeds in the CLI's tables):
//! 1. **Heads on a multimodal expert** ([`run_heads`]). On `Obstacle2D-v0` (the expert passes the
//!    obstacle left or right, 50/50) BC with three heads on the same demonstrations: Gaussian/MSE
//!    (today's continuous BC: the mean of the two sides, i.e. straight into the obstacle), a
//!    Gaussian mixture of `obstacle_mixture_k` components (NLL; acting by the component mean of highest mixture density, [`crate::policy::mixture::mode`]) and a
//!    categorical head over a grid of `grid` steering values ([`Discretized`]; labels snapped to
//!    the nearest grid point). Measured on report episodes: collision rate, goal rate, return and
//!    the share of passes on the left (the expert's is 0.5). On `MultiRoute-v0` the same heads,
//!    the mixture and the categorical head *sampled* (the MSE head at its mean): the share of each
//!    route against the expert's 0.3 / 0.4 / 0.3.
//! 2. **History on a non-Markovian expert** ([`run_history`]). On `Cue-v0` BC (MSE head) on a
//!    [`FrameStack`] of `k` observations for each `k` of `history`: with `k ≤ 4` the cue has left
//!    the window when the expert turns and the learner ends between the goals; from `k = 5` on it
//!    sees the cue. Beside them a recurrent learner ([`crate::algos::bc_recurrent`], a GRU that sees
//!    one observation per step and carries its memory), on the same demonstrations.
//! 3. **Gated DAgger** ([`run_gated`]). On `Obstacle2DGap-v0` (a deterministic expert; MSE head)
//!    plain DAgger ([`DaggerTrainer`], β = 0: the learner acts every round, every visited state is
//!    labelled) against [`GatedDagger`] (novelty and safety gates), from the same
//!    demonstrations and with the same rounds × episodes: labels requested, control switches,
//!    crashes during training, the final return on report episodes, and labels against return per
//!    round.
//!
//! 4. **Weaving on the race track** ([`run_weaving`]). `Racing-v0` with cones in random lanes
//!    (`obstacles=`, the weaving task of HG-DAgger, Kelly et al. 2019) and the privileged MPPI
//!    expert (`mppi-race`), which passes a cone in the middle lane on whichever side its sampled
//!    plans find first: BC on its laps with the same three heads (the categorical one over a grid
//!    of steering × throttle), measured per cone reached: hits, and the share of middle-lane cones
//!    passed on the left.
//!
//! The experts of parts 1–3 are the envs' scripted ones ([`crate::envs::failure::scripted_action`]), reading the
//! privileged state, as [`ScriptedExpert`]. Episode seeds follow [`crate::seeds`]: demonstrations
//! and rollouts are training episodes, the per-round evaluations selection episodes, every
//! reported number comes from report episodes.

use serde::{Deserialize, Serialize};

use super::ExperimentError;
use crate::algos::bc::{self, BcConfig, Demos};
use crate::algos::bc_recurrent::{self, RecurrentBcConfig};
use crate::algos::dagger::{collect_demos, BetaSchedule, DaggerConfig, DaggerTrainer};
use crate::algos::gated_dagger::{GatedConfig, GatedDagger};
use crate::policy::{Labels, LearnedPolicy, Loss};
use crate::env::{Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Step};
use crate::envs::failure::{self, cue, multi_route, obstacle, ActionGrid, Discretized, FrameStack};
use crate::experts::{Expert, ExpertError};
use crate::env::Policy;
use crate::rng::{split, Rng};
use crate::seeds::{EpisodeSeeds, Purpose};

/// The scripted, privileged expert of a failure env (also through [`FrameStack`]), optionally
/// snapped to an [`ActionGrid`] (for a [`Discretized`] env).
pub struct ScriptedExpert {
    id: String,
    grid: Option<ActionGrid>,
}

impl ScriptedExpert {
    /// The expert of `env`'s id (an error for other envs).
    pub fn new(spec: &EnvSpec) -> Result<Self, ExpertError> {
        let rng = &mut split(0, "probe");
        let probe = vec![0.0; failure::MAX_STATE];
        if failure::scripted_action(&spec.id, &probe, rng).is_none() {
            return Err(ExpertError::Unfit {
                expert: "scripted".into(),
                env: spec.id.clone(),
                why: "only the failure envs have a scripted privileged expert".into(),
            });
        }
        Ok(Self { id: spec.id.clone(), grid: None })
    }
    /// Answer with the nearest point of `grid` (its index).
    pub fn on_grid(mut self, grid: ActionGrid) -> Self {
        self.grid = Some(grid);
        self
    }
}

impl Expert for ScriptedExpert {
    fn label(&mut self, sim: &dyn Simulator, _obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError> {
        let a = failure::scripted_action(&self.id, sim.state(), rng).expect("checked in new");
        Ok(match &self.grid {
            Some(g) => Action::Discrete(g.nearest(&a)),
            None => Action::Continuous(a),
        })
    }
    fn name(&self) -> String {
        format!("scripted:{}", self.id)
    }
}

/// Settings of the failure-modes experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FailureModesConfig {
    /// Run seeds. Default 0..5.
    pub seeds: Vec<u64>,
    /// Expert demonstration episodes for BC (parts 1 and 2). Default 40.
    pub demo_episodes: usize,
    /// Report episodes per learner. Default 100.
    pub report_episodes: usize,
    /// BC settings of every head (the loss is set per head). Default: MLP 64×64, 200 epochs,
    /// lr 3e-3, batch 64, patience 30.
    pub bc: BcConfig,
    /// Components of the mixture head on `MultiRoute-v0` (three routes). Default 3.
    pub mixture_k: usize,
    /// Components of the mixture head on `Obstacle2D-v0` (two sides). Default 2 (one per side;
    /// with the bounded σ of [`crate::policy::mixture`] K = 3 passes as well).
    pub obstacle_mixture_k: usize,
    /// Grid values per action coordinate of the categorical head. Default 5 ({−1, −½, 0, ½, 1}).
    pub grid: usize,
    /// Frame-stack lengths of part 2. Default [1, 2, 4, 5, 8].
    pub history: Vec<usize>,
    /// The recurrent learner of part 2 (a GRU on single observations). Default
    /// [`RecurrentBcConfig::default`]: 32 units, 200 epochs, 8 episodes per step, lr 3e-3.
    pub gru: RecurrentBcConfig,
    /// Episodes whose paths are recorded for the obstacle plot (seed 0 of `seeds`). Default 10.
    pub path_episodes: usize,
    /// Gated DAgger (part 3); its `rounds`, `episodes_per_round`, `demo_episodes` and `bc` also
    /// set plain DAgger's. Default [`GatedConfig::default`] with 8 rounds.
    pub gated: GatedConfig,
    /// Run parts 1, 2, 3. Default all true.
    pub parts: [bool; 3],
    /// Part 4, weaving on the race track; `None` skips it. Default `None` (it takes about two
    /// minutes a seed on 2 cores: the MPPI expert labels every state; `mimic experiment
    /// failure-modes --weaving` runs it with [`WeavingConfig::default`]).
    pub weaving: Option<WeavingConfig>,
}

/// Settings of part 4 (weaving between cones on `Racing-v0`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WeavingConfig {
    /// The racing comparison run per head (its `seeds` and `seed` are replaced by the
    /// experiment's). Default: [`super::racing::RacingConfig::default`] on
    /// `track=oval,obstacles=6,speed=4` (the 38 m oval with six cones, where the expert laps
    /// every time; middle-lane cones in a probe: 4 passed left, 2 right) with 8 rounds.
    pub racing: super::racing::RacingConfig,
    /// Mixture components. Default 2 (the two sides of a cone).
    pub mixture_k: usize,
}

impl Default for WeavingConfig {
    fn default() -> Self {
        let racing = super::racing::RacingConfig {
            env_kwargs: "track=oval,obstacles=6,speed=4".into(),
            rounds: 8,
            ..Default::default()
        };
        Self { racing, mixture_k: 2 }
    }
}

/// One head and learner on one seed of part 4 (the last round of the racing comparison).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeavingRun {
    /// `mse`, `mixture` or `categorical`.
    pub head: String,
    /// `bc`, `dagger` or `expert`.
    pub learner: String,
    /// Run seed.
    pub seed: u64,
    /// Labels trained on.
    pub labels: usize,
    /// Fraction of the first lap driven before a crash.
    pub completion: f64,
    /// Crashes per lap driven.
    pub crashes_per_lap: f64,
    /// Cones reached (passed or hit).
    pub cones_reached: usize,
    /// Cones hit over cones reached.
    pub cone_hit_rate: f64,
    /// Middle-lane cones passed on the left over those passed (`None`: none passed).
    pub left_share: Option<f64>,
}

impl Default for FailureModesConfig {
    fn default() -> Self {
        let bc = BcConfig {
            policy: crate::policy::PolicyClass::Mlp { hidden: vec![64, 64] },
            epochs: 200,
            lr: 3e-3,
            batch_size: 64,
            patience: Some(30),
            ..BcConfig::default()
        };
        Self {
            seeds: (0..5).collect(),
            demo_episodes: 40,
            report_episodes: 100,
            bc: bc.clone(),
            mixture_k: 3,
            obstacle_mixture_k: 2,
            grid: 5,
            history: vec![1, 2, 4, 5, 8],
            gru: RecurrentBcConfig::default(),
            path_episodes: 10,
            // 300 epochs (early stopping ends sooner): the first rounds hold a few hundred pairs,
            // a few gradient steps per epoch.
            gated: GatedConfig { rounds: 8, bc: BcConfig { epochs: 300, ..bc }, ..GatedConfig::default() },
            parts: [true; 3],
            weaving: None,
        }
    }
}

impl FailureModesConfig {
    /// A reduced run for the fast tests.
    pub fn quick() -> Self {
        let d = Self::default();
        Self {
            seeds: vec![0, 1],
            demo_episodes: 20,
            report_episodes: 40,
            bc: BcConfig { epochs: 60, ..d.bc.clone() },
            history: vec![1, 5],
            gated: GatedConfig { rounds: 4, ensemble: 3, ..d.gated },
            ..d
        }
    }

    fn check(&self) -> Result<(), ExperimentError> {
        let bad = |m: String| Err(ExperimentError::Config(m));
        if self.seeds.is_empty() || self.demo_episodes == 0 || self.report_episodes == 0 {
            return bad("seeds, demo_episodes and report_episodes must be non-empty / at least 1".into());
        }
        if self.mixture_k == 0 || self.obstacle_mixture_k == 0 || self.grid < 2 || self.history.contains(&0) {
            return bad(format!(
                "mixture_k ≥ 1, grid ≥ 2 and history lengths ≥ 1 needed (got {}, {}, {:?})",
                self.mixture_k, self.grid, self.history
            ));
        }
        self.gru.validate().map_err(|e| ExperimentError::Config(e.to_string()))?;
        self.bc.validate().map_err(|e| ExperimentError::Config(e.to_string()))
    }
}

/// The heads of part 1.
pub const HEADS: [&str; 3] = ["mse", "mixture", "categorical"];

/// One head on one seed on `Obstacle2D-v0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadRun {
    /// `mse`, `mixture` or `categorical`.
    pub head: String,
    /// Run seed.
    pub seed: u64,
    /// Fraction of report episodes that hit the obstacle.
    pub collision_rate: f64,
    /// Fraction that reached the goal (return +1).
    pub goal_rate: f64,
    /// Mean return.
    pub mean_return: f64,
    /// Of the episodes that passed the obstacle, the fraction on the left (expert: 0.5).
    pub left_share: Option<f64>,
}

/// One head on one seed on `MultiRoute-v0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RouteRun {
    /// Head.
    pub head: String,
    /// Run seed.
    pub seed: u64,
    /// Share of report episodes per route (expert: 0.3 / 0.4 / 0.3).
    pub shares: [f64; 3],
    /// Fraction that reached the goal.
    pub goal_rate: f64,
}

/// A learner's path over the obstacle: `(x, y)` per step, and the obstacle's centre y.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Head (or `expert`).
    pub head: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// The obstacle's centre y.
    pub obstacle_y: f64,
}

/// One learner (a history length, or the GRU) on one seed on `Cue-v0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HistoryRun {
    /// `mlp` (BC's MLP on a frame stack of `k`) or `gru` (the recurrent learner, `k` = 1: it sees
    /// one observation per step).
    pub learner: String,
    /// Frames stacked.
    pub k: usize,
    /// Run seed.
    pub seed: u64,
    /// Mean return (+1 right goal, −1 wrong goal, 0 between).
    pub mean_return: f64,
    /// Fraction at the right goal.
    pub goal_rate: f64,
}

/// One method (plain or gated DAgger) on one seed on `Obstacle2DGap-v0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GateRun {
    /// `plain` or `gated`.
    pub method: String,
    /// Run seed.
    pub seed: u64,
    /// Expert labels, demonstrations included.
    pub labels: usize,
    /// Learner → expert control switches during training (plain DAgger with β = 0: none).
    pub switches: usize,
    /// Training episodes that crashed (collision or off the road).
    pub crashes: usize,
    /// Mean return of the final policy on report episodes.
    pub final_return: f64,
    /// Collision rate of the final policy on report episodes.
    pub final_collision_rate: f64,
    /// `(labels so far, selection-episode return)` after each round.
    pub curve: Vec<(usize, f64)>,
    /// The round (from 1) whose policy had the best selection return (ties to the later round),
    /// chosen on [`Purpose::Select`] episodes, the same rule for both methods.
    pub best_round: usize,
    /// Expert labels used up to `best_round`: what that return needed.
    pub best_labels: usize,
    /// Mean return of the `best_round` policy on report episodes.
    pub best_return: f64,
}

/// Everything the experiment measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailureModesResult {
    /// Part 1, Obstacle2D-v0.
    pub heads: Vec<HeadRun>,
    /// Part 1, MultiRoute-v0.
    pub routes: Vec<RouteRun>,
    /// Paths of the first seed (expert and each head).
    pub paths: Vec<Path>,
    /// Part 2.
    pub history: Vec<HistoryRun>,
    /// Part 3.
    pub gates: Vec<GateRun>,
    /// Part 4.
    #[serde(default)]
    pub weaving: Vec<WeavingRun>,
}

fn err<E: std::fmt::Display>(e: E) -> ExperimentError {
    ExperimentError::Dagger(e.to_string())
}

/// Roll out `policy` on report episodes `0..n` of `seeds`; per episode the return and the final
/// simulator state; `path` records the `(x, y)` of the first `paths` episodes.
fn rollouts(
    env: &mut dyn Simulator,
    policy: &mut dyn Policy,
    seeds: &EpisodeSeeds,
    n: usize,
    paths: usize,
    rng: &mut Rng,
) -> Result<(Vec<(f64, Vec<f64>)>, Vec<Path>), ExperimentError> {
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let cap = crate::eval::episode_step_cap(env.spec(), env.tabular());
    let (mut out, mut ps) = (Vec::with_capacity(n), Vec::new());
    for k in 0..n {
        env.reset(Some(seeds.seed(Purpose::Report, k as u64).map_err(err)?), &mut obs)?;
        policy.reset();
        let mut ret = 0.0;
        let mut pts = vec![(env.state()[0], env.state()[1])];
        for _ in 0..cap {
            let a = policy.act(&obs, rng);
            let s = env.step(&a, &mut obs)?;
            ret += s.reward;
            pts.push((env.state()[0], env.state()[1]));
            if s.done() {
                break;
            }
        }
        if k < paths {
            ps.push(Path {
                head: String::new(),
                points: pts,
                obstacle_y: env.state().get(2).copied().unwrap_or(0.0),
            });
        }
        out.push((ret, env.state().to_vec()));
    }
    Ok((out, ps))
}

/// BC with `loss` on `demos` (continuous) or on the demos snapped to `grid` (categorical).
fn train_head(
    cfg: &BcConfig,
    head: &str,
    k: usize,
    demos: &Demos,
    grid: &ActionGrid,
    rng: &mut Rng,
) -> Result<LearnedPolicy, ExperimentError> {
    let (cfg, demos) = match head {
        "mse" => (BcConfig { loss: Some(Loss::Mse), ..cfg.clone() }, demos.clone()),
        "mixture" => (BcConfig { loss: Some(Loss::GaussianMixture { k }), ..cfg.clone() }, demos.clone()),
        _ => {
            let Labels::Continuous { dim, values } = demos.labels() else {
                return Err(ExperimentError::Config("the categorical head needs continuous labels".into()));
            };
            let idx: Vec<usize> = values.chunks_exact(*dim).map(|a| grid.nearest(a)).collect();
            let d = Demos::from_arrays(
                demos.observation_space(),
                &crate::env::Space::discrete(grid.len()),
                demos.obs().to_vec(),
                Labels::Discrete(idx),
            )
            .map_err(err)?;
            (BcConfig { loss: Some(Loss::CrossEntropy), ..cfg.clone() }, d)
        }
    };
    Ok(bc::train(&cfg, &demos, None, rng, |_| {}).map_err(err)?.0)
}

fn demos_for(
    env: &mut dyn Simulator,
    n: usize,
    seeds: &EpisodeSeeds,
    rng: &mut Rng,
) -> Result<Demos, ExperimentError> {
    let mut expert = ScriptedExpert::new(env.spec()).map_err(err)?;
    Ok(collect_demos(env, &mut expert, n, seeds.first(Purpose::Train), None, rng).map_err(err)?.0)
}

/// Part 1: the three heads on Obstacle2D-v0 and MultiRoute-v0.
pub fn run_heads(
    cfg: &FailureModesConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(Vec<HeadRun>, Vec<RouteRun>, Vec<Path>), ExperimentError> {
    cfg.check()?;
    let (mut heads, mut routes, mut paths) = (Vec::new(), Vec::new(), Vec::new());
    let total = cfg.seeds.len() * 2;
    for (si, &seed) in cfg.seeds.iter().enumerate() {
        let seeds = EpisodeSeeds::new(seed).map_err(err)?;
        for (ei, id) in [obstacle::ID, multi_route::ID].into_iter().enumerate() {
            let mut env = crate::envs::make(id)?;
            let mut rng = split(seed, &format!("failure-modes/{id}"));
            let demos = demos_for(&mut *env, cfg.demo_episodes, &seeds, &mut rng)?;
            let grid = ActionGrid::for_space(&env.spec().action_space, cfg.grid)?;
            if si == 0 && ei == 0 {
                paths.extend(expert_paths(id, &seeds, cfg.path_episodes)?);
            }
            for head in HEADS {
                let k = if ei == 0 { cfg.obstacle_mixture_k } else { cfg.mixture_k };
                let mut pi = train_head(&cfg.bc, head, k, &demos, &grid, &mut rng)?;
                let stochastic = ei == 1 && head != "mse";
                pi.set_stochastic(stochastic);
                let mut eval_env: Box<dyn Simulator> = if head == "categorical" {
                    Box::new(Discretized::new(crate::envs::make(id)?, cfg.grid)?)
                } else {
                    crate::envs::make(id)?
                };
                let mut erng = split(seed, &format!("failure-modes/{id}/{head}/act"));
                let np = if si == 0 && ei == 0 { cfg.path_episodes } else { 0 };
                let (eps, ps) =
                    rollouts(&mut *eval_env, &mut pi, &seeds, cfg.report_episodes, np, &mut erng)?;
                let n = eps.len() as f64;
                let goal_rate = eps.iter().filter(|e| e.0 > 0.5).count() as f64 / n;
                if ei == 0 {
                    let collisions = eps.iter().filter(|e| obstacle::collided(&e.1)).count() as f64 / n;
                    let passed: Vec<i8> = eps.iter().filter_map(|e| obstacle::passed_side(&e.1)).collect();
                    let left = (!passed.is_empty())
                        .then(|| passed.iter().filter(|&&s| s > 0).count() as f64 / passed.len() as f64);
                    heads.push(HeadRun {
                        head: head.into(),
                        seed,
                        collision_rate: collisions,
                        goal_rate,
                        mean_return: eps.iter().map(|e| e.0).sum::<f64>() / n,
                        left_share: left,
                    });
                    paths.extend(ps.into_iter().map(|p| Path { head: head.into(), ..p }));
                } else {
                    let mut shares = [0.0; 3];
                    for e in &eps {
                        shares[multi_route::route_taken(&e.1)] += 1.0 / n;
                    }
                    routes.push(RouteRun { head: head.into(), seed, shares, goal_rate });
                }
            }
            progress(si * 2 + ei + 1, total);
        }
    }
    Ok((heads, routes, paths))
}

fn expert_paths(id: &str, seeds: &EpisodeSeeds, n: usize) -> Result<Vec<Path>, ExperimentError> {
    let mut env = crate::envs::make(id)?;
    let mut ex = ScriptedExpert::new(env.spec()).map_err(err)?;
    let mut rng = split(seeds.run_seed(), "failure-modes/expert-paths");
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let mut out = Vec::new();
    for k in 0..n {
        env.reset(Some(seeds.seed(Purpose::Report, k as u64).map_err(err)?), &mut obs)?;
        let mut pts = vec![(env.state()[0], env.state()[1])];
        loop {
            let a = ex.label(&*env, &obs, &mut rng).map_err(err)?;
            let s = env.step(&a, &mut obs)?;
            pts.push((env.state()[0], env.state()[1]));
            if s.done() {
                break;
            }
        }
        out.push(Path { head: "expert".into(), points: pts, obstacle_y: env.state()[2] });
    }
    Ok(out)
}

/// Part 2: BC on a frame stack of `k` observations of Cue-v0, for each `k`.
pub fn run_history(
    cfg: &FailureModesConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<HistoryRun>, ExperimentError> {
    cfg.check()?;
    let mut out = Vec::new();
    let total = cfg.seeds.len() * (cfg.history.len() + 1);
    for (si, &seed) in cfg.seeds.iter().enumerate() {
        let seeds = EpisodeSeeds::new(seed).map_err(err)?;
        for (ki, &k) in cfg.history.iter().enumerate() {
            let mut env = FrameStack::new(crate::envs::make(cue::ID)?, k)?;
            let mut rng = split(seed, &format!("failure-modes/cue/{k}"));
            let demos = demos_for(&mut env, cfg.demo_episodes, &seeds, &mut rng)?;
            let bc = BcConfig { loss: Some(Loss::Mse), ..cfg.bc.clone() };
            let (mut pi, _) = bc::train(&bc, &demos, None, &mut rng, |_| {}).map_err(err)?;
            let (eps, _) = rollouts(&mut env, &mut pi, &seeds, cfg.report_episodes, 0, &mut rng)?;
            let n = eps.len() as f64;
            out.push(HistoryRun {
                learner: "mlp".into(),
                k,
                seed,
                mean_return: eps.iter().map(|e| e.0).sum::<f64>() / n,
                goal_rate: eps.iter().filter(|e| e.0 > 0.5).count() as f64 / n,
            });
            progress(si * (cfg.history.len() + 1) + ki + 1, total);
        }
        // The recurrent learner on one observation per step, from as many demonstration episodes
        // (the same seeds; each episode kept whole for backpropagation through time).
        let mut env = crate::envs::make(cue::ID)?;
        let mut rng = split(seed, "failure-modes/cue/gru");
        let mut expert = ScriptedExpert::new(env.spec()).map_err(err)?;
        let first = seeds.first(Purpose::Train);
        let episodes = (0..cfg.demo_episodes as u64)
            .map(|e| Ok(collect_demos(&mut *env, &mut expert, 1, first + e, None, &mut rng).map_err(err)?.0))
            .collect::<Result<Vec<Demos>, ExperimentError>>()?;
        let (mut pi, _) = bc_recurrent::train(&cfg.gru, &episodes, &mut rng).map_err(err)?;
        let (eps, _) = rollouts(&mut *env, &mut pi, &seeds, cfg.report_episodes, 0, &mut rng)?;
        let n = eps.len() as f64;
        out.push(HistoryRun {
            learner: "gru".into(),
            k: 1,
            seed,
            mean_return: eps.iter().map(|e| e.0).sum::<f64>() / n,
            goal_rate: eps.iter().filter(|e| e.0 > 0.5).count() as f64 / n,
        });
        progress((si + 1) * (cfg.history.len() + 1), total);
    }
    Ok(out)
}

/// Counts the crashes (terminated with a negative reward) of training episodes (reset with a
/// [`Purpose::Train`] seed) of the env it wraps; passes everything through.
struct CrashCounter {
    inner: Box<dyn Simulator>,
    training: bool,
    crashes: usize,
}

impl Env for CrashCounter {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.training = seed.and_then(EpisodeSeeds::purpose_of) == Some(Purpose::Train);
        self.inner.reset(seed, obs)
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        let s = self.inner.step(action, obs)?;
        if self.training && s.terminated && s.reward < 0.0 {
            self.crashes += 1;
        }
        Ok(s)
    }
}

impl Simulator for CrashCounter {
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn snapshot(&self) -> Snapshot {
        self.inner.snapshot()
    }
    fn restore(&mut self, s: &Snapshot) -> Result<(), EnvError> {
        self.inner.restore(s)
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(CrashCounter {
            inner: self.inner.boxed_clone(),
            training: self.training,
            crashes: self.crashes,
        })
    }
}

fn collision_rate(
    env: &mut dyn Simulator,
    policy: &mut dyn Policy,
    seeds: &EpisodeSeeds,
    n: usize,
) -> Result<f64, ExperimentError> {
    let mut rng = split(seeds.run_seed(), "failure-modes/collisions");
    let (runs, _) = rollouts(env, policy, seeds, n, 0, &mut rng)?;
    Ok(runs.iter().filter(|e| obstacle::collided(&e.1)).count() as f64 / n as f64)
}

/// Part 3: plain DAgger against gated DAgger on Obstacle2DGap-v0.
pub fn run_gated(
    cfg: &FailureModesConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<GateRun>, ExperimentError> {
    cfg.check()?;
    let g = &cfg.gated;
    let mut out = Vec::new();
    let total = cfg.seeds.len() * 2;
    for (si, &seed) in cfg.seeds.iter().enumerate() {
        let seeds = EpisodeSeeds::new(seed).map_err(err)?;
        // Plain DAgger: the same demonstrations (training episodes 0..demo_episodes), then the
        // learner acts (β = 0) and every visited state is labelled.
        let mut env =
            CrashCounter { inner: crate::envs::make(obstacle::GAP_ID)?, training: false, crashes: 0 };
        let mut expert = ScriptedExpert::new(env.spec()).map_err(err)?;
        let mut rng = split(seed, "failure-modes/plain");
        let demos = collect_demos(
            &mut env,
            &mut expert,
            g.demo_episodes,
            seeds.first(Purpose::Train),
            None,
            &mut rng,
        )
        .map_err(err)?
        .0;
        let dcfg = DaggerConfig {
            rounds: g.rounds,
            beta: BetaSchedule::Constant { beta: 0.0 },
            min_episodes: g.episodes_per_round,
            min_steps: 0,
            warm_start: false,
            bc: g.bc.clone(),
            eval_episodes: g.eval_episodes,
            ..DaggerConfig::default()
        };
        let spec = env.spec().clone();
        let mut t = DaggerTrainer::new(dcfg, &spec, Some(&demos), seeds, &mut rng).map_err(err)?;
        t.skip_train_episodes(g.demo_episodes as u64).map_err(err)?;
        let mut curve = Vec::new();
        while let Some(r) = t.run_round(&mut env, &mut expert).map_err(err)? {
            curve.push((r.labels_used, r.eval_return.unwrap_or(f64::NAN)));
        }
        let crashes = env.crashes;
        let fr = t.final_report(&mut env, cfg.report_episodes).map_err(err)?;
        let best_labels = t
            .outcome()
            .reports
            .iter()
            .find(|r| r.round == fr.best_round)
            .map(|r| r.labels_used)
            .unwrap_or(t.labels_used());
        let mut last = t.outcome().last;
        let coll = collision_rate(&mut env, &mut last, &seeds, cfg.report_episodes)?;
        out.push(GateRun {
            method: "plain".into(),
            seed,
            labels: t.labels_used(),
            switches: 0,
            crashes,
            final_return: fr.last.mean_return().unwrap_or(f64::NAN),
            final_collision_rate: coll,
            curve,
            best_round: fr.best_round,
            best_labels,
            best_return: fr.best.mean_return().unwrap_or(f64::NAN),
        });
        progress(si * 2 + 1, total);

        let mut env = crate::envs::make(obstacle::GAP_ID)?;
        let mut rng = split(seed, "failure-modes/gated");
        let mut gd = GatedDagger::new(g.clone(), &mut *env, &mut expert, seeds, &mut rng).map_err(err)?;
        while gd.run_round(&mut *env, &mut expert).map_err(err)?.is_some() {}
        let ev = gd.final_report(&mut *env, cfg.report_episodes).map_err(err)?;
        let (best_round, best_labels) = gd.best_round();
        let best = gd.final_report_best(&mut *env, cfg.report_episodes).map_err(err)?;
        let last = gd.reports().last().expect("round 0").clone();
        let mut pi = gd.policy().clone();
        let coll = collision_rate(&mut *env, &mut pi, &seeds, cfg.report_episodes)?;
        out.push(GateRun {
            method: "gated".into(),
            seed,
            labels: gd.labels_used(),
            switches: last.switches,
            crashes: last.crashes,
            final_return: ev.mean_return().unwrap_or(f64::NAN),
            final_collision_rate: coll,
            curve: gd.reports()[1..]
                .iter()
                .map(|r| (r.labels_used, r.eval_return.unwrap_or(f64::NAN)))
                .collect(),
            best_round,
            best_labels,
            best_return: best.mean_return().unwrap_or(f64::NAN),
        });
        progress(si * 2 + 2, total);
    }
    Ok(out)
}

/// All three parts (those enabled in `cfg.parts`).
pub fn run(
    cfg: &FailureModesConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FailureModesResult, ExperimentError> {
    cfg.check()?;
    let (heads, routes, paths) = if cfg.parts[0] { run_heads(cfg, progress)? } else { Default::default() };
    let history = if cfg.parts[1] { run_history(cfg, progress)? } else { Vec::new() };
    let gates = if cfg.parts[2] { run_gated(cfg, progress)? } else { Vec::new() };
    let weaving = match &cfg.weaving {
        Some(w) => run_weaving(w, &cfg.seeds, progress)?,
        None => Vec::new(),
    };
    Ok(FailureModesResult { heads, routes, paths, history, gates, weaving })
}

/// Part 4: for each head, the racing comparison (BC and DAgger at equal labels, the `mppi-race`
/// expert) on `Racing-v0` with cones; the last round of each learner and the expert's row.
/// The categorical head is the env's `actions=discrete` (15 steer × throttle actions, labelled
/// by the expert's best grid action), the others the continuous controls.
pub fn run_weaving(
    cfg: &WeavingConfig,
    seeds: &[u64],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<WeavingRun>, ExperimentError> {
    if cfg.mixture_k == 0 || seeds.is_empty() {
        return Err(ExperimentError::Config("weaving: mixture_k ≥ 1 and at least one seed needed".into()));
    }
    let mut out = Vec::new();
    let total = HEADS.len() * seeds.len();
    for (hi, head) in HEADS.into_iter().enumerate() {
        let mut rc = cfg.racing.clone();
        match head {
            "mse" => rc.bc.loss = Some(Loss::Mse),
            "mixture" => rc.bc.loss = Some(Loss::GaussianMixture { k: cfg.mixture_k }),
            _ => {
                rc.bc.loss = Some(Loss::CrossEntropy);
                rc = rc.with_env_kwargs(&format!("{},actions=discrete", cfg.racing.env_kwargs))?;
            }
        }
        for (si, &seed) in seeds.iter().enumerate() {
            let rc = super::racing::RacingConfig { seeds: 1, seed, ..rc.clone() };
            let r = super::racing::run_seed(&rc, seed, |_, _, _| {})?;
            let last = |v: &[super::racing::RoundStats]| v.last().cloned().expect("rounds ≥ 1");
            let mut rows = vec![("bc", last(&r.bc)), ("dagger", last(&r.dagger))];
            if let Some(e) = r.expert.clone() {
                rows.push(("expert", super::racing::RoundStats { drive: e, ..last(&r.dagger) }));
            }
            for (learner, st) in rows {
                let d = &st.drive;
                out.push(WeavingRun {
                    head: head.into(),
                    learner: learner.into(),
                    seed,
                    labels: st.labels,
                    completion: d.completion,
                    crashes_per_lap: d.crashes_per_lap,
                    cones_reached: d.cones_reached,
                    cone_hit_rate: d.cone_hits as f64 / d.cones_reached.max(1) as f64,
                    left_share: (d.middle_passed > 0).then(|| d.middle_left as f64 / d.middle_passed as f64),
                });
            }
            progress(hi * seeds.len() + si + 1, total);
        }
    }
    Ok(out)
}
