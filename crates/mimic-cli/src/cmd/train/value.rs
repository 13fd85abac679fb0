//! `mimic train sarsa|q-learning|expected-sarsa`: classical value-based control with a tabular or
//! linear approximator (`mimic::algos::{sarsa, q_learning, expected_sarsa}`), into a run folder.
//!
//! The run folder gets `run.toml` (RunInfo), `config.toml` (the resolved
//! `mimic::algos::common::ControlConfig`), `metrics.csv` (per episode: episode, return, length,
//! terminated, ε, α), `weights.safetensors` (the approximator's parameters as one f64 tensor `q`,
//! with the approximator spec, bounds, number of actions, observation space and env in the
//! metadata, checked on load; the format is `mimic::value::weights`, which `mimic eval` and
//! `policy:RUN` load) and `curve.png`/`curve.svg` (the learning curve). At the end the
//! greedy policy is run once, on the run's first report episode (`mimic::seeds`: reset seed
//! `2·10¹⁸ + seed·10⁶`, the episode `mimic eval --episodes 1` runs by default), through the
//! library's one evaluation loop and its step cap; on a tabular env with a grid layout its path
//! and its policy are drawn on the map.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use mimic::algos::common::{ControlConfig, TrainLog, ValueEpisode};
use mimic::algos::{expected_sarsa, q_learning, sarsa};
use mimic::value::weights::weights_bytes;
use mimic::value::{build_q, BoundsSpec, FeatureSpec, QFunction};
use mimic::env::tabular::{GridLayout, TabularMdp};
use mimic::env::{Action, Env, EnvSpec, Space};
use serde::Serialize;

use crate::output::{mean_std, Csv, RunDir, RunInfo};
use crate::plot::{write_plot, Chart, Scale, Series};

/// The presets `--preset` names.
const PRESETS: &str = "default, cliff-walking, mountain-car-tiles";

pub use mimic::value::weights::WEIGHTS_FILE;

/// Which TD control algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// `mimic::algos::sarsa`
    Sarsa,
    /// `mimic::algos::q_learning`
    QLearning,
    /// `mimic::algos::expected_sarsa`
    ExpectedSarsa,
}

impl Method {
    /// The name in `run.toml` and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Sarsa => "sarsa",
            Method::QLearning => "q-learning",
            Method::ExpectedSarsa => "expected-sarsa",
        }
    }

    /// The method a `run.toml` names, if it is one of these.
    pub fn from_name(name: &str) -> Option<Self> {
        [Method::Sarsa, Method::QLearning, Method::ExpectedSarsa].into_iter().find(|m| m.name() == name)
    }

    fn train(
        self,
        cfg: &ControlConfig,
        env: &mut dyn Env,
        q: &mut dyn QFunction,
        rng: &mut mimic::rng::Rng,
        on_episode: impl FnMut(&ValueEpisode),
    ) -> Result<TrainLog, mimic::algos::AlgoError> {
        match self {
            Method::Sarsa => sarsa::train(cfg, env, q, rng, on_episode),
            Method::QLearning => q_learning::train(cfg, env, q, rng, on_episode),
            Method::ExpectedSarsa => expected_sarsa::train(cfg, env, q, rng, on_episode),
        }
    }
}

/// Arguments of `mimic train sarsa|q-learning|expected-sarsa`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `mimic envs`); its action space must be Discrete.
    #[arg(long)]
    env: String,
    /// Approximator: tabular, tiles:TILINGSxK1x...xKd[:HASH], fourier:ORDER[:scaled], poly:DEGREE,
    /// rbf:N[:sigma=S][:norm].
    #[arg(long, default_value = "tabular")]
    approx: String,
    /// Observation bounds for scaling Box features, one entry per dimension, LOW:HIGH or _ (keep
    /// the space's bound), e.g. `_,-3:3,_,-3.5:3.5` for CartPole.
    #[arg(long)]
    bounds: Option<String>,
    /// Episodes (the config's `episodes`).
    #[arg(long)]
    episodes: Option<usize>,
    /// Seed: the run seed (the config's `seed`; episode k is reset with training seed
    /// seed·10⁶ + k, `mimic::seeds`) and the exploration generator.
    #[arg(long)]
    seed: Option<u64>,
    /// The run folder to create.
    #[arg(long)]
    out: PathBuf,
    /// Base config: default, cliff-walking (S&B Example 6.6) or mountain-car-tiles (S&B §10.1).
    /// Default: cliff-walking on CliffWalking envs, mountain-car-tiles on MountainCar-v0 with
    /// tiles, else default (ControlConfig::default()).
    #[arg(long)]
    preset: Option<String>,
    /// A TOML file of ControlConfig keys (episodes, gamma, alpha, epsilon, clock, seed) laid over
    /// the preset.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config key, e.g. `--set alpha=const:0.5 --set gamma=0.9` (after --config).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Replace an existing non-empty run folder.
    #[arg(long)]
    force: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    algo: String,
    env: String,
    approx: String,
    q: String,
    episodes: usize,
    seed: u64,
    /// reset seed of the final greedy episode: the run's report episode 0 (`mimic::seeds`)
    final_greedy_seed: u64,
    steps: u64,
    seconds: f64,
    steps_per_second: f64,
    mean_return_last_100: f64,
    std_return_last_100: f64,
    mean_length_last_100: f64,
    final_greedy_return: f64,
    final_greedy_length: usize,
    /// how the greedy episode ended: terminated, truncated, or capped (step cap, no time limit)
    final_greedy_end: String,
    /// states of the greedy episode, start first (tabular envs)
    path: Option<Vec<usize>>,
    path_map: Option<String>,
    policy_map: Option<String>,
    out: String,
}

