//! `mimic eval --run DIR`: evaluate the policy a run folder holds, whatever made it.
//!
//! The run's `run.toml` names the algorithm (`RunInfo.algo`), which names the file the policy is
//! in: `weights.safetensors` for value runs (`sarsa`, `q-learning`, `expected-sarsa`),
//! `model.safetensors` (or `best.safetensors` with `--model best`) for `dqn`, `fqi` and
//! `online-q`, `policy.json` for `bc` and `dagger`. One loader, `mimic::experts::PolicyExpert`
//! (the one `policy:RUN` uses), turns it into a deterministic policy: greedy in the Q function or
//! network, the mode of a learned policy. One episode loop evaluates it, and with `--render`
//! draws the first episode(s) ([`crate::render`]); the drawn episodes are evaluated ones, so the
//! numbers are the same with and without `--render`.
//!
//! Episode seeds (`mimic::seeds`): by default the run's report episodes, episode k reset with
//! `2·10¹⁸ + run_seed·10⁶ + k`, the range every run reports on and that no training episode or
//! selection evaluation (DAgger's best round, DQN's best network) uses; so the first `n` episodes
//! give the number the training command reported for `n` episodes. With `--seed S`, episode k
//! resets with `S + k` for every run kind. The loop is the library's one evaluation loop,
//! `mimic::eval::evaluate_with`: episodes are capped at the env's time limit, or for an env without
//! one (CliffWalking) at 4 × its states (tabular) or 10000 steps, and a greedy policy that loops
//! is reported as `capped`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use mimic::env::EnvSpec;
use mimic::eval::{EpisodeEnd, EvalEpisodes, EvalEvent};
use mimic::experts::PolicyExpert;
use mimic::policy::Policy;
use mimic::seeds::{EpisodeSeeds, Purpose};
use serde::Serialize;

use super::train::value::{greedy_policy, Method};
use crate::output::RunDir;
use crate::render::{RenderArgs, Renderer};

/// Arguments of `mimic eval`.
#[derive(clap::Args)]
pub struct Args {
    /// The run folder (made by `mimic train ... --out DIR`).
    #[arg(long)]
    run: PathBuf,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of the first episode's reset; episode k resets with seed + k. Default: the run's
    /// report episodes, 2·10^18 + run_seed·10^6 + k (mimic::seeds), which no training episode
    /// and no selection evaluation (DAgger's best round, DQN's best network) used; the training
    /// command's own report ran the first of them.
    #[arg(long)]
    seed: Option<u64>,
    /// Expert demonstrations: also report the mean log-likelihood log π̂(a*|s) of their actions
    /// (the imitation reward) and the disagreement (BC and DAgger runs).
    #[arg(long)]
    demos: Option<PathBuf>,
    /// dqn/fqi/online-q runs: which network, `final` (model.safetensors) or `best` (DQN's best
    /// periodic evaluation, best.safetensors).
    #[arg(long, default_value = "final", value_parser = ["final", "best"])]
    model: String,
    /// Env kwargs `key=value,...` to evaluate under instead of the ones `run.toml` records
    /// (default: the recorded ones, so the run's own env is rebuilt).
    #[arg(long = "env-kwargs")]
    env_kwargs: Option<String>,
    /// Print one JSON object instead of text (frames of --render then go to stderr).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    render: RenderArgs,
}

/// The run kinds `mimic eval` knows.
const KNOWN: &str = "sarsa, q-learning, expected-sarsa, bc, dagger, dqn, fqi, online-q";

