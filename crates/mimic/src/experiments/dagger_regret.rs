//! DAgger is Follow-the-Leader: its per-round online losses and its regret against the best
//! policy in hindsight (Ross, Gordon & Bagnell 2011, §4; the lecture's "Analysis of DAgger:
//! DAgger as online learning").
//!
//! Round 0 is the expert's demonstrations `D_0` (behavior cloning's data). In round
//! `i = 1, …, N` DAgger plays `π̂_i = argmin_{π∈Π} Σ_{j<i} ℓ_j(π)` (ERM on the aggregate, here
//! [`TabularErm`]), rolls it out, has the expert label every visited state, and suffers the
//! **online loss** `ℓ_i(π̂_i)`: the 0-1 loss of `π̂_i` on the round's new data `D_i`, which it was
//! trained before seeing. The rounds' losses are the adversary's in the online-learning game:
//! `ℓ_i(π) = E_{s∼D_i} 1(π(s) ≠ π*(s))`.
//!
//! After `n` rounds the **average regret** is
//! `R_n / n = (1/n) Σ_{i≤n} ℓ_i(π̂_i) − min_{π∈Π} (1/n) Σ_{i≤n} ℓ_i(π)`;
//! the minimiser, the **best policy in hindsight**, is the weighted ERM with every sample of
//! round `i` weighted `1/|D_i|`. DAgger being a no-regret (FTL on a finite class whose losses change
//! little between rounds), `R_n / n → 0`. Behavior cloning is the player that never updates:
//! it plays `π_BC` (ERM on `D_0`) in every round, and its average regret stays where the
//! distribution shift puts it.
//!
//! [`run_dagger`] works on any [`Simulator`] with `Discrete` observations and actions, with an
//! [`Expert`] that may read the full simulator state (privileged information).

use serde::{Deserialize, Serialize};

use super::{ExperimentError, TabularErm};
use crate::algos::dp::{value_iteration, DpConfig};
use crate::env::{Action, Env, Simulator};
use crate::envs::toytext::Tightrope;
use crate::rng::split;

/// An expert that labels the state a simulator is in.
pub enum Expert {
    /// [`Tightrope::expert_action`] (reads the hidden gust) for a rope of this half-width.
    Tightrope {
        /// Half-width `K` of the rope.
        half_width: usize,
    },
    /// A tabular policy over state indices (e.g. greedy in `Q*` from value iteration).
    Table(Vec<usize>),
}

impl Expert {
    /// The expert's action in the simulator's current state.
    pub fn act(&self, sim: &dyn Simulator) -> usize {
        match self {
            Expert::Tightrope { half_width } => Tightrope::expert_action(sim.state(), *half_width),
            Expert::Table(p) => p[sim.state()[0] as usize],
        }
    }

    /// The built-in expert of an environment: the scripted one for `Tightrope-v0`, value
    /// iteration at discount `gamma` for tabular environments; `None` for others.
    pub fn for_env(sim: &dyn Simulator, gamma: f64) -> Result<Option<Self>, ExperimentError> {
        if sim.spec().id == "Tightrope-v0" {
            let n = sim.spec().observation_space.n().unwrap_or(0);
            return Ok(Some(Expert::Tightrope { half_width: n / 2 }));
        }
        match sim.tabular() {
            Some(mdp) => Ok(Some(Expert::Table(value_iteration(mdp, gamma, &DpConfig::default())?.policy))),
            None => Ok(None),
        }
    }
}

/// Settings of a DAgger run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaggerConfig {
    /// Online rounds `N` after the expert's round 0. Default 20.
    pub rounds: usize,
    /// Episodes rolled out per round (round 0 included). Default 10.
    pub episodes_per_round: usize,
    /// Discount factor for the value-iteration expert of tabular envs. Default 0.99.
    pub expert_gamma: f64,
    /// Seed of the episodes' resets. Default 0.
    pub seed: u64,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self { rounds: 20, episodes_per_round: 10, expert_gamma: 0.99, seed: 0 }
    }
}

