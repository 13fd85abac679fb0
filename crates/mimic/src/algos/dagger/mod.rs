//! DAgger (Dataset Aggregation; Ross, Gordon & Bagnell, AISTATS 2011): interactive imitation
//! learning that trains on the states the learner itself visits.
//!
//! The lecture's algorithm, with the mixture policy of the paper:
//!
//! ```text
//! D ← D_0 (expert demonstrations, or ∅);  π̂_1 ← BC(D_0) (or an untrained policy)
//! for i = 1..N:
//!     π_i = β_i π* + (1 − β_i) π̂_i          (per step: execute the expert's action w.p. β_i)
//!     D_i = {(s, π*(s))} for every state s visited by rolling out π_i
//!     D ← D ∪ D_i                             (aggregate)
//!     π̂_{i+1} ← SL(D)                          (behavior cloning on all data)
//! ```
//!
//! As in `imitation` (FIELD.md §2.5), β is the probability of executing the **expert's** action;
//! the label stored is always the expert's action, whoever acted. The mixing coin is drawn from its
//! own generator, `u ~ U[0, 1)`, and the expert acts when `u < β_i`. Schedules ([`BetaSchedule`]):
//! constant, linear decay to 0 over K rounds (`imitation`'s `LinearBetaSchedule`: β_i =
//! min(1, max(0, (K − (i−1))/K))), exponential `p^{i−1}`, and expert only in round 1.
//!
//! DAgger is Follow-the-Leader on the online losses `ℓ_i(π) = E_{s~d^{π_i}} ℓ(π(s), π*(s))`; each
//! round records `ℓ_i(π̂_i)`, the loss of the policy that was current when `D_i` was collected,
//! on that new data (before training on it): the online loss whose average regret the analysis
//! bounds. [`DaggerTrainer::regret`] (or [`hindsight_regret`] on any sequence of rounds) computes,
//! for every prefix of `n` rounds, the best policy in hindsight
//! `π_n^hind ≈ argmin_{π∈Π} (1/n) Σ_{i≤n} ℓ_i(π)` (weighted BC on `D_1 ∪ … ∪ D_n`, each pair of
//! round i weighted `1/|D_i|`) and the average regret
//! `R_n/n = (1/n) Σ_{i≤n} ℓ_i(π̂_i) − (1/n) Σ_{i≤n} ℓ_i(π_n^hind)` (Ross, Gordon & Bagnell 2011,
//! §4: DAgger is Follow-the-Leader, a no-regret algorithm when the losses are strongly convex),
//! for the surrogate loss BC minimises and for the 0-1 disagreement. Also recorded per round: labels used, dataset size, the learner's mean return over
//! evaluation episodes, the BC losses.
//!
//! Episode seeds follow [`crate::seeds`]: the rollouts of all rounds are the run's training
//! episodes `0, 1, 2, …` ([`Purpose::Train`], one counter across rounds, saved with the state so a
//! resumed run continues the sequence); the per-round evaluation that picks the best round runs
//! on the selection episodes `0..eval_episodes` ([`Purpose::Select`], the same ones every round,
//! so rounds are compared on equal terms); the numbers to report come from
//! [`DaggerTrainer::final_report`], which re-evaluates the last and the best policy on the report
//! episodes ([`Purpose::Report`]), never on the episodes the best round was chosen on. [`DaggerTrainer`] runs one round at a
//! time; its whole state (data, policies, generators) serialises after each round, and resuming
//! from a saved state gives the same result as an uninterrupted run. A label budget
//! ([`DaggerConfig::max_labels`]) ends the run cleanly: the round in progress stops collecting,
//! trains on what it has, and is the last.
//!
//! A round interrupted by an error (an expert program that dies, a person who quits) keeps what it
//! gathered: the labels, episodes and steps of the round in progress stay in the trainer
//! ([`DaggerTrainer::round_in_progress`]) and are saved with it, and the next
//! [`run_round`](DaggerTrainer::run_round) (after a resume) continues that round with the next
//! training episode. Callers that roll out themselves (a person taking over control, HG-DAgger,
//! where only the states under the person's control are labelled) use the same pieces:
//! [`begin_episode`](DaggerTrainer::begin_episode), [`learner_action`](DaggerTrainer::learner_action),
//! [`record_step`](DaggerTrainer::record_step), then [`finish_round`](DaggerTrainer::finish_round).

mod collect;
mod config;
mod regret;

use std::path::Path;

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::bc::{self, BcError, BcReport, Demos};
use crate::env::Policy;
use crate::env::{Action, EnvError, EnvSpec, Simulator};
use crate::eval::{EvalEpisodes, Evaluation};
use crate::experts::{Expert, ExpertError};
use crate::policy::LearnedPolicy;
use crate::rng::{split, Rng};
use crate::seeds::{EpisodeSeeds, Purpose, SeedError};
pub use collect::{collect_dataset, collect_demos};
pub use config::{BetaSchedule, DaggerConfig};
pub use regret::{hindsight_regret, Hindsight, HindsightConfig, RegretRound};

