//! `mimic predict mc|td|lstd`: estimate the state values `v_π` of a fixed policy
//! (`mimic::algos::{mc, td, lstd}`), and on a tabular env compare them with the exact
//! `v_π` from `mimic::env::dp::policy_evaluation`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use mimic::algos::lstd::LstdConfig;
use mimic::algos::mc::McConfig;
use mimic::algos::td::TdConfig;
use mimic::algos::{lstd, mc, td};
use mimic::value::{build_features, build_v, BoundsSpec, FeatureSpec, LinearV, TabularV, ValueFunction};
use mimic::env::dp::{policy_evaluation, value_iteration, DpConfig};
use mimic::env::tabular::TabularMdp;
use mimic::env::Action;
use mimic::policy::{FnPolicy, Policy};
use serde::Serialize;

use super::train::value::with_flag;

/// Which prediction method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Monte-Carlo prediction (first-visit sample averages by default), S&B §5.1 / §9.3.
    Mc,
    /// TD(0), S&B §6.1 / §9.3.
    Td,
    /// LSTD(0), S&B §9.8.
    Lstd,
}

/// Arguments of `mimic predict`.
#[derive(clap::Args)]
pub struct Args {
    /// mc, td or lstd.
    method: Method,
    /// Environment id.
    #[arg(long)]
    env: String,
    /// The policy to evaluate: random, heuristic (classic-control envs), or optimal (tabular envs:
    /// the greedy policy of value iteration at the config's γ).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Approximator of v: tabular, tiles:..., fourier:ORDER, poly:DEGREE, rbf:N.
    #[arg(long, default_value = "tabular")]
    approx: String,
    /// Observation bounds for Box features (LOW:HIGH or _ per dimension).
    #[arg(long)]
    bounds: Option<String>,
    /// Episodes (the config's `episodes`).
    #[arg(long)]
    episodes: Option<usize>,
    /// Seed: the run seed (TD, MC and LSTD reset episode k with training seed seed·10⁶ + k,
    /// `mimic::seeds`) and the policy's generator.
    #[arg(long)]
    seed: Option<u64>,
    /// A TOML file of the method's config keys (McConfig, TdConfig or LstdConfig).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config key, e.g. `--set gamma=0.9 --set alpha=const:0.05`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    method: String,
    env: String,
    policy: String,
    approx: String,
    episodes: usize,
    steps: u64,
    gamma: f64,
    seed: u64,
    mean_return: f64,
    /// v̂ of the first reset observation
    v_start: f64,
    /// exact v_π of the start (tabular envs: the initial distribution's expectation)
    v_pi_start: Option<f64>,
    /// max over the states a policy acts in of |V − V^π| (tabular envs)
    max_abs_error: Option<f64>,
    /// the states that maximum is over
    states_compared: Option<usize>,
    /// learned V per state (tabular envs)
    v: Option<Vec<f64>>,
    /// exact V^π per state (tabular envs)
    v_pi: Option<Vec<f64>>,
}

/// π(a|s) as a table for the policy named `name` on a tabular MDP, if it has one.
fn policy_table(name: &str, mdp: &TabularMdp, gamma: f64) -> Result<Option<Vec<f64>>> {
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    Ok(match name {
        "random" => Some(vec![1.0 / na as f64; n * na]),
        "optimal" => {
            let sol = value_iteration(mdp, gamma, &DpConfig::default())?;
            let mut pi = vec![0.0; n * na];
            for (s, &a) in sol.policy.iter().enumerate() {
                pi[s * na + a] = 1.0;
            }
            Some(pi)
        }
        _ => None,
    })
}

/// The states the policy acts in: those it reaches with positive probability from the initial
/// distribution (entered without termination). The others (holes, goals, states it never visits)
/// are never updated, so they are left out of the comparison.
fn acted_states(mdp: &TabularMdp, pi: &[f64]) -> Vec<bool> {
    let na = mdp.n_actions();
    let mut acted: Vec<bool> = mdp.initial_distribution().iter().map(|&p| p > 0.0).collect();
    let mut stack: Vec<usize> = (0..mdp.n_states()).filter(|&s| acted[s]).collect();
    while let Some(s) = stack.pop() {
        for a in (0..na).filter(|&a| pi[s * na + a] > 0.0) {
            for o in mdp.outcomes(s, a) {
                if o.prob > 0.0 && !o.terminated && !acted[o.next_state] {
                    acted[o.next_state] = true;
                    stack.push(o.next_state);
                }
            }
        }
    }
    acted
}

