//! `mimic collect`, `mimic bc`, `mimic dagger`: demonstrations, Behavior Cloning, DAgger.
//!
//! Run folders (`--out runs/NAME`) hold `run.toml` (what made it), `config.toml` (the resolved
//! config), `metrics.csv` (per epoch for BC, per round for DAgger), `policy.safetensors` (weights
//! with a self-describing header) and `policy.json` (the same policy, loadable as an expert with
//! `--expert policy:runs/NAME`), and `curve.png` / `curve.svg`. DAgger also keeps its trainer state
//! (`state.json`, `round-XXX.json`) after every round, so `--resume` continues from the last finished
//! round and ends where an uninterrupted run would. A resumed run may be given more `--rounds`;
//! another seed, expert, env or config is refused naming both values, and `run.toml` (which
//! records the expert) lists the resuming command lines.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use mimic::algos::bc::{self, BcConfig, Demos};
use mimic::algos::dagger::{BetaSchedule, DaggerConfig, DaggerTrainer, RoundReport};
use mimic::policy::LearnedPolicy;
use mimic::env::Simulator;
use mimic::eval::EvalEpisodes;
use mimic::experts::{build_expert, Expert, ExpertSpec, Interruptible};
use mimic::seeds::{EpisodeSeeds, Purpose};
use serde::Serialize;

use crate::human::{HumanArgs, HumanExpert, Mode, Ui};
use crate::output::{mean_std, Csv, RunDir, RunInfo};
use crate::plot::{write_plot, Chart, Scale, Series};

/// Arguments of `mimic collect`.
#[derive(clap::Args)]
pub struct CollectArgs {
    /// Environment id.
    #[arg(long)]
    env: String,
    /// Env kwargs `key=value,...` (e.g. `track=circuit,obs=lidar,speed=6` for Racing-v0; see
    /// `docs/racing.md`); recorded in `run.toml`.
    #[arg(long = "env-kwargs", default_value = "")]
    env_kwargs: String,
    /// `heuristic`, `optimal`, `search[:DEPTH]`, `mpc[:cem|mppi]`, `policy:RUN`, `cmd:PROGRAM ARGS`
    /// (docs/experts.md) or `human` (a person at the terminal, docs/experts.md).
    #[arg(long)]
    expert: String,
    /// Episodes of the expert acting alone.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Episode k resets with seed + k (so `mimic rollout` and `mimic eval --seed` replay them); the
    /// seeds must lie in the training range of mimic::seeds (below 10^18), as demonstrations are
    /// training episodes; the expert's generator is split from the seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output: a `.parquet` file or a Minari dataset folder.
    #[arg(long)]
    out: PathBuf,
    /// Overwrite `--out`.
    #[arg(long)]
    force: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    human: HumanArgs,
}

fn expert_for(spec: &str, env: &dyn Simulator) -> Result<Box<dyn Expert>> {
    let spec: ExpertSpec = spec.parse()?;
    Ok(build_expert(&spec, env)?)
}

