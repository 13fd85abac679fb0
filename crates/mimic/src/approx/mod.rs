//! Function approximators: tabular, linear in features, neural.

pub mod nn;
pub mod regressor;
