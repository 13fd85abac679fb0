//! `mimic train dqn|fqi|online-q`: the neural (and linear) Q-learning family, and `--resume`.
//!
//! A DQN run folder holds `run.toml`, `config.toml` (the resolved `DqnConfig`, SB3's key names),
//! `metrics.csv` (per episode: step, episode, return, length, ε, loss, mean Q, steps/s),
//! `eval.csv` (periodic greedy evaluations), `checkpoint.safetensors` (weights, target weights,
//! optimizer state, replay buffer, generators, env snapshots and counters, written atomically
//! every `--checkpoint-every` steps and at the end), `model.safetensors` (the final Q-network with
//! its header), `best.safetensors` (the network of the best periodic evaluation, as SB3's
//! `EvalCallback` keeps `best_model.zip`) and `curve.png`/`curve.svg`. Episode seeds follow
//! `mimic::seeds`: the periodic evaluations (which choose `best.safetensors`) run the run's
//! selection episodes; the final report evaluates both networks (and FQI/online-Q runs their
//! network) on the run's report episodes `0..--eval-episodes`, which `mimic eval` runs by default.
//! `mimic train --resume DIR` continues from the checkpoint
//! and ends with the same files as an uninterrupted run of the same seed, wall-clock columns
//! aside: metrics.csv rows up to the checkpoint are kept (they are written before each
//! checkpoint), and the checkpoint holds every periodic evaluation and the last periodic report,
//! so eval.csv and the loss/mean-Q columns continue as they would have. More `--steps` are
//! honoured; another `--seed`, `--env` or config is refused ([`resume`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use mimic::algos::dqn::{evaluate_greedy, Dqn, DqnConfig, DqnEvent};
use mimic::algos::fqi::{self, FqiConfig};
use mimic::algos::online_q::{online_q_iteration, OnlineQConfig};
use mimic::value::fitted_q::{RegressorKind, FITTED_Q_FILE};
use mimic::nn::{save_net, QNet};
use mimic::env::Simulator;
use mimic::eval::EvalEpisodes;
use mimic::seeds::{EpisodeSeeds, Purpose};
use serde::Serialize;

use crate::output::{Csv, RunDir, RunInfo};
use crate::plot::{write_plot, Chart, Series};

/// Arguments shared by `train dqn|fqi|online-q`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id (discrete actions).
    #[arg(long)]
    env: String,
    /// Named preset: `zoo` (rl-baselines3-zoo, for CartPole-v1, MountainCar-v0, Acrobot-v1),
    /// `cleanrl`, `sb3` (SB3's defaults). DQN only; default `zoo` where it exists, else `sb3`.
    #[arg(long)]
    preset: Option<String>,
    /// A TOML file with the algorithm's config.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a config key (SB3's names for DQN), e.g. `--set learning_rate=1e-3` (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// The run's seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Total env steps (overrides the config's `total_timesteps`).
    #[arg(long)]
    steps: Option<u64>,
    /// FQI only: a Parquet dataset of transitions (else FQI collects with a random policy).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// FQI only: the regressor: `mlp` (default, the Q-network), `extra-trees`, `forest`,
    /// `knn[:K]` (K neighbours) or `kernel[:H]` (bandwidth H in standard deviations).
    #[arg(long)]
    approx: Option<String>,
    /// Final greedy evaluation episodes: the run's report episodes 0..N (mimic::seeds), which no
    /// periodic evaluation used.
    #[arg(long, default_value_t = 20)]
    eval_episodes: usize,
    /// DQN: write a checkpoint every this many env steps.
    #[arg(long, default_value_t = 10_000)]
    checkpoint_every: u64,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Overwrite the run folder.
    #[arg(long)]
    force: bool,
    /// Print one JSON object at the end.
    #[arg(long)]
    json: bool,
}

fn pairs(sets: &[String]) -> Result<Vec<(String, String)>> {
    sets.iter().map(|s| crate::config::parse_set(s)).collect()
}

