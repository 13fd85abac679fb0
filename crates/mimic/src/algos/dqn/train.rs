//! The DQN training loop: set-up ([`Dqn::new`]), then each vector step ([`Dqn::step`]) chooses
//! ε-greedy actions, steps the envs, stores the transitions, updates the target network and runs
//! a training round of gradient steps on replay minibatches; [`Dqn::train`] runs it to the end.

use std::collections::VecDeque;
use std::time::Instant;

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::checkpoint::Resumable;
use super::{Dqn, DqnConfig, DqnState, EvalStats};
use crate::algos::q_family::{bad, td_target, DqnEpisode, DqnError};
use crate::nn::{AnyModel, MlpSpec, Model, ModelSpec, NnError, ObsEncoder, QNet, QNetwork};
use crate::nn::Regressor;
use crate::data::replay::{ReplayBatch, ReplayBuffer};
use crate::env::vector::VecEnv;
use crate::env::{Action, EnvSpec, Simulator, Snapshot, Space};
use crate::rng::split;
use crate::seeds::{EpisodeSeeds, Purpose};

/// The periodic training report (every `log_interval` env steps).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogStats {
    /// Env timesteps so far.
    pub timestep: u64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Current ε.
    pub epsilon: f64,
    /// Mean TD loss over the gradient steps since the last report (None if none).
    pub loss: Option<f32>,
    /// Mean `Q(s, a)` over those minibatches.
    pub mean_q: Option<f32>,
    /// Gradient steps so far.
    pub updates: u64,
    /// Mean return of the last 100 episodes (SB3's `ep_rew_mean`).
    pub mean_return: Option<f64>,
    /// Mean length of the last 100 episodes.
    pub mean_length: Option<f64>,
    /// Env steps per second of wall time since the last report.
    pub steps_per_sec: f64,
}

/// What [`Dqn::train_until`] reports to its callback.
#[derive(Clone, Debug, PartialEq)]
pub enum DqnEvent {
    /// An episode ended.
    Episode(DqnEpisode),
    /// A periodic report.
    Log(LogStats),
    /// A periodic evaluation (only with an eval env).
    Eval(EvalStats),
}

impl<E: Simulator> Dqn<E> {
    /// A fresh trainer. `envs` are the `cfg.n_envs` copies (e.g. `envs::make` results); copy `i`
    /// is reset with the run's training episode seed `i` (`cfg.seed · 10⁶ + i`, [`crate::seeds`]).
    pub fn new(cfg: DqnConfig, envs: Vec<E>) -> Result<Self, DqnError> {
        let mut d = Self::build(cfg, envs, None)?;
        let first = d.episode_seeds().first(Purpose::Train);
        d.envs.reset(Some(first))?;
        d.obs.copy_from_slice(d.envs.observations());
        Ok(d)
    }

