//! `mimic rollout`: run a policy in an environment, report returns, optionally save trajectories.
//!
//! The policy is `random`, `heuristic` (the env's scripted controller), `policy:RUN` (a trained
//! run folder, loaded by `mimic::experts::PolicyExpert`: a BC/DAgger policy, or greedy in a
//! DQN/FQI/online-Q network or a tabular/linear Q function) or `actions:FILE` (replayed). With
//! `--render` the first episode(s) are drawn frame by frame ([`crate::render`]).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use mimic::env::{Action, EnvSpec, Space};
use mimic::experts::PolicyExpert;
use mimic::policy::{Policy, RandomPolicy};
use serde::Serialize;

use crate::render::{RenderArgs, Renderer};

/// Arguments of `mimic rollout`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `mimic envs`).
    #[arg(long)]
    env: String,
    /// Env kwargs `key=value,...` (e.g. `track=circuit,obs=lidar,speed=6` for Racing-v0; see
    /// `docs/racing.md`).
    #[arg(long = "env-kwargs", default_value = "")]
    env_kwargs: String,
    /// `random`, `heuristic`, `policy:RUN` (a trained run folder, acting greedily/with its mode) or
    /// `actions:FILE` (a JSON array of actions replayed from reset(seed)).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Episodes to run (ignored by `actions:FILE`, which runs until its actions run out).
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the first episode's reset; episode k resets with seed + k.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the trajectories here: a `.parquet` file, or a folder for Minari's dataset layout.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Overwrite `--out` if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object instead of text (frames of --render then go to stderr).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    render: RenderArgs,
}

#[derive(Serialize)]
struct Report {
    env: String,
    policy: String,
    episodes: usize,
    steps: usize,
    mean_return: f64,
    std_return: f64,
    min_return: f64,
    max_return: f64,
    mean_length: f64,
    out: Option<String>,
}

/// One entry of a Box action: a finite number that `f32` holds (1e300 would become infinity, which
/// the env would clip to a bound without a word).
fn box_entry(path: &Path, i: usize, f: f64) -> Result<f32> {
    let x = f as f32;
    if !f.is_finite() || !x.is_finite() {
        bail!(
            "{}: action {i} has the entry {f}, outside the range of f32 (±{:e}); Box actions take finite f32 numbers",
            path.display(),
            f32::MAX
        );
    }
    Ok(x)
}

/// Parse a JSON array of actions for `space`, naming the file and the index on errors.
pub fn read_actions(path: &Path, space: &Space) -> Result<Vec<Action>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read actions file {}", path.display()))?;
    let values: Vec<serde_json::Value> = serde_json::from_str(&text)
        .with_context(|| format!("{}: expected a JSON array of actions", path.display()))?;
    values
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let a = match (space, v) {
                (Space::Discrete(_), serde_json::Value::Number(n)) => match n.as_u64() {
                    Some(k) => Action::Discrete(k as usize),
                    None => bail!("{}: action {i} is {n}, expected a non-negative integer", path.display()),
                },
                (Space::Box(_), serde_json::Value::Array(xs)) => {
                    let mut out = Vec::with_capacity(xs.len());
                    for x in xs {
                        match x.as_f64() {
                            Some(f) => out.push(box_entry(path, i, f)?),
                            None => bail!("{}: action {i} has a non-number entry {x}", path.display()),
                        }
                    }
                    Action::continuous(&out)
                }
                (Space::Box(_), serde_json::Value::Number(n)) => match n.as_f64() {
                    Some(f) => Action::continuous(&[box_entry(path, i, f)?]),
                    None => bail!("{}: action {i} is {n}, not a number", path.display()),
                },
                (Space::Discrete(_), other) => {
                    bail!("{}: action {i} is {other}, expected an integer for {space}", path.display())
                }
                (Space::Box(_), other) => bail!(
                    "{}: action {i} is {other}, expected an array of numbers for {space}",
                    path.display()
                ),
            };
            // Discrete actions must be in the space. Box actions need the right length; their values
            // go to the env, which clips where Gymnasium clips (Pendulum, MountainCarContinuous).
            let fits = match (&a, space) {
                (Action::Continuous(v), Space::Box(b)) => v.len() == b.dim(),
                _ => space.contains(&a),
            };
            if !fits {
                bail!("{}: action {i} ({v}) is not in the action space {space}", path.display());
            }
            Ok(a)
        })
        .collect()
}