/// What one DAgger round measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundReport {
    /// Round number i, from 1.
    pub round: usize,
    /// β_i used in the rollouts.
    pub beta: f64,
    /// Episodes rolled out (the last may be cut by the label budget).
    pub episodes: usize,
    /// States visited and labelled this round, |D_i|.
    pub new_labels: usize,
    /// Fraction of steps on which the expert's action was executed.
    pub expert_action_fraction: f64,
    /// Expert labels used so far, demonstrations included.
    pub labels_used: usize,
    /// |D| after aggregation.
    pub dataset_size: usize,
    /// ℓ_i(π̂_i): mean loss of the policy current during the rollouts on the new data D_i
    /// (`None` when the budget left no new data).
    pub online_loss: Option<f64>,
    /// Disagreement of π̂_i with the expert on D_i.
    pub online_disagreement: Option<f64>,
    /// Mean return of the rolled-out episodes (of π_i, the mixture).
    pub rollout_return: Option<f64>,
    /// Training loss on D of the returned BC epoch (`None` when D is empty).
    pub train_loss: Option<f64>,
    /// BC validation loss of the returned parameters, if there is a validation split.
    pub val_loss: Option<f64>,
    /// Mean return of π̂_{i+1} over the evaluation episodes (None if `eval_episodes = 0`): the
    /// selection episodes of the run ([`Purpose::Select`]), which choose the best round; not a
    /// number to report (see [`DaggerTrainer::final_report`]).
    pub eval_return: Option<f64>,
    /// The episodes `eval_return` was measured on.
    #[serde(default)]
    pub eval_episodes: Option<EvalEpisodes>,
    /// Mean seconds per expert label this round (when the expert measures it).
    pub expert_secs_per_label: Option<f64>,
    /// Whether the label budget ended the run in this round.
    pub budget_exhausted: bool,
}

/// Errors of DAgger.
#[derive(Debug, thiserror::Error)]
pub enum DaggerError {
    /// A bad config value.
    #[error("bad DAgger config: {0}")]
    Config(String),
    /// The environment failed.
    #[error(transparent)]
    Env(Box<EnvError>),
    /// The expert failed or does not fit.
    #[error(transparent)]
    Expert(Box<ExpertError>),
    /// Behavior cloning failed.
    #[error(transparent)]
    Bc(#[from] BcError),
    /// The env is not the one the trainer was made for.
    #[error("environment mismatch: {0}")]
    EnvMismatch(String),
    /// An evaluation could not record its episodes.
    #[error(transparent)]
    Eval(Box<crate::eval::EvalError>),
    /// An episode seed outside the scheme (see [`crate::seeds`]).
    #[error(transparent)]
    Seeds(#[from] SeedError),
    /// Saving or loading the state failed.
    #[error("{path}: {why}")]
    Io {
        /// the file
        path: std::path::PathBuf,
        /// why
        why: String,
    },
}

impl From<EnvError> for DaggerError {
    fn from(e: EnvError) -> Self {
        DaggerError::Env(Box::new(e))
    }
}

impl From<ExpertError> for DaggerError {
    fn from(e: ExpertError) -> Self {
        DaggerError::Expert(Box::new(e))
    }
}

/// The round in progress: what it gathered so far (see [`DaggerTrainer::round_in_progress`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundProgress {
    /// The labelled pairs `(s, π*(s))` of the round so far: `D_i` so far.
    data: Demos,
    /// Episodes begun (an interrupted one counts).
    episodes: usize,
    /// Steps taken, labelled or not.
    steps: usize,
    /// Steps on which the expert's action was executed.
    expert_steps: usize,
    /// The return of each episode begun (the last may be partial).
    returns: Vec<f64>,
    /// Steps of the last episode begun.
    episode_steps: usize,
}

impl RoundProgress {
    fn new(spec: &EnvSpec) -> Self {
        Self {
            data: Demos::for_spec(spec),
            episodes: 0,
            steps: 0,
            expert_steps: 0,
            returns: Vec::new(),
            episode_steps: 0,
        }
    }
    /// Labels gathered this round.
    pub fn labels(&self) -> usize {
        self.data.len()
    }
    /// Episodes begun this round.
    pub fn episodes(&self) -> usize {
        self.episodes
    }
    /// Steps taken this round.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// Steps of the episode in progress (the last begun).
    pub fn episode_steps(&self) -> usize {
        self.episode_steps
    }
    /// An episode begun and interrupted before its first step is not one.
    fn drop_empty_episode(&mut self) {
        if self.episodes > 0 && self.episode_steps == 0 {
            self.episodes -= 1;
            self.returns.pop();
        }
    }
}

/// Generators of one DAgger run, one per purpose.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Streams {
    /// The per-step coin of the mixture policy.
    mix: Rng,
    /// BC initialisation, splits and minibatches.
    train: Rng,
    /// Stochastic experts (MPC sampling).
    expert: Rng,
    /// Stochastic learner actions.
    learner: Rng,
}