    /// `restore`: per copy, the snapshot, observation and "ended last step" flag to resume from.
    #[allow(clippy::type_complexity)]
    pub(super) fn build(
        cfg: DqnConfig,
        envs: Vec<E>,
        restore: Option<Vec<(Snapshot, Vec<f32>, bool)>>,
    ) -> Result<Self, DqnError> {
        cfg.validate()?;
        if envs.len() != cfg.n_envs {
            return Err(bad("n_envs", format!("{} but {} env copies were given", cfg.n_envs, envs.len())));
        }
        let mut restore = restore.map(|v| v.into_iter());
        let wrapped = envs
            .into_iter()
            .map(|inner| match restore.as_mut().and_then(|r| r.next()) {
                Some((snap, obs, pending)) => {
                    Resumable { inner, pending: Some((snap, obs)), reset_on_next_step: pending }
                }
                None => Resumable { inner, pending: None, reset_on_next_step: false },
            })
            .collect();
        let envs = VecEnv::new(wrapped)?;
        let spec = envs.spec().clone();
        let n_actions = match &spec.action_space {
            Space::Discrete(d) => d.n(),
            other => {
                return Err(DqnError::ActionSpace { algo: "DQN", env: spec.id.clone(), space: other.clone() })
            }
        };
        let encoder = ObsEncoder::for_space(&spec.observation_space);
        let mspec = MlpSpec {
            input: encoder.feature_dim(),
            hidden: cfg.net_arch.clone(),
            output: n_actions,
            activation: cfg.activation,
        };
        let mut init = split(cfg.seed, "init");
        let mut model = AnyModel::new(&ModelSpec::Mlp(mspec), &mut init)?;
        let target = model.clone();
        model.set_device(cfg.device)?;
        let mut reg = Regressor::new(model, cfg.loss, cfg.optimizer.clone(), cfg.learning_rate)?;
        reg.set_max_grad_norm(cfg.max_grad_norm)?;
        let q = QNet::new(encoder, reg)?;
        let n = cfg.n_envs;
        let obs_dim = spec.observation_space.flat_dim();
        let replay = ReplayBuffer::new(cfg.buffer_size, obs_dim)?;
        let s = DqnState {
            num_timesteps: 0,
            n_calls: 0,
            n_updates: 0,
            episodes: 0,
            collected: 0,
            collected_transitions: 0,
            epsilon: cfg.exploration_initial_eps,
            pending_reset: vec![false; n],
            ep_return: vec![0.0; n],
            ep_len: vec![0; n],
            recent: VecDeque::new(),
            log_loss: (0.0, 0.0, 0),
            next_log: cfg.log_interval,
            next_eval: cfg.eval_freq,
            best: None,
            last_log: None,
            evals: Vec::new(),
            rng_policy: split(cfg.seed, "policy"),
            rng_replay: split(cfg.seed, "replay"),
        };
        Ok(Self {
            spec,
            envs,
            q,
            target,
            replay,
            s,
            n_actions,
            obs: vec![0.0; n * obs_dim],
            batch: ReplayBatch::default(),
            next_q: Vec::new(),
            next_features: Vec::new(),
            next_q_online: Vec::new(),
            y: Vec::new(),
            actions: vec![Action::Discrete(0); n],
            eval_env: None,
            best_params: None,
            clock: (Instant::now(), 0),
            cfg,
        })
    }

    /// Run until `timesteps` env steps in total (or `total_timesteps`, whichever is first),
    /// reporting episodes, periodic logs and evaluations to `on_event`.
    pub fn train_until(
        &mut self,
        timesteps: u64,
        mut on_event: impl FnMut(DqnEvent),
    ) -> Result<(), DqnError> {
        let end = timesteps.min(self.cfg.total_timesteps);
        while self.s.num_timesteps < end {
            self.step(&mut on_event)?;
        }
        Ok(())
    }

    /// Run the whole `total_timesteps`, then finish the rollout in progress (as SB3's `learn`,
    /// whose last `train_freq` rollout may pass `total_timesteps`), training on it.
    pub fn train(&mut self, mut on_event: impl FnMut(DqnEvent)) -> Result<(), DqnError> {
        self.train_until(self.cfg.total_timesteps, &mut on_event)?;
        while self.s.collected > 0 {
            self.step(&mut on_event)?;
        }
        Ok(())
    }

    /// uniform before `learning_starts`. A copy that ended last step is reset by this step and
    /// ignores its action; when all copies do, nothing is drawn.
    fn choose_actions(&mut self) {
        let d = self.spec.observation_space.flat_dim();
        let s = &mut self.s;
        if s.pending_reset.iter().all(|&p| p) {
            self.actions.iter_mut().for_each(|a| *a = Action::Discrete(0));
            return;
        }
        let explore = s.num_timesteps < self.cfg.learning_starts || s.rng_policy.random::<f64>() < s.epsilon;
        for (i, a) in self.actions.iter_mut().enumerate() {
            *a = if s.pending_reset[i] {
                Action::Discrete(0)
            } else if explore {
                Action::Discrete(s.rng_policy.random_range(0..self.n_actions))
            } else {
                Action::Discrete(self.q.greedy_action(&self.obs[i * d..(i + 1) * d]))
            };
        }
    }

