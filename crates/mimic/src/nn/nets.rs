//! The trait Q-learning algorithms use, [`QNetwork`], and its implementation on any [`Model`]:
//! [`QNet`].
//!
//! Observations go through an [`ObsEncoder`] first: a `Discrete(n)` observation (one number holding
//! the index) becomes a one-hot vector of length `n` ([`one_hot`], the crate's one one-hot rule), as
//! SB3's `preprocess_obs` does; `Box` observations pass through.

use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

use super::{check_len, Model, NnError, Targets};
use crate::nn::{Regressor, StepReport};
use crate::env::Space;
use crate::numeric::argmax;

/// Observation preprocessing in front of a network.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObsEncoder {
    /// Flat `Box` observations, unchanged.
    Identity {
        /// observation width
        dim: usize,
    },
    /// `Discrete(n)` index → one-hot of length `n` ([`one_hot`]).
    OneHot {
        /// number of states
        n: usize,
    },
}

impl ObsEncoder {
    /// The encoder SB3 would use for a space.
    pub fn for_space(space: &Space) -> Self {
        match space {
            Space::Discrete(d) => ObsEncoder::OneHot { n: d.n() },
            Space::Box(b) => ObsEncoder::Identity { dim: b.dim() },
        }
    }
    /// Width of a raw (flat) observation.
    pub fn obs_dim(&self) -> usize {
        match self {
            ObsEncoder::Identity { dim } => *dim,
            ObsEncoder::OneHot { .. } => 1,
        }
    }
    /// Width of an encoded observation (the network's input).
    pub fn feature_dim(&self) -> usize {
        match self {
            ObsEncoder::Identity { dim } => *dim,
            ObsEncoder::OneHot { n } => *n,
        }
    }
    /// Encode one observation into `out` (length `feature_dim()`): the acting path, which cannot
    /// fail. An index that breaks [`one_hot`]'s rule (impossible for an observation of the space
    /// the network was checked against) gives the all-zero vector here; every batch path
    /// ([`encode_batch`](Self::encode_batch): training, batched prediction) returns the error.
    pub fn encode(&self, obs: &[f32], out: &mut [f32]) {
        match self {
            ObsEncoder::Identity { .. } => out.copy_from_slice(obs),
            ObsEncoder::OneHot { n } => {
                let _ = one_hot(obs[0], *n, out);
            }
        }
    }
    /// Encode `n` observations into `out` (resized to `n × feature_dim()`).
    pub fn encode_batch(&self, obs: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        check_len("observation batch", obs.len(), n * self.obs_dim())?;
        let f = self.feature_dim();
        out.resize(n * f, 0.0);
        for (o, e) in obs.chunks_exact(self.obs_dim()).zip(out.chunks_exact_mut(f)) {
            match self {
                ObsEncoder::Identity { .. } => e.copy_from_slice(o),
                ObsEncoder::OneHot { n } => one_hot(o[0], *n, e)?,
            }
        }
        Ok(())
    }
}

/// The one one-hot rule: write the one-hot vector of `index` (an observation's number holding a
/// `Discrete(n)` index) into `out` (length `n`). An index that is not an integer in `0..n` (negative,
/// fractional, NaN, `≥ n`) is an error ([`NnError::OneHot`]), and `out` is then all zeros.
///
/// ```
/// use mimic::nn::one_hot;
/// let mut v = [9.0; 3];
/// one_hot(2.0, 3, &mut v).unwrap();
/// assert_eq!(v, [0.0, 0.0, 1.0]);
/// assert!(one_hot(3.0, 3, &mut v).is_err());
/// assert!(one_hot(-1.0, 3, &mut v).is_err() && one_hot(0.5, 3, &mut v).is_err());
/// assert_eq!(v, [0.0; 3]);
/// ```
pub fn one_hot(index: f32, n: usize, out: &mut [f32]) -> Result<(), NnError> {
    check_len("one-hot vector", out.len(), n)?;
    out.fill(0.0);
    if index >= 0.0 && index.fract() == 0.0 && (index as usize) < n {
        out[index as usize] = 1.0;
        Ok(())
    } else {
        Err(NnError::OneHot { value: index, n })
    }
}