/// What a DAgger run recorded, round by round (index `i − 1` for round `i`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaggerRun {
    /// `π̂_{N+1}`: ERM on all rounds' data (the policy DAgger returns).
    pub final_policy: Vec<usize>,
    /// Behavior cloning's policy: ERM on round 0 (the expert's demonstrations) only.
    pub bc_policy: Vec<usize>,
    /// `ℓ_i(π̂_i)`, the online loss of each round.
    pub online_loss: Vec<f64>,
    /// `(1/n) Σ_{i≤n} ℓ_i(π̂_i) − min_π (1/n) Σ_{i≤n} ℓ_i(π)` after each round `n`.
    pub avg_regret: Vec<f64>,
    /// The best policy in hindsight on rounds `1..=N`.
    pub hindsight_policy: Vec<usize>,
    /// Its average loss `(1/N) Σ_i ℓ_i(π_best)`.
    pub hindsight_loss: f64,
    /// Mean episode return of each round's rollouts of `π̂_i`.
    pub round_return: Vec<f64>,
    /// BC playing `π_BC` in every round: its loss on that round's own rollouts.
    pub bc_online_loss: Vec<f64>,
    /// BC's average regret after each round (against the best policy in hindsight on BC's rounds).
    pub bc_avg_regret: Vec<f64>,
    /// Mean episode return of BC's rollouts in each round.
    pub bc_round_return: Vec<f64>,
    /// Mean return of the expert's round-0 episodes.
    pub expert_return: f64,
    /// BC's 0-1 loss on its own training data (the expert's distribution).
    pub bc_train_error: f64,
    /// Expert labels DAgger used in all (round 0 included); BC's are counted the same way.
    pub labels: usize,
}

/// Roll out `episodes` episodes, acting with `policy` (by observation index) or, when `None`,
/// with the expert; the expert labels every visited state. Returns the labels and the mean return.
pub(crate) fn collect(
    env: &mut dyn Simulator,
    expert: &Expert,
    policy: Option<&[usize]>,
    episodes: usize,
    seeds: &mut crate::rng::Rng,
) -> Result<(TabularErm, f64), ExperimentError> {
    use rand::Rng as _;
    let spec = env.spec().clone();
    let (n_obs, n_act) = (spec.observation_space.n().unwrap_or(0), spec.action_space.n().unwrap_or(0));
    let mut data = TabularErm::new(n_obs, n_act);
    let mut obs = [0.0f32];
    let mut total = 0.0;
    for _ in 0..episodes {
        env.reset(Some(seeds.random::<u32>() as u64), &mut obs)?;
        loop {
            let o = obs[0] as usize;
            let label = expert.act(&*env);
            data.add(o, label, 1.0);
            let a = policy.map_or(label, |p| p[o]);
            let step = env.step(&Action::Discrete(a), &mut obs)?;
            total += step.reward;
            if step.done() {
                break;
            }
        }
    }
    Ok((data, total / episodes as f64))
}

/// Average regret after each round of a player whose policies were `played[i]` on `rounds[i]`.
fn average_regrets(rounds: &[TabularErm], played: &[Vec<usize>]) -> (Vec<f64>, Vec<usize>, f64) {
    let mut hindsight = rounds[0].scaled(0.0);
    let mut online_sum = 0.0;
    let mut out = Vec::with_capacity(rounds.len());
    let mut best = (Vec::new(), 0.0);
    for (n, (d, p)) in rounds.iter().zip(played).enumerate() {
        online_sum += d.loss(p);
        // ℓ_i is the mean over D_i: weight each sample of round i by 1/|D_i|.
        hindsight.merge(&d.scaled(1.0 / d.total()));
        let pi_best = hindsight.fit();
        // Σ_i ℓ_i(π) = (n+1) · weighted loss, since each round has total weight 1.
        let best_avg = hindsight.loss(&pi_best);
        out.push(online_sum / (n + 1) as f64 - best_avg);
        best = (pi_best, best_avg);
    }
    (out, best.0, best.1)
}

