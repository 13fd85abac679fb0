//! Function approximators: tabular, linear in features, neural.

pub mod policy;
