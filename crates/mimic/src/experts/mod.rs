//! Experts that label the states a learner visits (heuristics, exact optimum, search, MPC, saved
//! runs, any program). Floor 6: imports `envs`, `policy`, `value`, `nn` and below.
//!
//! Interactive imitation learning assumes "we can query the expert π* at any time and any state
//! during training" (lecture: Interactive Imitation Learning). An [`Expert`] answers that query:
//! given the [`Simulator`] in the state the learner reached, it returns `a* = π*(s)`. It may read
//! the full simulator state, which can hold more than the learner's observation (privileged
//! information, as the MPC expert of Pan et al. 2018 uses expensive sensors the learner lacks), and
//! it may plan on a snapshot of it.
//!
//! Experts, chosen by [`ExpertSpec`] strings and built by [`build_expert`]:
//! - `heuristic`: the env's scripted controller ([`crate::envs::heuristic`]), on the observation;
//! - `optimal`: the optimal policy of a tabular env by value iteration on its model ([`optimal`]);
//! - `search[:DEPTH]`: exhaustive depth-limited lookahead over discrete action sequences on a
//!   snapshot ([`search`]), the lecture's "expert brute-force algorithm";
//! - `mpc[:cem|mppi]`: sampling model-predictive control on a snapshot, for continuous actions
//!   ([`mpc`]);
//! - `mppi-race`: information-theoretic MPPI on `Racing-v0`'s vehicle model from the privileged
//!   state, as AutoRally runs it ([`racing_mppi`]); `mpc:mppi` on `Racing-v0` builds it too;
//! - `policy:RUN`: a trained mimic policy saved in a run folder ([`saved`]): the policy of a BC or
//!   DAgger run, or greedy `argmax_a Q(s, a)` in the Q-network of a DQN, FQI or online-Q run or in
//!   the tabular/linear Q function of a sarsa, q-learning or expected-sarsa run;
//! - `cmd:PROGRAM ARGS` (options as `cmd[timeout=SECS,handshake]:…`): any program, spoken to in JSON lines on its stdin and stdout
//!   ([`command`]);
//! - `human`: a person at a terminal. The library prints nothing, so it only parses this spec;
//!   the `mimic` binary builds the terminal UI ([`build_expert`] refuses it with a message).
//!
//! Every expert built by [`build_expert`] is wrapped in [`Timed`], which measures the wall-clock
//! time of each label ([`LabelStats`]): the point of learning from a slow expert is a policy that
//! acts orders of magnitude faster.

pub mod command;
pub mod heuristic;
pub mod mpc;
pub mod optimal;
pub mod racing_mppi;
pub mod saved;
pub mod search;

use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::env::{Action, EnvError, Simulator};
use crate::rng::Rng;

pub use command::{CommandConfig, CommandExpert};
pub use heuristic::HeuristicExpert;
pub use mpc::{MpcConfig, MpcExpert, MpcMethod};
pub use optimal::OptimalExpert;
pub use racing_mppi::{RacingMppiConfig, RacingMppiExpert};
pub use saved::PolicyExpert;
pub use search::{SearchConfig, SearchExpert};

/// An oracle `π*` that labels any state of a simulator.
pub trait Expert: Send {
    /// The expert's action `a* = π*(s)` for the simulator's current state; `obs` is the learner's
    /// observation of it. The simulator is not changed (planners work on a copy). `rng` is for
    /// stochastic experts (sampling planners); deterministic ones ignore it.
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError>;
    /// Called at the start of each episode (planners drop their warm start). Default: nothing.
    fn reset(&mut self) {}
    /// A short name for reports, e.g. `search:12`.
    fn name(&self) -> String;
    /// Label timing, for experts that measure it ([`Timed`]). Default: `None`.
    fn stats(&self) -> Option<LabelStats> {
        None
    }
    /// Honour `stop` while waiting: an expert that waits on something outside mimic (a program,
    /// a person) fails a label with [`ExpertError::Stopped`] within a moment of the request, so
    /// the caller keeps what was gathered. Default: nothing (labels that do not wait finish, and
    /// [`Interruptible`] checks before each one).
    fn watch(&mut self, stop: &Stop) {
        let _ = stop;
    }
}

/// A request to stop, shared between whoever asks (the binary's signal handlers: SIGINT, SIGTERM,
/// SIGHUP) and the experts and loops that honour it. Cloning shares the request. It holds the
/// signal's number (0: none), so messages can say what stopped the run.
#[derive(Clone, Debug, Default)]
pub struct Stop(Arc<AtomicUsize>);

