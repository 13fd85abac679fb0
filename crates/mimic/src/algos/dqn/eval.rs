//! Greedy evaluation of a DQN run and the periodic-evaluation callback (SB3's `EvalCallback`):
//! every `eval_freq` steps the online network plays the run's selection episodes, and the best
//! one is kept ([`Dqn::best_model`]).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Dqn, DqnEvent};
use crate::algos::q_family::{bad, DqnError};
use crate::nn::{AnyModel, Model, QNet, QNetwork};
use crate::env::{Env, Simulator};
use crate::eval::EvalEpisodes;
use crate::seeds::Purpose;

/// The best periodic evaluation of a run (SB3's `EvalCallback` keeps `best_model.zip` the same
/// way: the online network at the evaluation with the highest mean return, ties keep the first).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestEval {
    /// Env timesteps of training at that evaluation.
    pub timestep: u64,
    /// Its mean return.
    pub mean_return: f64,
}

/// A greedy evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalStats {
    /// Env timesteps of training when it ran.
    pub timestep: u64,
    /// The episodes (reset seeds) it ran.
    pub episodes: EvalEpisodes,
    /// Episodes cut at [`crate::eval::episode_step_cap`] (an env without a time limit).
    pub capped: usize,
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Length of each episode.
    pub lengths: Vec<u64>,
    /// Mean return.
    pub mean_return: f64,
    /// Standard deviation of the returns (population, as NumPy's `std`).
    pub std_return: f64,
}

impl<E: Simulator> Dqn<E> {
    /// Evaluate every `eval_freq` steps on `env` during [`Dqn::train_until`].
    pub fn set_eval_env(&mut self, env: Box<dyn Env>) {
        self.eval_env = Some(env);
    }
    /// [`Dqn::resume`], so a resumed run reports the whole history.
    pub fn evaluations(&self) -> &[EvalStats] {
        &self.s.evals
    }
    /// The best periodic evaluation so far, if any evaluation ran.
    pub fn best_eval(&self) -> Option<BestEval> {
        self.s.best
    }
    /// The online network as it was at the best periodic evaluation ([`Dqn::best_eval`]).
    pub fn best_model(&self) -> Option<AnyModel> {
        let params = self.best_params.as_ref()?;
        let mut m = self.q.model().clone();
        m.params_mut().copy_from_slice(params);
        Some(m)
    }
    /// The best network as a greedy [`QNetwork`] (for evaluation), if any evaluation ran.
    pub fn best_q_network(&self) -> Option<QNet<AnyModel>> {
        let params = self.best_params.as_ref()?;
        let mut q = self.q.clone();
        q.regressor_mut().model_mut().params_mut().copy_from_slice(params);
        Some(q)
    }
    /// Save the best network ([`Dqn::best_model`]) like [`Dqn::save_network`]; `false` if no
    /// evaluation has run yet (nothing written).
    pub fn save_best_network(&self, path: &Path) -> Result<bool, DqnError> {
        match self.best_model() {
            Some(m) => {
                crate::nn::save_net(path, &self.net_header(), &m)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// ε-greedy actions for all copies, as SB3's `DQN.predict`: one draw decides for the whole

    /// Greedy (ε = 0) evaluation of the current network on episodes `0..episodes` of `purpose`
    /// ([`Purpose::Select`]: the periodic evaluations; [`Purpose::Report`]: numbers to report).
    pub fn evaluate(
        &self,
        env: &mut dyn Env,
        episodes: usize,
        purpose: Purpose,
    ) -> Result<EvalStats, DqnError> {
        let ep = EvalEpisodes::of(&self.episode_seeds(), purpose, episodes)
            .map_err(|e| bad("episodes", e.to_string()))?;
        evaluate_greedy(&self.q, env, ep, self.s.num_timesteps)
    }

    /// The periodic evaluation at the end of a vector step, when `eval_freq` steps have passed
    /// since the last one and an eval env is set.
    pub(super) fn eval_callback(&mut self, on_event: &mut dyn FnMut(DqnEvent)) -> Result<(), DqnError> {
        if self.cfg.eval_freq > 0 && self.eval_env.is_some() && self.s.num_timesteps >= self.s.next_eval {
            self.s.next_eval +=
                self.cfg.eval_freq * ((self.s.num_timesteps - self.s.next_eval) / self.cfg.eval_freq + 1);
            let mut env = self.eval_env.take().expect("checked above");
            let r = self.evaluate(env.as_mut(), self.cfg.n_eval_episodes, Purpose::Select);
            self.eval_env = Some(env);
            let r = r?;
            // EvalCallback: `if mean_reward > self.best_mean_reward: save best_model`.
            if self.s.best.is_none_or(|b| r.mean_return > b.mean_return) {
                self.s.best = Some(BestEval { timestep: r.timestep, mean_return: r.mean_return });
                self.best_params = Some(self.q.model().params().to_vec());
            }
            self.s.evals.push(r.clone());
            on_event(DqnEvent::Eval(r));
        }
        Ok(())
    }
}

/// Greedy evaluation of any Q-network on `episodes` (see [`Dqn::evaluate`]), through the one
/// capped loop [`crate::eval::evaluate_q_network`]; `timestep` labels the result.
pub fn evaluate_greedy(
    q: &dyn QNetwork,
    env: &mut dyn Env,
    episodes: EvalEpisodes,
    timestep: u64,
) -> Result<EvalStats, DqnError> {
    let ev = crate::eval::evaluate_q_network(env, q, episodes).map_err(|e| match e {
        crate::eval::EvalError::Env(e) => DqnError::Env(e),
        other => DqnError::Eval(other.to_string()),
    })?;
    let returns = ev.returns();
    let n = returns.len().max(1) as f64;
    let m = returns.iter().sum::<f64>() / n;
    let var = returns.iter().map(|r| (r - m) * (r - m)).sum::<f64>() / n;
    Ok(EvalStats {
        timestep,
        episodes,
        capped: ev.count(crate::eval::EpisodeEnd::Capped),
        lengths: ev.lengths().into_iter().map(|l| l as u64).collect(),
        returns,
        mean_return: m,
        std_return: var.sqrt(),
    })
}
