//! mimic's integration tests: one test binary (issue 27: one link instead of 21, and the files' tests share
//! one pool of test threads instead of running file after file). Each file beside this one is a
//! module: `cargo test --release -p mimic --test integration <file>::` runs one file's tests.

mod support;

mod approx;
mod check_env;
mod custom_env;
mod data;
mod dqn;
mod failure_modes;
mod gpu;
mod gym_parity;
mod imitation;
mod learning;
mod loaders;
mod nn_stack;
mod online;
mod racing;
mod racing_learning;
mod same_bytes;
mod tabular;
mod theory;
mod value_based;
mod value_based_envs;
mod value_based_slow;