/// A resumable DAgger run: call [`run_round`](Self::run_round) until it returns `None`; save
/// between rounds with [`save`](Self::save), resume with [`load`](Self::load).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DaggerTrainer {
    cfg: DaggerConfig,
    spec: EnvSpec,
    rounds_done: usize,
    data: Demos,
    /// `D_i` is `data[round_ends[i−1]..round_ends[i]]`; `round_ends[0]` = |D_0|.
    round_ends: Vec<usize>,
    labels_used: usize,
    policy: LearnedPolicy,
    trained: bool,
    round_policies: Vec<LearnedPolicy>,
    best: Option<(f64, usize)>,
    reports: Vec<RoundReport>,
    streams: Streams,
    finished: bool,
    /// The run's episode seeds.
    seeds: EpisodeSeeds,
    /// Training episodes rolled out so far (all rounds): the next rollout is training episode
    /// `train_episodes` of [`seeds`](Self::seeds).
    train_episodes: u64,
    /// The round in progress, if one was interrupted or is being rolled out by the caller.
    #[serde(default)]
    progress: Option<RoundProgress>,
}

/// The numbers to report of a finished run: the last and the best policy, both evaluated on the
/// report episodes ([`Purpose::Report`]), which neither training nor the choice of the best round
/// used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaggerFinalReport {
    /// The episodes both were evaluated on.
    pub episodes: EvalEpisodes,
    /// Round of the best policy (0: the initial policy).
    pub best_round: usize,
    /// π̂_{N+1}, the last policy.
    pub last: Evaluation,
    /// The best round's policy.
    pub best: Evaluation,
}

/// The policies and reports of a finished run.
#[derive(Clone, Debug)]
pub struct DaggerOutcome {
    /// π̂_{N+1}, the last policy.
    pub last: LearnedPolicy,
    /// The round policy with the best held-out score (eval return, else lowest validation loss;
    /// ties to the later round).
    pub best: LearnedPolicy,
    /// Round of the best policy.
    pub best_round: usize,
    /// One report per round.
    pub reports: Vec<RoundReport>,
}

impl DaggerTrainer {
    /// A new run for an env of `spec`: validates the config, draws the run's generators from
    /// `rng`, and trains π̂_1 by BC on `demos` (`D_0`) if given (they count as labels used).
    /// Rollouts, selection and report episodes take their seeds from `seeds` (the run seed's
    /// [`EpisodeSeeds`]).
    pub fn new(
        cfg: DaggerConfig,
        spec: &EnvSpec,
        demos: Option<&Demos>,
        seeds: EpisodeSeeds,
        rng: &mut Rng,
    ) -> Result<Self, DaggerError> {
        cfg.validate()?;
        seeds.check_count(Purpose::Select, cfg.eval_episodes as u64)?;
        let seed: u64 = rng.random();
        let mut streams = Streams {
            mix: split(seed, "dagger/mix"),
            train: split(seed, "dagger/train"),
            expert: split(seed, "dagger/expert"),
            learner: split(seed, "dagger/learner"),
        };
        let mut data = Demos::for_spec(spec);
        let loss = cfg.bc.loss_for(&spec.action_space);
        let mut policy = LearnedPolicy::new_with_init(
            cfg.bc.policy.clone(),
            loss,
            &spec.observation_space,
            &spec.action_space,
            cfg.bc.init,
            &mut streams.train,
        )
        .map_err(BcError::from)?;
        policy.set_env_id(&spec.id);
        let mut trained = false;
        if let Some(d) = demos {
            d.check_spec(spec)?;
            data.extend(d)?;
            if !d.is_empty() {
                let (p, _) = bc::train(&cfg.bc, &data, None, &mut streams.train, |_| {})?;
                policy = p;
                policy.set_env_id(&spec.id);
                trained = true;
            }
        }
        let labels_used = data.len();
        Ok(Self {
            round_ends: vec![data.len()],
            cfg,
            spec: spec.clone(),
            rounds_done: 0,
            data,
            labels_used,
            policy,
            trained,
            round_policies: Vec::new(),
            best: None,
            reports: Vec::new(),
            streams,
            finished: false,
            seeds,
            train_episodes: 0,
            progress: None,
        })
    }

    /// The run's episode seeds.
    pub fn episode_seeds(&self) -> EpisodeSeeds {
        self.seeds
    }
    /// Training episodes rolled out so far (the rollouts used training seeds `0..` this).
    pub fn train_episodes(&self) -> u64 {
        self.train_episodes
    }
    /// Declare training episodes `0..n` of the run used already (e.g. by the demonstrations `D_0`,
    /// collected with [`collect_demos`] from [`EpisodeSeeds::first`]`(Purpose::Train)`), so that
    /// the rollouts continue at training episode `n` instead of revisiting them. Only before the
    /// first round.
    pub fn skip_train_episodes(&mut self, n: u64) -> Result<(), DaggerError> {
        if self.rounds_done > 0 {
            return Err(DaggerError::Config("training episodes can only be skipped before round 1".into()));
        }
        self.seeds.seed(Purpose::Train, n)?;
        self.train_episodes = n;
        Ok(())
    }