/// The preset `name` names.
fn preset(name: &str) -> Result<ControlConfig> {
    Ok(match name {
        "default" => ControlConfig::default(),
        "cliff-walking" => ControlConfig::cliff_walking(),
        "mountain-car-tiles" => ControlConfig::mountain_car_tiles(),
        other => bail!("unknown preset '{other}'; presets: {PRESETS}"),
    })
}

/// The preset used when `--preset` is not given.
fn auto_preset(env: &str, spec: &FeatureSpec) -> &'static str {
    if env.starts_with("CliffWalking") {
        "cliff-walking"
    } else if env == "MountainCar-v0" && matches!(spec, FeatureSpec::Tiles { .. }) {
        "mountain-car-tiles"
    } else {
        "default"
    }
}

/// A library approximator error, with the flag that fixes a bounds problem.
pub fn with_flag(e: mimic::value::ApproxError) -> anyhow::Error {
    match e {
        mimic::value::ApproxError::Bounds(_) => anyhow::anyhow!("{e}; pass the bounds with --bounds"),
        e => e.into(),
    }
}

/// The number of discrete actions, or an error saying what would work.
pub fn n_actions(spec: &EnvSpec) -> Result<usize> {
    match &spec.action_space {
        Space::Discrete(d) => Ok(d.n()),
        other => bail!(
            "{} has action space {other}; Sarsa, Q-learning and Expected Sarsa need a Discrete action \
             space (e.g. MountainCar-v0 instead of MountainCarContinuous-v0, or CartPole-v1)",
            spec.id
        ),
    }
}