/// An action-value function `Q(s, ·)` over a discrete action set.
pub trait QNetwork: Send {
    /// Flat observation width.
    fn obs_dim(&self) -> usize;
    /// Number of actions.
    fn n_actions(&self) -> usize;
    /// `Q(obs, ·)` for one observation (cheap: no framework call), into `out` (`n_actions`).
    fn q_values(&self, obs: &[f32], out: &mut [f32]);
    /// `Q(s, ·)` for a batch of `n` observations, into `out` (`n × n_actions`).
    fn q_values_batch(&self, obs: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError>;
    /// One gradient step on the loss between `Q(s_i, a_i)` and the fixed targets `y_i`.
    fn train_step(
        &mut self,
        obs: &[f32],
        n: usize,
        actions: &[usize],
        targets: &[f32],
    ) -> Result<StepReport, NnError>;
    /// `argmax_a Q(obs, a)` (first maximum on ties, as `torch.argmax`).
    fn greedy_action(&self, obs: &[f32]) -> usize {
        let mut q: SmallVec<[f32; 32]> = SmallVec::from_elem(0.0, self.n_actions());
        self.q_values(obs, &mut q);
        argmax(&q)
    }
}

/// A [`QNetwork`] on a [`Regressor`] over any [`Model`], with an [`ObsEncoder`] in front.
#[derive(Clone, Debug)]
pub struct QNet<M> {
    encoder: ObsEncoder,
    reg: Regressor<M>,
    enc_buf: Vec<f32>,
}

impl<M: Model> QNet<M> {
    /// Check that the model takes the encoder's features and wrap it.
    pub fn new(encoder: ObsEncoder, reg: Regressor<M>) -> Result<Self, NnError> {
        check_len("network input width", reg.model().input_dim(), encoder.feature_dim())?;
        Ok(Self { encoder, reg, enc_buf: Vec::new() })
    }
    /// The encoder.
    pub fn encoder(&self) -> &ObsEncoder {
        &self.encoder
    }
    /// The regressor (model, loss, optimizer).
    pub fn regressor(&self) -> &Regressor<M> {
        &self.reg
    }
    /// The regressor, mutable.
    pub fn regressor_mut(&mut self) -> &mut Regressor<M> {
        &mut self.reg
    }
    /// The model.
    pub fn model(&self) -> &M {
        self.reg.model()
    }
}

/// `Q(obs, ·)` of a bare model behind an encoder, without allocating for small inputs.
pub(crate) fn model_q_one<M: Model + ?Sized>(enc: &ObsEncoder, m: &M, obs: &[f32], out: &mut [f32]) {
    match enc {
        ObsEncoder::Identity { .. } => m.predict_one(obs, out),
        ObsEncoder::OneHot { n } => {
            let mut f: SmallVec<[f32; 256]> = SmallVec::from_elem(0.0, *n);
            enc.encode(obs, &mut f);
            m.predict_one(&f, out)
        }
    }
}

impl<M: Model> QNetwork for QNet<M> {
    fn obs_dim(&self) -> usize {
        self.encoder.obs_dim()
    }
    fn n_actions(&self) -> usize {
        self.reg.model().output_dim()
    }
    fn q_values(&self, obs: &[f32], out: &mut [f32]) {
        model_q_one(&self.encoder, self.reg.model(), obs, out)
    }
    fn q_values_batch(&self, obs: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        match self.encoder {
            ObsEncoder::Identity { .. } => self.reg.predict(obs, n, out),
            ObsEncoder::OneHot { .. } => {
                let mut f = Vec::new();
                self.encoder.encode_batch(obs, n, &mut f)?;
                self.reg.predict(&f, n, out)
            }
        }
    }
    fn train_step(
        &mut self,
        obs: &[f32],
        n: usize,
        actions: &[usize],
        targets: &[f32],
    ) -> Result<StepReport, NnError> {
        let t = Targets::Selected { index: actions, value: targets };
        match self.encoder {
            ObsEncoder::Identity { .. } => self.reg.train_step(obs, n, &t),
            ObsEncoder::OneHot { .. } => {
                let mut buf = std::mem::take(&mut self.enc_buf);
                self.encoder.encode_batch(obs, n, &mut buf)?;
                let r = self.reg.train_step(&buf, n, &t);
                self.enc_buf = buf;
                r
            }
        }
    }
}