    /// Whether all rounds ran or the label budget is spent.
    pub fn is_finished(&self) -> bool {
        self.finished || self.rounds_done >= self.cfg.rounds
    }
    /// Run `rounds` rounds in all instead of the config's `rounds` (a resumed run given more
    /// rounds). Refused below the rounds already done. Nothing else in a round depends on the
    /// total, so the rounds that follow are those of a run started with `rounds`; a run that
    /// stopped because its label budget was spent stays finished.
    pub fn set_rounds(&mut self, rounds: usize) -> Result<(), DaggerError> {
        if rounds < self.rounds_done.max(1) {
            return Err(DaggerError::Config(format!(
                "rounds {rounds}: the run has already done {} rounds",
                self.rounds_done
            )));
        }
        self.cfg.rounds = rounds;
        Ok(())
    }
    /// Change the label budget ([`DaggerConfig::max_labels`]) between rounds: a run that stopped
    /// on its budget continues if the new one is larger (a resumed run given more labels, or
    /// `mimic demo` spending a fixed number per round).
    pub fn set_max_labels(&mut self, max_labels: Option<usize>) {
        self.cfg.max_labels = max_labels;
        self.finished = max_labels.is_some_and(|m| self.labels_used >= m);
    }
    /// Rounds finished.
    pub fn rounds_done(&self) -> usize {
        self.rounds_done
    }
    /// The config.
    pub fn config(&self) -> &DaggerConfig {
        &self.cfg
    }
    /// The current learner π̂ (π̂_{i+1} after round i).
    pub fn policy(&self) -> &LearnedPolicy {
        &self.policy
    }
    /// The aggregated dataset D.
    pub fn data(&self) -> &Demos {
        &self.data
    }
    /// D_i (`i = 0`: the initial demonstrations).
    pub fn round_data(&self, i: usize) -> Option<Demos> {
        let end = *self.round_ends.get(i)?;
        let start = if i == 0 { 0 } else { self.round_ends[i - 1] };
        let mut d = Demos::new(self.data.observation_space(), self.data.action_space());
        for k in start..end {
            d.push(self.data.obs_at(k), &self.data.labels().get(k)).expect("stored pairs are valid");
        }
        Some(d)
    }
    /// π̂_{i+1}, the policy trained at the end of round `i` (from 1).
    pub fn round_policy(&self, i: usize) -> Option<&LearnedPolicy> {
        self.round_policies.get(i.checked_sub(1)?)
    }
    /// Expert labels used so far.
    pub fn labels_used(&self) -> usize {
        self.labels_used
    }
    /// Reports of the rounds done.
    pub fn reports(&self) -> &[RoundReport] {
        &self.reports
    }

    /// Roll out `π_i` in `env`, label with `expert`, aggregate, retrain. Returns `None` when the
    /// run is already finished.
    pub fn run_round(
        &mut self,
        env: &mut dyn Simulator,
        expert: &mut dyn Expert,
    ) -> Result<Option<RoundReport>, DaggerError> {
        if self.is_finished() {
            return Ok(None);
        }
        if env.spec().observation_space != self.spec.observation_space
            || env.spec().action_space != self.spec.action_space
        {
            return Err(DaggerError::EnvMismatch(format!(
                "the trainer is for {}, the env given is {}",
                self.spec.id,
                env.spec().id
            )));
        }
        let i = self.rounds_done + 1;
        let beta = self.cfg.beta.beta(i);
        let stats_before = expert.stats();
        // Continue an interrupted round, or begin one.
        self.progress.get_or_insert_with(|| RoundProgress::new(&self.spec));
        let r = self.roll_out(env, expert, beta);
        if r.is_err() {
            // Keep what the round gathered (saved with the trainer; the next call continues it).
            if let Some(p) = self.progress.as_mut() {
                p.drop_empty_episode();
            }
        }
        let budget_hit = r?;
        let expert_secs_per_label = match (stats_before, expert.stats()) {
            (Some(a), Some(b)) if b.labels > a.labels => {
                Some((b.total_secs - a.total_secs) / (b.labels - a.labels) as f64)
            }
            _ => None,
        };
        self.finish(env, expert_secs_per_label, budget_hit).map(Some)
    }

