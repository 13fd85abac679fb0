//! Algorithms, one file each. They take a config and explicit generators, and never name a
//! concrete environment.

pub mod bc;
pub mod dagger;
pub mod dp;
