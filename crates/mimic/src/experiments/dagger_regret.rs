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
//! [`RegretExpert`] that may read the full simulator state (privileged information); there the best
//! policy in hindsight is exact.
//!
//! [`run_trainer`] runs the same experiment through the main DAgger trainer
//! ([`crate::algos::dagger::DaggerTrainer`], a [`LearnedPolicy`](crate::policy::LearnedPolicy)
//! trained by behavior cloning) with an expert of [`crate::experts`], on any env (CartPole-v1
//! with its heuristic controller by default). The losses are then BC's surrogate (cross-entropy for
//! discrete actions) and the 0-1 disagreement, and the best policy in hindsight is approximated by
//! weighted BC ([`crate::algos::dagger::hindsight_regret`]).
//!
//! Episode seeds ([`crate::seeds`]): every episode either experiment rolls out is a training
//! episode ([`Purpose::Train`]) of the run seed, each with its own seed. [`run_dagger`] with
//! `E` episodes per round and `N` rounds resets round `i`'s episodes (round 0: the expert's
//! `D_0`) with training episodes `i·E, …, (i+1)·E − 1`, and BC's round `i ≥ 1` with
//! `(N+i)·E, …, (N+i+1)·E − 1` ([`RegretDaggerConfig::train_episodes`] in all). [`run_trainer`]
//! resets `D_0` with training episodes `0..demo_episodes`, DAgger's rollouts continue after them
//! ([`DaggerTrainer::skip_train_episodes`](crate::algos::dagger::DaggerTrainer::skip_train_episodes)),
//! and BC's rollouts after DAgger's last. Nothing is selected or evaluated apart from these
//! rollouts (the trainer's `eval_episodes` is 0 by default; if set, its selection episodes are
//! [`Purpose::Select`]'s).

use serde::{Deserialize, Serialize};

use super::{ExperimentError, TabularErm};
use crate::env::dp::{value_iteration, DpConfig};
use crate::env::{Action, Env, Simulator};
use crate::envs::toytext::Tightrope;
use crate::rng::split;
use crate::seeds::{EpisodeSeeds, Purpose};

use super::SeedCursor;

/// An expert that labels the state a simulator is in.
pub enum RegretExpert {
    /// [`Tightrope::expert_action`] (reads the hidden gust) for a rope of this half-width.
    Tightrope {
        /// Half-width `K` of the rope.
        half_width: usize,
    },
    /// A tabular policy over state indices (e.g. greedy in `Q*` from value iteration).
    Table(Vec<usize>),
}

impl RegretExpert {
    /// The expert's action in the simulator's current state.
    pub fn act(&self, sim: &dyn Simulator) -> usize {
        match self {
            RegretExpert::Tightrope { half_width } => Tightrope::expert_action(sim.state(), *half_width),
            RegretExpert::Table(p) => p[sim.state()[0] as usize],
        }
    }

    /// The built-in expert of an environment: the scripted one for `Tightrope-v0`, value
    /// iteration at discount `gamma` for tabular environments; `None` for others.
    pub fn for_env(sim: &dyn Simulator, gamma: f64) -> Result<Option<Self>, ExperimentError> {
        if sim.spec().id == "Tightrope-v0" {
            let n = sim.spec().observation_space.n().unwrap_or(0);
            return Ok(Some(RegretExpert::Tightrope { half_width: n / 2 }));
        }
        match sim.tabular() {
            Some(mdp) => {
                Ok(Some(RegretExpert::Table(value_iteration(mdp, gamma, &DpConfig::default())?.policy)))
            }
            None => Ok(None),
        }
    }
}

/// Settings of a DAgger run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegretDaggerConfig {
    /// Online rounds `N` after the expert's round 0. Default 20.
    pub rounds: usize,
    /// Episodes rolled out per round (round 0 included). Default 10.
    pub episodes_per_round: usize,
    /// Discount factor for the value-iteration expert of tabular envs. Default 0.99.
    pub expert_gamma: f64,
    /// Run seed (below 10¹²): the episodes are its training episodes (see the module docs).
    /// Default 0.
    pub seed: u64,
}