    /// π_i = β_i π* + (1 − β_i) π̂_i until the round has its episodes and steps, labelling every
    /// visited state with the expert; true when the label budget stopped it.
    fn roll_out(
        &mut self,
        env: &mut dyn Simulator,
        expert: &mut dyn Expert,
        beta: f64,
    ) -> Result<bool, DaggerError> {
        let mut obs = vec![0.0f32; self.spec.observation_space.flat_dim()];
        // Episodes end at the env's time limit; on an env without one, at a step cap (a learner
        // that loops must not stall the round).
        let cap = crate::eval::episode_step_cap(&self.spec, env.tabular());
        while !self.round_target_met() {
            // Training episode k of the run (k counts across rounds).
            let seed = self.begin_episode()?;
            env.reset(Some(seed), &mut obs)?;
            expert.reset();
            let mut ep_steps = 0usize;
            loop {
                if self.cfg.max_labels.is_some_and(|m| self.labels_used >= m) {
                    if let Some(p) = self.progress.as_mut() {
                        p.drop_empty_episode();
                    }
                    return Ok(true);
                }
                // The label is always the expert's action, whoever acts.
                let a_star = expert.label(&*env, &obs, &mut self.streams.expert)?;
                let u: f64 = self.streams.mix.random();
                let expert_acts = u < beta;
                let a = if expert_acts { a_star.clone() } else { self.learner_action(&obs) };
                self.progress_mut().data.push(&obs, &a_star)?;
                self.labels_used += 1;
                let step = env.step(&a, &mut obs)?;
                self.record_step(None, step.reward, expert_acts)?;
                ep_steps += 1;
                if step.done() || ep_steps >= cap {
                    break;
                }
            }
        }
        Ok(false)
    }

    fn progress_mut(&mut self) -> &mut RoundProgress {
        self.progress.get_or_insert_with(|| RoundProgress::new(&self.spec))
    }

    /// The round in progress: labels, episodes and steps gathered since the last finished round
    /// (`None` between rounds). An interrupted round is kept here and saved with the trainer.
    pub fn round_in_progress(&self) -> Option<&RoundProgress> {
        self.progress.as_ref()
    }

    /// Whether the round in progress has its episodes and steps ([`DaggerConfig::min_episodes`],
    /// [`DaggerConfig::min_steps`]).
    pub fn round_target_met(&self) -> bool {
        self.progress
            .as_ref()
            .is_some_and(|p| p.episodes >= self.cfg.min_episodes && p.steps >= self.cfg.min_steps)
    }

    /// Whether the label budget ([`DaggerConfig::max_labels`]) is spent.
    pub fn budget_spent(&self) -> bool {
        self.cfg.max_labels.is_some_and(|m| self.labels_used >= m)
    }

    /// For callers that roll out themselves: begin the next episode of the round in progress
    /// (beginning the round if none is) and return the training seed to reset the env with.
    pub fn begin_episode(&mut self) -> Result<u64, DaggerError> {
        let seed = self.seeds.seed(Purpose::Train, self.train_episodes)?;
        self.train_episodes += 1;
        self.policy.reset();
        let p = self.progress_mut();
        p.episodes += 1;
        p.returns.push(0.0);
        p.episode_steps = 0;
        Ok(seed)
    }

    /// For callers that roll out themselves: the current learner π̂_i's action on `obs` (sampled
    /// when [`DaggerConfig::stochastic_learner`], else its mode), from the run's learner stream.
    pub fn learner_action(&mut self, obs: &[f32]) -> Action {
        self.policy.set_stochastic(self.cfg.stochastic_learner);
        let a = self.policy.act(obs, &mut self.streams.learner);
        self.policy.set_stochastic(false);
        a
    }

    /// For callers that roll out themselves: record one step of the episode in progress,
    /// `label` = `Some((s, a*))` when the expert labelled the state the step was taken from (in
    /// HG-DAgger, only the states under the expert's control), the step's reward, and whether
    /// the expert's action was executed.
    pub fn record_step(
        &mut self,
        label: Option<(&[f32], &Action)>,
        reward: f64,
        expert_acted: bool,
    ) -> Result<(), DaggerError> {
        if let Some((obs, a)) = label {
            self.progress_mut().data.push(obs, a)?;
            self.labels_used += 1;
        }
        let p = self.progress_mut();
        if p.returns.is_empty() {
            return Err(DaggerError::Config("record_step before begin_episode".into()));
        }
        p.steps += 1;
        p.episode_steps += 1;
        p.expert_steps += expert_acted as usize;
        *p.returns.last_mut().expect("an episode was begun") += reward;
        Ok(())
    }

    /// For callers that roll out themselves: end the round in progress: aggregate its labels,
    /// retrain, evaluate on the selection episodes, and report (as [`run_round`](Self::run_round)
    /// does after its rollouts). `expert_secs_per_label` goes into the report. The round is the
    /// last if the label budget is spent.
    pub fn finish_round(
        &mut self,
        env: &mut dyn Simulator,
        expert_secs_per_label: Option<f64>,
    ) -> Result<RoundReport, DaggerError> {
        if let Some(p) = self.progress.as_mut() {
            p.drop_empty_episode();
        }
        let budget_hit = self.budget_spent();
        self.finish(env, expert_secs_per_label, budget_hit)
    }

