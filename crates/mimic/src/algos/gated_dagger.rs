//! Gated DAgger: the learner asks the expert only where it is unsure, and the expert takes over
//! before harm (issue 13 §5).
//!
//! The learner is an ensemble of `B` policies, each trained by behavior cloning on a bootstrap
//! resample of the aggregate data D (EnsembleDAgger, Menda et al. 2018; ThriftyDAgger, Hoque et
//! al. 2021, B = 5). It acts by the members' mean action (continuous) or their majority vote
//! (discrete) ([`EnsemblePolicy`]). Two gates decide, at every step of a training rollout,
//! whether the expert controls:
//!
//! - **novelty** (EnsembleDAgger / ThriftyDAgger): the *doubt* `δ(s)`, the trace of the members'
//!   covariance of their mode actions (continuous; HG-DAgger's `‖diag Σ‖` up to the norm) or the
//!   fraction of members outside the majority (discrete), above the `(1 − α)` quantile of the
//!   doubts over the training data D. α = 0.05 by default ([`GatedConfig::alpha`]): Hoque et al.
//!   use 0.01 on data sets far larger than the few thousand pairs here, where the 99% quantile is
//!   a handful of points.
//! - **safety** (SafeDAgger, Zhang & Cho 2017): a classifier (an MLP with a categorical head,
//!   the BC stack on labels {safe, unsafe}) predicts whether the learner's action deviates from
//!   the expert's by more than τ, ‖π̂(s) − π*(s)‖₂ > τ (0-1 disagreement for discrete actions).
//!   Its training labels are the *out-of-bag* deviations on D (for each pair, the mean of the
//!   members whose bootstrap sample missed it; SafeDAgger holds out a separate set), and τ is
//!   chosen so that a fraction [`GatedConfig::unsafe_fraction`] = 0.2 of D is unsafe, as in the
//!   paper. The gate fires when `P(unsafe | s) > 0.5`.
//!
//! While a gate fires the expert acts and its action is recorded as a label; when both gates
//! clear, control returns to the learner. Only the states under expert control are labelled:
//! that is what saves labels against plain DAgger, which labels every visited state. Counted per
//! round: labels requested, control switches (learner → expert takeovers), steps under expert
//! control, and crashes (training episodes that end `terminated` with a negative reward: a
//! collision or a wrong goal in the failure envs).
//!
//! Episode seeds follow [`crate::seeds`]: the initial demonstrations and every rollout are the
//! run's training episodes (one counter), the per-round evaluation uses the selection episodes,
//! and [`GatedDagger::final_report`] the report episodes.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::bc::{self, BcConfig, Demos};
use super::dagger::DaggerError;
use crate::policy::{Labels, LearnedPolicy, Loss, PolicyClass};
use crate::env::{Action, ActionVec, EnvSpec, Simulator, Space};
use crate::eval::{EvalEpisodes, Evaluation};
use crate::experts::Expert;
use crate::env::Policy;
use crate::rng::{split, Rng};
use crate::seeds::{EpisodeSeeds, Purpose};

/// Settings of gated DAgger.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatedConfig {
    /// B, ensemble members. Default 5 (ThriftyDAgger).
    pub ensemble: usize,
    /// Behavior cloning of each member (fresh initialisation every round). Default
    /// [`BcConfig::default`] with `validation_fraction = 0.1`.
    pub bc: BcConfig,
    /// Expert demonstration episodes before round 1 (D₀, labels counted). Default 3.
    pub demo_episodes: usize,
    /// Rounds of gated rollouts. Default 6.
    pub rounds: usize,
    /// Training episodes per round. Default 5.
    pub episodes_per_round: usize,
    /// Use the novelty gate. Default true.
    pub novelty: bool,
    /// α: the novelty threshold is the (1 − α) quantile of the doubts on D. Default 0.05 (module
    /// docs).
    pub alpha: f64,
    /// Use the safety gate. Default true.
    pub safety: bool,
    /// Fraction of D labelled unsafe, which fixes τ. Default 0.2 (SafeDAgger).
    pub unsafe_fraction: f64,
    /// Hidden layers of the safety classifier (tanh MLP). Default `[32, 32]`.
    pub safety_hidden: Vec<usize>,
    /// Selection episodes after each round (the learner's return, for the labels-against-return
    /// curve). Default 10.
    pub eval_episodes: usize,
}

impl Default for GatedConfig {
    fn default() -> Self {
        Self {
            ensemble: 5,
            bc: BcConfig::default(),
            demo_episodes: 3,
            rounds: 6,
            episodes_per_round: 5,
            novelty: true,
            alpha: 0.05,
            safety: true,
            unsafe_fraction: 0.2,
            safety_hidden: vec![32, 32],
            eval_episodes: 10,
        }
    }
}

