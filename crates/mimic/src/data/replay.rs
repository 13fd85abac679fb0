//! Experience replay (Lin 1992; Mnih et al. 2015): a fixed-capacity ring of transitions
//! `(s, a, r, s', terminated, truncated)` sampled uniformly with replacement.
//!
//! When full, each new transition overwrites the oldest. Sampling draws `batch_size` indices
//! uniformly from the stored ones with the caller's generator (as SB3's
//! `np.random.randint(0, size, batch_size)`) and gathers them into a reusable [`ReplayBatch`]: no
//! allocation per sample. `terminated` and `truncated` are stored apart: a TD target bootstraps
//! through truncation (`y = r + γ max Q(s', ·)`) and stops only at termination (`y = r`), which is
//! what SB3's `handle_timeout_termination=True` computes as `done · (1 − timeout)`.
//! Actions are discrete (an index); rewards are stored as `f32`, as SB3 does.

use rand::Rng as _;

use crate::rng::Rng;
use crate::data::tensor_io::{TensorReader, TensorWriter};

/// Why a replay buffer could not be built, filled, sampled or read back. The messages are those
/// of the network stack's errors (`ReplayError` converts each variant to its own).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// An observation of the wrong length.
    #[error("shape mismatch in {what}: got {got}, expected {expected}")]
    Shape {
        /// which buffer
        what: &'static str,
        /// its length
        got: usize,
        /// the length it should have
        expected: usize,
    },
    /// A bad setting (capacity 0) or use (sampling an empty buffer).
    #[error("invalid {name} = {value}: {why}")]
    Config {
        /// the setting
        name: &'static str,
        /// its value
        value: String,
        /// the rule it breaks
        why: &'static str,
    },
    /// A checkpoint's replay section that cannot be read.
    #[error("{0}")]
    File(String),
    /// The checkpoint file itself.
    #[error(transparent)]
    Tensor(#[from] crate::data::tensor_io::TensorIoError),
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), ReplayError> {
    if got == expected {
        Ok(())
    } else {
        Err(ReplayError::Shape { what, got, expected })
    }
}

/// A ring buffer of discrete-action transitions (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    pos: usize,
    len: usize,
}

/// A sampled minibatch, row-major; reused across draws.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayBatch {
    /// `batch × obs_dim` observations `s`.
    pub obs: Vec<f32>,
    /// `batch × obs_dim` next observations `s'`.
    pub next_obs: Vec<f32>,
    /// Actions `a`.
    pub actions: Vec<usize>,
    /// Rewards `r`.
    pub rewards: Vec<f32>,
    /// `s'` is terminal: do not bootstrap.
    pub terminated: Vec<bool>,
    /// The episode was cut after this transition (time limit): still bootstrap.
    pub truncated: Vec<bool>,
}