    /// One vector step (n_envs transitions), and the target update and training round it triggers.
    pub fn step(&mut self, on_event: &mut dyn FnMut(DqnEvent)) -> Result<(), DqnError> {
        let n = self.cfg.n_envs;
        let d = self.spec.observation_space.flat_dim();
        self.choose_actions();
        self.envs.step(&self.actions)?;
        let mut real = 0u64;
        for i in 0..n {
            let next = &self.envs.observations()[i * d..(i + 1) * d];
            if self.s.pending_reset[i] || self.envs.autoreset_mask()[i] {
                // Final observation → reset observation: not a transition.
                self.s.pending_reset[i] = false;
                self.obs[i * d..(i + 1) * d].copy_from_slice(next);
                continue;
            }
            real += 1;
            let (r, te, tr) = (self.envs.rewards()[i], self.envs.terminated()[i], self.envs.truncated()[i]);
            let a = self.actions[i].as_discrete().unwrap_or(0);
            self.replay.push(&self.obs[i * d..(i + 1) * d], a, r, next, te, tr)?;
            self.obs[i * d..(i + 1) * d].copy_from_slice(next);
            self.s.ep_return[i] += r;
            self.s.ep_len[i] += 1;
            if te || tr {
                self.s.pending_reset[i] = true;
                self.s.episodes += 1;
                let e = DqnEpisode {
                    timestep: self.s.num_timesteps + real,
                    episode: self.s.episodes,
                    ret: self.s.ep_return[i],
                    length: self.s.ep_len[i],
                    env: i,
                    terminated: te,
                };
                if self.s.recent.len() == 100 {
                    self.s.recent.pop_front();
                }
                self.s.recent.push_back((e.ret, e.length));
                self.s.ep_return[i] = 0.0;
                self.s.ep_len[i] = 0;
                on_event(DqnEvent::Episode(e));
            }
        }
        if real == 0 {
            return Ok(());
        }
        self.s.num_timesteps += real;
        self.s.collected += 1;
        self.s.collected_transitions += real;
        // SB3 `_on_step`: target update every target_update_interval / n_envs calls, then ε.
        self.s.n_calls += 1;
        if self.s.n_calls % (self.cfg.target_update_interval / n as u64).max(1) == 0 {
            self.update_target();
        }
        self.s.epsilon = self.cfg.epsilon(self.s.num_timesteps);
        // SB3 `learn`: after each rollout of train_freq vector steps, once past learning_starts.
        if self.s.collected >= self.cfg.train_freq {
            let steps = if self.cfg.gradient_steps >= 0 {
                self.cfg.gradient_steps as u64
            } else {
                self.s.collected_transitions
            };
            self.s.collected = 0;
            self.s.collected_transitions = 0;
            if self.s.num_timesteps > self.cfg.learning_starts {
                for _ in 0..steps {
                    self.train_once()?;
                }
            }
        }
        if self.s.num_timesteps >= self.s.next_log {
            self.s.next_log += self.cfg.log_interval
                * ((self.s.num_timesteps - self.s.next_log) / self.cfg.log_interval + 1);
            let log = self.log_stats();
            self.s.last_log = Some(log);
            on_event(DqnEvent::Log(log));
        }
        self.eval_callback(on_event)
    }

    fn log_stats(&mut self) -> LogStats {
        let (ls, qs, k) = std::mem::take(&mut self.s.log_loss);
        let now = Instant::now();
        let dt = now.duration_since(self.clock.0).as_secs_f64();
        let steps_per_sec = if dt > 0.0 { (self.s.num_timesteps - self.clock.1) as f64 / dt } else { 0.0 };
        self.clock = (now, self.s.num_timesteps);
        let m = self.s.recent.len() as f64;
        LogStats {
            timestep: self.s.num_timesteps,
            episodes: self.s.episodes,
            epsilon: self.s.epsilon,
            loss: (k > 0).then(|| (ls / k as f64) as f32),
            mean_q: (k > 0).then(|| (qs / k as f64) as f32),
            updates: self.s.n_updates,
            mean_return: (m > 0.0).then(|| self.s.recent.iter().map(|e| e.0).sum::<f64>() / m),
            mean_length: (m > 0.0).then(|| self.s.recent.iter().map(|e| e.1 as f64).sum::<f64>() / m),
            steps_per_sec,
        }
    }

    /// θ⁻ ← τθ + (1−τ)θ⁻ (a copy for τ = 1).
    fn update_target(&mut self) {
        let tau = self.cfg.tau;
        let online = self.q.model().params();
        let target = self.target.params_mut();
        if tau >= 1.0 {
            target.copy_from_slice(online);
        } else {
            for (t, &o) in target.iter_mut().zip(online) {
                *t = tau * o + (1.0 - tau) * *t;
            }
        }
    }

