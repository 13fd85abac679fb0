//! `mimic experiment NAME`: the lecture's claims as runnable experiments (see docs/experiments.md).
//!
//! Each experiment writes `results.md` (the table with mean ± std over seeds, and the exact
//! command), `results.csv` and its plots (PNG and SVG) into `--out`, and shows a progress bar on
//! stderr. `--json` prints one JSON summary object on stdout.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Result};
use indicatif::ProgressBar;
use mimic::experiments::compounding_error::{self, CompoundingErrorConfig};
use mimic::experiments::dagger_regret::{self, DaggerRegretConfig};
use mimic::experiments::distribution_shift::{self, DistributionShiftConfig};
use serde_json::json;

use crate::output::{mean_std, Csv, RunDir};
use crate::plot::{write_plot, Chart, Scale, Series};

/// Which experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Name {
    /// The lecture's three-state MDP: supervised error ε, value gap εγ/(1−γ)², exact and Monte-Carlo.
    DistributionShift,
    /// BC's O(εT²) against DAgger's O(εT) on Tightrope-v0, with fitted exponents.
    CompoundingError,
    /// FTRL and OGD against each adversary: regret and regret/√T against T, with the bounds.
    FtrlRegret,
    /// DAgger as online learning: average regret per round, next to BC.
    DaggerRegret,
    /// Ernst et al. (2005)'s car on the hill: FQI with extra-trees, k-NN, kernel averager, MLP.
    CarOnHill,
    /// When imitation fails: policy heads on a multimodal expert, history on a non-Markovian
    /// one, gated against plain DAgger.
    FailureModes,
    /// BC vs DAgger on Racing-v0 (lidar MLP, mppi-race expert), crashes per lap per round.
    Racing,
}

impl Name {
    fn slug(self) -> &'static str {
        match self {
            Name::DistributionShift => "distribution-shift",
            Name::CompoundingError => "compounding-error",
            Name::FtrlRegret => "ftrl-regret",
            Name::DaggerRegret => "dagger-regret",
            Name::CarOnHill => "car-on-hill",
            Name::FailureModes => "failure-modes",
            Name::Racing => "racing",
        }
    }
}

/// Arguments of `mimic experiment`.
#[derive(clap::Args)]
pub struct Args {
    /// The experiment to run.
    #[arg(value_enum)]
    name: Name,
    /// Output folder (default: results/NAME).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seeds (default: 5 Monte-Carlo repetitions for distribution-shift, 20 for
    /// compounding-error, 5 games for ftrl-regret, 10 for dagger-regret; 5 for
    /// dagger-regret through the main trainer).
    #[arg(long)]
    seeds: Option<usize>,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Environment for dagger-regret: Tightrope-v0 or a tabular env (exact tabular learner), or any
    /// env with an expert, e.g. CartPole-v1 (the main DAgger trainer, a learned policy).
    #[arg(long)]
    env: Option<String>,
    /// Expert for dagger-regret through the main trainer (`heuristic`, `optimal`, `search[:D]`,
    /// `mpc[:cem|mppi]`, `policy:RUN`; default heuristic). Given, it selects the main trainer
    /// on tabular envs too.
    #[arg(long)]
    expert: Option<String>,
    /// DAgger rounds N for dagger-regret (default: 20 tabular, 10 through the main trainer).
    #[arg(long)]
    rounds: Option<usize>,
    /// Racing-v0 kwargs for `racing` (default: the experiment's, `track=circuit,obs=lidar,speed=6`).
    #[arg(long = "env-kwargs")]
    env_kwargs: Option<String>,
    /// racing: the learner's hidden layers for a lidar or state observation, e.g. `64,64`
    /// (default the experiment's 32,32).
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    /// racing with obs=camera: the CNN's convolution layers as CHANNELSxKERNELsSTRIDE, e.g.
    /// `8x4s4,16x3s2` (default the experiment's `16x3s2,32x3s2`).
    #[arg(long, value_delimiter = ',')]
    conv: Option<Vec<String>>,
    /// racing: expert labels per round, BC's and DAgger's alike (default the experiment's 200).
    #[arg(long = "labels-per-round")]
    labels_per_round: Option<usize>,
    /// failure-modes: add part 4, the three heads on Racing-v0 with cones (BC and DAgger with the
    /// MPPI expert; about two minutes a seed).
    #[arg(long)]
    weaving: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Overwrite a non-empty output folder.
    #[arg(long)]
    force: bool,
}

fn progress_bar(total: usize, what: &str) -> ProgressBar {
    let pb = crate::progress::bar(total as u64, what);
    pb.set_message(String::new());
    pb
}

/// The command line as it was typed (for `results.md`).
fn command_line() -> String {
    let mut parts = vec!["mimic".to_string()];
    parts.extend(std::env::args().skip(1).map(|a| if a.contains(' ') { format!("'{a}'") } else { a }));
    parts.join(" ")
}

pub fn run(args: Args) -> Result<()> {
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(args.name.slug()));
    if (args.env.is_some() || args.expert.is_some() || args.rounds.is_some())
        && !matches!(args.name, Name::DaggerRegret | Name::Racing)
        || (args.env.is_some() || args.expert.is_some()) && args.name == Name::Racing
    {
        bail!("--env, --expert and --rounds are only for dagger-regret (--rounds also for racing)");
    }
    if args.env_kwargs.is_some() && args.name != Name::Racing {
        bail!("--env-kwargs is only for racing");
    }
    if args.rounds == Some(0) {
        bail!("--rounds must be at least 1");
    }
    if args.weaving && args.name != Name::FailureModes {
        bail!("--weaving is only for failure-modes");
    }
    if args.hidden.is_some() && args.name != Name::Racing {
        bail!("--hidden is only for racing");
    }
    if args.conv.is_some() && args.name != Name::Racing {
        bail!("--conv is only for racing (with obs=camera)");
    }
    if args.labels_per_round.is_some() && args.name != Name::Racing {
        bail!("--labels-per-round is only for racing");
    }
    if args.labels_per_round == Some(0) {
        bail!("--labels-per-round must be at least 1");
    }
    if args.hidden.as_ref().is_some_and(|h| h.is_empty() || h.contains(&0)) {
        bail!("--hidden takes layer widths of at least 1, e.g. 64,64");
    }
    if args.seeds == Some(0) {
        bail!("--seeds must be at least 1");
    }
    let racing_cfg = if args.name == Name::Racing { Some(racing_config(&args)?) } else { None };
    let dir = RunDir::create(&out, args.force)?;
    match args.name {
        Name::DistributionShift => distribution_shift_cmd(&args, &dir),
        Name::CompoundingError => compounding_error_cmd(&args, &dir),
        Name::FtrlRegret => ftrl_regret_cmd(&args, &dir),
        Name::DaggerRegret => dagger_regret_cmd(&args, &dir),
        Name::CarOnHill => car_on_hill_cmd(&args, &dir),
        Name::FailureModes => failure_modes_cmd(&args, &dir),
        Name::Racing => racing_cmd(racing_cfg.expect("built above for racing"), &args, &dir),
    }
}

/// One `--conv` layer, `CHANNELSxKERNELsSTRIDE` (e.g. `16x3s2`), no padding or pooling.
fn parse_conv_layer(text: &str) -> Result<mimic::nn::ConvLayerSpec> {
    let bad = || {
        anyhow::anyhow!(
            "--conv layer {text:?}: expected CHANNELSxKERNELsSTRIDE with each at least 1, e.g. 16x3s2"
        )
    };
    let (c, rest) = text.trim().split_once('x').ok_or_else(bad)?;
    let (k, st) = rest.split_once('s').ok_or_else(bad)?;
    let num = |v: &str| v.parse::<usize>().ok().filter(|&n| n >= 1).ok_or_else(bad);
    Ok(mimic::nn::ConvLayerSpec {
        channels: num(c)?,
        kernel: num(k)?,
        stride: num(st)?,
        padding: 0,
        pool: 0,
    })
}

/// The racing experiment's config from the command line (checked before any folder is made).
fn racing_config(args: &Args) -> Result<mimic::experiments::racing::RacingConfig> {
    use mimic::experiments::racing::RacingConfig;
    let mut cfg = RacingConfig { seeds: args.seeds.unwrap_or(5), seed: args.seed, ..RacingConfig::default() };
    if let Some(r) = args.rounds {
        cfg.rounds = r;
    }
    if let Some(l) = args.labels_per_round {
        cfg.labels_per_round = l;
    }
    if let Some(k) = &args.env_kwargs {
        // obs=camera brings the camera CNN (RacingConfig::with_env_kwargs).
        cfg = cfg.with_env_kwargs(k)?;
    }
    if let Some(layers) = &args.conv {
        let mimic::policy::PolicyClass::Cnn { conv, .. } = &mut cfg.bc.policy else {
            bail!("--conv sets the camera CNN's layers: give --env-kwargs with obs=camera");
        };
        *conv = layers.iter().map(|l| parse_conv_layer(l)).collect::<Result<_>>()?;
    }
    if let Some(h) = &args.hidden {
        if matches!(cfg.bc.policy, mimic::policy::PolicyClass::Cnn { .. }) {
            bail!("--hidden sets an MLP learner; obs=camera uses the camera CNN");
        }
        cfg.bc.policy = mimic::policy::PolicyClass::Mlp { hidden: h.clone() };
    }
    Ok(cfg)
}