pub fn run(method: Method, args: Args) -> Result<()> {
    // Check everything before touching the run folder.
    let mut env = super::super::make_env(&args.env)?;
    let spec_env = env.spec().clone();
    let approx: FeatureSpec = args.approx.parse()?;
    let bounds: Option<BoundsSpec> = args.bounds.as_deref().map(str::parse).transpose()?;
    let n = n_actions(&spec_env)?;
    let mut q = build_q(&approx, &spec_env.observation_space, n, bounds.as_ref()).map_err(with_flag)?;
    let preset_name = args.preset.clone().unwrap_or_else(|| auto_preset(&args.env, &approx).to_string());
    let mut flags: Vec<(&str, String)> = Vec::new();
    if let Some(e) = args.episodes {
        flags.push(("episodes", e.to_string()));
    }
    if let Some(s) = args.seed {
        flags.push(("seed", s.to_string()));
    }
    let cfg: ControlConfig =
        super::resolve_config(&preset(&preset_name)?, args.config.as_deref(), &flags, &args.set)?;

    // The episode count against the seed scheme (at most 10⁶ training episodes a run), before
    // anything is created: the zero-episode check below cannot see it.
    mimic::seeds::EpisodeSeeds::new(cfg.seed)
        .and_then(|s| s.check_count(mimic::seeds::Purpose::Train, cfg.episodes as u64))
        .with_context(|| format!("episodes = {}, seed = {}", cfg.episodes, cfg.seed))?;
    // A run of zero episodes checks the config (γ, schedules) and the env's actions against q.
    let check = ControlConfig { episodes: 0, ..cfg.clone() };
    method.train(&check, &mut *env, &mut *q, &mut mimic::rng::split(0, "check"), |_| {})?;

    let run = RunDir::create(&args.out, args.force)?;
    run.write_info(&RunInfo::new(method.name(), &args.env, cfg.seed))?;
    run.write_toml("config.toml", &cfg)?;

    // Train, one progress tick per episode with the running mean return of the last 100.
    let pb = crate::progress::bar(cfg.episodes as u64, "episodes");
    let mut episodes: Vec<ValueEpisode> = Vec::with_capacity(cfg.episodes);
    let mut rng = mimic::rng::split(cfg.seed, &format!("train:{}", method.name()));
    let started = Instant::now();
    let log = method
        .train(&cfg, &mut *env, &mut *q, &mut rng, |s| {
            episodes.push(*s);
            let tail = &episodes[episodes.len().saturating_sub(100)..];
            let avg = tail.iter().map(|e| e.ret).sum::<f64>() / tail.len() as f64;
            pb.set_message(format!("return {:.1} (mean of last {} {avg:.1})", s.ret, tail.len()));
            pb.inc(1);
        })
        .with_context(|| format!("training {} on {}", method.name(), args.env))?;
    pb.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();

    // metrics.csv
    let mut csv = Csv::new(&["episode", "return", "length", "terminated", "epsilon", "alpha"]);
    for e in &episodes {
        csv.row(&[
            e.episode.to_string(),
            e.ret.to_string(),
            e.length.to_string(),
            e.terminated.to_string(),
            e.epsilon.to_string(),
            e.alpha.to_string(),
        ]);
    }
    run.write("metrics.csv", csv.as_str().as_bytes())?;
    // weights.safetensors
    let bytes = weights_bytes(&*q, &approx, bounds.as_ref(), &spec_env, method.name())?;
    run.write(WEIGHTS_FILE, &bytes)?;
    // curve.png / curve.svg
    plot_curve(&run.path("curve"), &format!("{} on {} ({approx})", method.name(), args.env), &log.returns)?;

    // The final greedy policy, once on the run's first report episode, on a fresh env.
    let mut eval_env = super::super::make_env(&args.env)?;
    let tabular = eval_env.tabular().cloned();
    let mut path = tabular.as_ref().map(|_| Vec::new());
    let report_seed = mimic::seeds::EpisodeSeeds::new(cfg.seed)?.first(mimic::seeds::Purpose::Report);
    let g = greedy_episode(&mut *eval_env, &mut *q, report_seed, path.as_mut())?;
    let (policy_map, path_map) = match &tabular {
        Some(mdp) => {
            let policy = greedy_policy(&mut *q, mdp.n_states())?;
            (mdp.render_policy(&policy), path.as_deref().and_then(|p| render_path(mdp, &policy, p)))
        }
        None => (None, None),
    };

    let tail = &log.returns[log.returns.len().saturating_sub(100)..];
    let tail_len: Vec<f64> =
        log.lengths[log.lengths.len().saturating_sub(100)..].iter().map(|&l| l as f64).collect();
    let (m, s) = mean_std(tail);
    let report = Report {
        algo: method.name().into(),
        env: args.env.clone(),
        approx: approx.to_string(),
        q: q.name(),
        episodes: log.returns.len(),
        seed: cfg.seed,
        final_greedy_seed: report_seed,
        steps: log.steps,
        seconds,
        steps_per_second: log.steps as f64 / seconds.max(1e-9),
        mean_return_last_100: m,
        std_return_last_100: s,
        mean_length_last_100: mean_std(&tail_len).0,
        final_greedy_return: g.ret,
        final_greedy_length: g.length,
        final_greedy_end: g.end.into(),
        path,
        path_map,
        policy_map,
        out: run.root().display().to_string(),
    };
    if args.json {
        return super::super::print_json(&report);
    }
    println!(
        "{} on {} with {} ({}): {} episodes, {} steps in {:.3} s ({:.0} steps/s)",
        report.algo,
        report.env,
        report.approx,
        report.q,
        report.episodes,
        report.steps,
        report.seconds,
        report.steps_per_second
    );
    println!(
        "last {} episodes: return {:.2} ± {:.2}, length {:.1}",
        tail.len(),
        report.mean_return_last_100,
        report.std_return_last_100,
        report.mean_length_last_100
    );
    println!(
        "greedy policy on report episode 0 (reset seed {}): return {}, {} steps ({})",
        report.final_greedy_seed,
        report.final_greedy_return,
        report.final_greedy_length,
        report.final_greedy_end
    );
    if let Some(m) = &report.path_map {
        println!("greedy path:\n{m}");
    }
    if let Some(m) = &report.policy_map {
        println!("greedy policy:\n{m}");
    }
    println!(
        "wrote {}/{{run.toml, config.toml, metrics.csv, {WEIGHTS_FILE}, curve.png, curve.svg}}",
        report.out
    );
    Ok(())
}

