//! DAgger's settings: the β schedule of Ross et al. 2011 (§3: `βᵢ = p^{i−1}`, or β₁ = 1 and
//! βᵢ = 0 after) and Pan et al.'s linear decay, rounds, label budgets and presets.

use serde::{Deserialize, Serialize};

use super::bc::BcConfig;
use super::*;
use crate::policy::PolicyClass;

/// β_i, the probability of executing the expert's action in round `i` (from 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BetaSchedule {
    /// β_i = β for every round.
    Constant {
        /// the probability, in [0, 1]
        beta: f64,
    },
    /// β_i = min(1, max(0, (K − (i − 1)) / K)): 1 in round 1, 0 from round K + 1
    /// (`imitation`'s `LinearBetaSchedule(K)`, default K = 15).
    Linear {
        /// K, rounds to decay over (≥ 1)
        rounds: usize,
    },
    /// β_i = p^{i−1} (`imitation`'s `ExponentialBetaSchedule(p)`).
    Exponential {
        /// p, in [0, 1]
        p: f64,
    },
    /// β_i = 1[i = 1]: the expert acts in round 1 only (the lecture's plain DAgger).
    FirstRoundOnly,
}

impl std::str::FromStr for BetaSchedule {
    type Err = DaggerError;
    /// `const:B`, `linear:K`, `exp:P` or `first` (β_i = 1[i = 1]).
    ///
    /// ```
    /// use mimic::algos::dagger::BetaSchedule;
    /// assert_eq!("linear:5".parse::<BetaSchedule>().unwrap(), BetaSchedule::Linear { rounds: 5 });
    /// assert_eq!("exp:0.7".parse::<BetaSchedule>().unwrap(), BetaSchedule::Exponential { p: 0.7 });
    /// assert!("linear:x".parse::<BetaSchedule>().is_err());
    /// ```
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || {
            DaggerError::Config(format!(
                "bad beta schedule '{s}': expected const:B (0 ≤ B ≤ 1), linear:K (K ≥ 1 rounds), exp:P (0 ≤ P ≤ 1) or first"
            ))
        };
        let (kind, arg) = s.split_once(':').unwrap_or((s, ""));
        let sched = match kind {
            "const" | "constant" => BetaSchedule::Constant { beta: arg.parse().map_err(|_| bad())? },
            "linear" => BetaSchedule::Linear { rounds: arg.parse().map_err(|_| bad())? },
            "exp" | "exponential" => BetaSchedule::Exponential { p: arg.parse().map_err(|_| bad())? },
            "first" if arg.is_empty() => BetaSchedule::FirstRoundOnly,
            _ => return Err(bad()),
        };
        sched.validate().map_err(|_| bad())?;
        Ok(sched)
    }
}

impl BetaSchedule {
    /// β for round `i` (1-based).
    ///
    /// ```
    /// use mimic::algos::dagger::BetaSchedule;
    /// let s = BetaSchedule::Linear { rounds: 4 };
    /// let b: Vec<f64> = (1..=6).map(|i| s.beta(i)).collect();
    /// assert_eq!(b, [1.0, 0.75, 0.5, 0.25, 0.0, 0.0]);
    /// assert_eq!(BetaSchedule::Exponential { p: 0.5 }.beta(3), 0.25);
    /// assert_eq!(BetaSchedule::FirstRoundOnly.beta(2), 0.0);
    /// ```
    pub fn beta(&self, i: usize) -> f64 {
        let r = i.saturating_sub(1) as f64;
        match self {
            BetaSchedule::Constant { beta } => *beta,
            BetaSchedule::Linear { rounds } => ((*rounds as f64 - r) / *rounds as f64).clamp(0.0, 1.0),
            BetaSchedule::Exponential { p } => p.powf(r),
            BetaSchedule::FirstRoundOnly => (i == 1) as u8 as f64,
        }
    }

    pub(super) fn validate(&self) -> Result<(), DaggerError> {
        let ok = match self {
            BetaSchedule::Constant { beta } => (0.0..=1.0).contains(beta),
            BetaSchedule::Linear { rounds } => *rounds >= 1,
            BetaSchedule::Exponential { p } => (0.0..=1.0).contains(p),
            BetaSchedule::FirstRoundOnly => true,
        };
        if ok {
            Ok(())
        } else {
            Err(DaggerError::Config(format!("invalid beta schedule {self:?}")))
        }
    }
}