fn make_envs(id: &str, n: usize) -> Result<Vec<Box<dyn Simulator>>> {
    (0..n.max(1)).map(|_| super::super::make_env(id)).collect()
}

#[derive(Serialize)]
struct Summary {
    algo: String,
    env: String,
    seed: u64,
    timesteps: u64,
    /// The env steps asked for (`--steps` or the config's); `timesteps` may be more, see
    /// [`overshoot_note`].
    requested_timesteps: u64,
    /// `None` with `--eval-episodes 0` (no evaluation ran).
    mean_return: Option<f64>,
    std_return: Option<f64>,
    eval_episodes: usize,
    /// Seed of the first report episode (episode k: + k), in the run's report range.
    eval_first_seed: u64,
    /// Report episodes cut at the step cap (an env without a time limit).
    capped: usize,
    wall_seconds: f64,
    run: String,
    /// DQN with periodic evaluation: the best network's final evaluation.
    #[serde(skip_serializing_if = "Option::is_none")]
    best: Option<BestSummary>,
}

#[derive(Serialize)]
struct BestSummary {
    /// Training step of the periodic evaluation that chose it.
    timestep: u64,
    /// That periodic evaluation's mean return (on the episodes it was chosen on).
    selection_return: f64,
    /// `None` with `--eval-episodes 0`.
    mean_return: Option<f64>,
    std_return: Option<f64>,
}

/// The report episodes of run seed `seed`.
fn report_episodes(seed: u64, n: usize) -> Result<EvalEpisodes> {
    Ok(EvalEpisodes::of(&EpisodeSeeds::new(seed)?, Purpose::Report, n)?)
}

fn finish(s: Summary, json: bool) -> Result<()> {
    if json {
        return super::super::print_json(&s);
    }
    let score = |m: Option<f64>, sd: Option<f64>| match (m, sd) {
        (Some(m), Some(sd)) => {
            format!("greedy return {m:.2} ± {sd:.2} over {} report episodes", s.eval_episodes)
        }
        _ => "no evaluation (--eval-episodes 0)".to_string(),
    };
    println!(
        "{} on {} (seed {}): {} (seeds from {}{}) after {} steps; wall time {:.1} s; wrote {}",
        s.algo,
        s.env,
        s.seed,
        score(s.mean_return, s.std_return),
        s.eval_first_seed,
        if s.capped > 0 { format!(", {} capped", s.capped) } else { String::new() },
        s.timesteps,
        s.wall_seconds,
        s.run
    );
    if let Some(b) = &s.best {
        let same = if b.mean_return.is_some() { " (the same episodes)" } else { "" };
        println!(
            "best network (periodic evaluation at step {}: {:.2}): {}{same}",
            b.timestep,
            b.selection_return,
            score(b.mean_return, b.std_return)
        );
    }
    Ok(())
}

/// DQN collects in rollouts of `train_freq` vector steps and finishes the one in progress (as
/// SB3's `learn` does), so a run may take more env steps than asked for: say so rather than run
/// 256 steps for `--steps 100` silently.
fn overshoot_note(cfg: &DqnConfig, taken: u64) -> Option<String> {
    (taken > cfg.total_timesteps).then(|| {
        format!(
            "note: ran {taken} env steps, not {}: DQN finishes its rollout in progress (train_freq = {} vector steps \
             × n_envs = {}), as SB3's learn does; pass --steps as a multiple of {} to get exactly that many",
            cfg.total_timesteps,
            cfg.train_freq,
            cfg.n_envs,
            cfg.train_freq * cfg.n_envs as u64
        )
    })
}

/// Per-episode metrics rows, kept so that a resumed run rewrites the whole file.
struct Metrics {
    csv: Csv,
    curve: Vec<(f64, f64)>,
    evals: Vec<(f64, f64, f64)>,
    last: (Option<f32>, Option<f32>, f64),
}

