//! One module per subcommand.

pub mod demo;
pub mod envs;
pub mod eval;
pub mod experiment;
pub mod imitate;
pub mod inspect;
pub mod predict;
pub mod racing;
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

/// Make an environment by id with `--env-kwargs` (`key=value,...`, the empty string: none).
/// Errors name the flag and, from the env, the bad key.
pub fn make_env_with(id: &str, kwargs: &str) -> Result<Box<dyn mimic::env::Simulator>> {
    use anyhow::Context;
    let kw: mimic::envs::EnvKwargs = kwargs.parse().with_context(|| format!("--env-kwargs '{kwargs}'"))?;
    mimic::envs::make_with(id, &kw).with_context(|| format!("--env {id} --env-kwargs '{kwargs}'"))
}

/// `--env-kwargs` as `run.toml` records it: `None` for none, else the normalised `k=v,...`.
pub fn recorded_kwargs(kwargs: &str) -> Option<String> {
    let kw: mimic::envs::EnvKwargs = kwargs.parse().ok()?;
    (!kw.is_empty()).then(|| kw.to_string())
}
