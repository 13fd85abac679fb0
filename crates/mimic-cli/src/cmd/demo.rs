//! `mimic demo`: the main job on built-in defaults. By default (issue 12) Behavior Cloning
//! against DAgger on `Racing-v0`: the `mppi-race` expert plans on the privileged state, a lidar
//! MLP learns from it ([`mimic::experiments::racing`], its demo preset), per round crashes per
//! lap and completion are printed, and the pictures (track with paths and crashes, crashes per
//! lap) are written into the run folder. `--env CartPole-v1` runs the CartPole demo below:
//! CartPole-v1 with the scripted (heuristic) expert, at the same expert-label budget.
//!
//! DAgger runs `rounds` rounds of `labels_per_round` labels (β linear over 2 rounds: the expert
//! drives round 1, the learner afterwards). After each round, BC is trained on the same number of
//! expert labels, taken from the expert's own rollouts. Both learners are the same class (an MLP
//! 32×32 by default) trained by the same BC config. For each we report the mean return over the
//! run's report episodes (`mimic::seeds`: neither BC's demonstrations nor DAgger's rollouts, both
//! training episodes, nor DAgger's selection episodes) and the disagreement with the expert **on the learner's own state distribution**
//! (the lecture's ε under d^{π̂}, measured by rolling the learner out and asking the expert).

use std::path::PathBuf;

use anyhow::{bail, Result};
use mimic::algos::bc::{self, BcConfig, Demos};
use mimic::algos::dagger::{self, BetaSchedule, DaggerConfig, DaggerTrainer};
use mimic::policy::{LearnedPolicy, PolicyClass};
use mimic::env::Simulator;
use mimic::eval::EvalEpisodes;
use mimic::experts::{build_expert, Expert, ExpertSpec};
use mimic::policy::Policy;
use mimic::seeds::{EpisodeSeeds, Purpose};
use serde::Serialize;

use crate::output::{Csv, RunDir, RunInfo};
use crate::plot::{write_plot, Chart, Scale, Series};

/// Arguments of `mimic demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment: `Racing-v0` (the racing comparison, expert mppi-race) or an env with a
    /// heuristic expert, e.g. `CartPole-v1`.
    #[arg(long, default_value = "Racing-v0")]
    env: String,
    /// Env kwargs `key=value,...` (Racing-v0: on top of the demo's `track=circuit,obs=lidar,speed=6`;
    /// see `docs/racing.md`); recorded in `run.toml`.
    #[arg(long = "env-kwargs", default_value = "")]
    env_kwargs: String,
    /// Expert spec (see `mimic dagger --help`).
    #[arg(long, default_value = "heuristic")]
    expert: String,
    /// DAgger rounds; BC gets the same label budget after each (default 5; Racing-v0: 8).
    #[arg(long)]
    rounds: Option<usize>,
    /// Expert labels collected per round, exactly (a round's last episode is cut at its budget;
    /// default 500; Racing-v0: 200).
    #[arg(long)]
    labels_per_round: Option<usize>,
    /// Learner class: `mlp` (32×32, imitation's default) or `linear`.
    #[arg(long, default_value = "mlp")]
    policy: String,
    /// Evaluation episodes per learner and round (default 10; Racing-v0: 50, the expert row 2).
    #[arg(long)]
    episodes: Option<usize>,
    /// Seed (Racing-v0: the first run seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Racing-v0: run seeds `seed, seed + 1, ...` (default 3). The CartPole demo runs one.
    #[arg(long)]
    seeds: Option<usize>,
    /// Output folder (default: runs/demo, or runs/demo-2, ... if that exists).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Overwrite `--out`.
    #[arg(long)]
    force: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Disagreement with the expert on the learner's own states: roll out `policy`, label each state.
fn on_policy_disagreement(
    env: &mut dyn Simulator,
    policy: &mut LearnedPolicy,
    expert: &mut dyn Expert,
    seed: u64,
    episodes: usize,
) -> Result<f64> {
    let mut rng = mimic::rng::split(seed, "demo/disagreement");
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let (mut n, mut differ) = (0usize, 0usize);
    for k in 0..episodes {
        env.reset(Some(seed + k as u64), &mut obs)?;
        expert.reset();
        loop {
            let a = policy.act(&obs, &mut rng);
            let star = expert.label(&*env, &obs, &mut rng)?;
            n += 1;
            differ += (a != star) as usize;
            if env.step(&a, &mut obs)?.done() {
                break;
            }
        }
    }
    Ok(differ as f64 / n.max(1) as f64)
}