impl Metrics {
    const HEADER: [&'static str; 8] =
        ["step", "episode", "return", "length", "epsilon", "loss", "mean_q", "steps_per_s"];
    fn new() -> Self {
        Self { csv: Csv::new(&Self::HEADER), curve: Vec::new(), evals: Vec::new(), last: (None, None, 0.0) }
    }
    /// Rows of an earlier `metrics.csv` up to the checkpoint's step (a resumed run replays what
    /// came after), the checkpoint's periodic evaluations and its last periodic report (whose
    /// loss and mean Q the next rows carry, as in the uninterrupted run).
    fn resume(run: &RunDir, dqn: &Dqn<Box<dyn Simulator>>) -> Result<Self> {
        let step = dqn.timesteps();
        let mut m = Self::new();
        m.evals =
            dqn.evaluations().iter().map(|e| (e.timestep as f64, e.mean_return, e.std_return)).collect();
        if let Some(l) = dqn.last_log() {
            m.last = (l.loss, l.mean_q, l.steps_per_sec);
        }
        let text = std::fs::read_to_string(run.path("metrics.csv")).unwrap_or_default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let (Some(s), Some(r)) =
                (f.first().and_then(|x| x.parse::<u64>().ok()), f.get(2).and_then(|x| x.parse::<f64>().ok()))
            else {
                continue;
            };
            if s <= step {
                m.csv.row(&f.iter().map(|x| x.to_string()).collect::<Vec<_>>());
                m.curve.push((s as f64, r));
            }
        }
        Ok(m)
    }
    fn on(&mut self, e: &DqnEvent, eps: f64) {
        let opt = |x: Option<f32>| x.map(|v| v.to_string()).unwrap_or_default();
        match e {
            DqnEvent::Log(l) => self.last = (l.loss, l.mean_q, l.steps_per_sec),
            DqnEvent::Episode(ep) => {
                self.csv.row(&[
                    ep.timestep.to_string(),
                    ep.episode.to_string(),
                    ep.ret.to_string(),
                    ep.length.to_string(),
                    eps.to_string(),
                    opt(self.last.0),
                    opt(self.last.1),
                    format!("{:.1}", self.last.2),
                ]);
                self.curve.push((ep.timestep as f64, ep.ret));
            }
            DqnEvent::Eval(ev) => self.evals.push((ev.timestep as f64, ev.mean_return, ev.std_return)),
        }
    }
    fn write(&self, run: &RunDir, env: &str) -> Result<()> {
        run.write("metrics.csv", self.csv.as_str().as_bytes())?;
        let mut ev = Csv::new(&["step", "mean_return", "std_return"]);
        for (s, m, sd) in &self.evals {
            ev.row(&[s.to_string(), m.to_string(), sd.to_string()]);
        }
        run.write("eval.csv", ev.as_str().as_bytes())?;
        let title = format!("DQN on {env}");
        let chart = Chart::linear(&title, "environment steps", "episode return");
        let mut series = vec![Series::line("training episodes", self.curve.clone())];
        if !self.evals.is_empty() {
            let mut s =
                Series::line("greedy evaluation (± std)", self.evals.iter().map(|e| (e.0, e.1)).collect());
            s.band = Some(self.evals.iter().map(|e| e.2).collect());
            series.push(s);
        }
        write_plot(&run.path("curve"), &chart, &series)
    }
}

