//! Tasks where imitation fails: a multimodal expert (two or three equally right actions whose
//! average is wrong or collapses the modes) and a non-Markovian one (the right action depends on
//! what the current observation does not show). Issue 13 §1–§2; the lecture's two reasons a
//! learner cannot fit its expert.
//!
//! - [`obstacle`] `Obstacle2D-v0`: a point moves forward towards a goal with an obstacle ahead;
//!   the expert passes it on the left or the right, chosen 50/50 per episode by the env's
//!   generator (privileged state). `Obstacle2DGap-v0` is the same task with the side decided by the
//!   wider gap (a deterministic, Markovian expert: the gated-DAgger task).
//! - [`multi_route`] `MultiRoute-v0`: BeT's multi-route toy, three routes (0,0)→(20,20) taken with
//!   probabilities 0.3/0.4/0.3, expert action noise 0.25.
//! - [`cue`] `Cue-v0`: a cue seen only in the first observation decides which of two goals is
//!   right; the expert turns only after the cue has gone.
//!
//! Wrappers ([`wrappers`]): [`FrameStack`] (the last k observations, for history), and
//! [`Discretized`] with its [`ActionGrid`] (a continuous action space seen as a grid of discrete
//! actions, for a categorical head).
//!
//! The experts read the simulator's full state ([`crate::env::Simulator::state`]), which holds the
//! episode's hidden choice: [`scripted_action`]. All three envs share one implementation of the
//! Gymnasium contract ([`PointEnv`]): `reset(seed)` reseeds a [`GymRng`], the state is float64,
//! observations its float32 view; nothing is allocated per step.

pub mod cue;
pub mod multi_route;
pub mod obstacle;
pub mod wrappers;

pub use wrappers::{ActionGrid, Discretized, FrameStack};

use crate::env::seeding::GymRng;
use crate::env::{
    check_action, check_obs_buffer, reseed, Action, ActionVec, Env, EnvError, EnvSpec, Simulator, Snapshot,
    Step, TimeLimit,
};
use crate::rng::Rng;

/// Largest state length of a [`Model`] (the state lives inline in [`PointEnv`]).
pub const MAX_STATE: usize = 8;

/// The dynamics of one of the failure envs, as pure functions of a float64 state.
pub trait Model: Clone + Send + Sync + std::fmt::Debug + 'static {
    /// Registered id.
    fn id(&self) -> &'static str;
    /// Length of the state vector (≤ [`MAX_STATE`]).
    const STATE_LEN: usize;
    /// Spaces (no time limit: [`make`](crate::envs::make) adds it).
    fn spec() -> EnvSpec;
    /// Draw the initial state from the env's generator.
    fn reset(&self, state: &mut [f64], rng: &mut GymRng);
    /// Apply a checked action; returns `(reward, terminated)`.
    fn step(&self, state: &mut [f64], action: &Action) -> (f64, bool);
    /// The observation of a state.
    fn observe(&self, state: &[f64], obs: &mut [f32]);
    /// One line for `--render`.
    fn render(&self, state: &[f64]) -> String;
}

/// An environment made of a [`Model`]: the Gymnasium bookkeeping shared by the failure envs.
#[derive(Clone, Debug)]
pub struct PointEnv<M: Model> {
    model: M,
    spec: EnvSpec,
    state: [f64; MAX_STATE],
    rng: Option<GymRng>,
    started: bool,
}

impl<M: Model> PointEnv<M> {
    /// The env with no state yet: call `reset(Some(seed))` first.
    pub fn new(model: M) -> Self {
        let mut spec = M::spec();
        spec.id = model.id().into();
        Self { model, spec, state: [0.0; MAX_STATE], rng: None, started: false }
    }
    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }
}