    fn finish(
        &mut self,
        env: &mut dyn Simulator,
        expert_secs_per_label: Option<f64>,
        budget_hit: bool,
    ) -> Result<RoundReport, DaggerError> {
        let i = self.rounds_done + 1;
        let beta = self.cfg.beta.beta(i);
        let p = self.progress.take().unwrap_or_else(|| RoundProgress::new(&self.spec));
        let RoundProgress { data: new, episodes, steps, expert_steps: expert_acts, returns, .. } = p;

        // The online loss ℓ_i(π̂_i) on the new data, before learning from it.
        let (online_loss, online_disagreement) = if new.is_empty() {
            (None, None)
        } else {
            (
                Some(self.policy.mean_loss(new.obs(), new.labels(), None)),
                Some(self.policy.disagreement(new.obs(), new.labels(), None, self.cfg.bc.disagreement_tol)),
            )
        };

        // D ← D ∪ D_i; π̂_{i+1} ← BC(D).
        self.data.extend(&new)?;
        self.round_ends.push(self.data.len());
        let mut train_loss = None;
        let mut val_loss = None;
        if !self.data.is_empty() {
            let init = (self.cfg.warm_start && self.trained).then(|| self.policy.clone());
            let (mut p, rep): (LearnedPolicy, BcReport) =
                bc::train(&self.cfg.bc, &self.data, init, &mut self.streams.train, |_| {})?;
            p.set_env_id(&self.spec.id);
            if let Some(e) = rep.epochs.get(rep.best_epoch.saturating_sub(1)) {
                train_loss = Some(e.train_loss);
                val_loss = e.val_loss;
            }
            self.policy = p;
            self.trained = true;
        }
        self.policy.set_stochastic(false);

        // Selection: the same selection episodes every round.
        let (eval_return, eval_episodes) = if self.cfg.eval_episodes > 0 {
            let episodes = EvalEpisodes::of(&self.seeds, Purpose::Select, self.cfg.eval_episodes)?;
            let mut rng = split(self.seeds.run_seed(), "dagger/evaluate");
            let r = crate::eval::evaluate(env, &mut self.policy, episodes, &mut rng).map_err(eval_err)?;
            (r.mean_return(), Some(episodes))
        } else {
            (None, None)
        };
        // Best on the selection episodes (or on validation loss): ties go to the later round,
        // which was trained on more of the learner's own states.
        let score =
            eval_return.or(val_loss.map(|v| -v)).or(train_loss.map(|v| -v)).unwrap_or(f64::NEG_INFINITY);
        if self.best.is_none_or(|(b, _)| score >= b) {
            self.best = Some((score, i));
        }
        self.round_policies.push(self.policy.clone());

        let report = RoundReport {
            round: i,
            beta,
            episodes,
            new_labels: new.len(),
            expert_action_fraction: if steps == 0 { 0.0 } else { expert_acts as f64 / steps as f64 },
            labels_used: self.labels_used,
            dataset_size: self.data.len(),
            online_loss,
            online_disagreement,
            rollout_return: (!returns.is_empty()).then(|| returns.iter().sum::<f64>() / returns.len() as f64),
            train_loss,
            val_loss,
            eval_return,
            eval_episodes,
            expert_secs_per_label,
            budget_exhausted: budget_hit,
        };
        self.rounds_done = i;
        self.finished = budget_hit;
        self.reports.push(report.clone());
        Ok(report)
    }

    /// DAgger as online learning: for every prefix of the rounds done so far, the best policy in
    /// hindsight on the rounds' new data `D_1, …, D_n` and the player's average regret, from the
    /// recorded `ℓ_i(π̂_i)` ([`RoundReport::online_loss`], [`RoundReport::online_disagreement`]);
    /// see [`hindsight_regret`]. The demonstrations `D_0` are not a round of the game (no policy
    /// was played on them); a round that collected nothing (the label budget) is left out.
    /// `rng` draws the hindsight learner's initialisation and minibatches: pass a generator split
    /// from the run's seed, e.g. `split(seed, "dagger/hindsight")`, for a reproducible number.
    pub fn regret(&self, cfg: &HindsightConfig, rng: &mut Rng) -> Result<Hindsight, DaggerError> {
        let (mut rounds, mut online) = (Vec::new(), Vec::new());
        for r in &self.reports {
            if let (Some(l), Some(d)) = (r.online_loss, r.online_disagreement) {
                rounds.push(self.round_data(r.round).expect("a reported round has data"));
                online.push((l, d));
            }
        }
        hindsight_regret(&self.cfg.bc, &rounds, &online, cfg, rng)
    }

    /// The last and the best policy, and the reports.
    pub fn outcome(&self) -> DaggerOutcome {
        let best_round = self.best.map(|(_, r)| r).unwrap_or(0);
        DaggerOutcome {
            last: self.policy.clone(),
            best: self.round_policy(best_round).cloned().unwrap_or_else(|| self.policy.clone()),
            best_round,
            reports: self.reports.clone(),
        }
    }