/// `mimic experiment racing`: [`mimic::experiments::racing`] over `--seeds` (default 5).
fn racing_cmd(cfg: mimic::experiments::racing::RacingConfig, args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::experiments::racing;
    let pb = progress_bar(cfg.seeds * cfg.rounds, "racing");
    let res = racing::run(&cfg, |seed, b, d| {
        pb.inc(1);
        pb.println(super::racing::round_line(seed, b, d));
    })?;
    pb.finish_and_clear();
    let (md, summary) = super::racing::write_results(dir, &res, &command_line())?;
    if args.json {
        super::print_json(&summary)?;
    } else {
        println!("{md}");
        eprintln!(
            "wrote {}/results.md, results.csv, paths.png/svg and crashes_per_lap.png/svg",
            dir.root().display()
        );
    }
    Ok(())
}

/// Ernst et al. (2005)'s extra-trees score on the car on the hill (FQI, one-step transitions
/// from random states; see docs/value-based.md for where it comes from).
const PAPER_EXTRA_TREES: f64 = 0.295;

fn car_on_hill_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::value::fitted_q::RegressorKind;
    use mimic::experiments::car_on_hill::{self, CarOnHillConfig};
    let mut cfg = CarOnHillConfig::default();
    if std::env::var("MIMIC_CAR_ON_HILL_QUICK").is_ok_and(|v| v == "1") {
        cfg = CarOnHillConfig { seeds: cfg.seeds.clone(), ..CarOnHillConfig::quick() };
        cfg.regressors =
            vec![RegressorKind::ExtraTrees, RegressorKind::Knn, RegressorKind::Kernel, RegressorKind::Mlp];
    }
    let n = args.seeds.unwrap_or(5);
    cfg.seeds = (args.seed..args.seed + n as u64).collect();
    let total = cfg.batch_sizes.len() * cfg.seeds.len() * cfg.regressors.len();
    let pb = progress_bar(total, "car-on-hill");
    let res = car_on_hill::run(&cfg, |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let big = *cfg.batch_sizes.iter().max().expect("validated");
    let n_it = cfg.iterations;
    let mut csv = Csv::new(&["regressor", "batch_size", "seed", "iteration", "score", "fit_seconds"]);
    for r in &res.rows {
        csv.row(&[
            r.regressor.name().to_string(),
            r.batch_size.to_string(),
            r.seed.to_string(),
            r.iteration.to_string(),
            format!("{:.6}", r.score),
            format!("{:.3}", r.fit_seconds),
        ]);
    }
    let mut md = String::new();
    writeln!(md, "# Car on the hill: fitted Q-iteration (Ernst, Geurts & Wehenkel 2005)\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Batches of one-step transitions from uniform random states and actions; FQI for N = {n_it} \
         iterations (γ = 0.95); score = the greedy policy's discounted return averaged over the \
         paper's 289-state grid. Mean ± std over {} seeds of batch generation ({:?}); the \
         uniformly random policy scores {:.3}.\n",
        cfg.seeds.len(),
        cfg.seeds,
        res.random_score
    )?;
    writeln!(md, "| regressor | batch | score (N = {n_it}) | paper | FQI seconds per run |")?;
    writeln!(md, "| --- | ---: | ---: | ---: | ---: |")?;
    let mut summary = serde_json::Map::new();
    for &k in &cfg.regressors {
        let Some((m, sd, _)) = car_on_hill::summary(&res, k, big, n_it) else { continue };
        let secs: Vec<f64> = res
            .rows
            .iter()
            .filter(|r| r.regressor == k && r.batch_size == big && r.iteration == n_it)
            .map(|r| r.fit_seconds)
            .collect();
        let paper =
            if k == RegressorKind::ExtraTrees { format!("{PAPER_EXTRA_TREES:.3}") } else { "–".into() };
        writeln!(md, "| {} | {big} | {} | {paper} | {:.1} |", k.name(), pm((m, sd), 3), ms(&secs).0)?;
        summary.insert(k.name().into(), json!({"mean": m, "std": sd}));
    }
    // Score against batch size (N fixed) and against N (largest batch).
    let mut by_size = Vec::new();
    let mut by_iter = Vec::new();
    for &k in &cfg.regressors {
        let mut pts = Vec::new();
        let mut band = Vec::new();
        for &b in &cfg.batch_sizes {
            if let Some((m, sd, _)) = car_on_hill::summary(&res, k, b, n_it) {
                pts.push((b as f64, m));
                band.push(sd);
            }
        }
        let mut s = Series::line(k.name(), pts);
        s.band = Some(band);
        by_size.push(s);
        if k != RegressorKind::Mlp {
            let mut its: Vec<usize> = cfg.score_at.iter().copied().filter(|&i| i <= n_it).collect();
            its.push(n_it);
            its.sort();
            its.dedup();
            let pts: Vec<(f64, f64)> = its
                .iter()
                .filter_map(|&i| car_on_hill::summary(&res, k, big, i).map(|(m, _, _)| (i as f64, m)))
                .collect();
            by_iter.push(Series::line(k.name(), pts));
        }
    }
    let flat =
        |name: &str, xs: &[f64]| Series::line(name, xs.iter().map(|&x| (x, res.random_score)).collect());
    let sizes: Vec<f64> = cfg.batch_sizes.iter().map(|&b| b as f64).collect();
    by_size.push(flat("random policy", &sizes));
    write_plot(
        &dir.path("score_vs_batch"),
        &Chart::linear(
            "Car on the hill: score against batch size",
            "one-step transitions in the batch",
            &format!("score after N = {n_it}"),
        ),
        &by_size,
    )?;
    by_iter.push(flat("random policy", &[1.0, n_it as f64]));
    write_plot(
        &dir.path("score_vs_iterations"),
        &Chart::linear(
            "Car on the hill: score against FQI iterations",
            "iterations N",
            &format!("score (batch of {big})"),
        ),
        &by_iter,
    )?;
    writeln!(md, "\nPlots: `score_vs_batch.png` (mean ± std over seeds), `score_vs_iterations.png` (mean).")?;
    finish(
        args,
        dir,
        md,
        csv,
        json!({"experiment": "car-on-hill", "random_score": res.random_score, "scores": summary}),
    )
}

/// `run seeds 0–4` (or `run seed 3`) for `n` seeds from `first`.
fn run_seeds(first: u64, n: usize) -> String {
    if n <= 1 {
        format!("run seed {first}")
    } else {
        format!("run seeds {first}–{}", first + n as u64 - 1)
    }
}

fn ms(xs: &[f64]) -> (f64, f64) {
    mean_std(xs)
}

fn pm(x: (f64, f64), digits: usize) -> String {
    format!("{:.d$} ± {:.d$}", x.0, x.1, d = digits)
}

fn finish(args: &Args, dir: &RunDir, md: String, csv: Csv, summary: serde_json::Value) -> Result<()> {
    dir.write("results.md", md.as_bytes())?;
    dir.write("results.csv", csv.as_str().as_bytes())?;
    if args.json {
        super::print_json(&summary)?;
    } else {
        println!("{md}");
        eprintln!("wrote {}/results.md, results.csv and plots", dir.root().display());
    }
    Ok(())
}

