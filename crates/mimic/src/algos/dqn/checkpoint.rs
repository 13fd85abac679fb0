//! Saving a DQN run: its networks as self-describing safetensors files, and checkpoints that
//! [`Dqn::resume`] continues bit-identically to an uninterrupted run.

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{Dqn, DqnConfig, DqnState};
use crate::algos::q_family::DqnError;
use crate::nn::io::{get_model, put_model};
use crate::nn::{Model, NetHeader, NetKind, NnError, OptimizerState};
use crate::data::replay::ReplayBuffer;
use crate::env::{Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Step};
use crate::data::tensor_io::{write_atomic, TensorReader, TensorWriter};

/// An env wrapper that lets a resumed run continue from snapshots inside a [`VecEnv`]: its first
/// `reset` restores the snapshot (and observation) instead of resetting, and if the copy had just
/// ended, its next `step` performs the reset that the vector env would have done.
pub(super) struct Resumable<E> {
    pub(super) inner: E,
    pub(super) pending: Option<(Snapshot, Vec<f32>)>,
    pub(super) reset_on_next_step: bool,
}

impl<E: Simulator> Env for Resumable<E> {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        match self.pending.take() {
            Some((snap, o)) => {
                self.inner.restore(&snap)?;
                obs.copy_from_slice(&o);
                Ok(())
            }
            None => self.inner.reset(seed, obs),
        }
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        if self.reset_on_next_step {
            self.reset_on_next_step = false;
            self.inner.reset(None, obs)?;
            return Ok(Step { reward: 0.0, terminated: false, truncated: false });
        }
        self.inner.step(action, obs)
    }
}

#[derive(Serialize, Deserialize)]
struct CheckpointHeader {
    format: String,
    format_version: u32,
    mimic_version: String,
    env_id: String,
    config: DqnConfig,
    state: DqnState,
    optimizer_step: u64,
    snapshots: Vec<Snapshot>,
}

const CKPT_FORMAT: &str = "mimic-dqn-checkpoint";

impl<E: Simulator> Dqn<E> {
    /// The network file header for the online network.
    pub fn net_header(&self) -> NetHeader {
        let mut h = NetHeader::new(NetKind::QNetwork, self.q.model().spec(), self.q.encoder().clone())
            .with_env(&self.spec);
        h.loss = Some(self.cfg.loss);
        h.algorithm = Some("dqn".into());
        h
    }
    /// Save the online Q-network as a self-describing safetensors file.
    pub fn save_network(&self, path: &Path) -> Result<(), DqnError> {
        Ok(crate::nn::save_net(path, &self.net_header(), self.q.model())?)
    }

    /// Everything needed to resume, as safetensors bytes.
    pub fn checkpoint(&self) -> Result<Vec<u8>, DqnError> {
        let snapshots = self.envs.envs().iter().map(|e| e.inner.snapshot()).collect();
        let st = self.q.regressor().optimizer_state()?;
        let header = CheckpointHeader {
            format: CKPT_FORMAT.into(),
            format_version: 1,
            mimic_version: env!("CARGO_PKG_VERSION").into(),
            env_id: self.spec.id.clone(),
            config: self.cfg.clone(),
            state: self.s.clone(),
            optimizer_step: st.step,
            snapshots,
        };
        let mut w = TensorWriter::default();
        w.meta("mimic", serde_json::to_string(&header).map_err(|e| DqnError::Checkpoint(e.to_string()))?);
        put_model(&mut w, "online.", self.q.model());
        put_model(&mut w, "target.", &self.target);
        if let Some(p) = &self.best_params {
            w.f32("best", vec![p.len()], p);
        }
        w.f32("optim.m", vec![st.m.len()], &st.m);
        w.f32("optim.v", vec![st.v.len()], &st.v);
        w.f32("optim.g", vec![st.g.len()], &st.g);
        w.f32("obs", vec![self.obs.len()], &self.obs);
        self.replay.write(&mut w, "replay.");
        Ok(w.to_bytes().map_err(NnError::from)?)
    }