/// What `mimic eval` reports.
#[derive(Serialize)]
struct Report {
    algo: String,
    env: String,
    /// the loaded policy, e.g. `policy:runs/x/weights.safetensors (greedy in a ...)`
    policy: String,
    episodes: usize,
    /// seed of episode 0 (episode k: seed + k)
    seed: u64,
    /// the range the seeds lie in (`train`, `select`, `report`; `report` by default)
    seed_purpose: Option<Purpose>,
    mean_return: f64,
    /// population standard deviation (NumPy's default, as SB3's `evaluate_policy`)
    std_return: f64,
    min_return: f64,
    max_return: f64,
    mean_length: f64,
    terminated: usize,
    truncated: usize,
    capped: usize,
    /// value runs: the approximator spec
    #[serde(skip_serializing_if = "Option::is_none")]
    approx: Option<String>,
    /// dqn/fqi/online-q runs: `final` or `best`
    #[serde(skip_serializing_if = "Option::is_none")]
    network: Option<String>,
    /// value runs on a tabular env with a grid: the greedy action of every state
    #[serde(skip_serializing_if = "Option::is_none")]
    policy_map: Option<String>,
    /// bc/dagger runs with --demos: mean log π̂(a*|s) over the demonstrations
    #[serde(skip_serializing_if = "Option::is_none")]
    mean_log_likelihood: Option<f64>,
    /// bc/dagger runs with --demos: disagreement with the demonstrations' actions
    #[serde(skip_serializing_if = "Option::is_none")]
    disagreement: Option<f64>,
}

/// The policy file of a run of kind `algo`, with what saves it (for the error when it is missing).
fn policy_file(dir: &Path, algo: &str, model: &str) -> Result<Option<PathBuf>> {
    let (file, what) = match algo {
        a if Method::from_name(a).is_some() => {
            (mimic::value::weights::WEIGHTS_FILE, "its learned Q function")
        }
        "dqn" | "fqi" | "online-q" if model == "best" => {
            let p = dir.join("best.safetensors");
            if !p.is_file() {
                bail!(
                    "{} has no best.safetensors: only DQN runs with periodic evaluation (eval_freq > 0) keep a best \
                     network; evaluate the final one with --model final",
                    dir.display()
                );
            }
            return Ok(Some(p));
        }
        // FQI with trees, k-NN or a kernel saves a fitted Q-function instead of a network.
        "fqi" if dir.join(mimic::value::fitted_q::FITTED_Q_FILE).is_file() => {
            (mimic::value::fitted_q::FITTED_Q_FILE, "its fitted Q-function")
        }
        "dqn" | "fqi" | "online-q" => (mimic::experts::saved::Q_NETWORK_FILE, "its Q-network"),
        "bc" | "dagger" => (mimic::experts::saved::POLICY_FILE, "its policy"),
        _ => return Ok(None),
    };
    let p = dir.join(file);
    if !p.is_file() {
        bail!("{} has no {file}: a {algo} run saves {what} there", dir.display());
    }
    Ok(Some(p))
}