pub fn collect(args: CollectArgs) -> Result<()> {
    crate::output::check_fresh(&args.out, args.force)?;
    if args.episodes == 0 {
        bail!("--episodes 0: a dataset needs at least one episode (nothing was written)");
    }
    let mut env = super::make_env_with(&args.env, &args.env_kwargs)?;
    let spec: ExpertSpec = args.expert.parse()?;
    let is_human = spec == ExpertSpec::Human;
    if !is_human {
        args.human.refuse_without_human(&args.expert)?;
    }
    // A signal stops the collection at the next label; the finished episodes are written.
    let stop = crate::signals::install()?;
    let mut boxed: Option<Box<dyn Expert>> = if is_human {
        args.human.mode(Mode::Drive, &[Mode::Drive], "mimic collect")?;
        crate::human::check(env.spec())?;
        None
    } else {
        Some(Box::new(Interruptible::new(build_expert(&spec, &*env)?, stop.clone())))
    };
    let name = boxed.as_ref().map_or_else(|| "human".to_string(), |e| e.name());
    // The dataset id takes the expert's kind (`cmd[timeout=5]:…` → `cmd`): ids are letters, digits, _ and -.
    // Minari's dataset-id grammar takes letters, digits, '_' and '-': the expert's kind only
    // (`optimal(gamma=0.99)` → `optimal`, `search:8` → `search`), any other character as '_'.
    let kind: String = name
        .split([':', '[', '('])
        .next()
        .unwrap_or("expert")
        .chars()
        .map(|c| if c.is_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .collect();
    let id = format!("mimic/{}/{}-v0", args.env, if kind.is_empty() { "expert" } else { &kind });
    let last = args.seed.checked_add(args.episodes.saturating_sub(1) as u64);
    if last.and_then(EpisodeSeeds::purpose_of) != Some(Purpose::Train)
        || EpisodeSeeds::purpose_of(args.seed) != Some(Purpose::Train)
    {
        bail!(
            "--seed {} with --episodes {}: demonstrations are training episodes, so their reset seeds must lie in the \
             training range [0, 10^18) of mimic::seeds (the selection and report ranges start at 10^18 and 2·10^18)",
            args.seed,
            args.episodes
        );
    }
    let mut human = if is_human {
        let title = format!("mimic collect · {} · episodes {}", args.env, args.episodes);
        let mut h = HumanExpert::new(Ui::open(title, env.spec(), Mode::Drive, &args.human)?);
        h.watch(&stop);
        Some(h)
    } else {
        None
    };
    let mut rng = mimic::rng::split(args.seed, "expert");
    // Episodes are kept one by one: if one fails (a refused step, a bad label, a number outside the
    // space, a person who quits), the episodes before it are still written, and the error names
    // the episode and step.
    let meta = mimic::data::DatasetMeta::new(id, env.spec())
        .with_algorithm(name.clone())
        .with_env_kwargs(&args.env_kwargs)?;
    let cap = mimic::eval::episode_step_cap(env.spec(), env.tabular());
    let collected = {
        let expert: &mut dyn Expert = match (&mut human, &mut boxed) {
            (Some(h), _) => h,
            (None, Some(b)) => &mut **b,
            (None, None) => unreachable!("an expert is built"),
        };
        mimic::data::collect_episodes(&mut *env, meta, args.episodes, args.seed, cap, |env, obs, t| {
            if t == 0 {
                expert.reset();
            }
            expert.label(env, obs, &mut rng)
        })?
    };
    let ds = collected.dataset;
    let mut quit = false;
    let mut session = None;
    if let Some(h) = human.as_mut() {
        h.close();
        let s = h.session();
        quit = s.quit;
        let side = PathBuf::from(format!("{}.human.json", args.out.display()));
        let _ = std::fs::remove_file(&side);
        crate::human::record(&side, &s)?;
        session = Some(s);
    }
    if let Some(e) = collected.error {
        if quit {
            if ds.total_episodes() == 0 {
                println!("quit before the first episode ended: nothing was written");
                return Ok(());
            }
            mimic::data::write_dataset(&args.out, &ds, args.force)?;
            if !args.json {
                println!(
                    "quit: the {} episodes finished ({} steps) were written to {}; the episode in progress was dropped",
                    ds.total_episodes(),
                    ds.total_steps(),
                    args.out.display()
                );
            }
        } else {
            if ds.total_episodes() == 0 {
                bail!("collection failed at {e}; no episode was finished, nothing was written");
            }
            mimic::data::write_dataset(&args.out, &ds, args.force)?;
            bail!(
                "collection stopped at {e}; the {} episodes finished before it ({} steps) were written to {}",
                ds.total_episodes(),
                ds.total_steps(),
                args.out.display()
            );
        }
    } else {
        mimic::data::write_dataset(&args.out, &ds, args.force)?;
    }
    let returns: Vec<f64> = ds.trajectories().iter().map(|t| t.total_reward()).collect();
    let (m, s) = mean_std(&returns);
    let secs = match (&boxed, &session) {
        (Some(b), _) => b.stats().map(|st| st.mean_secs()),
        (None, Some(s)) if s.labels > 0 => Some(s.seconds / s.labels as f64),
        _ => None,
    };
    #[derive(Serialize)]
    struct Out {
        env: String,
        expert: String,
        episodes: usize,
        steps: usize,
        mean_return: f64,
        std_return: f64,
        secs_per_label: Option<f64>,
        /// `--expert human`: labels per minute of the session
        labels_per_minute: Option<f64>,
        /// `--expert human`: the person quit with q
        quit: bool,
        out: String,
    }
    let o = Out {
        env: args.env,
        expert: name,
        episodes: ds.total_episodes(),
        steps: ds.total_steps(),
        mean_return: m,
        std_return: s,
        secs_per_label: secs,
        labels_per_minute: session.as_ref().map(|s| s.labels_per_minute),
        quit,
        out: args.out.display().to_string(),
    };
    if args.json {
        return super::print_json(&o);
    }
    println!(
        "{} expert {}: {} episodes, {} labels, return {:.2} ± {:.2}",
        o.env, o.expert, o.episodes, o.steps, m, s
    );
    if let Some(t) = secs {
        println!("expert time per label: {:.1} µs", t * 1e6);
    }
    println!("wrote {}", o.out);
    Ok(())
}

/// Arguments of `mimic bc`.
#[derive(clap::Args)]
pub struct BcArgs {
    /// Environment id (the demonstrations must match its spaces).
    #[arg(long)]
    env: String,
    /// Env kwargs `key=value,...` (e.g. `track=circuit,obs=lidar,speed=6` for Racing-v0; see
    /// `docs/racing.md`); recorded in `run.toml`.
    #[arg(long = "env-kwargs", default_value = "")]
    env_kwargs: String,
    /// Demonstrations (`mimic collect`, or any Minari-layout Parquet).
    #[arg(long)]
    demos: PathBuf,
    /// A TOML file with a BcConfig.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Named preset: `default`, `linear`, `cartpole`.
    #[arg(long)]
    preset: Option<String>,
    /// Override a config key, e.g. `--set epochs=20` (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// Seed of initialisation, splits and minibatches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Evaluation episodes of the learned policy: the run's report episodes 0..N (mimic::seeds;
    /// `mimic eval --run DIR` runs the same ones by default).
    #[arg(long, default_value_t = 20)]
    eval_episodes: usize,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Overwrite the run folder.
    #[arg(long)]
    force: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn bc_preset(name: &str) -> Result<BcConfig> {
    Ok(match name {
        "default" => BcConfig::default(),
        "linear" => BcConfig::linear(),
        "cartpole" => BcConfig::cartpole(),
        other => bail!("unknown BC preset '{other}'; valid presets: default, linear, cartpole"),
    })
}

fn dagger_preset(name: &str) -> Result<DaggerConfig> {
    Ok(match name {
        "default" => DaggerConfig::default(),
        "cartpole" => DaggerConfig::cartpole(),
        "tabular" => DaggerConfig::tabular(),
        "pendulum" => DaggerConfig::pendulum(),
        other => {
            bail!("unknown DAgger preset '{other}'; valid presets: default, cartpole, tabular, pendulum")
        }
    })
}

fn resolve<T: Serialize + serde::de::DeserializeOwned>(
    base: T,
    config: &Option<PathBuf>,
    sets: &[String],
) -> Result<T> {
    let cfg = match config {
        Some(p) => crate::config::read_file(p)?,
        None => base,
    };
    crate::config::apply_overrides(cfg, sets)
}

/// Save a policy as `NAME.safetensors` and `NAME.json` in the run folder.
fn save_policy(run: &RunDir, name: &str, policy: &LearnedPolicy) -> Result<()> {
    run.write(&format!("{name}.safetensors"), &policy.to_safetensors()?)?;
    run.write(&format!("{name}.json"), policy.to_json().as_bytes())?;
    Ok(())
}

/// Load the policy of a BC or DAgger run folder, checking it was trained for `env`.
pub fn load_policy(run: &Path, env: &str) -> Result<LearnedPolicy> {
    let file = run.join("policy.safetensors");
    let bytes = std::fs::read(&file).with_context(|| format!("cannot read {}", file.display()))?;
    let p = LearnedPolicy::from_safetensors(&bytes).with_context(|| format!("{}", file.display()))?;
    if let Some(trained) = p.env_id() {
        if trained != env {
            bail!("{} holds a policy for {trained}, not {env}", file.display());
        }
    }
    Ok(p)
}

pub fn bc(args: BcArgs) -> Result<()> {
    let base = bc_preset(args.preset.as_deref().unwrap_or("default"))?;
    let cfg: BcConfig = resolve(base, &args.config, &args.sets)?;
    let mut env = super::make_env_with(&args.env, &args.env_kwargs)?;
    let spec = env.spec().clone();
    let ds = mimic::data::read_dataset(&args.demos)?;
    let demos = Demos::from_dataset_for(&ds, &spec)
        .with_context(|| format!("demonstrations {}", args.demos.display()))?;
    // Check the config and the policy class (sizes included) before the run folder is touched.
    cfg.validate()?;
    LearnedPolicy::new_with_init(
        cfg.policy.clone(),
        cfg.loss_for(&spec.action_space),
        &spec.observation_space,
        &spec.action_space,
        cfg.init,
        &mut mimic::rng::split(0, "check"),
    )?;
    let run = RunDir::create(&args.out, args.force)?;
    run.write_info(&RunInfo::new("bc", &args.env, args.seed).with_env_kwargs(&args.env_kwargs))?;
    run.write_toml("config.toml", &cfg)?;
    let pb = crate::progress::bar(cfg.epochs as u64, "epochs");
    let mut rng = mimic::rng::split(args.seed, "bc");
    let (mut policy, report) = bc::train(&cfg, &demos, None, &mut rng, |e| {
        pb.set_position(e.epoch as u64);
        pb.set_message(format!("loss {:.4} disagreement {:.3}", e.train_loss, e.train_disagreement));
    })?;
    pb.finish_and_clear();
    policy.set_env_id(&args.env);
    save_policy(&run, "policy", &policy)?;
    let mut csv = Csv::new(&["epoch", "train_loss", "val_loss", "train_disagreement", "val_disagreement"]);
    let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    for e in &report.epochs {
        csv.row(&[
            e.epoch.to_string(),
            e.train_loss.to_string(),
            opt(e.val_loss),
            e.train_disagreement.to_string(),
            opt(e.val_disagreement),
        ]);
    }
    run.write("metrics.csv", csv.as_str().as_bytes())?;
    let mut series = vec![Series::line(
        "train loss",
        report.epochs.iter().map(|e| (e.epoch as f64, e.train_loss)).collect(),
    )];
    if report.epochs.iter().all(|e| e.val_loss.is_some()) {
        series.push(Series::line(
            "validation loss",
            report.epochs.iter().map(|e| (e.epoch as f64, e.val_loss.unwrap_or(f64::NAN))).collect(),
        ));
    }
    let title = format!("Behavior Cloning on {} ({} pairs)", args.env, demos.len());
    let chart = Chart::linear(&title, "epoch", "loss");
    write_plot(&run.path("curve"), &chart, &series)?;
    let report_eps = EvalEpisodes::of(&EpisodeSeeds::new(args.seed)?, Purpose::Report, args.eval_episodes)?;
    let mut eval_rng = mimic::rng::split(args.seed, "bc/evaluate");
    let returns = mimic::eval::evaluate(&mut *env, &mut policy, report_eps, &mut eval_rng)?.returns();
    // No episodes, no number (not the −0.0 of an empty mean).
    let (m, s) = if returns.is_empty() {
        (None, None)
    } else {
        let (m, s) = mean_std(&returns);
        (Some(m), Some(s))
    };
    let last = report.epochs.last().context("BC ran no epoch")?;
    #[derive(Serialize)]
    struct Out {
        env: String,
        labels: usize,
        epochs: usize,
        best_epoch: usize,
        train_loss: f64,
        val_loss: Option<f64>,
        disagreement: f64,
        /// `None` with `--eval-episodes 0`.
        mean_return: Option<f64>,
        std_return: Option<f64>,
        /// seed of the first report episode (episode k: + k)
        eval_first_seed: u64,
        run: String,
    }
    let o = Out {
        env: args.env.clone(),
        labels: demos.len(),
        epochs: report.epochs.len(),
        best_epoch: report.best_epoch,
        train_loss: last.train_loss,
        val_loss: last.val_loss,
        disagreement: last.val_disagreement.unwrap_or(last.train_disagreement),
        mean_return: m,
        std_return: s,
        eval_first_seed: report_eps.first_seed,
        run: run.root().display().to_string(),
    };
    if args.json {
        return super::print_json(&o);
    }
    let score = match (m, s) {
        (Some(m), Some(s)) => format!("return {m:.1} ± {s:.1} over {} episodes", args.eval_episodes),
        _ => "no evaluation (--eval-episodes 0)".to_string(),
    };
    println!(
        "BC on {}: {} labels, {} epochs (best {}), loss {:.4}, disagreement {:.3}; {score}",
        o.env, o.labels, o.epochs, o.best_epoch, o.train_loss, o.disagreement
    );
    println!("wrote {}", o.run);
    Ok(())
}

/// Arguments of `mimic dagger`.
#[derive(clap::Args)]
pub struct DaggerArgs {
    /// Environment id.
    #[arg(long)]
    env: String,
    /// Env kwargs `key=value,...` (e.g. `track=circuit,obs=lidar,speed=6` for Racing-v0; see
    /// `docs/racing.md`); recorded in `run.toml`.
    #[arg(long = "env-kwargs", default_value = "")]
    env_kwargs: String,
    /// `heuristic`, `optimal`, `search[:DEPTH]`, `mpc[:cem|mppi]`, `policy:RUN`, `cmd:PROGRAM ARGS`
    /// or `human` (docs/experts.md) (default `heuristic`; with --resume, the run's).
    #[arg(long)]
    expert: Option<String>,
    /// Rounds N (overrides the config's `rounds`; with --resume, more rounds than the run was
    /// given are honoured).
    #[arg(long)]
    rounds: Option<usize>,
    /// β schedule: `const:B`, `linear:K`, `exp:P` or `first`.
    #[arg(long)]
    beta: Option<String>,
    /// Stop once this many expert labels are used.
    #[arg(long)]
    max_labels: Option<usize>,
    /// Start from these expert demonstrations (D_0) instead of the expert's first-round rollouts.
    #[arg(long)]
    demos: Option<PathBuf>,
    /// A TOML file with a DaggerConfig.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Named preset: `default`, `cartpole`, `tabular`, `pendulum` (default: by env).
    #[arg(long)]
    preset: Option<String>,
    /// Override a config key, e.g. `--set bc.epochs=20` (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// The run's seed (default 0; with --resume, the run's: another is refused).
    #[arg(long)]
    seed: Option<u64>,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in `--out` from its last finished round. `--rounds` may add rounds; a
    /// different `--seed`, `--expert`, `--env` or config (`--config`, `--set`, `--preset`,
    /// `--beta`, `--max-labels`, `--demos`) is refused.
    #[arg(long)]
    resume: bool,
    /// Overwrite the run folder.
    #[arg(long)]
    force: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    human: HumanArgs,
}

/// Who labels a DAgger run: a built expert, or a person (label mode: an [`Expert`]; takeover:
/// the HG-DAgger loop of [`crate::human::takeover_round`]).
enum Driver {
    Expert(Box<dyn Expert>),
    Label(HumanExpert),
    Takeover(Ui),
}

impl Driver {
    /// Close a person's UI and append the session to the run's `human.json`.
    fn close(&mut self, run: &Path) -> Result<()> {
        let session = match self {
            Driver::Expert(_) => return Ok(()),
            Driver::Label(h) => {
                h.close();
                h.session()
            }
            Driver::Takeover(ui) => {
                ui.close();
                ui.session()
            }
        };
        crate::human::record(&run.join("human.json"), &session)
    }
    fn secs_per_label(&self) -> Option<f64> {
        let s = match self {
            Driver::Expert(e) => return e.stats().map(|s| s.mean_secs()),
            Driver::Label(h) => h.session(),
            Driver::Takeover(ui) => ui.session(),
        };
        (s.labels > 0).then(|| s.seconds / s.labels as f64)
    }
}

/// A DAgger run stopped by an error mid-round: save the trainer (with the round in progress) and
/// say so in the error.
fn interrupted(run: &RunDir, trainer: &DaggerTrainer, e: anyhow::Error) -> anyhow::Error {
    let kept = trainer.round_in_progress().map_or(0, |p| p.labels());
    let round = trainer.rounds_done() + 1;
    match trainer.save(run.root()) {
        Ok(()) => e.context(format!(
            "DAgger stopped in round {round}; the state was saved with the {kept} labels of that round gathered so far \
             ({} labels in all): `mimic dagger --out {} --resume` continues it",
            trainer.labels_used(),
            run.root().display()
        )),
        Err(se) => e.context(format!("DAgger stopped in round {round}, and saving its state failed too: {se}")),
    }
}

fn default_preset(env: &dyn Simulator) -> &'static str {
    if env.tabular().is_some() {
        "tabular"
    } else if env.spec().id == "CartPole-v1" {
        "cartpole"
    } else if env.spec().action_space.n().is_none() {
        "pendulum"
    } else {
        "default"
    }
}

/// Write metrics.csv and the curve of a DAgger run from its reports.
fn write_dagger_outputs(run: &RunDir, env: &str, reports: &[RoundReport]) -> Result<()> {
    let mut csv = Csv::new(&[
        "round",
        "beta",
        "labels_used",
        "dataset_size",
        "online_loss",
        "online_disagreement",
        "train_loss",
        // The greedy return on the run's selection episodes (what picks the best round); reported
        // numbers come from the report episodes (`final_report`), not from this column.
        "select_return",
        "expert_secs_per_label",
    ]);
    let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    for r in reports {
        csv.row(&[
            r.round.to_string(),
            r.beta.to_string(),
            r.labels_used.to_string(),
            r.dataset_size.to_string(),
            opt(r.online_loss),
            opt(r.online_disagreement),
            opt(r.train_loss),
            opt(r.eval_return),
            opt(r.expert_secs_per_label),
        ]);
    }
    run.write("metrics.csv", csv.as_str().as_bytes())?;
    let pts: Vec<(f64, f64)> =
        reports.iter().filter_map(|r| r.eval_return.map(|g| (r.labels_used as f64, g))).collect();
    let title = format!("DAgger on {env}");
    let chart = Chart {
        title: &title,
        x_label: "expert labels used",
        y_label: "mean evaluation return",
        x_scale: Scale::Linear,
        y_scale: Scale::Linear,
    };
    write_plot(&run.path("curve"), &chart, &[Series::line("DAgger learner", pts)])
}

/// The DAgger config that `args` describe for `env`: the preset (or the env's default), the
/// `--config` file, `--set`, then `--rounds`, `--beta`, `--max-labels`.
fn dagger_config(args: &DaggerArgs, env: &dyn Simulator) -> Result<DaggerConfig> {
    let base = dagger_preset(args.preset.as_deref().unwrap_or(default_preset(env)))?;
    let mut cfg: DaggerConfig = resolve(base, &args.config, &args.sets)?;
    if let Some(r) = args.rounds {
        cfg.rounds = r;
    }
    if let Some(b) = &args.beta {
        cfg.beta = b.parse::<BetaSchedule>()?;
    }
    if args.max_labels.is_some() {
        cfg.max_labels = args.max_labels;
    }
    Ok(cfg)
}

/// `mimic dagger --resume`: open the run, refuse what would change it, honour more rounds.
fn resume_dagger(args: &DaggerArgs, env: &dyn Simulator) -> Result<(RunDir, RunInfo, DaggerTrainer)> {
    let run = RunDir::open_locked(&args.out)?;
    let mut info = run.info()?;
    let dir = args.out.display();
    if info.algo != "dagger" {
        bail!("{dir} is a {} run, not a dagger run; --resume continues the run it finds", info.algo);
    }
    if info.env != args.env {
        bail!(
            "--env {}: the run in {dir} was trained on {}; a resumed run keeps its env",
            args.env,
            info.env
        );
    }
    if info.env_kwargs != super::recorded_kwargs(&args.env_kwargs) {
        bail!(
            "--env-kwargs '{}': the run in {dir} was trained with '{}'; a resumed run keeps its env",
            args.env_kwargs,
            info.env_kwargs.as_deref().unwrap_or("")
        );
    }
    if let Some(s) = args.seed {
        if s != info.seed {
            bail!("--seed {s}: the run in {dir} has seed {}; a resumed run keeps its seed (start a new run for another)", info.seed);
        }
    }
    let recorded = info.expert.clone().unwrap_or_else(|| "heuristic".into());
    if let Some(e) = &args.expert {
        // The same expert, written differently (spacing, quoting) or with another `cmd:` timeout
        // (a program that needs longer on this machine), is the same expert: the resumed session
        // uses the timeout given now.
        let same_program = match (e.parse::<ExpertSpec>(), recorded.parse::<ExpertSpec>()) {
            (Ok(ExpertSpec::Command(a)), Ok(ExpertSpec::Command(b))) => {
                a.argv == b.argv && a.handshake == b.handshake && a.protocol == b.protocol
            }
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if !same_program {
            bail!("--expert {e}: the run in {dir} was labelled by {recorded}; a resumed run keeps its expert (start a new run for another)");
        }
        info.expert = Some(e.clone());
    }
    if args.demos.is_some() {
        bail!(
            "--demos: the run in {dir} already has its D_0; a resumed run cannot take other demonstrations"
        );
    }
    let mut trainer = DaggerTrainer::load(run.root()).with_context(|| format!("resuming {dir}"))?;
    let saved = trainer.config().clone();
    if args.preset.is_some()
        || args.config.is_some()
        || !args.sets.is_empty()
        || args.beta.is_some()
        || args.max_labels.is_some()
    {
        let given = dagger_config(args, env)?;
        let changes = super::train::config_changes(&saved, &given, &["rounds"])?;
        if !changes.is_empty() {
            bail!(
                "the options given change the config of the run in {dir}, which a resumed run cannot do:\n  {}\n(start a new run for another config; --rounds gives a resumed run more rounds)",
                changes.join("\n  ")
            );
        }
        if args.rounds.is_none() && given.rounds != saved.rounds {
            trainer.set_rounds(given.rounds)?;
        }
    }
    if let Some(r) = args.rounds {
        trainer.set_rounds(r).map_err(|e| anyhow::anyhow!("--rounds {r}: {e}"))?;
    }
    info.expert = Some(recorded);
    info.push_resume();
    run.write_info(&info)?;
    run.write_toml("config.toml", trainer.config())?;
    Ok((run, info, trainer))
}

pub fn dagger(args: DaggerArgs) -> Result<()> {
    if let Some(e) = args.expert.as_deref().filter(|e| e.trim() != "human") {
        args.human.refuse_without_human(e)?;
    }
    let mut env = super::make_env_with(&args.env, &args.env_kwargs)?;
    let (run, info, mut trainer) = if args.resume {
        resume_dagger(&args, &*env)?
    } else {
        // Everything is checked (expert, config, demonstrations, trainer) before the run folder
        // is touched.
        let cfg = dagger_config(&args, &*env)?;
        let demos = match &args.demos {
            Some(p) => {
                let ds = mimic::data::read_dataset(p)?;
                Some(
                    Demos::from_dataset_for(&ds, env.spec())
                        .with_context(|| format!("demonstrations {}", p.display()))?,
                )
            }
            None => None,
        };
        let seed = args.seed.unwrap_or(0);
        let expert = args.expert.clone().unwrap_or_else(|| "heuristic".into());
        if expert.parse::<ExpertSpec>()? == ExpertSpec::Human {
            args.human.mode(Mode::Label, &[Mode::Label, Mode::Takeover], "mimic dagger")?;
            crate::human::check(env.spec())?;
        } else {
            expert_for(&expert, &*env)?;
        }
        let mut rng = mimic::rng::split(seed, "dagger");
        let t = DaggerTrainer::new(cfg, env.spec(), demos.as_ref(), EpisodeSeeds::new(seed)?, &mut rng)?;
        let run = RunDir::create(&args.out, args.force)?;
        let mut info = RunInfo::new("dagger", &args.env, seed).with_env_kwargs(&args.env_kwargs);
        info.expert = Some(expert);
        run.write_info(&info)?;
        run.write_toml("config.toml", t.config())?;
        (run, info, t)
    };
    let spec: ExpertSpec = info.expert.as_deref().unwrap_or("heuristic").parse()?;
    if spec != ExpertSpec::Human {
        args.human.refuse_without_human(&spec.to_string())?;
    }
    // A signal stops the round at the next label; the round in progress is saved for --resume.
    let stop = crate::signals::install()?;
    let mut driver = if spec == ExpertSpec::Human {
        let mode = args.human.mode(Mode::Label, &[Mode::Label, Mode::Takeover], "mimic dagger")?;
        let title = format!("mimic dagger · {} · {}", args.env, run.root().display());
        let mut ui = Ui::open(title, env.spec(), mode, &args.human)?;
        ui.watch(&stop);
        ui.shared.lock().unwrap_or_else(|p| p.into_inner()).labels_before = trainer.labels_used();
        match mode {
            Mode::Takeover => Driver::Takeover(ui),
            _ => Driver::Label(HumanExpert::new(ui)),
        }
    } else {
        Driver::Expert(Box::new(Interruptible::new(build_expert(&spec, &*env)?, stop.clone())))
    };
    let human = !matches!(driver, Driver::Expert(_));
    let rounds = trainer.config().rounds as u64;
    // The terminal UI owns the screen: no bar and no rows (metrics.csv has them).
    let pb = if human { indicatif::ProgressBar::hidden() } else { crate::progress::bar(rounds, "rounds") };
    pb.set_position(trainer.rounds_done() as u64);
    if !args.json && !human {
        println!(
            "{:>5} {:>6} {:>8} {:>8} {:>12} {:>12} {:>13}",
            "round", "β", "labels", "|D|", "online loss", "disagree", "select_return"
        );
    }
    let fmt = |x: Option<f64>, p: usize| x.map(|v| format!("{v:.p$}")).unwrap_or_else(|| "-".into());
    // Rows go to stdout whether or not it is a terminal (`| cat`, a log file); the bar, on
    // stderr, is suspended while a row prints.
    for r in trainer.reports() {
        if !args.json && !human {
            crate::progress::println(
                &pb,
                &format!(
                    "{:>5} {:>6.3} {:>8} {:>8} {:>12} {:>12} {:>13}  (resumed)",
                    r.round,
                    r.beta,
                    r.labels_used,
                    r.dataset_size,
                    fmt(r.online_loss, 4),
                    fmt(r.online_disagreement, 3),
                    fmt(r.eval_return, 1)
                ),
            );
        }
    }
    loop {
        let i = trainer.rounds_done() + 1;
        let beta = trainer.config().beta.beta(i);
        let result: Result<Option<RoundReport>> = match &mut driver {
            Driver::Expert(e) => trainer.run_round(&mut *env, &mut **e).map_err(Into::into),
            Driver::Label(h) => {
                {
                    let shared = h.shared();
                    let mut s = shared.lock().unwrap_or_else(|p| p.into_inner());
                    s.round = Some((i, beta));
                    s.learner = Some(trainer.policy().clone());
                }
                trainer.run_round(&mut *env, h).map_err(Into::into)
            }
            Driver::Takeover(ui) => {
                ui.shared.lock().unwrap_or_else(|p| p.into_inner()).round = Some((i, beta));
                crate::human::takeover_round(ui, &mut trainer, &mut *env)
            }
        };
        let r = match result {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => {
                // The round in progress keeps its labels in the trainer: save them, so that
                // `--resume` continues the round instead of losing what the expert gave.
                pb.finish_and_clear();
                let quit = crate::human::is_quit(&e);
                if quit {
                    // The trainer's state first (it holds the labels), then the session record:
                    // a failure to write human.json must not lose the round.
                    let saved = trainer.save(run.root());
                    let closed = driver.close(run.root());
                    saved?;
                    closed?;
                    let kept = trainer.round_in_progress().map_or(0, |p| p.labels());
                    let msg = format!(
                        "quit in round {i}: saved the run with the {kept} labels of that round so far ({} labels in all); \
                         `mimic dagger --out {} --resume` continues",
                        trainer.labels_used(),
                        run.root().display()
                    );
                    if args.json {
                        return super::print_json(&serde_json::json!({
                            "quit": true, "round": i, "round_labels": kept,
                            "labels_used": trainer.labels_used(), "run": run.root().display().to_string(),
                        }));
                    }
                    println!("{msg}");
                    return Ok(());
                }
                let e = interrupted(&run, &trainer, e);
                if let Err(ce) = driver.close(run.root()) {
                    return Err(e.context(format!("and writing human.json failed: {ce:#}")));
                }
                return Err(e);
            }
        };
        // Save after every round: a kill loses at most the round in progress.
        trainer.save(run.root())?;
        save_policy(&run, "policy", trainer.policy())?;
        write_dagger_outputs(&run, &args.env, trainer.reports())?;
        pb.set_position(r.round as u64);
        crate::output::test_exit_point(r.round as u64);
        if !args.json && !human {
            crate::progress::println(
                &pb,
                &format!(
                    "{:>5} {:>6.3} {:>8} {:>8} {:>12} {:>12} {:>13}",
                    r.round,
                    r.beta,
                    r.labels_used,
                    r.dataset_size,
                    fmt(r.online_loss, 4),
                    fmt(r.online_disagreement, 3),
                    fmt(r.eval_return, 1)
                ),
            );
        }
    }
    pb.finish_and_clear();
    driver.close(run.root())?;
    let outcome = trainer.outcome();
    save_policy(&run, "policy", &outcome.last)?;
    save_policy(&run, "best_policy", &outcome.best)?;
    write_dagger_outputs(&run, &args.env, &outcome.reports)?;
    let last = outcome.reports.last();
    // The numbers to report: the last and the best policy on the run's report episodes, not on
    // the selection episodes that chose the best round.
    let eval_episodes = trainer.config().eval_episodes;
    let report = if eval_episodes > 0 { Some(trainer.final_report(&mut *env, eval_episodes)?) } else { None };
    #[derive(Serialize)]
    struct Out {
        env: String,
        expert: String,
        rounds: usize,
        labels_used: usize,
        best_round: usize,
        /// the last round's return on the selection episodes (what chose the best round)
        final_eval_return: Option<f64>,
        /// the last policy's mean return on the report episodes
        report_return_last: Option<f64>,
        /// the best round's policy's mean return on the report episodes
        report_return_best: Option<f64>,
        /// report episodes and the seed of the first (episode k: + k)
        report_episodes: usize,
        report_first_seed: Option<u64>,
        expert_secs_per_label: Option<f64>,
        run: String,
    }
    let o = Out {
        env: args.env.clone(),
        expert: info.expert.clone().unwrap_or_else(|| spec.to_string()),
        rounds: outcome.reports.len(),
        labels_used: trainer.labels_used(),
        best_round: outcome.best_round,
        final_eval_return: last.and_then(|r| r.eval_return),
        report_return_last: report.as_ref().and_then(|r| r.last.mean_return()),
        report_return_best: report.as_ref().and_then(|r| r.best.mean_return()),
        report_episodes: report.as_ref().map_or(0, |r| r.episodes.episodes),
        report_first_seed: report.as_ref().map(|r| r.episodes.first_seed),
        expert_secs_per_label: driver.secs_per_label(),
        run: run.root().display().to_string(),
    };
    if args.json {
        return super::print_json(&o);
    }
    println!(
        "DAgger on {} with {}: {} rounds, {} labels, best round {}; wrote {}",
        o.env, o.expert, o.rounds, o.labels_used, o.best_round, o.run
    );
    if let (Some(l), Some(b), Some(s)) = (o.report_return_last, o.report_return_best, o.report_first_seed) {
        println!(
            "report episodes ({} from seed {s}, not used to choose the best round): last policy {l:.1}, best round's {b:.1}",
            o.report_episodes
        );
    }
    Ok(())
}

/// How well the policy of a BC/DAgger run fits expert demonstrations (for `mimic eval --demos`):
/// the mean log-likelihood log π̂(a*|s) of their actions (the imitation reward) and the
/// disagreement with them.
pub fn demo_fit(run: &Path, env: &mimic::env::EnvSpec, demos: &Path) -> Result<(f64, f64)> {
    let mut policy = load_policy(run, &env.id)?;
    let ds = mimic::data::read_dataset(demos)?;
    let d =
        Demos::from_dataset_for(&ds, env).with_context(|| format!("demonstrations {}", demos.display()))?;
    Ok((policy.mean_log_likelihood(d.obs(), d.labels()), policy.disagreement(d.obs(), d.labels(), None, 0.1)))
}