    /// One gradient step on a replay minibatch (SB3 `DQN.train`, one iteration).
    fn train_once(&mut self) -> Result<(), DqnError> {
        let b = self.cfg.batch_size;
        let na = self.n_actions;
        self.replay.sample(b, &mut self.s.rng_replay, &mut self.batch)?;
        // Target network on s' (batched): Q_θ⁻(s', ·).
        match self.q.encoder() {
            ObsEncoder::Identity { .. } => self.target.predict(&self.batch.next_obs, b, &mut self.next_q)?,
            enc @ ObsEncoder::OneHot { .. } => {
                enc.encode_batch(&self.batch.next_obs, b, &mut self.next_features)?;
                self.target.predict(&self.next_features, b, &mut self.next_q)?
            }
        }
        if self.cfg.double_dqn {
            self.q.q_values_batch(&self.batch.next_obs, b, &mut self.next_q_online)?;
        }
        // y = r + γ (1 − terminated) · max_a' Q_θ⁻(s', a')   (double: Q_θ⁻(s', argmax_a' Q_θ(s', a')))
        self.y.clear();
        for k in 0..b {
            let row = &self.next_q[k * na..(k + 1) * na];
            let next = if self.cfg.double_dqn {
                row[crate::numeric::argmax(&self.next_q_online[k * na..(k + 1) * na])]
            } else {
                crate::algos::q_family::max_q(row)
            };
            self.y.push(td_target(self.batch.rewards[k], self.cfg.gamma, self.batch.terminated[k], next));
        }
        // θ ← θ − lr ∇ mean ℓ(Q_θ(s, a) − y)
        let r = self.q.train_step(&self.batch.obs, b, &self.batch.actions, &self.y).map_err(|e| match e {
            e @ NnError::NonFinite { .. } => {
                DqnError::NonFinite { timestep: self.s.num_timesteps, update: self.s.n_updates, source: e }
            }
            e => DqnError::Nn(e),
        })?;
        self.s.n_updates += 1;
        self.s.log_loss.0 += r.loss as f64;
        self.s.log_loss.1 += r.mean_output as f64;
        self.s.log_loss.2 += 1;
        Ok(())
    }

    /// The run's episode seeds (from `cfg.seed`, checked by [`DqnConfig::validate`]).
    pub fn episode_seeds(&self) -> EpisodeSeeds {
        EpisodeSeeds::new(self.cfg.seed).expect("validated")
    }
    /// The config.
    pub fn config(&self) -> &DqnConfig {
        &self.cfg
    }
    /// The env spec.
    pub fn env_spec(&self) -> &EnvSpec {
        &self.spec
    }
    /// Env timesteps so far.
    pub fn timesteps(&self) -> u64 {
        self.s.num_timesteps
    }
    /// Gradient steps so far.
    pub fn updates(&self) -> u64 {
        self.s.n_updates
    }
    /// Episodes finished so far.
    pub fn episodes(&self) -> u64 {
        self.s.episodes
    }
    /// Current ε.
    pub fn epsilon(&self) -> f64 {
        self.s.epsilon
    }
    /// True once `total_timesteps` have been taken and the last rollout is complete.
    pub fn done(&self) -> bool {
        self.s.num_timesteps >= self.cfg.total_timesteps && self.s.collected == 0
    }
    /// The online Q-network.
    pub fn q_network(&self) -> &QNet<AnyModel> {
        &self.q
    }
    /// The target network's model.
    pub fn target_model(&self) -> &AnyModel {
        &self.target
    }
    /// The replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }
    /// The last periodic report ([`DqnEvent::Log`]) so far; restored by [`Dqn::resume`].
    pub fn last_log(&self) -> Option<LogStats> {
        self.s.last_log
    }
    /// Train for `total` env steps in all instead of the config's `total_timesteps` (a resumed run
    /// given more steps). Refused below the steps already taken. ε's schedule is a fraction of
    /// the total, so it stretches with it from here on: the run is then not the same as one
    /// started with `total`.
    pub fn set_total_timesteps(&mut self, total: u64) -> Result<(), DqnError> {
        if total < self.s.num_timesteps {
            return Err(bad(
                "total_timesteps",
                format!("{total}, but the run has already taken {} steps", self.s.num_timesteps),
            ));
        }
        let cfg = DqnConfig { total_timesteps: total, ..self.cfg.clone() };
        cfg.validate()?;
        self.cfg = cfg;
        Ok(())
    }
}