impl<M: Model> Env for PointEnv<M> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        reseed(&mut self.rng, seed, self.model.id())?;
        let rng = self.rng.as_mut().expect("reseed leaves a generator");
        self.state = [0.0; MAX_STATE];
        self.model.reset(&mut self.state[..M::STATE_LEN], rng);
        self.started = true;
        self.model.observe(&self.state[..M::STATE_LEN], obs);
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        check_action(&self.spec, action)?;
        check_obs_buffer(&self.spec, obs)?;
        if !self.started {
            return Err(EnvError::NeedsReset {
                env: self.model.id().into(),
                what: "step() called before reset()",
            });
        }
        let (reward, terminated) = self.model.step(&mut self.state[..M::STATE_LEN], action);
        self.model.observe(&self.state[..M::STATE_LEN], obs);
        Ok(Step { reward, terminated, truncated: false })
    }
    fn render_text(&self) -> String {
        self.model.render(&self.state[..M::STATE_LEN])
    }
}

impl<M: Model> Simulator for PointEnv<M> {
    fn state(&self) -> &[f64] {
        &self.state[..M::STATE_LEN]
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            env_id: self.model.id().into(),
            state: self.state[..M::STATE_LEN].to_vec(),
            extra: vec![],
            rng: self.rng.clone(),
            elapsed_steps: 0,
            started: self.started,
        }
    }
    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        let id = self.model.id();
        let bad = |why: String| Err(EnvError::BadSnapshot { env: id.into(), why });
        if snapshot.env_id != id {
            return bad(format!("it was made by '{}'", snapshot.env_id));
        }
        if snapshot.state.len() != M::STATE_LEN || !snapshot.extra.is_empty() {
            return bad(format!("state has length {}, expected {}", snapshot.state.len(), M::STATE_LEN));
        }
        if snapshot.state.iter().any(|v| !v.is_finite()) {
            return bad("state is not finite".into());
        }
        self.state[..M::STATE_LEN].copy_from_slice(&snapshot.state);
        self.rng = snapshot.rng.clone();
        self.started = snapshot.started;
        Ok(())
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }
}

/// The registry entries (time limits applied).
pub(super) const ENTRIES: &[super::Registered] = &[
    super::Registered {
        id: obstacle::ID,
        description:
            "steer a point past an obstacle to a goal; the expert passes left or right at random (multimodal)",
        make: || {
            Box::new(TimeLimit::new(PointEnv::new(obstacle::Obstacle::coin()), obstacle::MAX_EPISODE_STEPS))
        },
    },
    super::Registered {
        id: obstacle::GAP_ID,
        description: "Obstacle2D with the side decided by the wider gap (a Markovian expert)",
        make: || {
            Box::new(TimeLimit::new(PointEnv::new(obstacle::Obstacle::gap()), obstacle::MAX_EPISODE_STEPS))
        },
    },
    super::Registered {
        id: multi_route::ID,
        description: "BeT's multi-route toy: three routes (0,0)->(20,20) with probabilities .3/.4/.3",
        make: || {
            Box::new(TimeLimit::new(PointEnv::new(multi_route::MultiRoute), multi_route::MAX_EPISODE_STEPS))
        },
    },
    super::Registered {
        id: cue::ID,
        description: "a cue shown only at the start says which of two goals is right (non-Markovian)",
        make: || Box::new(TimeLimit::new(PointEnv::new(cue::Cue), cue::MAX_EPISODE_STEPS)),
    },
];

/// The scripted expert's action for the state of one of these envs (`None` for other ids): it
/// reads the hidden choice in the state (side, route, cue). `rng` serves MultiRoute's action noise.
///
/// ```
/// use mimic::envs::{failure, make};
/// let mut env = make("Cue-v0").unwrap();
/// let mut obs = [0.0f32; 3];
/// env.reset(Some(0), &mut obs).unwrap();
/// let rng = &mut mimic::rng::split(0, "doc");
/// let a = failure::scripted_action("Cue-v0", env.state(), rng).unwrap();
/// assert_eq!(a.len(), 1);
/// assert!(failure::scripted_action("CartPole-v1", env.state(), rng).is_none());
/// ```
pub fn scripted_action(id: &str, state: &[f64], rng: &mut Rng) -> Option<ActionVec> {
    let base = id.split('+').next().unwrap_or(id);
    Some(match base {
        obstacle::ID | obstacle::GAP_ID => obstacle::expert(state),
        multi_route::ID => multi_route::expert(state, rng),
        cue::ID => cue::expert(state),
        _ => return None,
    })
}

fn clamp1(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}