impl Stop {
    /// No request yet.
    pub fn new() -> Self {
        Self::default()
    }
    /// Ask to stop; `signal` is the number of the signal that asked (any non-zero number).
    pub fn request(&self, signal: usize) {
        self.0.store(signal.max(1), Ordering::SeqCst);
    }
    /// Why a stop was asked for (`"interrupted by SIGTERM"`), or `None`.
    pub fn requested(&self) -> Option<String> {
        match self.0.load(Ordering::SeqCst) {
            0 => None,
            2 => Some("interrupted by SIGINT (Ctrl-C)".into()),
            15 => Some("interrupted by SIGTERM".into()),
            1 => Some("interrupted by SIGHUP (the terminal closed)".into()),
            n => Some(format!("interrupted by signal {n}")),
        }
    }
    /// The shared number itself, for a signal handler to store into (`signal-hook`'s
    /// `flag::register_usize`).
    pub fn cell(&self) -> &Arc<AtomicUsize> {
        &self.0
    }
}

/// An expert that stops once a [`Stop`] is requested: each label first checks it (and the inner
/// expert is told to [`watch`](Expert::watch) it while it waits).
pub struct Interruptible<E> {
    inner: E,
    stop: Stop,
}

impl<E: Expert> Interruptible<E> {
    /// `inner`, stopping on `stop`.
    pub fn new(mut inner: E, stop: Stop) -> Self {
        inner.watch(&stop);
        Self { inner, stop }
    }
}

impl<E: Expert> Expert for Interruptible<E> {
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError> {
        if let Some(why) = self.stop.requested() {
            return Err(ExpertError::Stopped { expert: self.inner.name(), why });
        }
        self.inner.label(sim, obs, rng)
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn name(&self) -> String {
        self.inner.name()
    }
    fn stats(&self) -> Option<LabelStats> {
        self.inner.stats()
    }
    fn watch(&mut self, stop: &Stop) {
        self.stop = stop.clone();
        self.inner.watch(stop)
    }
}

impl<E: Expert + ?Sized> Expert for Box<E> {
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError> {
        (**self).label(sim, obs, rng)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn name(&self) -> String {
        (**self).name()
    }
    fn stats(&self) -> Option<LabelStats> {
        (**self).stats()
    }
    fn watch(&mut self, stop: &Stop) {
        (**self).watch(stop)
    }
}

/// How many labels an expert gave and how long they took (wall clock).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelStats {
    /// Labels given.
    pub labels: u64,
    /// Total seconds spent labelling.
    pub total_secs: f64,
}

impl LabelStats {
    /// Mean seconds per label (0 before the first).
    pub fn mean_secs(&self) -> f64 {
        if self.labels == 0 {
            0.0
        } else {
            self.total_secs / self.labels as f64
        }
    }
}

/// Wraps an expert and measures each label's wall-clock time.
pub struct Timed<E> {
    inner: E,
    stats: LabelStats,
}

impl<E: Expert> Timed<E> {
    /// Measure `inner`.
    pub fn new(inner: E) -> Self {
        Self { inner, stats: LabelStats::default() }
    }
}

impl<E: Expert> Expert for Timed<E> {
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError> {
        let t = Instant::now();
        let a = self.inner.label(sim, obs, rng);
        self.stats.total_secs += t.elapsed().as_secs_f64();
        self.stats.labels += 1;
        a
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn name(&self) -> String {
        self.inner.name()
    }
    fn stats(&self) -> Option<LabelStats> {
        Some(self.stats)
    }
    fn watch(&mut self, stop: &Stop) {
        self.inner.watch(stop)
    }
}

/// Errors of experts: an expert that does not fit the env, or a failure while labelling.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExpertError {
    /// The expert cannot act in this environment (e.g. search on continuous actions).
    #[error("expert '{expert}' does not fit {env}: {why}")]
    Unfit {
        /// the expert spec
        expert: String,
        /// env id
        env: String,
        /// why
        why: String,
    },
    /// An expert string that does not parse.
    #[error(
        "unknown expert '{0}': expected heuristic, optimal, search[:DEPTH], mpc[:cem|mppi], mppi-race, policy:RUN, cmd:PROGRAM or human"
    )]
    Parse(String),
    /// An expert of a known kind with an argument it does not take (e.g. `search:0`).
    #[error("expert '{spec}': {why}")]
    BadArg {
        /// the expert string as given
        spec: String,
        /// what is wrong with its argument, and what would be right
        why: String,
    },
    /// A saved policy that cannot be loaded.
    #[error("cannot load expert policy from {path}: {why}")]
    Load {
        /// the run folder or file
        path: PathBuf,
        /// why
        why: String,
    },
    /// The expert could not act on a state (e.g. a saved Q function refusing an observation).
    #[error("expert '{expert}' cannot act: {why}")]
    Act {
        /// the expert's name
        expert: String,
        /// why
        why: String,
    },
    /// A `cmd:` expert's program failed: it could not start, died, hung past its timeout, or gave
    /// an answer that is not an action of the space (the message quotes it).
    #[error("expert '{command}': {why}")]
    Command {
        /// the expert spec, `cmd:…`
        command: String,
        /// what went wrong, with the program's exit status and stderr tail where it died
        why: String,
    },
    /// The expert ended the run on purpose (a person pressed `q`): not a failure; callers keep
    /// what was gathered and stop.
    #[error("expert '{expert}' stopped: {why}")]
    Stopped {
        /// the expert's name
        expert: String,
        /// why, e.g. "the person quit"
        why: String,
    },
    /// The simulator failed while the expert planned on it.
    #[error("simulator error while labelling: {0}")]
    Env(Box<EnvError>),
}