/// Build the policy named by `name` (`random`, `heuristic`, `policy:RUN`) for the env of `env`.
pub fn build_policy(name: &str, env: &EnvSpec) -> Result<Box<dyn Policy>> {
    let id = env.id.as_str();
    match name {
        "random" => Ok(Box::new(RandomPolicy::new(env.action_space.clone()))),
        "heuristic" => mimic::envs::heuristic(id).with_context(|| {
            let with: Vec<&str> = mimic::envs::registry()
                .filter(|e| mimic::envs::heuristic(e.id).is_some())
                .map(|e| e.id)
                .collect();
            format!("{id} has no heuristic controller; environments with one: {}", with.join(", "))
        }),
        other => match other.strip_prefix("policy:") {
            Some(run) if !run.is_empty() => Ok(Box::new(PolicyExpert::load(Path::new(run), env)?)),
            _ => bail!("unknown policy '{other}': expected random, heuristic, policy:RUN or actions:FILE"),
        },
    }
}

pub fn run(args: Args) -> Result<()> {
    let mut env = super::make_env_with(&args.env, &args.env_kwargs)?;
    if let Some(out) = &args.out {
        crate::output::check_fresh(out, args.force)?;
    }
    let spec = env.spec().clone();
    let mut renderer = Renderer::new(&args.render, args.json)?;
    let (trajectories, policy_name) = if let Some(file) = args.policy.strip_prefix("actions:") {
        if renderer.is_some() {
            bail!("--render draws random, heuristic and policy:RUN rollouts, not a replayed actions file");
        }
        let actions = read_actions(Path::new(file), &spec.action_space)?;
        (mimic::eval::replay_actions(&mut *env, &actions, args.seed)?, format!("actions:{file}"))
    } else {
        let mut policy = build_policy(&args.policy, &spec)?;
        let mut rng = mimic::rng::split(args.seed, "policy");
        let name = policy.name();
        // As `mimic::eval::rollouts`: episode k resets with seed + k, one generator throughout. An
        // env without a time limit (CliffWalking) gets the step cap of greedy evaluation for a
        // saved policy, which is deterministic and may loop forever; it ends as truncated.
        let cap = (args.policy.starts_with("policy:") && spec.max_episode_steps.is_none())
            .then(|| super::train::value::step_cap(&spec, env.tabular()));
        let mut trajectories = Vec::with_capacity(args.episodes);
        for k in 0..args.episodes {
            let seed = args.seed.wrapping_add(k as u64);
            let mut draw = renderer.as_mut().filter(|r| r.draws(k));
            let t = mimic::eval::rollout_episode_observed(
                &mut *env,
                &mut *policy,
                Some(seed),
                cap,
                &mut rng,
                |env, step| {
                    if let Some(r) = draw.as_deref_mut() {
                        r.observe(k, Some(seed), env, step);
                    }
                },
            )?;
            if let Some(r) = draw {
                let how = match (t.terminated(), cap) {
                    // Gymnasium reports both when a terminal state falls on the time limit's last step.
                    (true, _) if t.truncated() => "terminated (and truncated: the time limit's last step)",
                    (true, _) => "terminated",
                    (false, Some(n)) if t.len() == n => "capped",
                    _ => "truncated",
                };
                r.end(t.total_reward(), t.len(), how);
            }
            trajectories.push(t);
        }
        (trajectories, name)
    };
    if let Some(r) = renderer {
        r.finish()?;
    }
    let stats = mimic::eval::ReturnStats::from_trajectories(&trajectories)
        .context("the rollout produced no episodes (--episodes 0, or an empty actions file)")?;
    let steps: usize = trajectories.iter().map(|t| t.len()).sum();
    let mut written = None;
    if let Some(out) = &args.out {
        let kind = policy_name.split(':').next().unwrap_or("policy");
        let meta = mimic::data::DatasetMeta::new(format!("mimic/{}/{kind}-v0", spec.id), &spec)
            .with_algorithm(&policy_name)
            .with_env_kwargs(&args.env_kwargs)?;
        let dataset = mimic::data::Dataset::new(meta, trajectories)?;
        mimic::data::write_dataset(out, &dataset, args.force)?;
        written = Some(out.display().to_string());
    }
    let report = Report {
        env: spec.id.clone(),
        policy: policy_name,
        episodes: stats.episodes,
        steps,
        mean_return: stats.mean_return,
        std_return: stats.std_return,
        min_return: stats.min_return,
        max_return: stats.max_return,
        mean_length: stats.mean_length,
        out: written,
    };
    if args.json {
        return super::print_json(&report);
    }
    println!(
        "{}  {}  {} episodes, {} steps: return {:.2} ± {:.2} (min {:.2}, max {:.2}), length {:.1}",
        report.env,
        report.policy,
        report.episodes,
        report.steps,
        report.mean_return,
        report.std_return,
        report.min_return,
        report.max_return,
        report.mean_length
    );
    if let Some(o) = &report.out {
        println!("wrote {o}");
    }
    Ok(())
}