impl GatedConfig {
    /// EnsembleDAgger / ThriftyDAgger's novelty gate alone.
    pub fn ensemble_dagger() -> Self {
        Self { safety: false, ..Self::default() }
    }
    /// SafeDAgger's safety gate alone.
    pub fn safe_dagger() -> Self {
        Self { novelty: false, ..Self::default() }
    }

    fn validate(&self) -> Result<(), DaggerError> {
        let bad = |w: String| Err(DaggerError::Config(w));
        if self.ensemble == 0 {
            return bad("ensemble must have at least 1 member".into());
        }
        if self.rounds == 0 || self.episodes_per_round == 0 {
            return bad("rounds and episodes_per_round must be at least 1".into());
        }
        if self.demo_episodes == 0 {
            return bad("demo_episodes must be at least 1 (the gates' thresholds come from data)".into());
        }
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return bad(format!("alpha must be in (0, 1), got {}", self.alpha));
        }
        if !(self.unsafe_fraction > 0.0 && self.unsafe_fraction < 1.0) {
            return bad(format!("unsafe_fraction must be in (0, 1), got {}", self.unsafe_fraction));
        }
        if self.safety_hidden.contains(&0) {
            return bad("safety_hidden has a layer of width 0".into());
        }
        self.bc.validate()?;
        Ok(())
    }
}

/// What one round of gated DAgger measured (round 0: the demonstrations).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GatedRound {
    /// Round, from 1 (0 = after the demonstrations).
    pub round: usize,
    /// Expert labels so far, demonstrations included.
    pub labels_used: usize,
    /// Labels requested this round.
    pub new_labels: usize,
    /// Learner → expert takeovers so far.
    pub switches: usize,
    /// Training episodes that crashed so far (ended terminated with a negative reward).
    pub crashes: usize,
    /// Steps under expert control this round.
    pub expert_steps: usize,
    /// Steps under learner control this round.
    pub learner_steps: usize,
    /// The novelty threshold in force during this round's rollouts.
    pub doubt_threshold: f64,
    /// τ of the safety gate in force.
    pub tau: f64,
    /// Mean return of the ensemble trained after this round on the selection episodes.
    pub eval_return: Option<f64>,
}

/// The ensemble as a policy: the members' mean mode action (continuous, clipped) or their
/// majority vote (discrete, lowest index on ties).
#[derive(Clone, Debug)]
pub struct EnsemblePolicy {
    members: Vec<LearnedPolicy>,
    action_space: Space,
}

impl EnsemblePolicy {
    /// From trained members (at least one).
    pub fn new(members: Vec<LearnedPolicy>) -> Self {
        let action_space = members[0].action_space().clone();
        Self { members, action_space }
    }
    /// The members.
    pub fn members(&self) -> &[LearnedPolicy] {
        &self.members
    }
    /// The doubt at `obs` (module docs) and the ensemble's action.
    pub fn doubt_and_action(&mut self, obs: &[f32]) -> (f64, Action) {
        let b = self.members.len() as f64;
        match &self.action_space {
            Space::Discrete(d) => {
                let mut votes = [0usize; 64];
                let mut big = Vec::new();
                let counts: &mut [usize] = if d.n() <= 64 {
                    &mut votes[..d.n()]
                } else {
                    big.resize(d.n(), 0);
                    &mut big
                };
                for m in &mut self.members {
                    if let Action::Discrete(i) = m.act_mode(obs) {
                        counts[i] += 1;
                    }
                }
                let best =
                    counts.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map(|x| x.0);
                let best = best.unwrap_or(0);
                (1.0 - counts[best] as f64 / b, Action::Discrete(best))
            }
            Space::Box(bx) => {
                let dim = bx.dim();
                let mut sum = ActionVec::from_elem(0.0, dim);
                let mut sq = ActionVec::from_elem(0.0, dim);
                for m in &mut self.members {
                    if let Action::Continuous(a) = m.act_mode(obs) {
                        for j in 0..dim {
                            sum[j] += a[j];
                            sq[j] += a[j] * a[j];
                        }
                    }
                }
                let mut doubt = 0.0;
                for j in 0..dim {
                    let mean = sum[j] as f64 / b;
                    doubt += (sq[j] as f64 / b - mean * mean).max(0.0);
                    sum[j] = mean as f32;
                }
                (doubt, Action::Continuous(sum))
            }
        }
    }
}