fn drive(
    mut dqn: Dqn<Box<dyn Simulator>>,
    run: RunDir,
    info: RunInfo,
    mut metrics: Metrics,
    json: bool,
) -> Result<()> {
    let args_eval = info.eval_episodes.unwrap_or(20);
    let every = info.checkpoint_every.unwrap_or(10_000).max(1);
    let started = Instant::now();
    let total = dqn.config().total_timesteps;
    let pb = crate::progress::bar(total, "steps");
    pb.set_position(dqn.timesteps());
    let mut next_ckpt = (dqn.timesteps() / every + 1) * every;
    let mut checkpoints = 0u64;
    let mut recent: std::collections::VecDeque<f64> = Default::default();
    while !dqn.done() {
        let eps = dqn.epsilon();
        let mut events = Vec::new();
        dqn.step(&mut |e| events.push(e))?;
        for e in &events {
            metrics.on(e, eps);
            if let DqnEvent::Episode(ep) = e {
                recent.push_back(ep.ret);
                if recent.len() > 100 {
                    recent.pop_front();
                }
            }
        }
        let t = dqn.timesteps();
        if t % 256 == 0 || dqn.done() {
            pb.set_position(t);
            let mean = recent.iter().sum::<f64>() / recent.len().max(1) as f64;
            pb.set_message(format!(
                "ε {:.3} return(100) {:.1} {:.0} steps/s",
                dqn.epsilon(),
                mean,
                metrics.last.2
            ));
        }
        if t >= next_ckpt {
            // The metrics first, then the checkpoint: a resumed run keeps the rows up to its
            // checkpoint's step and writes the later ones again, so a kill between the two loses
            // nothing.
            metrics.write(&run, &info.env)?;
            dqn.save_best_network(&run.path("best.safetensors"))?;
            dqn.save_checkpoint(run.root())?;
            next_ckpt += every;
            checkpoints += 1;
            crate::output::test_exit_point(checkpoints);
        }
    }
    pb.finish_and_clear();
    metrics.write(&run, &info.env)?;
    dqn.save_checkpoint(run.root())?;
    dqn.save_network(&run.path("model.safetensors"))?;
    dqn.save_best_network(&run.path("best.safetensors"))?;
    let mut env = super::super::make_env(&info.env)?;
    let report = report_episodes(dqn.config().seed, args_eval)?;
    let ev = if args_eval > 0 { Some(dqn.evaluate(&mut *env, args_eval, Purpose::Report)?) } else { None };
    let best = match (dqn.best_eval(), dqn.best_q_network()) {
        (Some(b), Some(q)) => {
            let e =
                if args_eval > 0 { Some(evaluate_greedy(&q, &mut *env, report, b.timestep)?) } else { None };
            Some(BestSummary {
                timestep: b.timestep,
                selection_return: b.mean_return,
                mean_return: e.as_ref().map(|e| e.mean_return),
                std_return: e.as_ref().map(|e| e.std_return),
            })
        }
        _ => None,
    };
    if let Some(note) = overshoot_note(dqn.config(), dqn.timesteps()) {
        eprintln!("{note}");
    }
    finish(
        Summary {
            algo: "DQN".into(),
            env: info.env.clone(),
            seed: info.seed,
            timesteps: dqn.timesteps(),
            requested_timesteps: dqn.config().total_timesteps,
            mean_return: ev.as_ref().map(|e| e.mean_return),
            std_return: ev.as_ref().map(|e| e.std_return),
            eval_episodes: args_eval,
            eval_first_seed: report.first_seed,
            capped: ev.as_ref().map_or(0, |e| e.capped),
            wall_seconds: started.elapsed().as_secs_f64(),
            run: run.root().display().to_string(),
            best,
        },
        json,
    )
}

pub fn dqn(args: Args) -> Result<()> {
    let spec = super::super::make_env(&args.env)?.spec().clone();
    let preset = args.preset.clone().unwrap_or_else(|| {
        if DqnConfig::preset("zoo", &args.env).is_ok() {
            "zoo".into()
        } else {
            "sb3".into()
        }
    });
    let mut cfg = match &args.config {
        Some(p) => crate::config::read_file::<DqnConfig>(p)?,
        None => DqnConfig::preset(&preset, &args.env)?,
    };
    cfg.seed = args.seed;
    if let Some(s) = args.steps {
        cfg.total_timesteps = s;
    }
    let cfg = cfg.with_overrides(&pairs(&args.sets)?)?;
    // Everything is checked (config, network size, env) before the run folder is touched.
    let envs = make_envs(&args.env, cfg.n_envs)?;
    let mut dqn = Dqn::new(cfg.clone(), envs)?;
    if cfg.eval_freq > 0 {
        dqn.set_eval_env(Box::new(super::super::make_env(&spec.id)?));
    }
    let run = RunDir::create(&args.out, args.force)?;
    let mut info = RunInfo::new("dqn", &args.env, args.seed);
    info.eval_episodes = Some(args.eval_episodes);
    info.checkpoint_every = Some(args.checkpoint_every.max(1));
    run.write_info(&info)?;
    run.write_toml("config.toml", &cfg)?;
    drive(dqn, run, info, Metrics::new(), args.json)
}

