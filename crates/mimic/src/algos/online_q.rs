//! Online Q-iteration — the lecture's "online Q-iteration algorithm" (function approximator 1;
//! Watkins' Q-learning with a parametric Q-function).
//!
//! ```text
//! repeat:
//!     take action a (ε-greedy on Q_φ), observe (s, a, s', r)
//!     y = r + γ (1 − terminated) max_a' Q_φ(s', a')          (held constant: no gradient through y)
//!     φ ← φ − α ∇_φ (Q_φ(s, a) − y)²
//! ```
//! One transition, one gradient step, no replay and no target network: the baseline that DQN's two
//! fixes (replay, a slow target) are measured against.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::q_family::{
    check_gamma_and_epsilon, check_positive, linear_epsilon, q_network_for, td_target, DqnEpisode, DqnError,
};
use crate::nn::{Activation, AnyModel, Loss, OptimizerConfig, QNet, QNetwork};
use crate::env::{Action, Env};
use crate::rng::split;

/// Online Q-iteration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineQConfig {
    /// Env steps (default 50,000).
    pub total_timesteps: u64,
    /// Step size α of the plain SGD step `w ← w + α δ ∇q̂` (default 1e-3: 1e-2 made the 64×64 net
    /// diverge on CartPole-v1).
    pub learning_rate: f32,
    /// Discount γ (default 0.99).
    pub gamma: f32,
    /// ε at the start (default 1.0).
    pub exploration_initial_eps: f64,
    /// ε after the decay (default 0.05).
    pub exploration_final_eps: f64,
    /// Fraction of the run over which ε decays linearly (default 0.1).
    pub exploration_fraction: f64,
    /// Hidden widths; `null` = a linear Q-function starting at zero (default [64, 64]).
    pub net_arch: Option<Vec<usize>>,
    /// Hidden activation (default ReLU).
    pub activation: Activation,
    /// `mse` (the algorithm's squared error; default) or `huber`.
    pub loss: Loss,
    /// Optimizer (default plain SGD, the lecture's gradient step).
    pub optimizer: OptimizerConfig,
    /// Run seed (below 10¹²): network init and ε-greedy draws, and the first reset, with the
    /// run's training episode seed 0 (`seed · 10⁶`, [`crate::seeds`]; later episodes continue the
    /// env's generator, as DQN's do).
    pub seed: u64,
}

impl Default for OnlineQConfig {
    fn default() -> Self {
        Self {
            total_timesteps: 50_000,
            learning_rate: 1e-3,
            gamma: 0.99,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.05,
            exploration_fraction: 0.1,
            net_arch: Some(vec![64, 64]),
            activation: Activation::Relu,
            loss: Loss::Mse,
            optimizer: OptimizerConfig::Sgd {},
            seed: 0,
        }
    }
}

impl OnlineQConfig {
    /// This config with `key=value` overrides applied (unknown keys are errors listing valid ones).
    pub fn with_overrides(&self, overrides: &[(String, String)]) -> Result<Self, DqnError> {
        let c: Self = crate::config::apply_overrides(self, overrides)?;
        c.validate()?;
        Ok(c)
    }
    /// Check every rule a value must follow (the run calls it first, so a bad config is refused
    /// before anything is built): positive steps and step size, γ and the ε schedule in [0, 1],
    /// hidden widths of at least 1, the optimizer's own rules, a seed of the seed scheme.
    pub fn validate(&self) -> Result<(), DqnError> {
        check_positive("total_timesteps", self.total_timesteps as f64)?;
        check_positive("learning_rate", self.learning_rate as f64)?;
        check_gamma_and_epsilon(
            self.gamma as f64,
            self.exploration_initial_eps,
            self.exploration_final_eps,
            self.exploration_fraction,
        )?;
        if let Some(arch) = &self.net_arch {
            if arch.contains(&0) {
                return Err(crate::algos::q_family::bad(
                    "net_arch",
                    format!("{arch:?}: every width must be at least 1"),
                ));
            }
        }
        self.optimizer.validate()?;
        crate::seeds::EpisodeSeeds::new(self.seed)
            .map_err(|e| crate::algos::q_family::bad("seed", e.to_string()))?;
        Ok(())
    }
}

/// Train a Q-network by online Q-iteration on `env`; `on_episode` sees each finished episode.
pub fn online_q_iteration<E: Env + ?Sized>(
    env: &mut E,
    cfg: &OnlineQConfig,
    mut on_episode: impl FnMut(&DqnEpisode),
) -> Result<QNet<AnyModel>, DqnError> {
    cfg.validate()?;
    let first = crate::seeds::EpisodeSeeds::new(cfg.seed)
        .map_err(|e| crate::algos::q_family::bad("seed", e.to_string()))?
        .first(crate::seeds::Purpose::Train);
    let spec = env.spec().clone();
    let mut q = q_network_for(
        "online Q-iteration",
        &spec,
        cfg.net_arch.as_deref(),
        cfg.activation,
        cfg.loss,
        cfg.optimizer.clone(),
        cfg.learning_rate,
        &mut split(cfg.seed, "init"),
    )?;
    let na = q.n_actions();
    let mut rng = split(cfg.seed, "policy");
    let d = spec.observation_space.flat_dim();
    let (mut obs, mut next) = (vec![0.0; d], vec![0.0; d]);
    let mut qn = vec![0.0; na];
    env.reset(Some(first), &mut obs)?;
    let (mut ret, mut len, mut episodes) = (0.0, 0u64, 0u64);
    for t in 0..cfg.total_timesteps {
        let eps = linear_epsilon(
            cfg.exploration_initial_eps,
            cfg.exploration_final_eps,
            cfg.exploration_fraction,
            t,
            cfg.total_timesteps,
        );
        // take action a, observe (s, a, s', r)
        let a = if rng.random::<f64>() < eps { rng.random_range(0..na) } else { q.greedy_action(&obs) };
        let s = env.step(&Action::Discrete(a), &mut next)?;
        // y = r + γ max_a' Q_φ(s', a'), held constant
        q.q_values(&next, &mut qn);
        let y = td_target(
            s.reward as f32,
            cfg.gamma,
            s.terminated,
            super::q_family::max_q(&qn),
        );
        // φ ← φ − α ∇_φ (Q_φ(s, a) − y)²
        q.train_step(&obs, 1, &[a], &[y]).map_err(|e| match e {
            e @ crate::nn::NnError::NonFinite { .. } => {
                DqnError::NonFinite { timestep: t, update: t, source: e }
            }
            e => DqnError::Nn(e),
        })?;
        ret += s.reward;
        len += 1;
        if s.done() {
            episodes += 1;
            on_episode(&DqnEpisode {
                timestep: t + 1,
                episode: episodes,
                ret,
                length: len,
                env: 0,
                terminated: s.terminated,
            });
            ret = 0.0;
            len = 0;
            env.reset(None, &mut obs)?;
        } else {
            obs.copy_from_slice(&next);
        }
    }
    Ok(q)
}
