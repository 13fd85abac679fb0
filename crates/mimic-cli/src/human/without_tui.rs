//! Without the `tui` feature: the same names as `tui.rs`, so the commands compile, but
//! `--expert human` is refused before anything runs ([`super::check`] says how to build the UI).

use std::sync::{Arc, Mutex};

use anyhow::{bail, Result};
use mimic::algos::dagger::{DaggerTrainer, RoundReport};
use mimic::policy::LearnedPolicy;
use mimic::env::{Action, EnvSpec, Simulator};
use mimic::experts::{Expert, ExpertError};
use mimic::rng::Rng;

use super::{HumanArgs, Mode, Session};

const WHY: &str =
    "this mimic was built without its terminal UI (cargo build --release --features mimic-cli/tui)";

/// What the UI would show.
#[derive(Default)]
pub struct Shared {
    /// DAgger round and β.
    pub round: Option<(usize, f64)>,
    /// Labels before this session.
    pub labels_before: usize,
    /// The learner whose proposal is shown.
    pub learner: Option<LearnedPolicy>,
}

/// No terminal UI in this build.
pub struct Ui {
    /// The shared counters.
    pub shared: Arc<Mutex<Shared>>,
}

impl Ui {
    /// Always an error in this build.
    pub fn open(_title: String, _spec: &EnvSpec, _mode: Mode, _args: &HumanArgs) -> Result<Self> {
        bail!("--expert human: {WHY}")
    }
    /// Nothing to close.
    pub fn close(&mut self) {}
    /// Nothing to watch.
    pub fn watch(&mut self, _stop: &mimic::experts::Stop) {}
    /// No session.
    pub fn session(&self) -> Session {
        Session::default()
    }
}

/// No person in this build.
pub struct HumanExpert {
    ui: Ui,
}

impl HumanExpert {
    /// The expert on a UI (never built in this build).
    pub fn new(ui: Ui) -> Self {
        Self { ui }
    }
    /// The shared counters.
    pub fn shared(&self) -> Arc<Mutex<Shared>> {
        Arc::clone(&self.ui.shared)
    }
    /// No session.
    pub fn session(&self) -> Session {
        self.ui.session()
    }
    /// Nothing to close.
    pub fn close(&mut self) {}
}

impl Expert for HumanExpert {
    fn label(&mut self, _sim: &dyn Simulator, _obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        Err(ExpertError::Act { expert: "human".into(), why: WHY.into() })
    }
    fn name(&self) -> String {
        "human".into()
    }
}

/// Always an error in this build.
pub fn takeover_round(
    _ui: &mut Ui,
    _trainer: &mut DaggerTrainer,
    _env: &mut dyn Simulator,
) -> Result<Option<RoundReport>> {
    bail!("--expert human: {WHY}")
}