    /// The numbers to report: the last and the best policy ([`outcome`](Self::outcome)) evaluated
    /// on report episodes `0..episodes` of the run ([`Purpose::Report`]), disjoint from the
    /// training rollouts and from the selection episodes that chose the best round.
    pub fn final_report(
        &self,
        env: &mut dyn Simulator,
        episodes: usize,
    ) -> Result<DaggerFinalReport, DaggerError> {
        let outcome = self.outcome();
        let ep = EvalEpisodes::of(&self.seeds, Purpose::Report, episodes)?;
        let mut rng = split(self.seeds.run_seed(), "dagger/report");
        let (mut last, mut best) = (outcome.last, outcome.best);
        last.set_stochastic(false);
        best.set_stochastic(false);
        let last = crate::eval::evaluate(env, &mut last, ep, &mut rng).map_err(eval_err)?;
        let best = crate::eval::evaluate(env, &mut best, ep, &mut rng).map_err(eval_err)?;
        Ok(DaggerFinalReport { episodes: ep, best_round: outcome.best_round, last, best })
    }

    /// Write the run to `dir`: `state.json` (everything needed to resume), `policy.json` (the last
    /// policy, loadable as `policy:DIR`), `best_policy.json`, and per round `round-XXX.json` with
    /// D_i and π̂_{i+1}.
    pub fn save(&self, dir: &Path) -> Result<(), DaggerError> {
        let io = |path: &Path, e: &dyn std::fmt::Display| DaggerError::Io {
            path: path.to_path_buf(),
            why: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, &e))?;
        let write = |name: &str, text: String| -> Result<(), DaggerError> {
            let path = dir.join(name);
            let tmp = dir.join(format!("{name}.tmp"));
            std::fs::write(&tmp, text).map_err(|e| io(&tmp, &e))?;
            std::fs::rename(&tmp, &path).map_err(|e| io(&path, &e))
        };
        for i in 1..=self.rounds_done {
            let name = format!("round-{i:03}.json");
            if dir.join(&name).exists() {
                continue;
            }
            let round = serde_json::json!({
                "round": i,
                "report": self.reports[i - 1],
                "data": self.round_data(i),
                "policy": self.round_policies[i - 1],
            });
            write(&name, round.to_string())?;
        }
        write(crate::experts::saved::POLICY_FILE, self.policy.to_json())?;
        write("best_policy.json", self.outcome().best.to_json())?;
        write("state.json", serde_json::to_string(self).map_err(|e| io(dir, &e))?)
    }

    /// Resume from a directory written by [`save`](Self::save). A state written before episode
    /// seeds derived from the run seed (it has `cfg.eval_seed` and no `seeds`) is refused with a
    /// message: its rollouts drew random seeds, so it cannot continue the training sequence.
    pub fn load(dir: &Path) -> Result<Self, DaggerError> {
        let path = dir.join("state.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| DaggerError::Io { path: path.clone(), why: e.to_string() })?;
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
            if v.get("seeds").is_none() && v.get("cfg").and_then(|c| c.get("eval_seed")).is_some() {
                return Err(DaggerError::Io {
                    path,
                    why: "written by an older mimic whose DAgger drew rollout seeds at random and evaluated on \
                          eval_seed + k; episode seeds now derive from the run seed (training, selection and \
                          report ranges, mimic::seeds), so this run cannot be resumed: start a new run (its \
                          policies still load with `mimic eval` and `policy:RUN`)"
                        .into(),
                });
            }
        }
        serde_json::from_str(&text)
            .map_err(|e| DaggerError::Io { path, why: format!("not a DAgger state: {e}") })
    }
}

/// Run DAgger to the end: [`DaggerTrainer::new`], then rounds until finished, calling
/// `on_round` after each (e.g. to save the trainer).
pub fn train(
    cfg: DaggerConfig,
    env: &mut dyn Simulator,
    expert: &mut dyn Expert,
    demos: Option<&Demos>,
    seeds: EpisodeSeeds,
    rng: &mut Rng,
    mut on_round: impl FnMut(&RoundReport, &DaggerTrainer),
) -> Result<DaggerOutcome, DaggerError> {
    let spec = env.spec().clone();
    let mut t = DaggerTrainer::new(cfg, &spec, demos, seeds, rng)?;
    while let Some(r) = t.run_round(env, expert)? {
        on_round(&r, &t);
    }
    Ok(t.outcome())
}

