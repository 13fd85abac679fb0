//! `mimic experiment NAME`: the lecture's claims as runnable experiments (see docs/experiments.md).
//!
//! Each experiment writes `results.md` (the table with mean ± std over seeds, and the exact
//! command), `results.csv` and its plots (PNG and SVG) into `--out`, and shows a progress bar on
//! stderr. `--json` prints one JSON summary object on stdout.

use std::path::PathBuf;

use anyhow::{bail, Result};
use indicatif::ProgressBar;

use crate::output::RunDir;

mod car_on_hill;
mod compounding_error;
mod dagger_regret;
mod distribution_shift;
mod failure_modes;
mod ftrl_regret;
mod racing;
mod report;

use car_on_hill::*;
use compounding_error::*;
use dagger_regret::*;
use distribution_shift::*;
use failure_modes::*;
use ftrl_regret::*;
use racing::*;
use report::*;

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
    /// Racing-v0 kwargs for `racing`, on top of the experiment's `track=circuit,obs=lidar,speed=6`
    /// (`obs=state` keeps the track and speed).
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