impl From<EnvError> for ExpertError {
    fn from(e: EnvError) -> Self {
        ExpertError::Env(Box::new(e))
    }
}

/// Which expert to build: the parsed form of `heuristic`, `optimal`, `search[:DEPTH]`,
/// `mpc[:cem|mppi]`, `policy:RUN`, `cmd:PROGRAM ARGS` (or `cmd[OPTIONS]:…`), `human`.
///
/// ```
/// use mimic::experts::{ExpertSpec, MpcMethod};
/// assert_eq!("search:8".parse::<ExpertSpec>().unwrap(), ExpertSpec::Search { depth: Some(8) });
/// assert_eq!("mpc:mppi".parse::<ExpertSpec>().unwrap(), ExpertSpec::Mpc { method: MpcMethod::Mppi });
/// assert_eq!("mpc".parse::<ExpertSpec>().unwrap(), ExpertSpec::Mpc { method: MpcMethod::Cem });
/// assert!("search:x".parse::<ExpertSpec>().is_err());
/// // A known kind with a bad argument says what is wrong, not "unknown expert".
/// let e = "search:0".parse::<ExpertSpec>().unwrap_err().to_string();
/// assert!(e.contains("at least 1") && !e.contains("unknown expert"), "{e}");
/// assert_eq!("search:8".parse::<ExpertSpec>().unwrap().to_string(), "search:8");
/// let cmd = "cmd:python3 expert.py".parse::<ExpertSpec>().unwrap();
/// assert!(matches!(&cmd, ExpertSpec::Command(c) if c.argv == ["python3", "expert.py"]));
/// assert_eq!(cmd.to_string(), "cmd:python3 expert.py");
/// assert_eq!("human".parse::<ExpertSpec>().unwrap(), ExpertSpec::Human);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum ExpertSpec {
    /// The env's scripted controller.
    Heuristic,
    /// Value iteration on a tabular env's model.
    Optimal,
    /// Exhaustive lookahead; `None` = [`SearchConfig::default`]'s depth.
    Search {
        /// Lookahead depth in steps.
        depth: Option<usize>,
    },
    /// Sampling MPC.
    Mpc {
        /// CEM (default) or MPPI.
        method: MpcMethod,
    },
    /// MPPI on `Racing-v0`'s vehicle model ([`racing_mppi`]).
    RacingMppi,
    /// A trained policy, Q-network or Q function in a run folder (or its `policy.json` /
    /// `model.safetensors` / `weights.safetensors`).
    Policy {
        /// The run folder.
        run: PathBuf,
    },
    /// Another program, spoken to in JSON lines ([`command`]).
    Command(CommandConfig),
    /// A person at a terminal: built by the `mimic` binary, not by [`build_expert`].
    Human,
}