/// Settings of DAgger.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaggerConfig {
    /// N, the number of rounds. Default 10.
    pub rounds: usize,
    /// β schedule. Default `Linear { rounds: 15 }` (imitation's default).
    pub beta: BetaSchedule,
    /// A round collects at least this many episodes. Default 3 (imitation's
    /// `rollout_round_min_episodes`).
    pub min_episodes: usize,
    /// ... and at least this many steps (labels). Default 500 (imitation's
    /// `rollout_round_min_timesteps`).
    pub min_steps: usize,
    /// Train π̂_{i+1} starting from π̂_i's parameters (true, as imitation's trainer does) or from a
    /// fresh initialisation (false). Default true.
    pub warm_start: bool,
    /// The supervised learner run on D each round. Default [`BcConfig::default`].
    pub bc: BcConfig,
    /// Evaluation episodes of the new learner after each round, which choose the best round (0:
    /// none; the best policy is then the one of lowest BC validation loss); also the number of
    /// report episodes of [`DaggerTrainer::final_report`] in `mimic dagger`. The seeds are not a
    /// setting: they derive from the run seed ([`crate::seeds`]), the selection episodes
    /// `0..eval_episodes` every round. Default 10.
    pub eval_episodes: usize,
    /// Stop once this many expert labels have been used in total (demonstrations included).
    /// Default `None` (no budget).
    pub max_labels: Option<usize>,
    /// The learner samples from π̂ when it acts in rollouts (true, as imitation does) or takes its
    /// mode (false). Evaluation always uses the mode. Default false.
    pub stochastic_learner: bool,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self {
            rounds: 10,
            beta: BetaSchedule::Linear { rounds: 15 },
            min_episodes: 3,
            min_steps: 500,
            warm_start: true,
            bc: BcConfig::default(),
            eval_episodes: 10,
            max_labels: None,
            stochastic_learner: false,
        }
    }
}

impl DaggerConfig {
    /// CartPole-v1 with its heuristic or search expert: linear policy, β linear over 4 rounds.
    pub fn cartpole() -> Self {
        Self {
            rounds: 6,
            beta: BetaSchedule::Linear { rounds: 4 },
            min_episodes: 2,
            min_steps: 500,
            bc: BcConfig { epochs: 30, ..BcConfig::linear() },
            eval_episodes: 10,
            ..Self::default()
        }
    }

    /// Tabular envs (FrozenLake): a linear policy on one-hot states is a table.
    pub fn tabular() -> Self {
        Self {
            rounds: 8,
            beta: BetaSchedule::Linear { rounds: 4 },
            min_episodes: 20,
            min_steps: 200,
            bc: BcConfig {
                epochs: 100,
                lr: 0.05,
                validation_fraction: 0.0,
                patience: None,
                ..BcConfig::linear()
            },
            eval_episodes: 100,
            ..Self::default()
        }
    }

    /// Pendulum-v1 with the MPC expert: a 64×64 MLP regressing the torque.
    pub fn pendulum() -> Self {
        Self {
            rounds: 8,
            beta: BetaSchedule::Linear { rounds: 4 },
            min_episodes: 2,
            min_steps: 400,
            bc: BcConfig {
                policy: PolicyClass::Mlp { hidden: vec![64, 64] },
                epochs: 60,
                lr: 2e-3,
                batch_size: 64,
                ..BcConfig::default()
            },
            eval_episodes: 10,
            ..Self::default()
        }
    }

    pub(super) fn validate(&self) -> Result<(), DaggerError> {
        if self.rounds == 0 {
            return Err(DaggerError::Config("rounds must be at least 1".into()));
        }
        if self.min_episodes == 0 && self.min_steps == 0 {
            return Err(DaggerError::Config("a round must collect at least one episode or step".into()));
        }
        self.beta.validate()?;
        self.bc.validate()?;
        Ok(())
    }
}