pub fn run(args: Args) -> Result<()> {
    let dir = RunDir::open(&args.run)?;
    let info = dir.info()?;
    let episodes = match args.seed {
        Some(s) => EvalEpisodes::from_seed(s, args.episodes),
        None => {
            let seeds = EpisodeSeeds::new(info.seed).with_context(|| {
                format!("{}: run seed {}", dir.root().join("run.toml").display(), info.seed)
            })?;
            EvalEpisodes::of(&seeds, Purpose::Report, args.episodes).context("--episodes")?
        }
    };
    let seed = episodes.first_seed;
    let algo = info.algo.as_str();
    if args.model == "best" && !matches!(algo, "dqn" | "fqi" | "online-q") {
        bail!(
            "--model best: {} is a {algo} run, which has one policy; only dqn runs (with periodic evaluation, \
             eval_freq > 0) keep a best network (best.safetensors) beside the final one",
            args.run.display()
        );
    }
    let Some(file) = policy_file(dir.root(), algo, &args.model)? else {
        bail!(
            "run {} was made by '{algo}', which `mimic eval` cannot evaluate; it evaluates runs of: {KNOWN}",
            args.run.display()
        )
    };
    if args.episodes == 0 {
        bail!("--episodes 0: nothing to evaluate");
    }
    let dqn_family = matches!(algo, "dqn" | "fqi" | "online-q");
    if args.demos.is_some() && !matches!(algo, "bc" | "dagger") {
        bail!(
            "--demos measures how a BC or DAgger policy fits demonstrations; {} is a {algo} run",
            args.run.display()
        );
    }
    let kwargs = args.env_kwargs.clone().or_else(|| info.env_kwargs.clone()).unwrap_or_default();
    let mut env = super::make_env_with(&info.env, &kwargs)
        .with_context(|| format!("{}: its env", args.run.join("run.toml").display()))?;
    let spec: EnvSpec = env.spec().clone();
    let mut policy = PolicyExpert::load(&file, &spec)?;
    let mut renderer = Renderer::new(&args.render, args.json)?;

    // The one evaluation loop; the first episodes are drawn as they run.
    let tabular = env.tabular().cloned();
    let mut rng = mimic::rng::split(seed, "evaluate");
    let ev = mimic::eval::evaluate_policy_observed(&mut *env, &mut policy, episodes, &mut rng, |e| {
        let Some(r) = renderer.as_mut() else { return };
        match e {
            EvalEvent::Reset { episode, seed, env, .. } if r.draws(episode) => {
                r.reset(episode, Some(seed), env)
            }
            EvalEvent::Step { episode, env, action, step, .. } if r.draws(episode) => {
                r.step(env, action, step)
            }
            EvalEvent::End { episode, result } if r.draws(episode) => {
                r.end(result.ret, result.length, result.end.name())
            }
            _ => {}
        }
    })?;
    if let Some(r) = renderer {
        r.finish()?;
    }
    let (terminated, truncated, capped) =
        (ev.count(EpisodeEnd::Terminated), ev.count(EpisodeEnd::Truncated), ev.count(EpisodeEnd::Capped));
    let returns = ev.returns();
    let lengths: Vec<f64> = ev.lengths().iter().map(|&l| l as f64).collect();
    let stats =
        mimic::eval::ReturnStats::from_returns(&returns, &lengths).context("no episodes to summarise")?;
    let policy_map = match (&tabular, policy.q_function()) {
        (Some(mdp), Some(q)) => mdp.render_policy(&greedy_policy(q, mdp.n_states())?),
        _ => None,
    };
    let (mean_log_likelihood, disagreement) = match &args.demos {
        Some(d) => {
            let (ll, dis) = super::imitate::demo_fit(dir.root(), &spec, d)?;
            (Some(ll), Some(dis))
        }
        None => (None, None),
    };
    let report = Report {
        algo: info.algo.clone(),
        env: info.env.clone(),
        policy: Policy::name(&policy),
        episodes: args.episodes,
        seed,
        seed_purpose: EpisodeSeeds::purpose_of(seed),
        mean_return: stats.mean_return,
        std_return: stats.std_return,
        min_return: stats.min_return,
        max_return: stats.max_return,
        mean_length: stats.mean_length,
        terminated,
        truncated,
        capped,
        approx: policy.approx().map(|a| a.to_string()),
        network: dqn_family.then(|| args.model.clone()),
        policy_map,
        mean_log_likelihood,
        disagreement,
    };
    if args.json {
        return super::print_json(&report);
    }
    let what = match (&report.approx, &report.network) {
        (Some(a), _) => format!(" with {a}"),
        (_, Some(n)) => format!(" ({n} network)"),
        _ => String::new(),
    };
    let seeds = match report.seed_purpose {
        Some(p) if args.seed.is_none() => format!("the run's {p} episodes, seeds from"),
        _ => "seeds from".to_string(),
    };
    println!(
        "{} run on {}{what}: return {:.2} ± {:.2} (min {:.2}, max {:.2}), length {:.1} over {} episodes ({seeds} {})",
        report.algo,
        report.env,
        report.mean_return,
        report.std_return,
        report.min_return,
        report.max_return,
        report.mean_length,
        report.episodes,
        report.seed
    );
    println!(
        "episodes terminated {}, truncated {}, capped {}",
        report.terminated, report.truncated, report.capped
    );
    if let Some(m) = &report.policy_map {
        println!("greedy policy:\n{m}");
    }
    if let (Some(ll), Some(d)) = (report.mean_log_likelihood, report.disagreement) {
        println!("on the demonstrations: mean log π̂(a*|s) = {ll:.4}, disagreement {d:.4}");
    }
    Ok(())
}