#[derive(Serialize)]
struct Row {
    round: usize,
    labels: usize,
    bc_return: f64,
    bc_disagreement: f64,
    dagger_return: f64,
    dagger_disagreement: f64,
}

fn default_out(args: &Args) -> PathBuf {
    match &args.out {
        Some(p) => p.clone(),
        None => (1..)
            .map(
                |k| if k == 1 { PathBuf::from("runs/demo") } else { PathBuf::from(format!("runs/demo-{k}")) },
            )
            .find(|p| !p.exists())
            .expect("a free name"),
    }
}

pub fn run(args: Args) -> Result<()> {
    if args.env == mimic::envs::racing::ID {
        return racing_demo(args);
    }
    let started = std::time::Instant::now();
    let out = default_out(&args);
    if args.seeds.is_some_and(|n| n != 1) {
        bail!("--seeds: the {} demo runs one seed (Racing-v0's runs several)", args.env);
    }
    let rounds = args.rounds.unwrap_or(5);
    let labels_per_round = args.labels_per_round.unwrap_or(500);
    let episodes = args.episodes.unwrap_or(10);
    // Everything is checked (env, expert, learner, config) before the run folder is touched.
    if rounds == 0 || labels_per_round == 0 {
        bail!("--rounds and --labels-per-round must be at least 1 (got {} and {})", rounds, labels_per_round);
    }
    let mut env = super::make_env_with(&args.env, &args.env_kwargs)?;
    let spec = env.spec().clone();
    let expert_spec: ExpertSpec = args.expert.parse()?;
    let mut expert = build_expert(&expert_spec, &*env)?;
    let policy = match args.policy.as_str() {
        "mlp" => PolicyClass::mlp32(),
        "linear" => PolicyClass::Linear,
        other => bail!("unknown --policy '{other}': expected mlp or linear"),
    };
    let bc_cfg = BcConfig { policy, ..BcConfig::cartpole() };
    let budget = rounds * labels_per_round;
    // Each round spends exactly `labels_per_round` labels: the budget is raised by that much
    // before each round (the round's last episode is cut at it), so `--rounds 2
    // --labels-per-round 200` runs two rounds of 200 even when one episode is longer.
    let cfg = DaggerConfig {
        rounds: rounds,
        beta: BetaSchedule::Linear { rounds: 2 },
        min_episodes: 1,
        min_steps: labels_per_round,
        bc: bc_cfg.clone(),
        eval_episodes: episodes,
        max_labels: Some(labels_per_round),
        ..DaggerConfig::default()
    };
    let seeds = EpisodeSeeds::new(args.seed)?;
    let mut trainer = DaggerTrainer::new(
        cfg.clone(),
        &spec,
        None,
        seeds,
        &mut mimic::rng::split(args.seed, "demo/dagger"),
    )?;
    let run = RunDir::create(&out, args.force)?;
    let mut info = RunInfo::new("demo", &args.env, args.seed).with_env_kwargs(&args.env_kwargs);
    info.expert = Some(args.expert.clone());
    run.write_info(&info)?;
    run.write_toml("config.toml", &DaggerConfig { max_labels: Some(budget), ..cfg.clone() })?;
    // BC's data: the expert acting alone, as many labels as DAgger will use in total.
    let mut rng = mimic::rng::split(args.seed, "demo/expert");
    let (all_demos, demo_returns) = dagger::collect_demos(
        &mut *env,
        &mut *expert,
        1_000,
        seeds.first(Purpose::Train),
        Some(budget),
        &mut rng,
    )?;
    // DAgger's rollouts continue after BC's demonstration episodes.
    trainer.skip_train_episodes(demo_returns.len() as u64)?;
    let report = EvalEpisodes::of(&seeds, Purpose::Report, episodes)?;
    let eval_seed = report.first_seed;
    let mut eval_rng = mimic::rng::split(args.seed, "demo/evaluate");
    let pb = crate::progress::bar(rounds as u64, "rounds");
    let mut rows = Vec::new();
    loop {
        trainer.set_max_labels(Some((trainer.rounds_done() + 1) * labels_per_round));
        let Some(r) = trainer.run_round(&mut *env, &mut *expert)? else { break };
        if r.new_labels == 0 {
            break; // the label budget is spent
        }
        let labels = r.labels_used;
        // BC on the first `labels` expert labels.
        let mut prefix = Demos::for_spec(&spec);
        for i in 0..labels.min(all_demos.len()) {
            prefix.push(all_demos.obs_at(i), &all_demos.labels().get(i))?;
        }
        let (mut bc_pi, _) =
            bc::train(&bc_cfg, &prefix, None, &mut mimic::rng::split(args.seed, "demo/bc"), |_| {})?;
        let bc_ret = mimic::eval::evaluate(&mut *env, &mut bc_pi, report, &mut eval_rng)?.returns();
        let mut dg_pi = trainer.policy().clone();
        let dg_ret = mimic::eval::evaluate(&mut *env, &mut dg_pi, report, &mut eval_rng)?.returns();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let row = Row {
            round: r.round,
            labels,
            bc_return: mean(&bc_ret),
            bc_disagreement: on_policy_disagreement(&mut *env, &mut bc_pi, &mut *expert, eval_seed, 3)?,
            dagger_return: mean(&dg_ret),
            dagger_disagreement: on_policy_disagreement(&mut *env, &mut dg_pi, &mut *expert, eval_seed, 3)?,
        };
        pb.inc(1);
        rows.push(row);
    }
    pb.finish_and_clear();
    let mut csv = Csv::new(&[
        "round",
        "labels",
        "bc_return",
        "bc_disagreement",
        "dagger_return",
        "dagger_disagreement",
    ]);
    for r in &rows {
        csv.row(&[
            r.round.to_string(),
            r.labels.to_string(),
            r.bc_return.to_string(),
            r.bc_disagreement.to_string(),
            r.dagger_return.to_string(),
            r.dagger_disagreement.to_string(),
        ]);
    }
    run.write("metrics.csv", csv.as_str().as_bytes())?;
    let title = format!("BC vs DAgger on {} ({} expert)", args.env, args.expert);
    let chart = Chart {
        title: &title,
        x_label: "expert labels",
        y_label: &format!("mean return over {} episodes", episodes),
        x_scale: Scale::Linear,
        y_scale: Scale::Linear,
    };
    let pts = |f: fn(&Row) -> f64| rows.iter().map(|r| (r.labels as f64, f(r))).collect::<Vec<_>>();
    write_plot(
        &run.path("curve"),
        &chart,
        &[
            Series::line("Behavior Cloning", pts(|r| r.bc_return)),
            Series::line("DAgger", pts(|r| r.dagger_return)),
        ],
    )?;
    let secs = started.elapsed().as_secs_f64();
    if args.json {
        #[derive(Serialize)]
        struct Out<'a> {
            env: &'a str,
            rows: &'a [Row],
            seconds: f64,
            run: String,
        }
        return super::print_json(&Out {
            env: &args.env,
            rows: &rows,
            seconds: secs,
            run: run.root().display().to_string(),
        });
    }
    println!(
        "BC vs DAgger on {} with the {} expert, {} learner, same label budget",
        args.env, args.expert, args.policy
    );
    println!("(disagreement: fraction of the learner's own states where it acts unlike the expert)");
    println!(
        "{:>5} {:>7} | {:>10} {:>9} | {:>10} {:>9}",
        "round", "labels", "BC return", "BC disagr", "DAgger ret", "DA disagr"
    );
    for r in &rows {
        println!(
            "{:>5} {:>7} | {:>10.1} {:>9.3} | {:>10.1} {:>9.3}",
            r.round, r.labels, r.bc_return, r.bc_disagreement, r.dagger_return, r.dagger_disagreement
        );
    }
    println!("wrote {}/metrics.csv and curve.png/.svg in {secs:.1} s", run.root().display());
    Ok(())
}