/// The learning curve: return per episode and its moving average over 100 episodes.
fn plot_curve(stem: &Path, title: &str, returns: &[f64]) -> Result<()> {
    let raw: Vec<(f64, f64)> = returns.iter().enumerate().map(|(i, &r)| (i as f64, r)).collect();
    let window = 100.min(returns.len().max(1));
    let mut sum = 0.0;
    let mut avg = Vec::with_capacity(returns.len());
    for (i, &r) in returns.iter().enumerate() {
        sum += r;
        if i >= window {
            sum -= returns[i - window];
        }
        avg.push((i as f64, sum / (i + 1).min(window) as f64));
    }
    let chart = Chart {
        title,
        x_label: "episode",
        y_label: "return (undiscounted)",
        x_scale: Scale::Linear,
        y_scale: Scale::Linear,
    };
    write_plot(
        stem,
        &chart,
        &[
            Series::line("return per episode", raw),
            Series::line(format!("moving average ({window} episodes)"), avg),
        ],
    )
}

/// How many steps a greedy episode may take: the env's time limit, else (no time limit, e.g.
/// CliffWalking) 4 × the number of states for a tabular env (a greedy policy that does not reach
/// a terminal state by then loops), else 10000.
pub fn step_cap(spec: &EnvSpec, mdp: Option<&TabularMdp>) -> usize {
    mimic::eval::episode_step_cap(spec, mdp)
}

/// One greedy episode.
pub struct Greedy {
    /// Undiscounted return.
    pub ret: f64,
    /// Steps.
    pub length: usize,
    /// `terminated`, `truncated` (time limit) or `capped` (step cap).
    pub end: &'static str,
}

/// Run `argmax_a q̂(s, a)` from `reset(seed)` through the library's evaluation loop
/// (`mimic::eval::evaluate_with`, capped at `mimic::eval::episode_step_cap`); push the visited
/// state indices (Discrete observations) into `path`.
pub fn greedy_episode(
    env: &mut dyn Env,
    q: &mut dyn QFunction,
    seed: u64,
    mut path: Option<&mut Vec<usize>>,
) -> Result<Greedy> {
    use mimic::eval::{EvalEpisodes, EvalError, EvalEvent};
    // Greedy actions draw nothing.
    let mut rng = mimic::rng::split(seed, "evaluate/greedy");
    let ev = mimic::eval::evaluate_with(
        env,
        EvalEpisodes::from_seed(seed, 1),
        &mut rng,
        || {},
        |obs, _| Ok(Action::Discrete(q.greedy(obs).map_err(|e| EvalError::Act(e.to_string()))?)),
        |e| match e {
            EvalEvent::Reset { obs, .. } | EvalEvent::Step { obs, .. } => {
                if let Some(p) = path.as_deref_mut() {
                    p.push(obs[0] as usize);
                }
            }
            EvalEvent::End { .. } => {}
        },
    )?;
    let e = ev.episodes[0];
    Ok(Greedy { ret: e.ret, length: e.length, end: e.end.name() })
}

/// The greedy action of every state of a tabular env.
pub fn greedy_policy(q: &mut dyn QFunction, n_states: usize) -> Result<Vec<usize>> {
    (0..n_states).map(|s| Ok(q.greedy(&[s as f32])?)).collect()
}

/// The map with the greedy action's arrow on every state the path leaves from; other cells show
/// their own character (`.`, `S`, `C`, `G`, `H`, ...).
pub fn render_path(mdp: &TabularMdp, policy: &[usize], path: &[usize]) -> Option<String> {
    let layout: &GridLayout = mdp.layout()?;
    let mut on = vec![false; mdp.n_states()];
    // every state of the path but the last is left by the greedy action
    for &s in &path[..path.len().saturating_sub(1)] {
        *on.get_mut(s)? = true;
    }
    let mut out = String::new();
    for r in 0..layout.rows() {
        for c in 0..layout.cols() {
            let s = r * layout.cols() + c;
            let ch = layout.cells()[s];
            out.push(if on[s] && !GridLayout::MARKED.contains(&ch) {
                layout.arrows()[policy[s]]
            } else {
                ch
            });
        }
        out.push('\n');
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_is_drawn_on_the_map() {
        let env = mimic::envs::make("FrozenLakeNotSlippery-v1").unwrap();
        let mdp = env.tabular().unwrap();
        // right, right, down, down, down, right from S
        let mut policy = vec![0; 16];
        for (s, a) in [(0, 2), (1, 2), (2, 1), (6, 1), (10, 1), (14, 2)] {
            policy[s] = a;
        }
        let map = render_path(mdp, &policy, &[0, 1, 2, 6, 10, 14, 15]).unwrap();
        assert_eq!(map, "→→↓F\nFH↓H\nFF↓H\nHF→G\n");
    }
}
