//! Ctrl-C, SIGTERM and SIGHUP while `collect` or `dagger` gathers labels: the first asks the run to
//! stop ([`mimic::experts::Stop`]: experts and the terminal UI see it within a moment), and the
//! command then saves what was gathered as it does when an expert fails (finished episodes for
//! `collect`, the round in progress for `dagger --resume`) and restores the terminal. A second
//! signal of any of the three ends the process at once (exit 128 + its number), for a run that
//! does not come to a label soon (a long training step).

use anyhow::Result;
use mimic::experts::Stop;

/// Install the handlers and return the stop request they set. Other commands keep the default
/// (a signal ends them: they write nothing half-way that a signal could corrupt, since every file
/// is written under a temporary name and renamed).
#[cfg(unix)]
pub fn install() -> Result<Stop> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    use signal_hook::flag;
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let stop = Stop::new();
    let second = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM, SIGHUP] {
        // Order matters: the conditional exit sees the flag of an earlier signal, then this
        // signal sets it (signal-hook's documented double-Ctrl-C pattern).
        flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&second))?;
        flag::register(sig, Arc::clone(&second))?;
        flag::register_usize(sig, Arc::clone(stop.cell()), sig as usize)?;
    }
    Ok(stop)
}

/// Elsewhere no signal handling: a stop that is never requested.
#[cfg(not(unix))]
pub fn install() -> Result<Stop> {
    Ok(Stop::new())
}