/// What `mimic train --resume DIR` may be given besides the folder.
pub struct ResumeArgs {
    /// Print one JSON object.
    pub json: bool,
    /// Train to this many env steps in all (honoured if not below the steps taken).
    pub steps: Option<u64>,
    /// Must be the run's seed.
    pub seed: Option<u64>,
    /// Must be the run's env.
    pub env: Option<String>,
    /// Must not change the run's config.
    pub config: Option<PathBuf>,
    /// Must not change the run's config.
    pub sets: Vec<String>,
    /// Final evaluation episodes (default: the run's).
    pub eval_episodes: Option<usize>,
    /// Steps between checkpoints (default: the run's).
    pub checkpoint_every: Option<u64>,
}

/// `mimic train --resume DIR`: continue from the checkpoint. More `--steps` are honoured; a
/// different `--seed`, `--env` or config (`--config`, `--set`) is refused with both values, since
/// the checkpoint holds a run of those and cannot become another. `run.toml` records the resuming
/// command line, `config.toml` the config that actually ran.
pub fn resume(dir: &Path, args: ResumeArgs) -> Result<()> {
    let run = RunDir::open_locked(dir)?;
    let mut info = run.info()?;
    if info.algo != "dqn" {
        bail!("{} is a '{}' run; --resume continues DQN runs (a DAgger run resumes with `mimic dagger --resume --out DIR`)", dir.display(), info.algo);
    }
    if let Some(e) = &args.env {
        if *e != info.env {
            bail!(
                "--env {e}: the run in {} was trained on {}; a resumed run keeps its env",
                dir.display(),
                info.env
            );
        }
    }
    if let Some(s) = args.seed {
        if s != info.seed {
            bail!("--seed {s}: the run in {} has seed {}; a resumed run keeps its seed (start a new run for another)", dir.display(), info.seed);
        }
    }
    let cfg_text = std::fs::read_to_string(run.path("config.toml")).unwrap_or_default();
    if cfg_text.lines().any(|l| l.trim_start().starts_with("eval_seed")) {
        bail!(
            "{}: this run was made by an older mimic whose periodic evaluations used `eval_seed`; episode seeds \
             now derive from the run seed (training, selection and report ranges, mimic::seeds), so it cannot be \
             resumed with the same evaluations: start a new run (its networks still load with `mimic eval`)",
            run.path("config.toml").display()
        );
    }
    let cfg: DqnConfig = run.read_toml("config.toml")?;
    let path = run.path("checkpoint.safetensors");
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut dqn = Dqn::resume(&bytes, make_envs(&info.env, cfg.n_envs)?)
        .with_context(|| format!("{}", path.display()))?;
    if args.config.is_some() || !args.sets.is_empty() {
        let saved = dqn.config().clone();
        let mut given = match &args.config {
            Some(p) => crate::config::read_file::<DqnConfig>(p)?,
            None => saved.clone(),
        };
        given.seed = saved.seed;
        let given = given.with_overrides(&pairs(&args.sets)?)?;
        let changes = super::config_changes(&saved, &given, &["total_timesteps"])?;
        if !changes.is_empty() {
            let what = match (&args.config, args.sets.is_empty()) {
                (Some(p), true) => format!("--config {}", p.display()),
                (Some(p), false) => {
                    format!("--config {} with --set {}", p.display(), args.sets.join(" --set "))
                }
                (None, _) => format!("--set {}", args.sets.join(" --set ")),
            };
            bail!(
                "{what} changes the config of the run in {}, which a resumed run cannot do:\n  {}\n(start a new run with --out for another config; --steps gives a resumed run more steps)",
                dir.display(),
                changes.join("\n  ")
            );
        }
        if given.total_timesteps != saved.total_timesteps && args.steps.is_none() {
            dqn.set_total_timesteps(given.total_timesteps)?;
        }
    }
    if let Some(s) = args.steps {
        let old = dqn.config().total_timesteps;
        dqn.set_total_timesteps(s).map_err(|e| anyhow::anyhow!("--steps {s}: {e}"))?;
        if s != old {
            eprintln!(
                "resuming at step {} with total_timesteps {old} → {s} (ε decays over exploration_fraction × {s} from here on)",
                dqn.timesteps()
            );
        }
    }
    if dqn.config().eval_freq > 0 {
        dqn.set_eval_env(Box::new(super::super::make_env(&info.env)?));
    }
    if let Some(n) = args.eval_episodes {
        info.eval_episodes = Some(n);
    }
    if let Some(n) = args.checkpoint_every {
        info.checkpoint_every = Some(n.max(1));
    }
    info.push_resume();
    run.write_info(&info)?;
    run.write_toml("config.toml", dqn.config())?;
    let metrics = Metrics::resume(&run, &dqn)?;
    drive(dqn, run, info, metrics, args.json)
}