impl FromStr for ExpertSpec {
    type Err = ExpertError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || ExpertError::Parse(s.to_string());
        // A command holds colons and brackets of its own: it is everything after `cmd:`.
        if let Some(rest) = s.strip_prefix("cmd") {
            if rest.starts_with(':') || rest.starts_with('[') {
                return Ok(ExpertSpec::Command(CommandConfig::parse(s, rest)?));
            }
        }
        let (head, arg) = match s.split_once(':') {
            Some((h, a)) => (h, Some(a)),
            None => (s, None),
        };
        Ok(match (head, arg) {
            ("heuristic", None) => ExpertSpec::Heuristic,
            ("optimal", None) => ExpertSpec::Optimal,
            ("search", None) => ExpertSpec::Search { depth: None },
            ("search", Some(d)) => match d.parse::<usize>() {
                Ok(d) if d >= 1 => ExpertSpec::Search { depth: Some(d) },
                _ => {
                    return Err(ExpertError::BadArg {
                        spec: s.to_string(),
                        why: format!(
                            "the search depth must be a whole number of steps, at least 1 (e.g. search:8), not '{d}'"
                        ),
                    })
                }
            },
            ("mpc", Some(m)) if m != "cem" && m != "mppi" => {
                return Err(ExpertError::BadArg {
                    spec: s.to_string(),
                    why: format!("the MPC method is cem or mppi, not '{m}'"),
                })
            }
            ("mppi-race", None) => ExpertSpec::RacingMppi,
            ("human", None) => ExpertSpec::Human,
            ("heuristic" | "optimal" | "mppi-race" | "human", Some(a)) => {
                return Err(ExpertError::BadArg { spec: s.to_string(), why: format!("{head} takes no argument (':{a}')") })
            }
            ("mpc", None) | ("mpc", Some("cem")) => ExpertSpec::Mpc { method: MpcMethod::Cem },
            ("mpc", Some("mppi")) => ExpertSpec::Mpc { method: MpcMethod::Mppi },
            ("policy", Some(run)) if !run.is_empty() => ExpertSpec::Policy { run: PathBuf::from(run) },
            _ => return Err(err()),
        })
    }
}

impl std::fmt::Display for ExpertSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExpertSpec::Heuristic => write!(f, "heuristic"),
            ExpertSpec::Optimal => write!(f, "optimal"),
            ExpertSpec::Search { depth: None } => write!(f, "search"),
            ExpertSpec::Search { depth: Some(d) } => write!(f, "search:{d}"),
            ExpertSpec::Mpc { method: MpcMethod::Cem } => write!(f, "mpc:cem"),
            ExpertSpec::Mpc { method: MpcMethod::Mppi } => write!(f, "mpc:mppi"),
            ExpertSpec::RacingMppi => write!(f, "mppi-race"),
            ExpertSpec::Policy { run } => write!(f, "policy:{}", run.display()),
            ExpertSpec::Command(c) => write!(f, "{c}"),
            ExpertSpec::Human => write!(f, "human"),
        }
    }
}

impl TryFrom<String> for ExpertSpec {
    type Error = ExpertError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<ExpertSpec> for String {
    fn from(s: ExpertSpec) -> String {
        s.to_string()
    }
}

/// Build the expert `spec` for the environment `env` (its id, spaces and, for `optimal`, its
/// tabular model), with default planner settings, wrapped in [`Timed`].
///
/// Errors clearly when the expert does not fit: `heuristic` on an env without a scripted
/// controller, `optimal` on an env without a tabular model, `search` on continuous actions,
/// `mpc` on discrete actions, `policy:RUN` trained for another env, a `cmd:` program that cannot
/// be started; `human` needs the terminal UI of the `mimic` binary and is refused here.
pub fn build_expert(spec: &ExpertSpec, env: &dyn Simulator) -> Result<Box<dyn Expert>, ExpertError> {
    Ok(match spec {
        ExpertSpec::Heuristic => Box::new(Timed::new(HeuristicExpert::new(env.spec())?)),
        ExpertSpec::Optimal => Box::new(Timed::new(OptimalExpert::new(env, optimal::DEFAULT_GAMMA)?)),
        ExpertSpec::Search { depth } => {
            let mut cfg = SearchConfig::default();
            if let Some(d) = depth {
                cfg.depth = *d;
            }
            Box::new(Timed::new(SearchExpert::new(cfg, env)?))
        }
        ExpertSpec::RacingMppi => {
            Box::new(Timed::new(RacingMppiExpert::new(RacingMppiConfig::default(), env)?))
        }
        ExpertSpec::Mpc { method: MpcMethod::Mppi } if env.spec().id == crate::envs::racing::ID => {
            Box::new(Timed::new(RacingMppiExpert::new(RacingMppiConfig::default(), env)?))
        }
        ExpertSpec::Mpc { method } => {
            let cfg = MpcConfig::for_env(&env.spec().id, *method);
            Box::new(Timed::new(MpcExpert::new(cfg, env)?))
        }
        ExpertSpec::Policy { run } => Box::new(Timed::new(PolicyExpert::load(run, env.spec())?)),
        ExpertSpec::Command(c) => Box::new(Timed::new(CommandExpert::start(c.clone(), env.spec())?)),
        ExpertSpec::Human => {
            return Err(unfit(
                "human",
                &env.spec().id,
                "a person labels through the terminal UI of the mimic binary (mimic collect / mimic dagger \
                 --expert human); the library cannot build it",
            ))
        }
    })
}

pub(crate) fn unfit(expert: &str, env: &str, why: impl Into<String>) -> ExpertError {
    ExpertError::Unfit { expert: expert.to_string(), env: env.to_string(), why: why.into() }
}
