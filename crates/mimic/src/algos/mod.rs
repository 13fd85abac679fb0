//! Algorithms, one file (or one folder) each: prediction, control, BC, DAgger, FQI, DQN. Floor 8:
//! imports `experts`, `eval` and below, and never names a concrete environment.

pub mod bc;
pub mod bc_recurrent;
pub mod common;
pub mod dagger;
pub mod dqn;
pub mod expected_sarsa;
pub mod fqi;
pub mod gated_dagger;
pub mod lstd;
pub mod mc;
pub mod online_q;
pub mod q_family;
pub mod q_learning;
pub mod sarsa;
pub mod td;

pub use common::AlgoError;