fn eval_err(e: crate::eval::EvalError) -> DaggerError {
    match e {
        crate::eval::EvalError::Env(e) => DaggerError::Env(Box::new(e)),
        other => DaggerError::Eval(Box::new(other)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algos::bc::BcConfig;
    use crate::env::{Action, Space};

    /// Per coordinate mean and `1 / max(std, 1e-6)` of the first `n` pairs of `d`, in f64 then
    /// rounded to f32 like `LearnedPolicy::fit_features`.
    fn stats(d: &Demos, n: usize) -> (Vec<f32>, Vec<f32>) {
        let dim = d.observation_space().flat_dim();
        let (mut mean, mut inv) = (Vec::new(), Vec::new());
        for j in 0..dim {
            let m = (0..n).map(|i| d.obs_at(i)[j] as f64).sum::<f64>() / n as f64;
            let v = (0..n).map(|i| (d.obs_at(i)[j] as f64 - m).powi(2)).sum::<f64>() / n as f64;
            mean.push(m as f32);
            inv.push((1.0 / v.sqrt().max(1e-6)) as f32);
        }
        (mean, inv)
    }

    /// Issue 10 §2.2: with the default warm start, every round's π̂_{i+1} (and the saved
    /// `round-XXX.json`) standardises with the statistics of that round's aggregate D, not of
    /// round 1. Before the fix the normaliser was fitted only on a cold start, so rounds 2.. kept
    /// round 1's μ and inv_std and this test failed at round 2.
    #[test]
    fn every_round_normalises_with_the_statistics_of_its_aggregate_data() {
        let mut env = crate::envs::make("CartPole-v1").unwrap();
        let mut expert = crate::experts::build_expert(&crate::experts::ExpertSpec::Heuristic, &*env).unwrap();
        let cfg = DaggerConfig { rounds: 4, eval_episodes: 0, ..DaggerConfig::cartpole() };
        assert!(cfg.warm_start);
        let spec = env.spec().clone();
        let mut t =
            DaggerTrainer::new(cfg, &spec, None, EpisodeSeeds::new(3).unwrap(), &mut split(3, "dagger"))
                .unwrap();
        while t.run_round(&mut *env, &mut *expert).unwrap().is_some() {}
        let dir = std::env::temp_dir().join(format!("mimic-normaliser-{}", std::process::id()));
        t.save(&dir).unwrap();
        let mut previous: Option<Vec<f32>> = None;
        for i in 1..=4 {
            let n = t.round_ends[i];
            let (mean, inv) = stats(t.data(), n);
            let text = std::fs::read_to_string(dir.join(format!("round-{i:03}.json"))).unwrap();
            let saved: serde_json::Value = serde_json::from_str(&text).unwrap();
            let saved = LearnedPolicy::from_json(&saved["policy"].to_string()).unwrap();
            for p in [t.round_policy(i).unwrap(), &saved] {
                let (m, s) = p.standardization().unwrap();
                assert_eq!((m, s), (&mean[..], &inv[..]), "round {i}: normaliser is not D's ({n} pairs)");
            }
            assert_ne!(previous.as_ref(), Some(&mean), "round {i}: D grew, its mean must move");
            previous = Some(mean);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Round 1: one pair labelled 0; round 2: three pairs labelled 1, all at the same (only)
    /// observation. With rounds weighted 1/|D_i| the cross-entropy minimiser is p(1) = 1/2 and
    /// (1/2)(ℓ_1 + ℓ_2) = ln 2; unweighted ERM on the union would give p(1) = 3/4 and
    /// (ln 4 + ln 4/3)/2 ≈ 0.837.
    #[test]
    fn hindsight_weights_every_round_equally() {
        let (obs, act) = (Space::discrete(1), Space::discrete(2));
        let round = |labels: &[usize]| {
            let mut d = Demos::new(&obs, &act);
            for &a in labels {
                d.push(&[0.0], &Action::Discrete(a)).unwrap();
            }
            d
        };
        let rounds = [round(&[0]), round(&[1, 1, 1])];
        let bc = BcConfig { epochs: 400, validation_fraction: 0.0, patience: None, ..BcConfig::linear() };
        let online = [(1.0, 1.0), (0.5, 0.0)];
        let h =
            hindsight_regret(&bc, &rounds, &online, &HindsightConfig::default(), &mut split(0, "t")).unwrap();
        let last = h.rounds.last().unwrap();
        assert!((last.hindsight_loss - std::f64::consts::LN_2).abs() < 0.01, "{last:?}");
        assert_eq!((last.mean_online_loss, last.mean_online_disagreement), (0.75, 0.5));
        assert!((last.avg_regret - (0.75 - last.hindsight_loss)).abs() < 1e-12);
        // Prefix 1: the minimiser on round 1 alone fits its label.
        assert!(
            h.rounds[0].hindsight_loss < 0.1 && h.rounds[0].hindsight_disagreement == 0.0,
            "{:?}",
            h.rounds[0]
        );
        // Rounds and losses must pair up, and every round needs data.
        assert!(hindsight_regret(
            &bc,
            &rounds,
            &online[..1],
            &HindsightConfig::default(),
            &mut split(0, "t")
        )
        .is_err());
        let empty = [round(&[0]), round(&[])];
        assert!(
            hindsight_regret(&bc, &empty, &online, &HindsightConfig::default(), &mut split(0, "t")).is_err()
        );
    }
}
