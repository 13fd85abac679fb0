//! # mimic
//!
//! Imitation learning (Behavior Cloning, DAgger) and value-based reinforcement learning, with
//! environments that reproduce Gymnasium's numbers exactly.
//!
//! The crate is organised by folders, each a layer; dependencies point one way
//! (`env` ← `envs`, `data`, `approx`, `experts` ← `algos` ← `eval`): algorithms never name a
//! concrete environment; `tensor_io` (safetensors files) sits below `data` and `approx`. See `ARCHITECTURE.md` in the repository for the code map.
#![warn(missing_docs)]

pub mod algos;
pub mod config;
pub mod data;
pub mod env;
pub mod envs;
pub mod eval;
pub mod experiments;
pub mod experts;
pub mod numeric;
pub mod online;
pub mod nn;
pub mod policy;
pub mod rng;
pub mod schedule;
pub mod seeds;
pub mod value;