pub fn fqi(args: Args) -> Result<()> {
    let started = Instant::now();
    let mut env = super::super::make_env(&args.env)?;
    let spec = env.spec().clone();
    let mut cfg = match &args.config {
        Some(p) => crate::config::read_file::<FqiConfig>(p)?,
        None => FqiConfig::default(),
    };
    cfg.seed = args.seed;
    if let Some(s) = args.steps {
        cfg.dataset_steps = s as usize;
    }
    if let Some(a) = &args.approx {
        apply_approx(&mut cfg, a)?;
    }
    let cfg = cfg.with_overrides(&pairs(&args.sets)?)?;
    let mut rng = mimic::rng::split(args.seed, "fqi");
    let data = match &args.dataset {
        Some(p) => {
            let ds = mimic::data::read_dataset(p)?;
            if ds.meta().env_id != args.env {
                bail!("{} holds transitions of {}, not {}", p.display(), ds.meta().env_id, args.env);
            }
            fqi::transitions_from_dataset(&ds)?
        }
        None => {
            let mut random = mimic::policy::RandomPolicy::new(spec.action_space.clone());
            // The run's training episodes (mimic::seeds).
            let first = EpisodeSeeds::new(args.seed)?.first(Purpose::Train);
            fqi::collect_transitions(&mut *env, &mut random, cfg.dataset_steps, first, &mut rng)?
        }
    };
    // Build the Q-function (sizes checked) before the run folder is touched.
    let mut mlp_q =
        if cfg.regressor == RegressorKind::Mlp { Some(cfg.q_network(&spec, &mut rng)?) } else { None };
    let mut fitted_q = if cfg.regressor == RegressorKind::Mlp { None } else { Some(cfg.fitted_q(&spec)?) };
    let report = report_episodes(args.seed, args.eval_episodes)?;
    let run = RunDir::create(&args.out, args.force)?;
    let info = RunInfo::new("fqi", &args.env, args.seed);
    run.write_info(&info)?;
    run.write_toml("config.toml", &cfg)?;
    let pb = crate::progress::bar(cfg.iterations as u64, "iterations");
    let mut csv = Csv::new(&["iteration", "mean_target", "max_target_change"]);
    let show = |it: &fqi::FqiIteration| {
        pb.set_position(it.iteration as u64);
        pb.set_message(format!("max |Δy| {:.4}", it.max_target_change));
    };
    let eval = |q: &dyn mimic::nn::QNetwork, env: &mut dyn mimic::env::Env| {
        (args.eval_episodes > 0).then(|| evaluate_greedy(q, env, report, 0)).transpose()
    };
    let (iters, ev) = if let Some(q) = mlp_q.as_mut() {
        let iters = fqi::fitted_q_iteration(q, &data, &cfg, &mut rng, show)?;
        save_q(q, &run, &spec, "fqi")?;
        let ev = eval(q, &mut *env)?;
        (iters, ev)
    } else {
        let q = fitted_q.as_mut().expect("built above");
        let iters = fqi::fitted_q_iteration_fitted(q, &data, &cfg, &mut rng, |it, _| show(it))?;
        let bytes =
            q.to_bytes(&spec, "fqi").map_err(|e| anyhow::anyhow!("cannot write {FITTED_Q_FILE}: {e}"))?;
        run.write(FITTED_Q_FILE, &bytes)?;
        let ev = eval(q, &mut *env)?;
        (iters, ev)
    };
    pb.finish_and_clear();
    for it in &iters {
        csv.row(&[it.iteration.to_string(), it.mean_target.to_string(), it.max_target_change.to_string()]);
    }
    run.write("metrics.csv", csv.as_str().as_bytes())?;
    let pts: Vec<(f64, f64)> =
        iters.iter().map(|it| (it.iteration as f64, it.max_target_change as f64)).collect();
    let title = format!("Fitted Q-iteration on {}", args.env);
    let chart = Chart::linear(&title, "iteration k", "max |y_k − y_(k−1)| over the data");
    write_plot(&run.path("curve"), &chart, &[Series::line("Bellman residual (sup over data)", pts)])?;
    finish(
        Summary {
            algo: format!("FQI ({})", cfg.regressor.name()),
            env: args.env,
            seed: args.seed,
            timesteps: data.len() as u64,
            requested_timesteps: data.len() as u64,
            mean_return: ev.as_ref().map(|e| e.mean_return),
            std_return: ev.as_ref().map(|e| e.std_return),
            eval_episodes: args.eval_episodes,
            eval_first_seed: report.first_seed,
            capped: ev.as_ref().map_or(0, |e| e.capped),
            wall_seconds: started.elapsed().as_secs_f64(),
            run: run.root().display().to_string(),
            best: None,
        },
        args.json,
    )
}

