//! Learned policies: what behavior cloning and DAgger train, and the files they are stored in.
//!
//! Holds the policy network's pieces ([`config`]: function class, initialisation, labels;
//! [`head`]: categorical, Gaussian and mixture heads; `learned`: [`LearnedPolicy`], its
//! standardisation and its files), the Gaussian-mixture head's equations ([`mixture`]) and the
//! recurrent policy ([`recurrent`]). It imports `nn` (the models), `env` (spaces, the [`Policy`]
//! trait, re-exported here), `numeric` and `rng`; nothing above it.

pub mod config;
pub mod head;
mod learned;
pub mod mixture;
pub mod recurrent;

pub use crate::env::policy::{FnPolicy, Policy, RandomPolicy};
pub use crate::nn::Loss;
pub use config::{loss_fits, LabelRef, Labels, PolicyClass, PolicyError, PolicyInit, POLICY_LAYOUT_VERSION};
pub use head::PolicyHead;
pub use learned::{LearnedPolicy, SAFETENSORS_KEY};