impl Policy for EnsemblePolicy {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        self.doubt_and_action(obs).1
    }
    fn name(&self) -> String {
        format!("ensemble of {}", self.members.len())
    }
}

/// The `q` quantile (0..1) of `xs` by the nearest rank (`xs` need not be sorted; NaN-free).
pub fn quantile(xs: &[f64], q: f64) -> f64 {
    if xs.is_empty() {
        return f64::INFINITY;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// A gated DAgger run: [`new`](Self::new) collects the demonstrations and fits the ensemble, then
/// [`run_round`](Self::run_round) `rounds` times.
pub struct GatedDagger {
    cfg: GatedConfig,
    spec: EnvSpec,
    data: Demos,
    ensemble: EnsemblePolicy,
    safety: Option<LearnedPolicy>,
    doubt_threshold: f64,
    tau: f64,
    seeds: EpisodeSeeds,
    train_episodes: u64,
    train_rng: Rng,
    expert_rng: Rng,
    labels: usize,
    switches: usize,
    crashes: usize,
    rounds_done: usize,
    reports: Vec<GatedRound>,
    /// The round ensemble with the best selection return: (return, round, labels so far, policy);
    /// ties to the later round, as [`super::dagger::DaggerOutcome::best`].
    best: Option<(f64, usize, usize, EnsemblePolicy)>,
}

impl GatedDagger {
    /// Collect `demo_episodes` expert episodes (training episodes `0..`), fit the ensemble, the
    /// thresholds and the safety classifier, and evaluate (round 0).
    pub fn new(
        cfg: GatedConfig,
        env: &mut dyn Simulator,
        expert: &mut dyn Expert,
        seeds: EpisodeSeeds,
        rng: &mut Rng,
    ) -> Result<Self, DaggerError> {
        cfg.validate()?;
        seeds.check_count(Purpose::Select, cfg.eval_episodes as u64)?;
        let seed: u64 = rng.random();
        let mut expert_rng = split(seed, "gated/expert");
        let first = seeds.first(Purpose::Train);
        let (data, _) =
            super::dagger::collect_demos(env, expert, cfg.demo_episodes, first, None, &mut expert_rng)?;
        let labels = data.len();
        let spec = env.spec().clone();
        let mut train_rng = split(seed, "gated/train");
        let (ensemble, safety, doubt_threshold, tau) = fit(&cfg, &data, &mut train_rng)?;
        let mut me = Self {
            train_episodes: cfg.demo_episodes as u64,
            cfg,
            spec,
            data,
            ensemble,
            safety,
            doubt_threshold,
            tau,
            seeds,
            train_rng,
            expert_rng,
            labels,
            switches: 0,
            crashes: 0,
            rounds_done: 0,
            reports: Vec::new(),
            best: None,
        };
        let eval_return = me.evaluate_select(env)?;
        me.reports.push(GatedRound {
            round: 0,
            labels_used: labels,
            new_labels: labels,
            switches: 0,
            crashes: 0,
            expert_steps: labels,
            learner_steps: 0,
            doubt_threshold: me.doubt_threshold,
            tau: me.tau,
            eval_return,
        });
        Ok(me)
    }

    fn evaluate_select(&mut self, env: &mut dyn Simulator) -> Result<Option<f64>, DaggerError> {
        if self.cfg.eval_episodes == 0 {
            return Ok(None);
        }
        let ep = EvalEpisodes::of(&self.seeds, Purpose::Select, self.cfg.eval_episodes)?;
        let mut rng = split(self.seeds.run_seed(), "gated/evaluate");
        let r = crate::eval::evaluate(env, &mut self.ensemble, ep, &mut rng)
            .map_err(|e| DaggerError::Eval(Box::new(e)))?;
        Ok(r.mean_return())
    }

    /// Whether the gates hand control to the expert at `obs`.
    pub fn gate(&mut self, obs: &[f32]) -> (bool, Action) {
        let (doubt, a) = self.ensemble.doubt_and_action(obs);
        let novel = self.cfg.novelty && doubt > self.doubt_threshold;
        let unsafe_ = self.cfg.safety
            && self.safety.as_mut().is_some_and(|c| c.log_prob(obs, &Action::Discrete(1)).exp() > 0.5);
        (novel || unsafe_, a)
    }

    /// One round: `episodes_per_round` gated rollouts, then refit on the aggregate. `None` when
    /// all rounds are done.
    pub fn run_round(
        &mut self,
        env: &mut dyn Simulator,
        expert: &mut dyn Expert,
    ) -> Result<Option<GatedRound>, DaggerError> {
        if self.rounds_done >= self.cfg.rounds {
            return Ok(None);
        }
        if env.spec().observation_space != self.spec.observation_space
            || env.spec().action_space != self.spec.action_space
        {
            return Err(DaggerError::EnvMismatch(format!(
                "the run is for {}, the env given is {}",
                self.spec.id,
                env.spec().id
            )));
        }
        let mut obs = vec![0.0f32; self.spec.observation_space.flat_dim()];
        let cap = crate::eval::episode_step_cap(&self.spec, env.tabular());
        let (mut new_labels, mut expert_steps, mut learner_steps) = (0, 0, 0);
        let (threshold, tau) = (self.doubt_threshold, self.tau);
        for _ in 0..self.cfg.episodes_per_round {
            let seed = self.seeds.seed(Purpose::Train, self.train_episodes)?;
            self.train_episodes += 1;
            env.reset(Some(seed), &mut obs)?;
            expert.reset();
            let mut in_control = false;
            for _ in 0..cap {
                let (ask, a_learner) = self.gate(&obs);
                if ask && !in_control {
                    self.switches += 1;
                }
                in_control = ask;
                let a = if in_control {
                    let a_star = expert.label(&*env, &obs, &mut self.expert_rng)?;
                    self.data.push(&obs, &a_star)?;
                    self.labels += 1;
                    new_labels += 1;
                    expert_steps += 1;
                    a_star
                } else {
                    learner_steps += 1;
                    a_learner
                };
                let step = env.step(&a, &mut obs)?;
                if step.terminated && step.reward < 0.0 {
                    self.crashes += 1;
                }
                if step.done() {
                    break;
                }
            }
        }
        let (ensemble, safety, d, t) = fit(&self.cfg, &self.data, &mut self.train_rng)?;
        self.ensemble = ensemble;
        self.safety = safety;
        self.doubt_threshold = d;
        self.tau = t;
        self.rounds_done += 1;
        let eval_return = self.evaluate_select(env)?;
        let r = GatedRound {
            round: self.rounds_done,
            labels_used: self.labels,
            new_labels,
            switches: self.switches,
            crashes: self.crashes,
            expert_steps,
            learner_steps,
            doubt_threshold: threshold,
            tau,
            eval_return,
        };
        self.reports.push(r.clone());
        self.keep_best(eval_return);
        Ok(Some(r))
    }

    fn keep_best(&mut self, eval_return: Option<f64>) {
        let ret = eval_return.unwrap_or(f64::NEG_INFINITY);
        if self.best.as_ref().is_none_or(|b| ret >= b.0) {
            self.best = Some((ret, self.rounds_done, self.labels, self.ensemble.clone()));
        }
    }

    /// The round (from 1, as plain DAgger's best round, which has no round 0) whose ensemble had
    /// the best selection return (ties to the later round), and the expert labels used up to it:
    /// the labels that return needed. Before round 1, round 0.
    pub fn best_round(&self) -> (usize, usize) {
        self.best.as_ref().map(|b| (b.1, b.2)).unwrap_or((self.rounds_done, self.labels))
    }
    /// The ensemble of [`best_round`](Self::best_round).
    pub fn best_policy(&self) -> &EnsemblePolicy {
        self.best.as_ref().map(|b| &b.3).unwrap_or(&self.ensemble)
    }

    /// The best round's ensemble evaluated on report episodes `0..episodes`.
    pub fn final_report_best(
        &self,
        env: &mut dyn Simulator,
        episodes: usize,
    ) -> Result<Evaluation, DaggerError> {
        let ep = EvalEpisodes::of(&self.seeds, Purpose::Report, episodes)?;
        let mut rng = split(self.seeds.run_seed(), "gated/report");
        let mut pi = self.best_policy().clone();
        crate::eval::evaluate(env, &mut pi, ep, &mut rng).map_err(|e| DaggerError::Eval(Box::new(e)))
    }

    /// The reports so far (round 0 first).
    pub fn reports(&self) -> &[GatedRound] {
        &self.reports
    }
    /// The current ensemble.
    pub fn policy(&self) -> &EnsemblePolicy {
        &self.ensemble
    }
    /// The aggregate data.
    pub fn data(&self) -> &Demos {
        &self.data
    }
    /// Expert labels so far.
    pub fn labels_used(&self) -> usize {
        self.labels
    }

    /// The final ensemble evaluated on report episodes `0..episodes` ([`Purpose::Report`]).
    pub fn final_report(&self, env: &mut dyn Simulator, episodes: usize) -> Result<Evaluation, DaggerError> {
        let ep = EvalEpisodes::of(&self.seeds, Purpose::Report, episodes)?;
        let mut rng = split(self.seeds.run_seed(), "gated/report");
        let mut pi = self.ensemble.clone();
        crate::eval::evaluate(env, &mut pi, ep, &mut rng).map_err(|e| DaggerError::Eval(Box::new(e)))
    }
}

/// Fit the ensemble on bootstrap resamples of `data`, the novelty threshold, τ and the safety
/// classifier (module docs).
fn fit(
    cfg: &GatedConfig,
    data: &Demos,
    rng: &mut Rng,
) -> Result<(EnsemblePolicy, Option<LearnedPolicy>, f64, f64), DaggerError> {
    let n = data.len();
    let mut members = Vec::with_capacity(cfg.ensemble);
    let mut in_bag = vec![vec![false; n]; cfg.ensemble];
    for bag in in_bag.iter_mut() {
        let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..n)).collect();
        for &i in &idx {
            bag[i] = true;
        }
        let obs: Vec<f32> = idx.iter().flat_map(|&i| data.obs_at(i).iter().copied()).collect();
        let sub = Demos::from_arrays(
            data.observation_space(),
            data.action_space(),
            obs,
            data.labels().select(&idx),
        )?;
        let (p, _) = bc::train(&cfg.bc, &sub, None, rng, |_| {})?;
        members.push(p);
    }
    let mut ensemble = EnsemblePolicy::new(members);
    // Novelty: the (1 − α) quantile of the doubts on D.
    let doubts: Vec<f64> = (0..n).map(|i| ensemble.doubt_and_action(data.obs_at(i)).0).collect();
    let threshold = quantile(&doubts, 1.0 - cfg.alpha);
    // Safety: out-of-bag deviation from the expert; τ leaves `unsafe_fraction` of D above it.
    let mut dev = Vec::with_capacity(n);
    for i in 0..n {
        let oob: Vec<usize> = (0..cfg.ensemble).filter(|&b| !in_bag[b][i]).collect();
        let use_: Vec<usize> = if oob.is_empty() { (0..cfg.ensemble).collect() } else { oob };
        let obs = data.obs_at(i);
        let d = match data.labels() {
            Labels::Discrete(y) => {
                let sub = EnsemblePolicy::new(use_.iter().map(|&b| ensemble.members[b].clone()).collect());
                let mut sub = sub;
                (sub.doubt_and_action(obs).1 != Action::Discrete(y[i])) as u8 as f64
            }
            Labels::Continuous { dim, values } => {
                let mut mean = vec![0.0f64; *dim];
                for &b in &use_ {
                    if let Action::Continuous(a) = ensemble.members[b].act_mode(obs) {
                        for j in 0..*dim {
                            mean[j] += a[j] as f64 / use_.len() as f64;
                        }
                    }
                }
                (0..*dim).map(|j| (mean[j] - values[i * dim + j] as f64).powi(2)).sum::<f64>().sqrt()
            }
        };
        dev.push(d);
    }
    let tau = quantile(&dev, 1.0 - cfg.unsafe_fraction);
    let unsafe_labels: Vec<usize> = dev.iter().map(|&d| (d > tau) as usize).collect();
    let safety = if cfg.safety && unsafe_labels.contains(&1) && unsafe_labels.contains(&0) {
        let demos = Demos::from_arrays(
            data.observation_space(),
            &Space::discrete(2),
            data.obs().to_vec(),
            Labels::Discrete(unsafe_labels),
        )?;
        let ccfg = BcConfig {
            policy: PolicyClass::Mlp { hidden: cfg.safety_hidden.clone() },
            loss: Some(Loss::CrossEntropy),
            ..cfg.bc.clone()
        };
        Some(bc::train(&ccfg, &demos, None, rng, |_| {})?.0)
    } else {
        None
    };
    Ok((ensemble, safety, threshold, tau))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_by_nearest_rank_and_config_checks() {
        let xs = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&xs, 0.8), 4.0);
        assert_eq!(quantile(&xs, 1.0), 5.0);
        assert_eq!(quantile(&xs, 0.0), 1.0);
        assert!(serde_json::from_str::<GatedConfig>(r#"{"alpah": 0.1}"#).is_err());
        assert!(GatedConfig { alpha: 0.0, ..GatedConfig::default() }.validate().is_err());
        assert!(GatedConfig { ensemble: 0, ..GatedConfig::default() }.validate().is_err());
        assert!(GatedConfig::default().validate().is_ok());
    }
}