fn distribution_shift_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    let seeds = args.seeds.unwrap_or(5);
    let base = DistributionShiftConfig::default();
    let n_cells = base.cells().len();
    let pb = progress_bar(seeds * (n_cells + 1), "distribution-shift");
    let mut results = Vec::with_capacity(seeds);
    for k in 0..seeds {
        let cfg = DistributionShiftConfig { seed: args.seed + k as u64, ..base.clone() };
        let done_before = k * (n_cells + 1);
        results.push(distribution_shift::run(&cfg, &mut |d, _| pb.set_position((done_before + d) as u64))?);
    }
    pb.finish_and_clear();
    let first = &results[0];
    let mut csv = Csv::new(&[
        "epsilon",
        "gamma",
        "lecture_gap",
        "error_exact",
        "error_mc_mean",
        "error_mc_std",
        "error_ci_coverage",
        "value_exact",
        "value_lecture",
        "value_mc_mean",
        "value_mc_std",
        "value_ci_coverage",
        "gap_exact",
        "gap_mc_mean",
        "gap_mc_std",
        "seeds",
    ]);
    let mut md = String::new();
    writeln!(md, "# Distribution shift: supervised error ε, value gap εγ/(1−γ)²\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "The lecture's three-state MDP (`DistributionShift-v0`) and its cloned policy π̂ (a1 at s0 with \
         probability 1 − ε/(1−γ), a2 at s1 and s2). *Exact*: linear solves for d^π*_s0 and V^π̂. \
         *MC*: {} samples per cell and seed — the error from states drawn from d^π*_s0 by geometric \
         stopping, the value from discounted returns of rollouts truncated at γ^H/(1−γ) ≤ 1e-9; \
         mean ± std over {seeds} seeds, and in how many seeds the 99% interval (Wilson for the \
         error, normal for the value) contains the exact number. Episodes (`mimic::seeds`, {}): \
         cell i's error samples are report episodes 2i·n … (2i+1)·n − 1 of the run seed and its \
         value rollouts the next n (n = {}, each sample its own episode); BC's demonstrations are \
         training episodes 0 … {}.\n",
        first.config.episodes,
        run_seeds(args.seed, seeds),
        first.config.episodes,
        first.config.bc_episodes - 1
    )?;
    writeln!(
        md,
        "| ε | γ | εγ/(1−γ)² | error exact | error MC | in CI | V^π̂(s0) exact | lecture γ/(1−γ) − εγ/(1−γ)² | V^π̂(s0) MC | in CI | gap exact | gap MC |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    let (mut exact_pts, mut mc_pts, mut mc_band, mut lecture_pts) = (vec![], vec![], vec![], vec![]);
    let (mut err_exact_pts, mut err_mc_pts, mut err_band) = (vec![], vec![], vec![]);
    let (mut worst_err, mut worst_val) = (0.0f64, 0.0f64);
    let (mut cover_e, mut cover_v, mut cover_n) = (0usize, 0usize, 0usize);
    for (i, c) in first.cells.iter().enumerate() {
        let cells: Vec<_> = results.iter().map(|r| &r.cells[i]).collect();
        let err_mc = ms(&cells.iter().map(|c| c.error_mc).collect::<Vec<_>>());
        let val_mc = ms(&cells.iter().map(|c| c.value_mc).collect::<Vec<_>>());
        let gap_mc = ms(&cells.iter().map(|c| c.gap_mc).collect::<Vec<_>>());
        let ce = cells.iter().filter(|c| c.error_in_ci).count();
        let cv = cells.iter().filter(|c| c.value_in_ci).count();
        (cover_e, cover_v, cover_n) = (cover_e + ce, cover_v + cv, cover_n + seeds);
        worst_err = worst_err.max((c.error_exact - c.epsilon).abs());
        worst_val = worst_val.max((c.value_exact - c.value_lecture).abs());
        writeln!(
            md,
            "| {} | {} | {:.4} | {:.6} | {} | {ce}/{seeds} | {:.4} | {:.4} | {} | {cv}/{seeds} | {:.4} | {} |",
            c.epsilon,
            c.gamma,
            c.gap_lecture,
            c.error_exact,
            pm(err_mc, 5),
            c.value_exact,
            c.value_lecture,
            pm(val_mc, 3),
            c.gap_exact,
            pm(gap_mc, 3)
        )?;
        csv.row(&[
            c.epsilon.to_string(),
            c.gamma.to_string(),
            c.gap_lecture.to_string(),
            c.error_exact.to_string(),
            err_mc.0.to_string(),
            err_mc.1.to_string(),
            format!("{}", ce as f64 / seeds as f64),
            c.value_exact.to_string(),
            c.value_lecture.to_string(),
            val_mc.0.to_string(),
            val_mc.1.to_string(),
            format!("{}", cv as f64 / seeds as f64),
            c.gap_exact.to_string(),
            gap_mc.0.to_string(),
            gap_mc.1.to_string(),
            seeds.to_string(),
        ]);
        exact_pts.push((c.gap_lecture, c.gap_exact));
        lecture_pts.push((c.gap_lecture, c.gap_lecture));
        mc_pts.push((c.gap_lecture, gap_mc.0));
        mc_band.push(gap_mc.1);
        err_exact_pts.push((c.epsilon, c.error_exact));
        err_mc_pts.push((c.epsilon, err_mc.0));
        err_band.push(err_mc.1);
    }
    let bc = &first.bc;
    writeln!(
        md,
        "\nLargest |error exact − ε| = {worst_err:.1e}; largest |V^π̂ exact − lecture| = {worst_val:.1e}. \
         The 99% intervals contained the exact error in {cover_e}/{cover_n} and the exact value in \
         {cover_v}/{cover_n} (cell, seed) pairs.\n"
    )?;
    writeln!(
        md,
        "**Real BC** (tabular ERM on {} expert episodes of {} steps): training samples per state \
         s0 / s1 / s2 = {} / {} / **{}** — s2 never appears in BC's data. Learned policy {:?} (a1 = 0, \
         a2 = 1), expert {:?}, training error {}: BC copies the expert where it has data, and its \
         action at s2 is only the class's fallback, never checked against the expert.\n",
        first.config.bc_episodes,
        first.config.bc_horizon,
        bc.state_counts[0],
        bc.state_counts[1],
        bc.state_counts[2],
        bc.policy,
        bc.expert,
        bc.train_error
    )?;
    writeln!(md, "![value gap](value_gap.png)\n\n![supervised error](supervised_error.png)")?;
    // Sort by the x value so that lines read left to right.
    let sort = |pts: &mut Vec<(f64, f64)>, band: Option<&mut Vec<f64>>| {
        let mut idx: Vec<usize> = (0..pts.len()).collect();
        idx.sort_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0));
        let p2: Vec<_> = idx.iter().map(|&i| pts[i]).collect();
        if let Some(b) = band {
            let b2: Vec<_> = idx.iter().map(|&i| b[i]).collect();
            *b = b2;
        }
        *pts = p2;
    };
    sort(&mut exact_pts, None);
    sort(&mut lecture_pts, None);
    sort(&mut mc_pts, Some(&mut mc_band));
    write_plot(
        &dir.path("value_gap"),
        &Chart {
            title: "Distribution shift: value gap of the cloned policy",
            x_label: "lecture's bound εγ/(1−γ)² (reward units)",
            y_label: "V*(s0) − V^π̂(s0) (reward units)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &[
            Series::line("exact (policy evaluation)", exact_pts),
            Series::with_band(format!("Monte-Carlo, mean ± std over {seeds} seeds"), mc_pts, mc_band),
            Series { dashed: true, ..Series::line("y = εγ/(1−γ)² (lecture)", lecture_pts) },
        ],
    )?;
    sort(&mut err_exact_pts, None);
    sort(&mut err_mc_pts, Some(&mut err_band));
    let eps_line = err_exact_pts.iter().map(|&(e, _)| (e, e)).collect();
    write_plot(
        &dir.path("supervised_error"),
        &Chart {
            title: "Supervised error of π̂ under the expert's distribution d^π*_s0",
            x_label: "ε",
            y_label: "E_{s∼d^π*} P(π̂(s) ≠ π*(s))",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &[
            Series::line("exact (all γ)", err_exact_pts),
            Series::with_band(format!("Monte-Carlo, mean ± std over {seeds} seeds"), err_mc_pts, err_band),
            Series { dashed: true, ..Series::line("y = ε (lecture)", eps_line) },
        ],
    )?;
    let summary = json!({
        "experiment": "distribution-shift",
        "cells": first.cells.len(),
        "seeds": seeds,
        "max_abs_error_minus_epsilon": worst_err,
        "max_abs_value_minus_lecture": worst_val,
        "error_ci_coverage": cover_e as f64 / cover_n as f64,
        "value_ci_coverage": cover_v as f64 / cover_n as f64,
        "bc_state_counts": bc.state_counts,
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

fn compounding_error_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    let cfg = CompoundingErrorConfig {
        seeds: args.seeds.unwrap_or(CompoundingErrorConfig::default().seeds),
        seed: args.seed,
        ..CompoundingErrorConfig::default()
    };
    let pb = progress_bar(cfg.horizons.len() * cfg.seeds, "compounding-error");
    let r = compounding_error::run(&cfg, &mut |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let mut md = String::new();
    writeln!(md, "# Compounding error: BC's O(εT²) against DAgger's O(εT)\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "`Tightrope-v0` (half-width {}, gust probability ε = {}); learner: tabular ERM over the \
         position; {} expert labels per learner and horizon (DAgger: round 0 from the expert + {} \
         rounds); cost J = expected steps off the centre in T steps, computed exactly; \
         gap = J(π̂) − J(π*), mean ± std over {} seeds. Episodes (`mimic::seeds`, {}): \
         training episodes of the run seed only, each used once: every horizon takes its own \
         block, DAgger's rollouts (and the BC rollouts its run records) first, then BC's expert \
         episodes; no episode is evaluated (the costs are exact).\n",
        cfg.half_width,
        cfg.gust_prob,
        cfg.labels,
        cfg.dagger_rounds,
        cfg.seeds,
        run_seeds(cfg.seed, cfg.seeds)
    )?;
    writeln!(md, "| T | labels | BC train error | BC gap | DAgger gap | εT²/2 | εT |")?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "horizon",
        "labels",
        "bc_train_error",
        "bc_gap_mean",
        "bc_gap_std",
        "dagger_gap_mean",
        "dagger_gap_std",
        "eps_t2",
        "eps_t",
        "seeds",
    ]);
    let (mut bc_pts, mut bc_band, mut dg_pts, mut dg_band, mut bc_fit_pts, mut dg_fit_pts) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for row in &r.rows {
        writeln!(
            md,
            "| {} | {} | {:.5} | {} | {} | {:.4} | {:.4} |",
            row.horizon,
            row.labels,
            row.bc_train_error,
            pm(row.bc_gap, 4),
            pm(row.dagger_gap, 4),
            row.eps_t2 / 2.0,
            row.eps_t
        )?;
        csv.row(&[
            row.horizon.to_string(),
            row.labels.to_string(),
            row.bc_train_error.to_string(),
            row.bc_gap.0.to_string(),
            row.bc_gap.1.to_string(),
            row.dagger_gap.0.to_string(),
            row.dagger_gap.1.to_string(),
            row.eps_t2.to_string(),
            row.eps_t.to_string(),
            cfg.seeds.to_string(),
        ]);
        let t = row.horizon as f64;
        bc_pts.push((t, row.bc_gap.0));
        bc_band.push(row.bc_gap.1);
        dg_pts.push((t, row.dagger_gap.0));
        dg_band.push(row.dagger_gap.1);
        bc_fit_pts.push((t, (r.bc_fit.intercept + r.bc_fit.slope * t.ln()).exp()));
        dg_fit_pts.push((t, (r.dagger_fit.intercept + r.dagger_fit.slope * t.ln()).exp()));
    }
    let (b, d) = (&r.bc_fit, &r.dagger_fit);
    writeln!(
        md,
        "\nFitted exponents (least squares of ln(mean gap) on ln T over the {} horizons): **BC {:.3}**, \
         **DAgger {:.3}**. {} The gaps are exact expectations, so the points carry no sampling noise; \
         the scatter of the {} points about the line (slope range [{:.3}, {:.3}] for BC, [{:.3}, {:.3}] \
         for DAgger, 95% Student t) measures curvature only (BC bends below T² once εT approaches 1).\n",
        b.n,
        b.slope,
        d.slope,
        if r.identical_across_seeds {
            "Every seed learned the same policies, so the table is one exact computation repeated, \
             not a sample: the std 0 and the exponents involve no sampling."
        } else {
            "The seeds learned different policies at some horizons (std > 0)."
        },
        b.n,
        b.slope_lo,
        b.slope_hi,
        d.slope_lo,
        d.slope_hi
    )?;
    writeln!(md, "![cost gap against horizon](gap_vs_horizon.png)")?;
    write_plot(
        &dir.path("gap_vs_horizon"),
        &Chart {
            title: "Compounding error on Tightrope-v0",
            x_label: "horizon T (steps)",
            y_label: "cost gap J(π̂) − J(π*) (steps off the centre)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &[
            Series::with_band("BC (mean ± std)", bc_pts, bc_band),
            Series::with_band("DAgger (mean ± std)", dg_pts, dg_band),
            Series { dashed: true, ..Series::line(format!("BC fit ∝ T^{:.2}", b.slope), bc_fit_pts) },
            Series { dashed: true, ..Series::line(format!("DAgger fit ∝ T^{:.2}", d.slope), dg_fit_pts) },
        ],
    )?;
    let summary = json!({
        "experiment": "compounding-error",
        "bc_exponent": r.bc_exponent(),
        "bc_exponent_ci": [b.slope_lo, b.slope_hi],
        "dagger_exponent": r.dagger_exponent(),
        "dagger_exponent_ci": [d.slope_lo, d.slope_hi],
        "identical_across_seeds": r.identical_across_seeds,
        "horizons": cfg.horizons,
        "bc_gap_mean": r.rows.iter().map(|x| x.bc_gap.0).collect::<Vec<_>>(),
        "dagger_gap_mean": r.rows.iter().map(|x| x.dagger_gap.0).collect::<Vec<_>>(),
        "seeds": cfg.seeds,
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

fn dagger_regret_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    let base = DaggerRegretConfig::default();
    let env = args.env.clone().unwrap_or(base.env.clone());
    if args.expert.is_some() || !dagger_regret::tabular_fits(&env)? {
        return dagger_regret_trainer_cmd(args, dir, env);
    }
    let mut cfg = DaggerRegretConfig { env, seeds: args.seeds.unwrap_or(base.seeds), ..base };
    cfg.dagger.seed = args.seed;
    if let Some(n) = args.rounds {
        cfg.dagger.rounds = n;
    }
    let pb = progress_bar(cfg.seeds, "dagger-regret");
    let r = dagger_regret::run(&cfg, &mut |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let n = cfg.dagger.rounds;
    let col = |f: &dyn Fn(&dagger_regret::DaggerRun) -> &Vec<f64>, i: usize| -> (f64, f64) {
        ms(&r.runs.iter().map(|run| f(run)[i]).collect::<Vec<_>>())
    };
    let mut md = String::new();
    writeln!(md, "# DAgger as online learning: average regret per round on {}\n", cfg.env)?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Tabular ERM learner; round 0 = {e} expert episodes, then {n} rounds of {e} episodes of \
         π̂_i (ERM on all earlier rounds), labelled by the expert. Online loss ℓ_i(π̂_i) = 0-1 loss \
         of π̂_i on round i's new data; average regret after n rounds = (1/n)Σ ℓ_i(π̂_i) − \
         min_π (1/n)Σ ℓ_i(π) (the best tabular policy in hindsight). BC plays its policy (ERM on \
         round 0) in every round. Mean ± std over {} seeds. Episodes (`mimic::seeds`, {}): \
         training episodes of the run seed only, each used once: DAgger's rounds 0–{n} on episodes \
         0 … {}, BC's rounds 1–{n} on the next {}.\n",
        cfg.seeds,
        run_seeds(cfg.dagger.seed, cfg.seeds),
        (n + 1) * cfg.dagger.episodes_per_round - 1,
        n * cfg.dagger.episodes_per_round,
        e = cfg.dagger.episodes_per_round
    )?;
    writeln!(md, "| round | DAgger ℓ_i(π̂_i) | DAgger avg regret | DAgger return | BC ℓ_i(π_BC) | BC avg regret | BC return |")?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "round",
        "dagger_online_loss_mean",
        "dagger_online_loss_std",
        "dagger_avg_regret_mean",
        "dagger_avg_regret_std",
        "dagger_return_mean",
        "bc_online_loss_mean",
        "bc_avg_regret_mean",
        "bc_avg_regret_std",
        "bc_return_mean",
        "seeds",
    ]);
    let (mut dg, mut dg_band, mut bcp, mut bc_band, mut dl, mut bl) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for i in 0..n {
        let l = col(&|x| &x.online_loss, i);
        let rg = col(&|x| &x.avg_regret, i);
        let ret = col(&|x| &x.round_return, i);
        let bl_i = col(&|x| &x.bc_online_loss, i);
        let brg = col(&|x| &x.bc_avg_regret, i);
        let bret = col(&|x| &x.bc_round_return, i);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            i + 1,
            pm(l, 4),
            pm(rg, 4),
            pm(ret, 2),
            pm(bl_i, 4),
            pm(brg, 4),
            pm(bret, 2)
        )?;
        csv.row(&[
            (i + 1).to_string(),
            l.0.to_string(),
            l.1.to_string(),
            rg.0.to_string(),
            rg.1.to_string(),
            ret.0.to_string(),
            bl_i.0.to_string(),
            brg.0.to_string(),
            brg.1.to_string(),
            bret.0.to_string(),
            cfg.seeds.to_string(),
        ]);
        let x = (i + 1) as f64;
        dg.push((x, rg.0));
        dg_band.push(rg.1);
        bcp.push((x, brg.0));
        bc_band.push(brg.1);
        dl.push((x, l.0));
        bl.push((x, bl_i.0));
    }
    let expert_ret = ms(&r.runs.iter().map(|x| x.expert_return).collect::<Vec<_>>());
    let bc_train = ms(&r.runs.iter().map(|x| x.bc_train_error).collect::<Vec<_>>());
    let hind = ms(&r.runs.iter().map(|x| x.hindsight_loss).collect::<Vec<_>>());
    writeln!(
        md,
        "\nExpert return {}; BC's training error (on the expert's states) {}; DAgger's best policy in \
         hindsight has average loss {} over the {n} rounds.\n",
        pm(expert_ret, 2),
        pm(bc_train, 4),
        pm(hind, 4)
    )?;
    writeln!(md, "![average regret](avg_regret.png)\n\n![online loss](online_loss.png)")?;
    write_plot(
        &dir.path("avg_regret"),
        &Chart::linear(
            &format!("Average regret per round on {}", cfg.env),
            "round n",
            "average regret R_n / n (0-1 loss)",
        ),
        &[
            Series::with_band("DAgger (mean ± std)", dg, dg_band),
            Series::with_band("BC, never updated (mean ± std)", bcp, bc_band),
        ],
    )?;
    write_plot(
        &dir.path("online_loss"),
        &Chart::linear(
            &format!("Online loss on each round's new data, {}", cfg.env),
            "round i",
            "ℓ_i(π̂_i): 0-1 loss on the states π̂_i visits",
        ),
        &[Series::line("DAgger π̂_i", dl), Series::line("BC π_BC", bl)],
    )?;
    let last = |f: &dyn Fn(&dagger_regret::DaggerRun) -> &Vec<f64>| col(f, n - 1).0;
    let summary = json!({
        "experiment": "dagger-regret",
        "learner": "tabular",
        "env": cfg.env,
        "rounds": n,
        "seeds": cfg.seeds,
        "dagger_avg_regret_final": last(&|x| &x.avg_regret),
        "bc_avg_regret_final": last(&|x| &x.bc_avg_regret),
        "dagger_avg_regret": r.runs.iter().map(|x| x.avg_regret.clone()).collect::<Vec<_>>(),
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

/// dagger-regret through the main DAgger trainer (learned policy, an expert of `mimic::experts`).
fn dagger_regret_trainer_cmd(args: &Args, dir: &RunDir, env: String) -> Result<()> {
    use mimic::algos::dagger::RegretRound;
    use mimic::experiments::dagger_regret::{TrainerRegretConfig, TrainerRegretRun};
    let base = TrainerRegretConfig::default();
    let mut cfg =
        TrainerRegretConfig { env, seeds: args.seeds.unwrap_or(base.seeds), seed: args.seed, ..base };
    if let Some(e) = &args.expert {
        cfg.expert = e.parse()?;
    }
    if let Some(n) = args.rounds {
        cfg.dagger.rounds = n;
    }
    let pb = progress_bar(cfg.seeds * (cfg.dagger.rounds + 1), "dagger-regret");
    let r = dagger_regret::run_trainer(&cfg, &mut |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    // Rounds every seed completed (a label budget could end a run early).
    let n = r.runs.iter().map(|x| x.dagger.len()).min().unwrap_or(0);
    if n == 0 {
        bail!("no DAgger round collected data");
    }
    type Get = dyn Fn(&RegretRound) -> f64;
    let col = |who: &dyn Fn(&TrainerRegretRun) -> &Vec<RegretRound>, f: &Get, i: usize| {
        ms(&r.runs.iter().map(|run| f(&who(run)[i])).collect::<Vec<_>>())
    };
    fn dgr(x: &TrainerRegretRun) -> &Vec<RegretRound> {
        &x.dagger
    }
    fn bcr(x: &TrainerRegretRun) -> &Vec<RegretRound> {
        &x.bc
    }
    let dc = &cfg.dagger;
    let class = match &dc.bc.policy {
        mimic::policy::PolicyClass::Linear => "linear".to_string(),
        other => format!("{other:?}"),
    };
    let loss = match r.loss {
        mimic::policy::Loss::CrossEntropy => "cross-entropy, nats",
        mimic::policy::Loss::Mse => "squared error",
        mimic::policy::Loss::GaussianNll => "Gaussian NLL, nats",
        mimic::policy::Loss::GaussianMixture { .. } => "Gaussian-mixture NLL, nats",
        mimic::policy::Loss::Huber => "Huber",
    };
    let mut md = String::new();
    writeln!(md, "# DAgger as online learning: average regret per round on {}\n", cfg.env)?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "The main DAgger trainer (`mimic::algos::dagger::DaggerTrainer`), expert `{}`, {class} policy \
         trained by BC ({} epochs, batch {}, lr {}, warm start). D_0 = {} expert episode(s); \
         π̂_1 = π_BC = BC(D_0); then {} rounds, each rolling out π̂_i alone (β = 0) for at least {} \
         episode(s) and {} steps, labelled by the expert, and retraining on all data. Online loss \
         ℓ_i(π̂_i): the surrogate BC minimises ({loss}) and the 0-1 disagreement of \
         π̂_i on round i's new data, before training on it. Best policy in hindsight after n rounds: \
         the same class and BC config trained on D_1 ∪ … ∪ D_n with round i's pairs weighted 1/|D_i| \
         (approximate: a non-convex or finitely trained fit, so the regret can be slightly off, \
         even negative). Average regret R_n/n = (1/n)Σ ℓ_i(π̂_i) − (1/n)Σ ℓ_i(π^hind_n). BC plays \
         π_BC in every round on its own rollouts (same sizes). Mean ± std over {} seeds. Episodes \
         (`mimic::seeds`, {}): training episodes of the run seed only, each used once: D_0 on \
         episodes 0 … {}, DAgger's rollouts after them, BC's after DAgger's last (the returns \
         are those rollouts').\n",
        cfg.expert,
        dc.bc.epochs,
        dc.bc.batch_size,
        dc.bc.lr,
        cfg.demo_episodes,
        dc.rounds,
        dc.min_episodes,
        dc.min_steps,
        cfg.seeds,
        run_seeds(cfg.seed, cfg.seeds),
        cfg.demo_episodes - 1
    )?;
    writeln!(
        md,
        "| round | DAgger ℓ_i(π̂_i) | DAgger hindsight | DAgger avg regret | DAgger 0-1 avg regret | DAgger return | BC ℓ_i(π_BC) | BC avg regret | BC 0-1 avg regret | BC return |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "round",
        "dagger_online_loss_mean",
        "dagger_online_loss_std",
        "dagger_online_disagreement_mean",
        "dagger_hindsight_loss_mean",
        "dagger_hindsight_loss_std",
        "dagger_hindsight_disagreement_mean",
        "dagger_avg_regret_mean",
        "dagger_avg_regret_std",
        "dagger_avg_regret_01_mean",
        "dagger_avg_regret_01_std",
        "dagger_return_mean",
        "bc_online_loss_mean",
        "bc_online_disagreement_mean",
        "bc_hindsight_loss_mean",
        "bc_avg_regret_mean",
        "bc_avg_regret_std",
        "bc_avg_regret_01_mean",
        "bc_avg_regret_01_std",
        "bc_return_mean",
        "seeds",
    ]);
    let (mut dg, mut dg_band, mut bcp, mut bc_band) = (vec![], vec![], vec![], vec![]);
    let (mut dg01, mut dg01_band, mut bc01, mut bc01_band) = (vec![], vec![], vec![], vec![]);
    let (mut dl, mut bl, mut hl) = (vec![], vec![], vec![]);
    let ret = |f: &dyn Fn(&TrainerRegretRun) -> &Vec<f64>, i: usize| {
        ms(&r.runs.iter().map(|x| f(x)[i]).collect::<Vec<_>>())
    };
    for i in 0..n {
        let l = col(&dgr, &|x| x.online_loss, i);
        let ld = col(&dgr, &|x| x.online_disagreement, i);
        let h = col(&dgr, &|x| x.hindsight_loss, i);
        let hd = col(&dgr, &|x| x.hindsight_disagreement, i);
        let rg = col(&dgr, &|x| x.avg_regret, i);
        let rg01 = col(&dgr, &|x| x.avg_regret_disagreement, i);
        let bl_i = col(&bcr, &|x| x.online_loss, i);
        let bld = col(&bcr, &|x| x.online_disagreement, i);
        let bh = col(&bcr, &|x| x.hindsight_loss, i);
        let brg = col(&bcr, &|x| x.avg_regret, i);
        let brg01 = col(&bcr, &|x| x.avg_regret_disagreement, i);
        let dret = ret(&|x| &x.dagger_return, i);
        let bret = ret(&|x| &x.bc_return, i);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            i + 1,
            pm(l, 4),
            pm(h, 4),
            pm(rg, 4),
            pm(rg01, 4),
            pm(dret, 1),
            pm(bl_i, 4),
            pm(brg, 4),
            pm(brg01, 4),
            pm(bret, 1)
        )?;
        csv.row(&[
            (i + 1).to_string(),
            l.0.to_string(),
            l.1.to_string(),
            ld.0.to_string(),
            h.0.to_string(),
            h.1.to_string(),
            hd.0.to_string(),
            rg.0.to_string(),
            rg.1.to_string(),
            rg01.0.to_string(),
            rg01.1.to_string(),
            dret.0.to_string(),
            bl_i.0.to_string(),
            bld.0.to_string(),
            bh.0.to_string(),
            brg.0.to_string(),
            brg.1.to_string(),
            brg01.0.to_string(),
            brg01.1.to_string(),
            bret.0.to_string(),
            cfg.seeds.to_string(),
        ]);
        let x = (i + 1) as f64;
        dg.push((x, rg.0));
        dg_band.push(rg.1);
        bcp.push((x, brg.0));
        bc_band.push(brg.1);
        dg01.push((x, rg01.0));
        dg01_band.push(rg01.1);
        bc01.push((x, brg01.0));
        bc01_band.push(brg01.1);
        dl.push((x, l.0));
        bl.push((x, bl_i.0));
        hl.push((x, h.0));
    }
    let expert_ret = ms(&r.runs.iter().map(|x| x.expert_return).collect::<Vec<_>>());
    let bc_train = ms(&r.runs.iter().map(|x| x.bc_train_loss).collect::<Vec<_>>());
    let bc_train01 = ms(&r.runs.iter().map(|x| x.bc_train_disagreement).collect::<Vec<_>>());
    let labels = ms(&r.runs.iter().map(|x| x.labels as f64).collect::<Vec<_>>());
    let last = |who: &dyn Fn(&TrainerRegretRun) -> &Vec<RegretRound>, f: &Get| col(who, f, n - 1);
    let (d_last, b_last) = (last(&dgr, &|x| x.avg_regret), last(&bcr, &|x| x.avg_regret));
    let (d_first, b_first) = (col(&dgr, &|x| x.avg_regret, 0), col(&bcr, &|x| x.avg_regret, 0));
    writeln!(
        md,
        "\nExpert return {}; π_BC's loss on D_0 (its training data) {}, disagreement {}; DAgger used \
         {} labels. Average regret from round 1 to {n}: **DAgger {:.4} → {:.4}**, **BC {:.4} → {:.4}** \
         ({loss}).\n",
        pm(expert_ret, 1),
        pm(bc_train, 4),
        pm(bc_train01, 4),
        pm(labels, 0),
        d_first.0,
        d_last.0,
        b_first.0,
        b_last.0
    )?;
    writeln!(
        md,
        "![average regret](avg_regret.png)\n\n![average 0-1 regret](avg_regret_01.png)\n\n![online loss](online_loss.png)"
    )?;
    write_plot(
        &dir.path("avg_regret"),
        &Chart::linear(
            &format!("Average regret per round on {} (main DAgger trainer)", cfg.env),
            "round n",
            &format!("average regret R_n / n ({loss})"),
        ),
        &[
            Series::with_band("DAgger (mean ± std)", dg, dg_band),
            Series::with_band("BC, never updated (mean ± std)", bcp, bc_band),
        ],
    )?;
    write_plot(
        &dir.path("avg_regret_01"),
        &Chart::linear(
            &format!("Average 0-1 regret per round on {} (main DAgger trainer)", cfg.env),
            "round n",
            "average regret R_n / n (0-1 disagreement)",
        ),
        &[
            Series::with_band("DAgger (mean ± std)", dg01, dg01_band),
            Series::with_band("BC, never updated (mean ± std)", bc01, bc01_band),
        ],
    )?;
    write_plot(
        &dir.path("online_loss"),
        &Chart::linear(
            &format!("Online loss on each round's new data, {}", cfg.env),
            "round i",
            &format!("ℓ_i: loss on round i's new data ({loss})"),
        ),
        &[
            Series::line("DAgger ℓ_i(π̂_i)", dl),
            Series::line("BC ℓ_i(π_BC)", bl),
            Series { dashed: true, ..Series::line("DAgger best in hindsight (1/n)Σ ℓ_i(π^hind_n)", hl) },
        ],
    )?;
    let summary = json!({
        "experiment": "dagger-regret",
        "learner": "dagger-trainer",
        "env": cfg.env,
        "expert": cfg.expert.to_string(),
        "rounds": n,
        "seeds": cfg.seeds,
        "dagger_avg_regret_final": d_last.0,
        "bc_avg_regret_final": b_last.0,
        "dagger_avg_regret_01_final": last(&dgr, &|x| x.avg_regret_disagreement).0,
        "bc_avg_regret_01_final": last(&bcr, &|x| x.avg_regret_disagreement).0,
        "dagger_hindsight_loss_final": last(&dgr, &|x| x.hindsight_loss).0,
        "dagger_mean_online_loss_final": last(&dgr, &|x| x.mean_online_loss).0,
        "dagger_avg_regret": r.runs.iter().map(|x| x.dagger.iter().map(|y| y.avg_regret).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "bc_avg_regret": r.runs.iter().map(|x| x.bc.iter().map(|y| y.avg_regret).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

fn ftrl_regret_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::online::experiment::{ftrl_regret, FtrlRegretConfig, LearnerKind};
    let cfg = FtrlRegretConfig {
        n_seeds: args.seeds.unwrap_or(FtrlRegretConfig::default().n_seeds),
        seed: args.seed,
        ..FtrlRegretConfig::standard()
    };
    // ftrl_regret runs as one call: the bar shows the games to play, finished at once.
    let games = cfg.learners.len() * cfg.adversaries.len() * cfg.horizons.len();
    let pb = progress_bar(games, "ftrl-regret");
    let r = ftrl_regret(&cfg)?;
    pb.set_position(games as u64);
    pb.finish_and_clear();
    let name = |l: LearnerKind| l.label();
    let adv =
        |a| serde_json::to_value(a).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
    let mut md = String::new();
    writeln!(md, "# FTRL and OGD are no-regret: FTRL O(d log T), OGD O(√T)\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Online linear regression with squared loss in d = {}, decisions in the ball ‖θ‖ ≤ {}, inputs \
         ‖x‖ ≤ {}, labels |y| ≤ {}; R_T = Σ_t ℓ_t(θ_t) − min_θ Σ_t ℓ_t(θ). Learners: FTRL with fixed \
         λ = {} (bound λD² + d(DX+Y)² ln(1 + TX²/(dλ)), O(d log T)); FTRL-tuned with λ = G√T/(D√2), the \
         tuning for Lipschitz losses (bound the smaller of D·G·√(2T) and the log bound); OGD with \
         η_t = D/(G√t) (bound 3DG√T). Mean ± std over {} games per cell.\n",
        cfg.dim, cfg.radius, cfg.x_max, cfg.y_max, cfg.ftrl_lambda, cfg.n_seeds
    )?;
    writeln!(md, "| learner | adversary | T | R_T | R_T/√T | R_T/T | bound | bound/T |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "learner",
        "adversary",
        "horizon",
        "regret_mean",
        "regret_std",
        "regret_over_sqrt_t_mean",
        "regret_over_sqrt_t_std",
        "average_regret_mean",
        "max_regret",
        "bound",
        "seeds",
    ]);
    let mut below = true;
    for row in &r.rows {
        let t = row.horizon as f64;
        below &= row.max_regret <= row.bound;
        writeln!(
            md,
            "| {} | {} | {} | {:.3} ± {:.3} | {:.4} ± {:.4} | {:.5} | {:.2} | {:.5} |",
            name(row.learner),
            adv(row.adversary),
            row.horizon,
            row.regret.mean,
            row.regret.std,
            row.regret_over_sqrt_t.mean,
            row.regret_over_sqrt_t.std,
            row.average_regret.mean,
            row.bound,
            row.bound / t
        )?;
        csv.row(&[
            name(row.learner).to_string(),
            adv(row.adversary),
            row.horizon.to_string(),
            row.regret.mean.to_string(),
            row.regret.std.to_string(),
            row.regret_over_sqrt_t.mean.to_string(),
            row.regret_over_sqrt_t.std.to_string(),
            row.average_regret.mean.to_string(),
            row.max_regret.to_string(),
            row.bound.to_string(),
            cfg.n_seeds.to_string(),
        ]);
    }
    writeln!(
        md,
        "\nEvery game's regret is {} its bound.\n",
        if below { "below" } else { "NOT always below" }
    )?;
    writeln!(
        md,
        "Fitted exponents p of R_T ∝ T^p (least squares of ln mean R_T on ln T, T ≥ 100; ½ is √T, \
         a log-T curve falls towards 0):\n"
    )?;
    for &l in &cfg.learners {
        let ps: Vec<String> = cfg
            .adversaries
            .iter()
            .map(|&a| {
                let p = mimic::online::experiment::regret_exponent(&r, l, a, 100);
                format!("{} {}", adv(a), p.map_or("n/a".to_string(), |p| format!("{p:.2}")))
            })
            .collect();
        writeln!(md, "- {}: {}", name(l), ps.join(", "))?;
    }
    writeln!(md, "\n![regret](regret.png)\n\n![regret over sqrt T](regret_over_sqrt_t.png)")?;
    let mut regret_series = Vec::new();
    let mut scaled_series = Vec::new();
    for &l in &cfg.learners {
        for &a in &cfg.adversaries {
            let rows: Vec<_> = r.rows.iter().filter(|x| x.learner == l && x.adversary == a).collect();
            let label = format!("{} vs {}", name(l), adv(a));
            regret_series.push(Series {
                band: Some(rows.iter().map(|x| x.regret.std).collect()),
                ..Series::line(
                    label.clone(),
                    rows.iter().map(|x| (x.horizon as f64, x.regret.mean.max(1e-6))).collect(),
                )
            });
            scaled_series.push(Series {
                band: Some(rows.iter().map(|x| x.regret_over_sqrt_t.std).collect()),
                ..Series::line(
                    label,
                    rows.iter().map(|x| (x.horizon as f64, x.regret_over_sqrt_t.mean)).collect(),
                )
            });
        }
        let rows: Vec<_> =
            r.rows.iter().filter(|x| x.learner == l && x.adversary == cfg.adversaries[0]).collect();
        regret_series.push(Series {
            dashed: true,
            ..Series::line(
                format!("{} bound", name(l)),
                rows.iter().map(|x| (x.horizon as f64, x.bound)).collect(),
            )
        });
        scaled_series.push(Series {
            dashed: true,
            ..Series::line(
                format!("{} bound / √T", name(l)),
                rows.iter().map(|x| (x.horizon as f64, x.bound / (x.horizon as f64).sqrt())).collect(),
            )
        });
    }
    write_plot(
        &dir.path("regret"),
        &Chart {
            title: "Regret of FTRL and OGD against three adversaries",
            x_label: "horizon T (rounds)",
            y_label: "regret R_T (squared-loss units)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &regret_series,
    )?;
    write_plot(
        &dir.path("regret_over_sqrt_t"),
        &Chart {
            title: "Regret / √T: flat or falling means O(√T)",
            x_label: "horizon T (rounds)",
            y_label: "R_T / √T",
            x_scale: Scale::Log,
            y_scale: Scale::Linear,
        },
        &scaled_series,
    )?;
    let summary = json!({
        "experiment": "ftrl-regret",
        "all_below_bound": below,
        "rows": r.rows,
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

/// One table cell: mean ± std of `xs` into the CSV and the JSON summary (key `part/learner/metric`).
fn put(
    csv: &mut Csv,
    summary: &mut serde_json::Map<String, serde_json::Value>,
    part: &str,
    learner: &str,
    metric: &str,
    xs: &[f64],
) -> (f64, f64) {
    let m = ms(xs);
    csv.row(&[
        part.into(),
        learner.into(),
        metric.into(),
        m.0.to_string(),
        m.1.to_string(),
        xs.len().to_string(),
    ]);
    summary.insert(format!("{part}/{learner}/{metric}"), json!({"mean": m.0, "std": m.1, "values": xs}));
    m
}

/// `mimic experiment failure-modes` (issue 13 §1, §2, §5): three tables, the plots and `--json`
/// with every number of the tables. `MIMIC_FAILURE_MODES_QUICK=1` runs the reduced config of the
/// tests.
fn failure_modes_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::experiments::failure_modes::{self, FailureModesConfig, HEADS};
    let mut cfg = if std::env::var("MIMIC_FAILURE_MODES_QUICK").is_ok_and(|v| v == "1") {
        FailureModesConfig::quick()
    } else {
        FailureModesConfig::default()
    };
    let n = args.seeds.unwrap_or(cfg.seeds.len().max(5));
    cfg.seeds = (args.seed..args.seed + n as u64).collect();
    if args.weaving {
        cfg.weaving = Some(failure_modes::WeavingConfig::default());
    }
    let total = n * (5 + cfg.history.len() + if args.weaving { HEADS.len() } else { 0 });
    let pb = progress_bar(total, "failure-modes");
    let mut base = 0usize;
    let mut last = 0usize;
    let r = failure_modes::run(&cfg, &mut |d, t| {
        if d < last {
            base += t.max(last);
        }
        last = d;
        pb.set_position((base + d) as u64)
    })?;
    pb.finish_and_clear();
    let mut md = String::new();
    let mut csv = Csv::new(&["part", "learner", "metric", "mean", "std", "seeds"]);
    let mut summary = serde_json::Map::new();
    writeln!(md, "# When imitation fails: multimodal and non-Markovian experts, gated DAgger\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Mean ± std over {n} seeds ({}); every number from {} report episodes per learner. BC: {:?}, {} epochs, \
         {} expert demonstration episodes.\n",
        cfg.seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
        cfg.report_episodes,
        cfg.bc.policy,
        cfg.bc.epochs,
        cfg.demo_episodes
    )?;
    if !r.heads.is_empty() {
        writeln!(
            md,
            "## 1. Policy heads on a multimodal expert (`Obstacle2D-v0`)\n\nThe expert passes the obstacle on the \
             left or the right, 50/50. Heads: Gaussian/MSE, a mixture of {} Gaussians (NLL, σ in [e^-3, e^-1]; acts \
             by the component mean of highest mixture density), categorical over {} steering values.\n",
            cfg.obstacle_mixture_k, cfg.grid
        )?;
        writeln!(md, "| head | collision rate | goal rate | return | left share of passes (expert 0.5) |")?;
        writeln!(md, "|---|---|---|---|---|")?;
        for h in HEADS {
            let rows: Vec<_> = r.heads.iter().filter(|x| x.head == h).collect();
            let c = put(
                &mut csv,
                &mut summary,
                "obstacle",
                h,
                "collision_rate",
                &rows.iter().map(|x| x.collision_rate).collect::<Vec<_>>(),
            );
            let g = put(
                &mut csv,
                &mut summary,
                "obstacle",
                h,
                "goal_rate",
                &rows.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            let ret = put(
                &mut csv,
                &mut summary,
                "obstacle",
                h,
                "return",
                &rows.iter().map(|x| x.mean_return).collect::<Vec<_>>(),
            );
            let left: Vec<f64> = rows.iter().filter_map(|x| x.left_share).collect();
            let l = if left.is_empty() {
                "– (never passed)".to_string()
            } else {
                pm(put(&mut csv, &mut summary, "obstacle", h, "left_share", &left), 2)
            };
            writeln!(md, "| {h} | {} | {} | {} | {l} |", pm(c, 2), pm(g, 2), pm(ret, 2))?;
        }
        writeln!(
            md,
            "\n## 1b. Route shares on `MultiRoute-v0` (BeT's toy; expert 0.30 / 0.40 / 0.30)\n\nThe mixture and \
             categorical heads sample; the MSE head acts by its mean.\n"
        )?;
        writeln!(
            md,
            "| head | route 0 (right, up) | route 1 (diagonal) | route 2 (up, right) | goal rate |"
        )?;
        writeln!(md, "|---|---|---|---|---|")?;
        for h in HEADS {
            let rows: Vec<_> = r.routes.iter().filter(|x| x.head == h).collect();
            let mut cells = Vec::new();
            for k in 0..3 {
                cells.push(pm(
                    put(
                        &mut csv,
                        &mut summary,
                        "routes",
                        h,
                        &format!("route{k}_share"),
                        &rows.iter().map(|x| x.shares[k]).collect::<Vec<_>>(),
                    ),
                    2,
                ));
            }
            let g = put(
                &mut csv,
                &mut summary,
                "routes",
                h,
                "goal_rate",
                &rows.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            writeln!(md, "| {h} | {} | {} | {} | {} |", cells[0], cells[1], cells[2], pm(g, 2))?;
        }
        for h in ["expert", "mse", "mixture", "categorical"] {
            let paths: Vec<_> = r.paths.iter().filter(|p| p.head == h).collect();
            if paths.is_empty() {
                continue;
            }
            let mut series: Vec<Series> = paths
                .iter()
                .enumerate()
                .map(|(i, p)| Series::line(format!("episode {i}"), p.points.clone()))
                .collect();
            let oy = paths[0].obstacle_y;
            let circle: Vec<(f64, f64)> = (0..=48)
                .map(|i| {
                    let t = i as f64 / 48.0 * std::f64::consts::TAU;
                    (5.0 + t.cos(), oy + t.sin())
                })
                .collect();
            series.push(Series { dashed: true, ..Series::line("obstacle of episode 0", circle) });
            let title = format!("Paths over the obstacle: {h}");
            write_plot(&dir.path(&format!("paths_{h}")), &Chart::linear(&title, "x", "y"), &series)?;
            writeln!(md, "\n![paths of {h}](paths_{h}.png)")?;
        }
        writeln!(md)?;
    }
    if !r.history.is_empty() {
        writeln!(
            md,
            "## 2. History on a non-Markovian expert (`Cue-v0`)\n\nThe cue is in the first observation only; the \
             expert turns at step 4. BC (MSE head) on a frame stack of k observations, and a recurrent learner (a GRU \
             of {} units that sees one observation per step, BC through time on the same demonstrations; return +1 \
             at the right goal, −1 at the wrong one, 0 between).\n",
            cfg.gru.hidden
        )?;
        writeln!(md, "| learner | k | return | right-goal rate |")?;
        writeln!(md, "|---|---|---|---|")?;
        let (mut pts, mut band) = (Vec::new(), Vec::new());
        for &k in &cfg.history {
            let rows: Vec<_> = r.history.iter().filter(|x| x.k == k && x.learner == "mlp").collect();
            let ret = put(
                &mut csv,
                &mut summary,
                "history",
                &format!("k{k}"),
                "return",
                &rows.iter().map(|x| x.mean_return).collect::<Vec<_>>(),
            );
            let g = put(
                &mut csv,
                &mut summary,
                "history",
                &format!("k{k}"),
                "goal_rate",
                &rows.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            writeln!(md, "| MLP, frame stack | {k} | {} | {} |", pm(ret, 2), pm(g, 2))?;
            pts.push((k as f64, ret.0));
            band.push(ret.1);
        }
        let gru: Vec<_> = r.history.iter().filter(|x| x.learner == "gru").collect();
        let mut series =
            vec![Series::with_band("BC, MSE head, frame stack of k (mean ± std)", pts.clone(), band)];
        if !gru.is_empty() {
            let ret = put(
                &mut csv,
                &mut summary,
                "history",
                "gru",
                "return",
                &gru.iter().map(|x| x.mean_return).collect::<Vec<_>>(),
            );
            let g = put(
                &mut csv,
                &mut summary,
                "history",
                "gru",
                "goal_rate",
                &gru.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            writeln!(md, "| GRU (one observation per step) | 1 | {} | {} |", pm(ret, 2), pm(g, 2))?;
            let xs = pts.iter().map(|p| p.0);
            let (lo, hi) = (xs.clone().fold(f64::INFINITY, f64::min), xs.fold(f64::NEG_INFINITY, f64::max));
            series.push(Series {
                dashed: true,
                ..Series::line("GRU on single observations (mean)", vec![(lo, ret.0), (hi, ret.0)])
            });
        }
        write_plot(
            &dir.path("return_vs_history"),
            &Chart::linear("Cue-v0: return against history length", "frames stacked k", "return"),
            &series,
        )?;
        writeln!(md, "\n![return against k](return_vs_history.png)\n")?;
    }
    if !r.gates.is_empty() {
        let g = &cfg.gated;
        writeln!(
            md,
            "## 3. Gated DAgger against plain DAgger (`Obstacle2DGap-v0`)\n\nBoth from {} expert episodes, then {} \
             rounds × {} episodes. Plain: the learner acts (β = 0), every visited state is labelled. Gated: an \
             ensemble of {}, novelty gate at the {} quantile of the training doubts, safety gate with τ leaving {} \
             of D unsafe; the expert labels only while it controls. Crashes: training episodes ending in a \
             collision or off the road.\n",
            g.demo_episodes, g.rounds, g.episodes_per_round, g.ensemble, 1.0 - g.alpha, g.unsafe_fraction
        )?;
        writeln!(
            md,
            "| method | expert labels | control switches | crashes in training | final return | final collision rate \
             | best round | labels to the best round | best-round return |"
        )?;
        writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
        let mut series = Vec::new();
        for m in ["plain", "gated"] {
            let rows: Vec<_> = r.gates.iter().filter(|x| x.method == m).collect();
            let f = |v: &dyn Fn(&&failure_modes::GateRun) -> f64| rows.iter().map(v).collect::<Vec<f64>>();
            let l = put(&mut csv, &mut summary, "gates", m, "labels", &f(&|x| x.labels as f64));
            let s = put(&mut csv, &mut summary, "gates", m, "switches", &f(&|x| x.switches as f64));
            let c = put(&mut csv, &mut summary, "gates", m, "crashes", &f(&|x| x.crashes as f64));
            let ret = put(&mut csv, &mut summary, "gates", m, "final_return", &f(&|x| x.final_return));
            let col = put(
                &mut csv,
                &mut summary,
                "gates",
                m,
                "final_collision_rate",
                &f(&|x| x.final_collision_rate),
            );
            let br = put(&mut csv, &mut summary, "gates", m, "best_round", &f(&|x| x.best_round as f64));
            let bl = put(&mut csv, &mut summary, "gates", m, "best_labels", &f(&|x| x.best_labels as f64));
            let bret = put(&mut csv, &mut summary, "gates", m, "best_return", &f(&|x| x.best_return));
            writeln!(
                md,
                "| {m} | {} | {} | {} | {} | {} | {} | {} | {} |",
                pm(l, 0),
                pm(s, 1),
                pm(c, 1),
                pm(ret, 2),
                pm(col, 2),
                pm(br, 1),
                pm(bl, 0),
                pm(bret, 2)
            )?;
            let rounds = rows[0].curve.len();
            let pts: Vec<(f64, f64)> = (0..rounds)
                .map(|i| {
                    let lab = ms(&rows.iter().map(|x| x.curve[i].0 as f64).collect::<Vec<_>>()).0;
                    let ret = ms(&rows.iter().map(|x| x.curve[i].1).collect::<Vec<_>>()).0;
                    (lab, ret)
                })
                .collect();
            summary.insert(format!("gates/{m}/curve"), json!(pts));
            series.push(Series::line(format!("{m} DAgger (mean over seeds)"), pts));
        }
        write_plot(
            &dir.path("labels_vs_return"),
            &Chart::linear(
                "Obstacle2DGap-v0: expert labels against return",
                "expert labels",
                "selection return",
            ),
            &series,
        )?;
        writeln!(md, "\n![labels against return](labels_vs_return.png)\n")?;
    }
    if let (false, Some(w)) = (r.weaving.is_empty(), &cfg.weaving) {
        writeln!(
            md,
            "## 4. Weaving between cones on the race track (`Racing-v0`, `{}`)\n\nFor each head the racing comparison \
             (BC on the expert's laps and DAgger at equal labels, {} rounds of {} labels, the `mppi-race` expert); \
             the last round of each learner and the expert's own episodes. Heads: MSE, a mixture of {} Gaussians on \
             [steer, throttle], categorical over the env's 15 discrete actions (`actions=discrete`). Cone hit rate: \
             cones hit over cones reached; left share: middle-lane cones passed on the left over those passed.\n",
            w.racing.env_kwargs, w.racing.rounds, w.racing.labels_per_round, w.mixture_k
        )?;
        writeln!(md, "| head | learner | labels | completion | crashes/lap | cone hit rate | middle cones passed left |")?;
        writeln!(md, "|---|---|---|---|---|---|---|")?;
        for h in HEADS {
            for learner in ["bc", "dagger", "expert"] {
                let rows: Vec<_> = r.weaving.iter().filter(|x| x.head == h && x.learner == learner).collect();
                if rows.is_empty() {
                    continue;
                }
                let key = format!("{h}/{learner}");
                let col =
                    |m: &str,
                     f: &dyn Fn(&failure_modes::WeavingRun) -> Option<f64>,
                     csv: &mut Csv,
                     summary: &mut serde_json::Map<String, serde_json::Value>| {
                        let xs: Vec<f64> = rows.iter().filter_map(|x| f(x)).collect();
                        if xs.is_empty() {
                            "–".to_string()
                        } else {
                            pm(put(csv, summary, "weaving", &key, m, &xs), 2)
                        }
                    };
                let c = col("completion", &|x| Some(x.completion), &mut csv, &mut summary);
                let cpl = col("crashes_per_lap", &|x| Some(x.crashes_per_lap), &mut csv, &mut summary);
                let hit = col("cone_hit_rate", &|x| Some(x.cone_hit_rate), &mut csv, &mut summary);
                let left = col("left_share", &|x| x.left_share, &mut csv, &mut summary);
                let labels = if learner == "expert" { "–".to_string() } else { rows[0].labels.to_string() };
                writeln!(md, "| {h} | {learner} | {labels} | {c} | {cpl} | {hit} | {left} |")?;
            }
        }
        writeln!(md)?;
    }
    summary.insert("experiment".into(), json!("failure-modes"));
    summary.insert("seeds".into(), json!(cfg.seeds));
    summary.insert("out".into(), json!(dir.root()));
    finish(args, dir, md, csv, serde_json::Value::Object(summary))
}