impl Default for RegretDaggerConfig {
    fn default() -> Self {
        Self { rounds: 20, episodes_per_round: 10, expert_gamma: 0.99, seed: 0 }
    }
}

impl RegretDaggerConfig {
    /// Training episodes a run resets: DAgger's `N + 1` rounds and BC's `N`, `E` each.
    pub fn train_episodes(&self) -> u64 {
        ((2 * self.rounds + 1) * self.episodes_per_round) as u64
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
/// with the expert; the expert labels every visited state. Episode seeds come from `seeds`.
/// Returns the labels and the mean return.
pub(crate) fn collect(
    env: &mut dyn Simulator,
    expert: &RegretExpert,
    policy: Option<&[usize]>,
    episodes: usize,
    seeds: &mut SeedCursor,
) -> Result<(TabularErm, f64), ExperimentError> {
    let spec = env.spec().clone();
    let (n_obs, n_act) = (spec.observation_space.n().unwrap_or(0), spec.action_space.n().unwrap_or(0));
    let mut data = TabularErm::new(n_obs, n_act);
    let mut obs = [0.0f32];
    let mut total = 0.0;
    for _ in 0..episodes {
        env.reset(Some(seeds.next_seed()?), &mut obs)?;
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
/// rollouts per round. Episodes: the run seed's training episodes `0..cfg.train_episodes()`
/// (module docs).
pub fn run_dagger(
    env: &mut dyn Simulator,
    expert: &RegretExpert,
    cfg: &RegretDaggerConfig,
) -> Result<DaggerRun, ExperimentError> {
    run_dagger_from(env, expert, cfg, 0)
}

/// [`run_dagger`] on training episodes `first..first + cfg.train_episodes()` of run seed
/// `cfg.seed` (for experiments that run several DAgger runs on one run seed).
pub(crate) fn run_dagger_from(
    env: &mut dyn Simulator,
    expert: &RegretExpert,
    cfg: &RegretDaggerConfig,
    first: u64,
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
    let run_seeds = EpisodeSeeds::new(cfg.seed)?;
    run_seeds.check_count(Purpose::Train, first + cfg.train_episodes())?;
    // DAgger's rounds 0..=N on training episodes first + [0, (N+1)E), BC's rounds 1..=N after them.
    let mut seeds = SeedCursor::new(run_seeds, Purpose::Train, first);
    let mut bc_seeds = SeedCursor::new(
        run_seeds,
        Purpose::Train,
        first + ((cfg.rounds + 1) * cfg.episodes_per_round) as u64,
    );
    // Round 0: D_0 from the expert's own rollouts; BC is ERM on D_0.
    let (d0, expert_return) = collect(env, expert, None, cfg.episodes_per_round, &mut seeds)?;
    let bc_policy = d0.fit();
    let bc_train_error = d0.loss(&bc_policy);
    let mut aggregate = d0.clone();
    let mut labels = d0.total() as usize;
    let (mut rounds, mut played, mut round_return) = (Vec::new(), Vec::new(), Vec::new());
    let (mut bc_rounds, mut bc_return) = (Vec::new(), Vec::new());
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
    pub dagger: RegretDaggerConfig,
    /// Number of seeds. Default 10.
    pub seeds: usize,
}

impl Default for DaggerRegretConfig {
    fn default() -> Self {
        Self {
            env: "Tightrope-v0".into(),
            dagger: RegretDaggerConfig {
                rounds: 20,
                episodes_per_round: 50,
                ..RegretDaggerConfig::default()
            },
            seeds: 10,
        }
    }
}

impl DaggerRegretConfig {
    /// A small run for tests.
    pub fn quick() -> Self {
        Self {
            dagger: RegretDaggerConfig { rounds: 8, episodes_per_round: 20, ..RegretDaggerConfig::default() },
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
    let expert = RegretExpert::for_env(&*env, cfg.dagger.expert_gamma)?.ok_or_else(|| {
        ExperimentError::Config(format!("{} has no built-in expert (Tightrope-v0 or a tabular env)", cfg.env))
    })?;
    let mut runs = Vec::with_capacity(cfg.seeds);
    for k in 0..cfg.seeds {
        let dc = RegretDaggerConfig { seed: cfg.dagger.seed.wrapping_add(k as u64), ..cfg.dagger.clone() };
        runs.push(run_dagger(&mut *env, &expert, &dc)?);
        progress(k + 1, cfg.seeds);
    }
    Ok(DaggerRegretResult { config: cfg.clone(), runs })
}

/// Whether `env` fits the exact tabular experiment ([`run`]): `Discrete` observations and actions
/// and a built-in expert of [`RegretExpert::for_env`] (`Tightrope-v0`, tabular envs).
pub fn tabular_fits(env: &str) -> Result<bool, ExperimentError> {
    let sim = crate::envs::make(env)?;
    let spec = sim.spec();
    let discrete = spec.observation_space.n().is_some() && spec.action_space.n().is_some();
    Ok(discrete && (spec.id == "Tightrope-v0" || sim.tabular().is_some()))
}

/// Settings of `dagger-regret` through the main DAgger trainer ([`run_trainer`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainerRegretConfig {
    /// Registered environment id. Default `CartPole-v1`.
    pub env: String,
    /// The expert that labels every visited state. Default `heuristic` (CartPole's scripted
    /// controller).
    pub expert: crate::experts::ExpertSpec,
    /// Expert episodes of `D_0` (behavior cloning's data; `π̂_1 = π_BC = BC(D_0)`). Default 1
    /// (500 labels on CartPole-v1).
    pub demo_episodes: usize,
    /// The DAgger run. Default: [`DaggerConfig::cartpole`](crate::algos::dagger::DaggerConfig::cartpole)
    /// (linear policy, cross-entropy, 30 epochs) with 10 rounds of at least one episode and 500
    /// steps, β_i = 0 (the player acts alone: `π_i = π̂_i`, plain Follow-the-Leader on
    /// `ℓ_i = ` the loss on `d^{π̂_i}`) and no evaluation episodes (the rollouts' returns are
    /// recorded).
    pub dagger: crate::algos::dagger::DaggerConfig,
    /// How the best policy in hindsight is trained. Default [`HindsightConfig::default`](crate::algos::dagger::HindsightConfig)
    /// (the run's BC config, warm-started across prefixes).
    pub hindsight: crate::algos::dagger::HindsightConfig,
    /// Number of seeds. Default 5.
    pub seeds: usize,
    /// First seed; seed `k` runs with `seed + k`. Default 0.
    pub seed: u64,
}

impl Default for TrainerRegretConfig {
    fn default() -> Self {
        use crate::algos::dagger::{BetaSchedule, DaggerConfig as TrainerConfig};
        Self {
            env: "CartPole-v1".into(),
            expert: crate::experts::ExpertSpec::Heuristic,
            demo_episodes: 1,
            dagger: TrainerConfig {
                rounds: 10,
                beta: BetaSchedule::Constant { beta: 0.0 },
                min_episodes: 1,
                min_steps: 500,
                eval_episodes: 0,
                ..TrainerConfig::cartpole()
            },
            hindsight: Default::default(),
            seeds: 5,
            seed: 0,
        }
    }
}

impl TrainerRegretConfig {
    /// A small run for tests: 2 seeds of 10 rounds of at least 300 steps, 15 epochs.
    pub fn quick() -> Self {
        let mut c = Self { seeds: 2, ..Self::default() };
        c.dagger.rounds = 10;
        c.dagger.min_steps = 300;
        c.dagger.bc.epochs = 15;
        c
    }
}

/// One seed of [`run_trainer`]: DAgger's and BC's online-learning quantities, round by round
/// (index `n − 1` for the prefix of `n` rounds).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerRegretRun {
    /// The seed of this run.
    pub seed: u64,
    /// DAgger: `ℓ_n(π̂_n)`, the best policy in hindsight on rounds `1..=n`, average regret.
    pub dagger: Vec<crate::algos::dagger::RegretRound>,
    /// BC, the player that never updates: `π_BC` in every round, on its own rollouts.
    pub bc: Vec<crate::algos::dagger::RegretRound>,
    /// Mean episode return of round `i`'s rollouts of DAgger's `π_i`.
    pub dagger_return: Vec<f64>,
    /// Mean episode return of round `i`'s rollouts of `π_BC`.
    pub bc_return: Vec<f64>,
    /// Mean return of the expert's `D_0` episodes.
    pub expert_return: f64,
    /// `π_BC`'s surrogate loss on `D_0` (its training data, the expert's distribution).
    pub bc_train_loss: f64,
    /// `π_BC`'s disagreement with the expert on `D_0`.
    pub bc_train_disagreement: f64,
    /// Expert labels DAgger used, `D_0` included.
    pub labels: usize,
}

/// The runs of every seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerRegretResult {
    /// The configuration.
    pub config: TrainerRegretConfig,
    /// The surrogate loss of the `ℓ_i` columns (BC's, for the env's action space).
    pub loss: crate::policy::Loss,
    /// One run per seed.
    pub runs: Vec<TrainerRegretRun>,
}

/// Roll out `policy` alone (mode actions) until at least `min_episodes` episodes and `min_steps`
/// steps, the expert labelling every visited state; episode seeds come from `seeds`. Returns the
/// pairs and the mean episode return.
fn rollout_labelled(
    env: &mut dyn Simulator,
    expert: &mut dyn crate::experts::Expert,
    policy: &mut crate::policy::LearnedPolicy,
    min_episodes: usize,
    min_steps: usize,
    seeds: &mut SeedCursor,
    expert_rng: &mut crate::rng::Rng,
) -> Result<(crate::algos::bc::Demos, f64), crate::algos::dagger::DaggerError> {
    let mut data = crate::algos::bc::Demos::for_spec(env.spec());
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let (mut episodes, mut steps, mut total) = (0usize, 0usize, 0.0);
    while episodes < min_episodes || steps < min_steps {
        env.reset(Some(seeds.next_seed()?), &mut obs)?;
        expert.reset();
        loop {
            data.push(&obs, &expert.label(&*env, &obs, expert_rng)?)?;
            let a = policy.act_mode(&obs);
            let step = env.step(&a, &mut obs)?;
            steps += 1;
            total += step.reward;
            if step.done() {
                break;
            }
        }
        episodes += 1;
    }
    Ok((data, total / episodes as f64))
}

/// DAgger through the main trainer, and BC beside it, for every seed; `progress(done, total)`
/// after each round of each seed (`total = seeds · (rounds + 1)`; the `+ 1` is BC's rounds and both
/// hindsight fits).
///
/// Per seed `s`: `D_0` = `demo_episodes` expert episodes; `π̂_1 = π_BC = BC(D_0)`; DAgger runs
/// `rounds` rounds ([`DaggerTrainer::run_round`](crate::algos::dagger::DaggerTrainer::run_round),
/// which records `ℓ_i(π̂_i)`), then [`DaggerTrainer::regret`](crate::algos::dagger::DaggerTrainer::regret)
/// gives the best policy in hindsight and the average regret of every prefix. BC plays `π_BC`
/// in every round: it rolls out the same number of episodes and steps, the expert labels its
/// states, and [`hindsight_regret`](crate::algos::dagger::hindsight_regret) scores it the same
/// way. Every generator is split from `s` by purpose, so the same config gives the same numbers;
/// the episodes are `s`'s training episodes (module docs).
pub fn run_trainer(
    cfg: &TrainerRegretConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<TrainerRegretResult, ExperimentError> {
    run_trainer_in(cfg, progress, &mut |env| env)
}

/// [`run_trainer`] with every seed's environment passed through `wrap` (tests record the resets).
pub(crate) fn run_trainer_in(
    cfg: &TrainerRegretConfig,
    progress: &mut dyn FnMut(usize, usize),
    wrap: &mut dyn FnMut(Box<dyn Simulator>) -> Box<dyn Simulator>,
) -> Result<TrainerRegretResult, ExperimentError> {
    use crate::algos::dagger::{collect_demos, hindsight_regret, DaggerTrainer};
    if cfg.seeds == 0 || cfg.demo_episodes == 0 {
        return Err(ExperimentError::Config(format!(
            "seeds {} and demo_episodes {} must be positive",
            cfg.seeds, cfg.demo_episodes
        )));
    }
    let total = cfg.seeds * (cfg.dagger.rounds + 1);
    let mut runs = Vec::with_capacity(cfg.seeds);
    let loss = cfg.dagger.bc.loss_for(&crate::envs::make(&cfg.env)?.spec().action_space);
    for k in 0..cfg.seeds {
        let s = cfg.seed.wrapping_add(k as u64);
        let mut env = crate::envs::make(&cfg.env)?;
        if env.spec().max_episode_steps.is_none() {
            env = Box::new(crate::env::TimeLimit::new(env, UNLIMITED_ENV_STEPS));
        }
        let mut env = wrap(env);
        let spec = env.spec().clone();
        let dagger_err = |e: crate::experts::ExpertError| ExperimentError::Dagger(e.to_string());
        let mut expert = crate::experts::build_expert(&cfg.expert, &*env).map_err(dagger_err)?;
        let mut expert_rng = split(s, "dagger-regret/expert");
        // D_0: the expert's demonstrations (behavior cloning's data), on the run's first training
        // episodes (mimic::seeds); DAgger's rollouts continue after them.
        let seeds = EpisodeSeeds::new(s)?;
        seeds.check_count(Purpose::Train, cfg.demo_episodes as u64)?;
        let demo_seed = seeds.first(Purpose::Train);
        let (d0, expert_returns) =
            collect_demos(&mut *env, &mut *expert, cfg.demo_episodes, demo_seed, None, &mut expert_rng)?;
        // π̂_1 = π_BC = BC(D_0).
        let mut trainer = DaggerTrainer::new(
            cfg.dagger.clone(),
            &spec,
            Some(&d0),
            seeds,
            &mut split(s, "dagger-regret/run"),
        )?;
        trainer.skip_train_episodes(cfg.demo_episodes as u64)?;
        let mut pi_bc = trainer.policy().clone();
        pi_bc.set_stochastic(false);
        // DAgger: rounds i = 1..N, each recording ℓ_i(π̂_i) before training on D_i.
        let mut dagger_return = Vec::with_capacity(cfg.dagger.rounds);
        while let Some(r) = trainer.run_round(&mut *env, &mut *expert)? {
            dagger_return.push(r.rollout_return.unwrap_or(f64::NAN));
            progress(k * (cfg.dagger.rounds + 1) + r.round, total);
        }
        let dagger = trainer.regret(&cfg.hindsight, &mut split(s, "dagger-regret/hindsight"))?.rounds;
        // BC, the player that never updates: π_BC on its own states in every round, on the
        // training episodes after DAgger's last.
        let mut bc_seeds = SeedCursor::new(seeds, Purpose::Train, trainer.train_episodes());
        let (mut bc_rounds, mut bc_online, mut bc_return) = (Vec::new(), Vec::new(), Vec::new());
        let tol = cfg.dagger.bc.disagreement_tol;
        for _ in 0..dagger.len() {
            let (d, ret) = rollout_labelled(
                &mut *env,
                &mut *expert,
                &mut pi_bc,
                cfg.dagger.min_episodes,
                cfg.dagger.min_steps,
                &mut bc_seeds,
                &mut expert_rng,
            )?;
            bc_online.push((
                pi_bc.mean_loss(d.obs(), d.labels(), None),
                pi_bc.disagreement(d.obs(), d.labels(), None, tol),
            ));
            bc_rounds.push(d);
            bc_return.push(ret);
        }
        let bc = hindsight_regret(
            &cfg.dagger.bc,
            &bc_rounds,
            &bc_online,
            &cfg.hindsight,
            &mut split(s, "dagger-regret/bc-hindsight"),
        )?
        .rounds;
        runs.push(TrainerRegretRun {
            seed: s,
            dagger,
            bc,
            dagger_return,
            bc_return,
            expert_return: expert_returns.iter().sum::<f64>() / expert_returns.len() as f64,
            bc_train_loss: pi_bc.mean_loss(d0.obs(), d0.labels(), None),
            bc_train_disagreement: pi_bc.disagreement(d0.obs(), d0.labels(), None, tol),
            labels: trainer.labels_used(),
        });
        progress((k + 1) * (cfg.dagger.rounds + 1), total);
    }
    Ok(TrainerRegretResult { config: cfg.clone(), loss, runs })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::{assert_distinct_in, SeedLog};
    use std::sync::{Arc, Mutex};

    #[test]
    fn tabular_runs_reset_distinct_training_episodes_of_their_run_seed() {
        let cfg = RegretDaggerConfig { rounds: 4, episodes_per_round: 3, ..RegretDaggerConfig::default() };
        let mut all = Vec::new();
        let mut results = Vec::new();
        for seed in [0u64, 1] {
            let log = Arc::new(Mutex::new(Vec::new()));
            let mut env = SeedLog::wrap(crate::envs::make("Tightrope-v0").unwrap(), &log);
            let expert = RegretExpert::for_env(&*env, 0.99).unwrap().unwrap();
            let c = RegretDaggerConfig { seed, ..cfg.clone() };
            results.push(run_dagger(&mut *env, &expert, &c).unwrap());
            let seeds = log.lock().unwrap().clone();
            assert_distinct_in(&seeds, Purpose::Train, "run_dagger");
            // Exactly training episodes 0..train_episodes() of the run seed, nothing else.
            let s = EpisodeSeeds::new(seed).unwrap();
            let mut sorted = seeds.clone();
            sorted.sort_unstable();
            let want: Vec<u64> =
                (0..c.train_episodes()).map(|k| s.seed(Purpose::Train, k).unwrap()).collect();
            assert_eq!(sorted, want);
            // Deterministic for a seed.
            let mut env = crate::envs::make("Tightrope-v0").unwrap();
            assert_eq!(run_dagger(&mut *env, &expert, &c).unwrap(), results[results.len() - 1]);
            all.extend(seeds);
        }
        // Two run seeds never share an episode.
        assert_distinct_in(&all, Purpose::Train, "two run seeds");
        // The scheme's bound is an error, not a wrap.
        let mut env = crate::envs::make("Tightrope-v0").unwrap();
        let expert = RegretExpert::for_env(&*env, 0.99).unwrap().unwrap();
        let big = RegretDaggerConfig { seed: crate::seeds::MAX_RUN_SEED, ..cfg.clone() };
        assert!(matches!(run_dagger(&mut *env, &expert, &big), Err(ExperimentError::Config(_))));
        let many = RegretDaggerConfig { episodes_per_round: 200_000, ..cfg };
        assert!(matches!(run_dagger(&mut *env, &expert, &many), Err(ExperimentError::Config(_))));
    }

    #[test]
    fn trainer_runs_reset_distinct_training_episodes() {
        let mut cfg = TrainerRegretConfig::quick();
        cfg.dagger.rounds = 2;
        cfg.dagger.min_steps = 50;
        cfg.dagger.bc.epochs = 2;
        let log = Arc::new(Mutex::new(Vec::new()));
        let a = run_trainer_in(&cfg, &mut |_, _| {}, &mut |env| SeedLog::wrap(env, &log)).unwrap();
        let seeds = log.lock().unwrap().clone();
        // D_0, DAgger's rollouts and BC's rollouts: all training episodes, none twice, over both
        // run seeds; the first of each run seed is its training episode 0 (D_0).
        assert_distinct_in(&seeds, Purpose::Train, "dagger-regret through the trainer");
        for s in [cfg.seed, cfg.seed + 1] {
            assert!(seeds.contains(&EpisodeSeeds::new(s).unwrap().seed(Purpose::Train, 0).unwrap()));
        }
        assert_eq!(run_trainer(&cfg, &mut |_, _| {}).unwrap(), a, "the same config gives the same numbers");
    }
}
