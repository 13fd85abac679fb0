//! `--expert human`: a person at the terminal is the expert (docs/experts.md).
//!
//! A full-screen terminal UI (ratatui on crossterm) shows the env's frame ([`Env::render_text`]),
//! the episode, step and return, the labels given, β and the round (in `mimic dagger`), the
//! learner's proposed action (in `label` and `takeover`), and the keys. Keys map to actions per
//! env ([`keys`]). Modes (`--human-mode`):
//! - `drive` (the default of `mimic collect`): the person acts; every step is a demonstration.
//! - `label` (the default of `mimic dagger`): DAgger's rollouts as the library runs them (the
//!   learner acts with probability 1 − β); every visited state is shown and waits for the person
//!   to press the key of the right action (`Enter` agrees with the learner's proposal).
//! - `takeover` (HG-DAgger, Kelly et al. 2019; `mimic dagger` only): the learner drives; `t`
//!   takes control and `t` hands it back; only the states under the person's control are
//!   labelled. Takeovers are counted.
//!
//! Pacing (`--pace`): `fps` takes a step every 1/`--fps` s with the last pressed action key held
//! (a real-time game; nothing moves before the first key); `wait` takes one step per key press
//! (turn-based; in `takeover` under the learner's control, `Enter` lets it take one step). The
//! default is `wait` for envs with discrete observations (the toy-text grid worlds) and `fps` for
//! the others; `label` always waits. `q` (or Ctrl-C) quits: `mimic collect` writes the
//! episodes finished, `mimic dagger` saves its state with the round in progress, and `--resume`
//! continues. Each session's labels, time and labels per minute are recorded (`human.json` in the
//! dagger run folder, `OUT.human.json` beside a collected dataset).

#[cfg(feature = "tui")]
pub mod keys;
#[cfg(feature = "tui")]
mod tui;
#[cfg(not(feature = "tui"))]
mod without_tui;

use std::io::IsTerminal;
use std::path::Path;

use anyhow::{bail, Context, Result};
use mimic::env::{EnvSpec, Space};
use mimic::experts::ExpertError;
use serde::{Deserialize, Serialize};

#[cfg(feature = "tui")]
pub use tui::{takeover_round, HumanExpert, Ui};
#[cfg(not(feature = "tui"))]
pub use without_tui::{takeover_round, HumanExpert, Ui};

/// How the person takes part.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The person acts (demonstrations).
    Drive,
    /// The learner acts (with probability 1 − β); the person labels every visited state.
    Label,
    /// The learner acts; the person takes over and hands back; only their states are labelled.
    Takeover,
}

/// When a step is taken.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pace {
    /// A step every 1/--fps seconds, the last pressed action key held.
    Fps,
    /// A step per key press.
    Wait,
}

/// The flags of `--expert human`.
#[derive(clap::Args, Clone, Debug)]
pub struct HumanArgs {
    /// With --expert human: drive (collect's default), label (dagger's default) or takeover
    /// (dagger only: HG-DAgger).
    #[arg(long, value_enum)]
    pub human_mode: Option<Mode>,
    /// With --expert human: fps (a step every 1/--fps s, the last key held) or wait (a step per
    /// key). Default: wait for envs with discrete observations, else fps; label mode always waits.
    #[arg(long, value_enum)]
    pub pace: Option<Pace>,
    /// With --expert human and --pace fps: steps per second.
    #[arg(long, default_value_t = DEFAULT_FPS)]
    pub fps: f64,
}

/// `--fps`'s default.
const DEFAULT_FPS: f64 = 10.0;

/// A mode as the command line spells it (`takeover`, not `Takeover`).
pub fn mode_name(m: Mode) -> String {
    use clap::ValueEnum as _;
    m.to_possible_value().map_or_else(|| format!("{m:?}").to_lowercase(), |v| v.get_name().to_string())
}

