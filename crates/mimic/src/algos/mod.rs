//! Algorithms, one file each. They take a config and explicit generators, and never name a
//! concrete environment.
pub mod dqn;
pub mod fqi;
pub mod online_q;