/// DAgger (Ross, Gordon & Bagnell 2011, Algorithm 3.1 with β_1 = 1, β_i = 0 after), recording the
/// online-learning quantities of the module docs; BC is run alongside on the same number of
/// rollouts per round.
pub fn run_dagger(
    env: &mut dyn Simulator,
    expert: &Expert,
    cfg: &DaggerConfig,
) -> Result<DaggerRun, ExperimentError> {
    let spec = env.spec().clone();
    if spec.observation_space.n().is_none() || spec.action_space.n().is_none() {
        return Err(ExperimentError::Config(format!(
            "{}: DAgger's tabular learner needs Discrete observations and actions, got {} and {}",
            spec.id, spec.observation_space, spec.action_space
        )));
    }
    if cfg.rounds == 0 || cfg.episodes_per_round == 0 {
        return Err(ExperimentError::Config(format!(
            "rounds {} and episodes_per_round {} must be positive",
            cfg.rounds, cfg.episodes_per_round
        )));
    }
    let mut seeds = split(cfg.seed, "dagger/episodes");
    // Round 0: D_0 from the expert's own rollouts; BC is ERM on D_0.
    let (d0, expert_return) = collect(env, expert, None, cfg.episodes_per_round, &mut seeds)?;
    let bc_policy = d0.fit();
    let bc_train_error = d0.loss(&bc_policy);
    let mut aggregate = d0.clone();
    let mut labels = d0.total() as usize;
    let (mut rounds, mut played, mut round_return) = (Vec::new(), Vec::new(), Vec::new());
    let (mut bc_rounds, mut bc_return) = (Vec::new(), Vec::new());
    let mut bc_seeds = split(cfg.seed, "dagger/bc-episodes");
    for _ in 0..cfg.rounds {
        // π̂_i = argmin_π Σ_{j<i} ℓ_j(π): ERM on D_0 ∪ … ∪ D_{i−1} (Follow-the-Leader).
        let pi_i = aggregate.fit();
        // D_i: states visited by π̂_i, labelled by the expert; ℓ_i(π̂_i) is the loss on them.
        let (d_i, ret) = collect(env, expert, Some(&pi_i), cfg.episodes_per_round, &mut seeds)?;
        labels += d_i.total() as usize;
        aggregate.merge(&d_i);
        rounds.push(d_i);
        played.push(pi_i);
        round_return.push(ret);
        // BC plays π_BC forever.
        let (b_i, bret) = collect(env, expert, Some(&bc_policy), cfg.episodes_per_round, &mut bc_seeds)?;
        bc_rounds.push(b_i);
        bc_return.push(bret);
    }
    let online_loss: Vec<f64> = rounds.iter().zip(&played).map(|(d, p)| d.loss(p)).collect();
    let (avg_regret, hindsight_policy, hindsight_loss) = average_regrets(&rounds, &played);
    let bc_played = vec![bc_policy.clone(); bc_rounds.len()];
    let bc_online_loss: Vec<f64> = bc_rounds.iter().map(|d| d.loss(&bc_policy)).collect();
    let (bc_avg_regret, _, _) = average_regrets(&bc_rounds, &bc_played);
    Ok(DaggerRun {
        final_policy: aggregate.fit(),
        bc_policy,
        online_loss,
        avg_regret,
        hindsight_policy,
        hindsight_loss,
        round_return,
        bc_online_loss,
        bc_avg_regret,
        bc_round_return: bc_return,
        expert_return,
        bc_train_error,
        labels,
    })
}

/// Settings of the `dagger-regret` experiment: a DAgger run per seed on one environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaggerRegretConfig {
    /// Registered environment id (Discrete observations and actions). Default `Tightrope-v0`.
    pub env: String,
    /// The DAgger run (`seed` is replaced by `seed + k` for seed `k`).
    pub dagger: DaggerConfig,
    /// Number of seeds. Default 10.
    pub seeds: usize,
}

impl Default for DaggerRegretConfig {
    fn default() -> Self {
        Self {
            env: "Tightrope-v0".into(),
            dagger: DaggerConfig { rounds: 20, episodes_per_round: 50, ..DaggerConfig::default() },
            seeds: 10,
        }
    }
}

impl DaggerRegretConfig {
    /// A small run for tests.
    pub fn quick() -> Self {
        Self {
            dagger: DaggerConfig { rounds: 8, episodes_per_round: 20, ..DaggerConfig::default() },
            seeds: 3,
            ..Self::default()
        }
    }
}

/// Time limit put on environments that have none, for `dagger-regret`.
pub const UNLIMITED_ENV_STEPS: usize = 500;

/// The runs of every seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaggerRegretResult {
    /// The configuration.
    pub config: DaggerRegretConfig,
    /// One run per seed.
    pub runs: Vec<DaggerRun>,
}

/// Run DAgger (and BC beside it) for every seed. `progress(done, total)` after each seed.
pub fn run(
    cfg: &DaggerRegretConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<DaggerRegretResult, ExperimentError> {
    if cfg.seeds == 0 {
        return Err(ExperimentError::Config("seeds must be positive".into()));
    }
    let mut env = crate::envs::make(&cfg.env)?;
    if env.spec().max_episode_steps.is_none() {
        // Environments without a time limit (CliffWalking) get one, so that a learner that loops
        // cannot stall a round.
        env = Box::new(crate::env::TimeLimit::new(env, UNLIMITED_ENV_STEPS));
    }
    let expert = Expert::for_env(&*env, cfg.dagger.expert_gamma)?.ok_or_else(|| {
        ExperimentError::Config(format!("{} has no built-in expert (Tightrope-v0 or a tabular env)", cfg.env))
    })?;
    let mut runs = Vec::with_capacity(cfg.seeds);
    for k in 0..cfg.seeds {
        let dc = DaggerConfig { seed: cfg.dagger.seed.wrapping_add(k as u64), ..cfg.dagger.clone() };
        runs.push(run_dagger(&mut *env, &expert, &dc)?);
        progress(k + 1, cfg.seeds);
    }
    Ok(DaggerRegretResult { config: cfg.clone(), runs })
}