    /// Write the checkpoint to `dir/checkpoint.safetensors` atomically (a crash or a later error
    /// never leaves a half-written file in place of the last good one).
    pub fn save_checkpoint(&self, dir: &Path) -> Result<std::path::PathBuf, DqnError> {
        std::fs::create_dir_all(dir)
            .map_err(|source| NnError::Io { path: dir.display().to_string(), source })?;
        let path = dir.join("checkpoint.safetensors");
        write_atomic(&path, &self.checkpoint()?).map_err(NnError::from)?;
        Ok(path)
    }

    /// Continue from checkpoint bytes with fresh env copies (same id and count as saved); the run
    /// then continues exactly as if it had not stopped.
    pub fn resume(bytes: &[u8], envs: Vec<E>) -> Result<Self, DqnError> {
        fn ck(e: impl std::fmt::Display) -> DqnError {
            DqnError::Checkpoint(e.to_string())
        }
        let r = TensorReader::parse(bytes).map_err(ck)?;
        let h: CheckpointHeader = serde_json::from_str(r.meta("mimic").map_err(ck)?)
            .map_err(|e| DqnError::Checkpoint(format!("header is not a mimic DQN checkpoint: {e}")))?;
        if h.format != CKPT_FORMAT {
            return Err(DqnError::Checkpoint(format!("format is '{}', expected '{CKPT_FORMAT}'", h.format)));
        }
        if let Some(e) = envs.first() {
            if e.spec().id != h.env_id {
                return Err(DqnError::Checkpoint(format!(
                    "checkpoint was made on {}, but the env given is {}",
                    h.env_id,
                    e.spec().id
                )));
            }
        }
        if h.snapshots.len() != envs.len() {
            return Err(DqnError::Checkpoint(format!(
                "checkpoint has {} env copies, {} were given",
                h.snapshots.len(),
                envs.len()
            )));
        }
        let dim = envs.first().map(|e| e.spec().observation_space.flat_dim()).unwrap_or(0);
        let saved_obs = r.f32("obs", &[h.snapshots.len() * dim]).map_err(ck)?;
        if h.state.pending_reset.len() != h.snapshots.len() {
            return Err(DqnError::Checkpoint("state vectors do not match the env copies".into()));
        }
        let restore = h
            .snapshots
            .iter()
            .zip(saved_obs.chunks(dim.max(1)))
            .zip(&h.state.pending_reset)
            .map(|((s, o), &p)| (s.clone(), o.to_vec(), p))
            .collect();
        let mut d = Self::build(h.config, envs, Some(restore))?;
        get_model(&r, "online.", d.q.regressor_mut().model_mut()).map_err(ck)?;
        get_model(&r, "target.", &mut d.target).map_err(ck)?;
        if h.state.best.is_some() {
            d.best_params = Some(r.f32("best", &[d.q.model().params().len()]).map_err(ck)?);
        }
        let st = OptimizerState {
            step: h.optimizer_step,
            m: r.f32_any("optim.m").map_err(ck)?,
            v: r.f32_any("optim.v").map_err(ck)?,
            g: r.f32_any("optim.g").map_err(ck)?,
        };
        d.q.regressor_mut().optimizer_mut().set_state(st).map_err(ck)?;
        d.replay = ReplayBuffer::read(&r, "replay.", d.n_actions).map_err(ck)?;
        if d.replay.obs_dim() != d.spec.observation_space.flat_dim()
            || d.replay.capacity() != d.cfg.buffer_size
        {
            return Err(DqnError::Checkpoint("replay buffer does not fit the env or config".into()));
        }
        // Put each copy back where it was: the VecEnv's reset restores the snapshots.
        d.envs.reset(Some(d.cfg.seed))?;
        d.obs.copy_from_slice(d.envs.observations());
        d.s = h.state;
        d.clock = (Instant::now(), d.s.num_timesteps);
        Ok(d)
    }
}
