//! One module per subcommand.

pub mod demo;
pub mod envs;
pub mod eval;
pub mod experiment;
pub mod imitate;
pub mod inspect;
pub mod predict;
pub mod rollout;
pub mod solve;
pub mod train;

use anyhow::Result;
use serde::Serialize;

/// Print one JSON object on stdout (for `--json`).
pub fn print_json<T: Serialize>(value: &T) -> Result<()> {
    println!("{}", serde_json::to_string(value)?);
    Ok(())
}

/// Make an environment by id, with the registry's error (which lists the known ids).
pub fn make_env(id: &str) -> Result<Box<dyn mimic::env::Simulator>> {
    Ok(mimic::envs::make(id)?)
}