/// `--approx NAME[:PARAM]` into the FQI config.
fn apply_approx(cfg: &mut FqiConfig, a: &str) -> Result<()> {
    let (name, param) = match a.split_once(':') {
        Some((n, p)) => (n, Some(p)),
        None => (a, None),
    };
    let forms = "mlp, extra-trees, forest, knn[:K], kernel[:H]";
    cfg.regressor = match name {
        "mlp" => RegressorKind::Mlp,
        "extra-trees" => RegressorKind::ExtraTrees,
        "forest" => RegressorKind::Forest,
        "knn" => RegressorKind::Knn,
        "kernel" => RegressorKind::Kernel,
        other => bail!("--approx {a}: unknown regressor '{other}'; valid: {forms}"),
    };
    match (cfg.regressor, param) {
        (_, None) => {}
        (RegressorKind::Knn, Some(p)) => {
            cfg.knn_k =
                p.parse().ok().filter(|k| (1..=64).contains(k)).ok_or_else(|| {
                    anyhow::anyhow!("--approx {a}: K must be an integer in 1..=64, got '{p}'")
                })?
        }
        (RegressorKind::Kernel, Some(p)) => {
            let h: f64 = p.parse().map_err(|_| {
                anyhow::anyhow!("--approx {a}: the bandwidth H must be a positive number, got '{p}'")
            })?;
            // Parsed in f64 first, so that a positive number outside f32's range is named as
            // such (1e-300 became 0 in f32 and was refused as "not positive").
            if !(h > 0.0 && h.is_finite()) {
                bail!("--approx {a}: the bandwidth H must be a positive number, got '{p}'");
            }
            if h < f32::MIN_POSITIVE as f64 || h > f32::MAX as f64 {
                bail!(
                    "--approx {a}: the bandwidth {p} is outside the range of f32, {:e} to {:e} (the kernel computes in f32)",
                    f32::MIN_POSITIVE,
                    f32::MAX
                );
            }
            cfg.kernel_bandwidth = h as f32;
        }
        (_, Some(p)) => bail!("--approx {a}: {name} takes no parameter (':{p}'); valid: {forms}"),
    }
    Ok(())
}