pub fn run(args: Args) -> Result<()> {
    let mut env = super::make_env(&args.env)?;
    let spec = env.spec().clone();
    let approx: FeatureSpec = args.approx.parse()?;
    let bounds: Option<BoundsSpec> = args.bounds.as_deref().map(str::parse).transpose()?;
    let mut flags: Vec<(&str, String)> = Vec::new();
    if let Some(e) = args.episodes {
        flags.push(("episodes", e.to_string()));
    }
    if let Some(s) = args.seed {
        flags.push(("seed", s.to_string()));
    }
    let file = args.config.as_deref();
    // Resolve the method's config; keep (episodes, gamma, seed) for the report.
    enum Cfg {
        Mc(McConfig),
        Td(TdConfig),
        Lstd(LstdConfig),
    }
    let (cfg, gamma, seed) = match args.method {
        Method::Mc => {
            let c: McConfig = super::train::resolve_config(&McConfig::default(), file, &flags, &args.set)?;
            (Cfg::Mc(c.clone()), c.gamma, c.seed)
        }
        Method::Td => {
            let c: TdConfig = super::train::resolve_config(&TdConfig::default(), file, &flags, &args.set)?;
            (Cfg::Td(c.clone()), c.gamma, c.seed)
        }
        Method::Lstd => {
            let c: LstdConfig =
                super::train::resolve_config(&LstdConfig::default(), file, &flags, &args.set)?;
            (Cfg::Lstd(c.clone()), c.gamma, c.seed)
        }
    };

    // The policy.
    let tabular = env.tabular().cloned();
    let pi_table = match &tabular {
        Some(mdp) => policy_table(&args.policy, mdp, gamma)?,
        None => None,
    };
    let mut policy: Box<dyn Policy> = match (args.policy.as_str(), &tabular, &pi_table) {
        ("optimal", Some(mdp), Some(pi)) => {
            let na = mdp.n_actions();
            let actions: Vec<usize> =
                (0..mdp.n_states()).map(|s| (0..na).find(|&a| pi[s * na + a] == 1.0).unwrap_or(0)).collect();
            Box::new(FnPolicy::new("optimal", move |obs: &[f32]| Action::Discrete(actions[obs[0] as usize])))
        }
        ("optimal", None, _) => {
            bail!("--policy optimal needs a tabular environment (it solves the MDP); {} is not one", args.env)
        }
        (name, _, _) => super::rollout::build_policy(name, &spec)
            .map_err(|e| anyhow::anyhow!("{e}; also: optimal (tabular envs)"))?,
    };
    let mut rng = mimic::rng::split(seed, "policy");

    // Learn v.
    let pb = crate::progress::bar(
        match &cfg {
            Cfg::Mc(c) => c.episodes,
            Cfg::Td(c) => c.episodes,
            Cfg::Lstd(c) => c.episodes,
        } as u64,
        "episodes",
    );
    let tick = |_: &mimic::algos::common::ValueEpisode| pb.inc(1);
    let (mut v, log): (Box<dyn ValueFunction>, _) = match &cfg {
        Cfg::Mc(c) => {
            let mut v = build_v(&approx, &spec.observation_space, bounds.as_ref()).map_err(with_flag)?;
            let log = mc::predict(c, &mut *env, &mut *policy, &mut *v, &mut rng, tick)?;
            (v, log)
        }
        Cfg::Td(c) => {
            let mut v = build_v(&approx, &spec.observation_space, bounds.as_ref()).map_err(with_flag)?;
            let log = td::predict(c, &mut *env, &mut *policy, &mut *v, &mut rng, tick)?;
            (v, log)
        }
        Cfg::Lstd(c) => {
            let features =
                build_features(&approx, &spec.observation_space, bounds.as_ref()).map_err(with_flag)?;
            let (w, log) = lstd::predict(c, &mut *env, &mut *policy, &*features, &mut rng, tick)?;
            let mut v: Box<dyn ValueFunction> = match approx {
                FeatureSpec::Tabular => Box::new(TabularV::new(w.len(), 0.0)?),
                _ => Box::new(LinearV::new(features)),
            };
            v.params_mut().copy_from_slice(&w);
            (v, log)
        }
    };
    pb.finish_and_clear();

    // v̂ at the first reset observation: that of training episode 0.
    let mut obs = vec![0.0f32; spec.observation_space.flat_dim()];
    let first = mimic::seeds::EpisodeSeeds::new(seed)?.seed(mimic::seeds::Purpose::Train, 0)?;
    env.reset(Some(first), &mut obs)?;
    let v_start = v.value(&obs)?;
    let episodes = log.returns.len();
    let mean_return =
        if episodes == 0 { f64::NAN } else { log.returns.iter().sum::<f64>() / episodes as f64 };

    // Against dynamic programming on a tabular env.
    let (mut v_pi_start, mut max_abs_error, mut states_compared, mut v_all, mut v_pi) =
        (None, None, None, None, None);
    if let (Some(mdp), Some(pi)) = (&tabular, &pi_table) {
        let exact = policy_evaluation(mdp, pi, gamma, &DpConfig::default())
            .with_context(|| format!("exact policy evaluation of {} at γ = {gamma}", args.policy))?;
        let learned: Vec<f64> =
            (0..mdp.n_states()).map(|s| v.value(&[s as f32])).collect::<Result<_, _>>()?;
        let acted = acted_states(mdp, pi);
        let err = (0..mdp.n_states())
            .filter(|&s| acted[s])
            .map(|s| (learned[s] - exact[s]).abs())
            .fold(0.0, f64::max);
        v_pi_start = Some(mdp.initial_distribution().iter().zip(&exact).map(|(p, v)| p * v).sum());
        max_abs_error = Some(err);
        states_compared = Some(acted.iter().filter(|&&a| a).count());
        v_all = Some(learned);
        v_pi = Some(exact);
    }

    let report = Report {
        method: format!("{:?}", args.method).to_lowercase(),
        env: args.env.clone(),
        policy: policy.name(),
        approx: approx.to_string(),
        episodes,
        steps: log.steps,
        gamma,
        seed,
        mean_return,
        v_start,
        v_pi_start,
        max_abs_error,
        states_compared,
        v: v_all,
        v_pi,
    };
    if args.json {
        return super::print_json(&report);
    }
    println!(
        "{} prediction of the {} policy on {} with {} (γ = {}): {} episodes, {} steps, mean return {:.4}",
        report.method,
        report.policy,
        report.env,
        report.approx,
        report.gamma,
        report.episodes,
        report.steps,
        report.mean_return
    );
    println!("v̂(first reset observation) = {:.6}", report.v_start);
    if let (Some(vs), Some(e), Some(k)) = (report.v_pi_start, report.max_abs_error, report.states_compared) {
        println!("exact v_π(start) = {vs:.6} (dp::policy_evaluation); max |V − V^π| = {e:.6} over the {k} states the policy acts in");
    }
    Ok(())
}