impl HumanArgs {
    /// The mode for a command whose default is `default`; `allowed` lists the modes it takes.
    pub fn mode(&self, default: Mode, allowed: &[Mode], command: &str) -> Result<Mode> {
        let m = self.human_mode.unwrap_or(default);
        if !allowed.contains(&m) {
            let names: Vec<String> = allowed.iter().map(|a| mode_name(*a)).collect();
            bail!("--human-mode {}: {command} takes {}", mode_name(m), names.join(" or "));
        }
        Ok(m)
    }
    /// The human flags given with another expert are an error (they would be silently ignored).
    pub fn refuse_without_human(&self, expert: &str) -> Result<()> {
        let mut given = Vec::new();
        if let Some(m) = self.human_mode {
            given.push(format!("--human-mode {}", mode_name(m)));
        }
        if let Some(p) = self.pace {
            given.push(format!("--pace {}", format!("{p:?}").to_lowercase()));
        }
        if self.fps != DEFAULT_FPS {
            given.push(format!("--fps {}", self.fps));
        }
        if !given.is_empty() {
            bail!("{} only apply with --expert human, not with --expert {expert}", given.join(", "));
        }
        Ok(())
    }
    #[cfg_attr(not(feature = "tui"), allow(dead_code))]
    fn pace(&self, spec: &EnvSpec, mode: Mode) -> Result<Pace> {
        if !(self.fps > 0.0 && self.fps.is_finite()) {
            bail!("--fps {}: steps per second must be a positive number", self.fps);
        }
        Ok(match (mode, self.pace) {
            (Mode::Label, _) => Pace::Wait,
            (_, Some(p)) => p,
            (_, None) if matches!(spec.observation_space, Space::Discrete(_)) => Pace::Wait,
            _ => Pace::Fps,
        })
    }
}

/// Check that a person can act in `spec` and that there is a terminal (before any file is
/// written).
pub fn check(spec: &EnvSpec) -> Result<()> {
    if !cfg!(feature = "tui") {
        bail!(
            "--expert human: this mimic was built without its terminal UI; build it with \
             `cargo build --release --features mimic-cli/tui` (docs/experts.md)"
        );
    }
    if let Space::Box(b) = &spec.action_space {
        if b.dim() != 1 {
            bail!(
                "--expert human: {} has a Box action space of {} numbers; the keyboard drives discrete actions \
                 and Box actions of one number only (docs/experts.md)",
                spec.id,
                b.dim()
            );
        }
    }
    terminal()
}

fn terminal() -> Result<()> {
    let (i, o) = (std::io::stdin().is_terminal(), std::io::stdout().is_terminal());
    if !i || !o {
        let which = match (i, o) {
            (false, false) => "stdin and stdout are",
            (false, true) => "stdin is",
            _ => "stdout is",
        };
        // Inside tmux (or any terminal) the cause is a redirection, not a missing terminal.
        let inside =
            std::env::var_os("TMUX").is_some() || std::env::var_os("TERM").is_some_and(|t| t != "dumb");
        if inside {
            bail!(
                "--expert human needs the terminal on stdin and stdout, but {which} redirected \
                 (a pipe or a file: drop the `|`, `>` or `<`; --json prints to stdout too)"
            );
        }
        bail!("--expert human needs a terminal (stdin and stdout); run it in a terminal, or in tmux");
    }
    Ok(())
}

/// One sitting at the keyboard: what `human.json` records.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Session {
    /// drive, label or takeover
    pub mode: String,
    /// Labels given in this session.
    pub labels: usize,
    /// Seconds from the UI's start to its end.
    pub seconds: f64,
    /// labels / (seconds / 60)
    pub labels_per_minute: f64,
    /// Times the person took control (takeover mode).
    pub takeovers: usize,
    /// Whether the session ended with `q`.
    pub quit: bool,
}

/// Whether an error is the person quitting.
pub fn is_quit(e: &anyhow::Error) -> bool {
    // Only the person's `q`: a stop by a signal is an interruption (saved, reported as an error).
    let quit = |e: &ExpertError| matches!(e, ExpertError::Stopped { expert, why } if expert == "human" && why.contains("quit"));
    e.chain().any(|c| {
        c.downcast_ref::<ExpertError>().is_some_and(quit)
            || matches!(
                c.downcast_ref::<mimic::algos::dagger::DaggerError>(),
                Some(mimic::algos::dagger::DaggerError::Expert(e)) if quit(e)
            )
    })
}

/// Append `session` to the `human.json` at `path` (a list of sessions, with totals).
pub fn record(path: &Path, session: &Session) -> Result<()> {
    #[derive(Serialize, Deserialize, Default)]
    struct File {
        labels: usize,
        seconds: f64,
        labels_per_minute: f64,
        takeovers: usize,
        sessions: Vec<Session>,
    }
    let mut f: File = match std::fs::read_to_string(path) {
        Ok(t) => {
            serde_json::from_str(&t).with_context(|| format!("{} is not a human.json", path.display()))?
        }
        Err(_) => File::default(),
    };
    f.sessions.push(session.clone());
    f.labels = f.sessions.iter().map(|s| s.labels).sum();
    f.seconds = f.sessions.iter().map(|s| s.seconds).sum();
    f.takeovers = f.sessions.iter().map(|s| s.takeovers).sum();
    f.labels_per_minute = if f.seconds > 0.0 { f.labels as f64 * 60.0 / f.seconds } else { 0.0 };
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&f)?)
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