impl ReplayBatch {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

impl ReplayBuffer {
    /// An empty buffer for `capacity ≥ 1` transitions of `obs_dim`-wide observations.
    pub fn new(capacity: usize, obs_dim: usize) -> Result<Self, ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::Config {
                name: "buffer_size",
                value: "0".into(),
                why: "must be at least 1",
            });
        }
        // Memory grows as transitions arrive (a 1M-capacity buffer for a short run stays small).
        Ok(Self {
            capacity,
            obs_dim,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            pos: 0,
            len: 0,
        })
    }
    /// Maximal number of transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }
    /// Nothing stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Store one transition, overwriting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: usize,
        reward: f64,
        next_obs: &[f32],
        terminated: bool,
        truncated: bool,
    ) -> Result<(), ReplayError> {
        check_len("replay observation", obs.len(), self.obs_dim)?;
        check_len("replay next observation", next_obs.len(), self.obs_dim)?;
        let d = self.obs_dim;
        if self.len < self.capacity {
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.push(action as u32);
            self.rewards.push(reward as f32);
            self.terminated.push(terminated);
            self.truncated.push(truncated);
            self.len += 1;
        } else {
            let i = self.pos;
            self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
            self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
            self.actions[i] = action as u32;
            self.rewards[i] = reward as f32;
            self.terminated[i] = terminated;
            self.truncated[i] = truncated;
        }
        self.pos = (self.pos + 1) % self.capacity;
        Ok(())
    }

    /// Draw `batch_size` transitions uniformly with replacement into `batch`.
    pub fn sample(&self, batch_size: usize, rng: &mut Rng, batch: &mut ReplayBatch) -> Result<(), ReplayError> {
        if self.len == 0 {
            return Err(ReplayError::Config {
                name: "replay buffer",
                value: "empty".into(),
                why: "cannot sample before any transition is stored",
            });
        }
        let d = self.obs_dim;
        batch.obs.clear();
        batch.next_obs.clear();
        batch.actions.clear();
        batch.rewards.clear();
        batch.terminated.clear();
        batch.truncated.clear();
        for _ in 0..batch_size {
            let i = rng.random_range(0..self.len);
            batch.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            batch.next_obs.extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            batch.actions.push(self.actions[i] as usize);
            batch.rewards.push(self.rewards[i]);
            batch.terminated.push(self.terminated[i]);
            batch.truncated.push(self.truncated[i]);
        }
        Ok(())
    }

    pub(crate) fn write(&self, w: &mut TensorWriter, prefix: &str) {
        let d = self.obs_dim;
        w.f32(&format!("{prefix}obs"), vec![self.len, d], &self.obs);
        w.f32(&format!("{prefix}next_obs"), vec![self.len, d], &self.next_obs);
        w.u32(&format!("{prefix}actions"), &self.actions);
        w.f32(&format!("{prefix}rewards"), vec![self.len], &self.rewards);
        let flags: Vec<u8> = self
            .terminated
            .iter()
            .zip(&self.truncated)
            .map(|(&te, &tr)| te as u8 | (tr as u8) << 1)
            .collect();
        w.u8(&format!("{prefix}flags"), &flags);
        w.u32(
            &format!("{prefix}ring"),
            &[self.capacity as u32, self.obs_dim as u32, self.pos as u32, self.len as u32],
        );
    }

    /// Read a buffer saved by `write`, checked against the env it is for: every stored action
    /// must be below `n_actions` (a corrupted or foreign checkpoint is an error, not an index out
    /// of range later in training).
    pub(crate) fn read(r: &TensorReader<'_>, prefix: &str, n_actions: usize) -> Result<Self, ReplayError> {
        let ring = r.u32(&format!("{prefix}ring"))?;
        if ring.len() != 4 {
            return Err(ReplayError::File("replay buffer header is corrupted".into()));
        }
        let (capacity, obs_dim, pos, len) =
            (ring[0] as usize, ring[1] as usize, ring[2] as usize, ring[3] as usize);
        let mut b = Self::new(capacity, obs_dim)?;
        b.obs = r.f32(&format!("{prefix}obs"), &[len, obs_dim])?;
        b.next_obs = r.f32(&format!("{prefix}next_obs"), &[len, obs_dim])?;
        b.actions = r.u32(&format!("{prefix}actions"))?;
        b.rewards = r.f32(&format!("{prefix}rewards"), &[len])?;
        let flags = r.u8(&format!("{prefix}flags"))?;
        if b.actions.len() != len || flags.len() != len || len > capacity || pos >= capacity.max(1) {
            return Err(ReplayError::File(
                "replay buffer arrays disagree with its header (corrupted checkpoint)".into(),
            ));
        }
        if let Some((i, &a)) = b.actions.iter().enumerate().find(|(_, &a)| a as usize >= n_actions) {
            return Err(ReplayError::File(format!(
                "replay buffer row {i} has action {a}, but the env has {n_actions} actions (corrupted checkpoint, or one made on another env)"
            )));
        }
        b.terminated = flags.iter().map(|f| f & 1 != 0).collect();
        b.truncated = flags.iter().map(|f| f & 2 != 0).collect();
        b.pos = pos;
        b.len = len;
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_overwrites_the_oldest_and_samples_uniformly() {
        let mut b = ReplayBuffer::new(3, 1).unwrap();
        for i in 0..5 {
            b.push(&[i as f32], i, i as f64, &[i as f32 + 1.0], i == 4, i == 3).unwrap();
        }
        assert_eq!(b.len(), 3);
        // Holds transitions 3, 4, 2 (slots 0, 1, 2).
        let mut rng = crate::rng::split(0, "replay");
        let mut batch = ReplayBatch::default();
        let mut counts = [0usize; 5];
        for _ in 0..300 {
            b.sample(10, &mut rng, &mut batch).unwrap();
            for k in 0..batch.len() {
                let a = batch.actions[k];
                counts[a] += 1;
                assert_eq!(batch.obs[k], a as f32);
                assert_eq!(batch.next_obs[k], a as f32 + 1.0);
                assert_eq!(batch.terminated[k], a == 4);
                assert_eq!(batch.truncated[k], a == 3);
            }
        }
        assert_eq!(counts[0] + counts[1], 0);
        for c in &counts[2..] {
            assert!((*c as f64 - 1000.0).abs() < 120.0, "{counts:?}");
        }
    }

    #[test]
    fn checkpoint_round_trip() {
        let mut b = ReplayBuffer::new(4, 2).unwrap();
        for i in 0..6 {
            b.push(&[i as f32, 0.5], i % 2, -1.0, &[0.0, i as f32], i % 3 == 0, i % 2 == 0).unwrap();
        }
        let mut w = TensorWriter::default();
        b.write(&mut w, "replay.");
        let bytes = w.to_bytes().unwrap();
        let r = TensorReader::parse(&bytes).unwrap();
        assert_eq!(ReplayBuffer::read(&r, "replay.", 2).unwrap(), b);
    }

    /// Bit flips and truncations of a saved buffer: `Ok` or `Err`, never a panic (issue 10 §2.4).
    #[test]
    fn corrupted_buffers_are_errors_not_panics() {
        use rand::Rng as _;
        let mut b = ReplayBuffer::new(8, 2).unwrap();
        for i in 0..11 {
            b.push(&[i as f32, 0.5], i % 3, -1.0, &[0.0, i as f32], i % 4 == 0, i % 5 == 0).unwrap();
        }
        let mut w = TensorWriter::default();
        b.write(&mut w, "replay.");
        let bytes = w.to_bytes().unwrap();
        let mut rng = crate::rng::split(0, "mutations");
        let mut errors = 0;
        for k in 0..300 {
            let mut m = bytes.clone();
            if k < 250 {
                let i = rng.random_range(0..m.len());
                m[i] ^= 1 << rng.random_range(0..8u32);
            } else {
                m.truncate(rng.random_range(0..m.len()));
            }
            let r = std::panic::catch_unwind(|| {
                TensorReader::parse(&m)
                    .map_err(ReplayError::from)
                    .and_then(|r| ReplayBuffer::read(&r, "replay.", 3))
            });
            match r {
                Ok(Ok(_)) => {}
                Ok(Err(_)) => errors += 1,
                Err(_) => panic!("mutation {k} panicked"),
            }
        }
        assert!(errors > 30, "{errors} of 300 mutations were errors");
    }

    /// A stored action index ≥ the env's number of actions is refused on reading (before, it was
    /// accepted and would have indexed past the Q-values in the first gradient step).
    #[test]
    fn stored_actions_are_checked_against_the_env() {
        let mut b = ReplayBuffer::new(4, 1).unwrap();
        for a in [0, 1, 2] {
            b.push(&[0.0], a, 0.0, &[1.0], false, false).unwrap();
        }
        let mut w = TensorWriter::default();
        b.write(&mut w, "replay.");
        let bytes = w.to_bytes().unwrap();
        let r = TensorReader::parse(&bytes).unwrap();
        assert_eq!(ReplayBuffer::read(&r, "replay.", 3).unwrap(), b);
        let e = ReplayBuffer::read(&r, "replay.", 2).unwrap_err().to_string();
        assert!(e.contains("row 2 has action 2") && e.contains("2 actions"), "{e}");
    }

    #[test]
    fn errors() {
        assert!(ReplayBuffer::new(0, 1).is_err());
        let mut b = ReplayBuffer::new(2, 2).unwrap();
        assert!(b.push(&[0.0], 0, 0.0, &[0.0, 0.0], false, false).is_err());
        assert!(b.sample(1, &mut crate::rng::split(0, "r"), &mut ReplayBatch::default()).is_err());
    }
}
