//! One-hot features of a `Discrete(n)` observation: `φ(s) = e_s`, the tabular special case of
//! linear function approximation (Sutton & Barto 2018, §9.4: with one-hot features the linear
//! semi-gradient update is exactly the tabular update).

use super::{FeatureBuf, FeatureVec, Features};
use crate::value::{discrete_index, ApproxError};

/// `φ(s) = e_s` over `n` states (sparse: one active index).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OneHot {
    n: usize,
}

impl OneHot {
    /// One-hot over `n >= 1` states.
    pub fn new(n: usize) -> Result<Self, ApproxError> {
        if n == 0 {
            return Err(ApproxError::Config("one-hot features need at least one state".into()));
        }
        Ok(Self { n })
    }
}

impl Features for OneHot {
    fn dim(&self) -> usize {
        self.n
    }
    fn obs_dim(&self) -> usize {
        1
    }
    fn is_sparse(&self) -> bool {
        true
    }
    fn eval<'b>(&self, obs: &[f32], buf: &'b mut FeatureBuf) -> Result<FeatureVec<'b>, ApproxError> {
        let s = discrete_index(obs, self.n)?;
        buf.active.clear();
        buf.active.push(s);
        Ok(FeatureVec::Sparse(&buf.active))
    }
    fn spec(&self) -> String {
        "tabular".into()
    }
}