fn save_q<M: mimic::nn::Model>(
    q: &QNet<M>,
    run: &RunDir,
    spec: &mimic::env::EnvSpec,
    algo: &str,
) -> Result<()> {
    use mimic::nn::{NetHeader, NetKind};
    let mut header = NetHeader::new(NetKind::QNetwork, q.model().spec(), q.encoder().clone()).with_env(spec);
    header.algorithm = Some(algo.into());
    save_net(&run.path("model.safetensors"), &header, q.model())?;
    Ok(())
}

pub fn online_q(args: Args) -> Result<()> {
    let started = Instant::now();
    let mut env = super::super::make_env(&args.env)?;
    let spec = env.spec().clone();
    let mut cfg = match &args.config {
        Some(p) => crate::config::read_file::<OnlineQConfig>(p)?,
        None => OnlineQConfig::default(),
    };
    cfg.seed = args.seed;
    if let Some(s) = args.steps {
        cfg.total_timesteps = s;
    }
    let cfg = cfg.with_overrides(&pairs(&args.sets)?)?;
    // A run of one step on a scratch env checks the config and builds the network (limits
    // included) before the run folder is touched.
    let check = OnlineQConfig { total_timesteps: 1, ..cfg.clone() };
    online_q_iteration(&mut *super::super::make_env(&args.env)?, &check, |_| {})?;
    let run = RunDir::create(&args.out, args.force)?;
    let info = RunInfo::new("online-q", &args.env, args.seed);
    run.write_info(&info)?;
    run.write_toml("config.toml", &cfg)?;
    let pb = crate::progress::bar(cfg.total_timesteps, "steps");
    let mut csv = Csv::new(&["step", "episode", "return", "length"]);
    let mut curve = Vec::new();
    let q = online_q_iteration(&mut *env, &cfg, |ep| {
        pb.set_position(ep.timestep);
        csv.row(&[
            ep.timestep.to_string(),
            ep.episode.to_string(),
            ep.ret.to_string(),
            ep.length.to_string(),
        ]);
        curve.push((ep.timestep as f64, ep.ret));
    })?;
    pb.finish_and_clear();
    run.write("metrics.csv", csv.as_str().as_bytes())?;
    let title = format!("Online Q-iteration on {}", args.env);
    let chart = Chart::linear(&title, "environment steps", "episode return");
    write_plot(&run.path("curve"), &chart, &[Series::line("training episodes", curve)])?;
    save_q(&q, &run, &spec, "online-q")?;
    let report = report_episodes(args.seed, args.eval_episodes)?;
    let ev = (args.eval_episodes > 0).then(|| evaluate_greedy(&q, &mut *env, report, 0)).transpose()?;
    finish(
        Summary {
            algo: "online Q-iteration".into(),
            env: args.env,
            seed: args.seed,
            timesteps: cfg.total_timesteps,
            requested_timesteps: cfg.total_timesteps,
            mean_return: ev.as_ref().map(|e| e.mean_return),
            std_return: ev.as_ref().map(|e| e.std_return),
            eval_episodes: args.eval_episodes,
            eval_first_seed: report.first_seed,
            capped: ev.as_ref().map_or(0, |e| e.capped),
            wall_seconds: started.elapsed().as_secs_f64(),
            run: run.root().display().to_string(),
            best: None,
        },
        args.json,
    )
}