/// The racing demo: [`mimic::experiments::racing`] on its demo preset (8 rounds, 3 seeds), per seed and
/// round crashes per lap and completion printed, then their means over the seeds; results and
/// pictures in the run folder.
fn racing_demo(args: Args) -> Result<()> {
    use mimic::experiments::racing::{self, RacingConfig};
    let started = std::time::Instant::now();
    let out = default_out(&args);
    if args.expert != "heuristic" && args.expert != "mppi-race" {
        bail!("--expert {}: the racing demo's expert is mppi-race", args.expert);
    }
    if args.policy != "mlp" {
        bail!("--policy {}: the racing demo's learner is the lidar MLP (mlp)", args.policy);
    }
    let mut cfg = RacingConfig { seed: args.seed, ..RacingConfig::demo() };
    cfg.seeds = args.seeds.unwrap_or(cfg.seeds);
    if !args.env_kwargs.is_empty() {
        // Checked alone first (errors name --env-kwargs), then on top of the demo's own kwargs:
        // `--env-kwargs obs=state` keeps its track and speed.
        super::make_env_with(&args.env, &args.env_kwargs)?;
        let base: mimic::envs::EnvKwargs = cfg.env_kwargs.parse()?;
        cfg.env_kwargs = base.merged(&args.env_kwargs.parse()?).to_string();
    }
    cfg.rounds = args.rounds.unwrap_or(cfg.rounds);
    cfg.labels_per_round = args.labels_per_round.unwrap_or(cfg.labels_per_round);
    cfg.eval_episodes = args.episodes.unwrap_or(cfg.eval_episodes);
    // The env and kwargs, then the rest, are checked before the run folder is touched.
    super::make_env_with(&args.env, &cfg.env_kwargs)?;
    cfg.validate()?;
    let run = RunDir::create(&out, args.force)?;
    let mut info = RunInfo::new("demo", &args.env, args.seed).with_env_kwargs(&cfg.env_kwargs);
    info.expert = Some("mppi-race".into());
    run.write_info(&info)?;
    run.write_toml("config.toml", &cfg)?;
    if !args.json {
        println!(
            "BC vs DAgger on Racing-v0 ({}), expert mppi-race, learner: lidar MLP; {} rounds of {} labels, β_i = {}^i; {} seed(s) from {}",
            cfg.env_kwargs, cfg.rounds, cfg.labels_per_round, cfg.beta0, cfg.seeds, cfg.seed
        );
        println!(
            "{:>4} {:>5} {:>7} | {:>14} {:>13} | {:>14} {:>13}",
            "seed", "round", "labels", "BC crashes/lap", "BC completion", "DAgger crash/l", "DAgger compl."
        );
    }
    let json = args.json;
    let res = racing::run(&cfg, |seed, b, d| {
        if !json {
            println!(
                "{:>4} {:>5} {:>7} | {:>14.2} {:>13.2} | {:>14.2} {:>13.2}",
                seed,
                b.round,
                b.labels,
                b.drive.crashes_per_lap,
                b.drive.completion,
                d.drive.crashes_per_lap,
                d.drive.completion
            );
        }
    })?;
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let (_, summary) = super::racing::write_results(&run, &res, &command)?;
    if json {
        return super::print_json(&summary);
    }
    println!("mean ± std over the {} seed(s):", cfg.seeds);
    println!(
        "{:>5} {:>7} | {:>14} {:>13} | {:>14} {:>13}",
        "round", "labels", "BC crashes/lap", "BC completion", "DAgger crash/l", "DAgger compl."
    );
    for round in 0..cfg.rounds {
        if let (Some(b), Some(d)) = (res.row("bc", round), res.row("dagger", round)) {
            let pm = |(m, s): (f64, f64)| format!("{m:.2} ± {s:.2}");
            println!(
                "{:>5} {:>7} | {:>14} {:>13} | {:>14} {:>13}",
                round,
                b.labels,
                pm(b.crashes_per_lap),
                pm(b.completion),
                pm(d.crashes_per_lap),
                pm(d.completion)
            );
        }
    }
    if let Some(e) = res.row("expert", cfg.rounds - 1) {
        println!("expert: crashes/lap {:.2}, completion {:.2}", e.crashes_per_lap.0, e.completion.0);
    }
    println!(
        "wrote {}/{{results.md, results.csv, paths.png, paths.svg, crashes_per_lap.png, crashes_per_lap.svg}} in {:.0} s",
        run.root().display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
