//! Classic control, exact to Gymnasium 1.4.0 (`gymnasium/envs/classic_control/`).
//!
//! Five environments, each a port of Gymnasium's source with the same constants, the same order of
//! floating-point operations and the same draws from the same generator, so that
//! `reset(Some(seed))` followed by the same actions gives Gymnasium's observations:
//!
//! | id | struct | obs | actions | time limit | reward threshold |
//! | --- | --- | --- | --- | --- | --- |
//! | `CartPole-v1` | [`CartPole`] | 4 | Discrete(2) | 500 | 475 |
//! | `MountainCar-v0` | [`MountainCar`] | 2 | Discrete(3) | 200 | −110 |
//! | `MountainCarContinuous-v0` | [`MountainCarContinuous`] | 2 | Box(1) in [−1, 1] | 999 | 90 |
//! | `Acrobot-v1` | [`Acrobot`] | 6 | Discrete(3) | 500 | −100 |
//! | `Pendulum-v1` | [`Pendulum`] | 3 | Box(1) in [−2, 2] | 200 | none |
//!
//! Internal states are float64 as in Gymnasium; where Gymnasium (under NumPy 2's NEP 50 promotion
//! rules) computes in float32, so does the port (MountainCarContinuous, parts of Pendulum, the
//! float32-cast reset state of Acrobot); see `shared/reference/GYMNASIUM-PARITY.md` §2.
//! `x ** 2` on a NumPy scalar calls the C library's `pow`, which is not always `x * x` to the last
//! bit, so the ports call `pow` too ([`np_square`], [`np_square_f32`]).
//! The fixtures in `tests/fixtures/gymnasium/` (made by `scripts/gen_gym_fixtures.py` with
//! Gymnasium itself) check the ports step by step.
//!
//! [`heuristic`] gives a scripted controller for each id (see [`heuristics`]).

mod acrobot;
mod cartpole;
mod continuous_mountain_car;
pub mod heuristics;
mod mountain_car;
mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use continuous_mountain_car::MountainCarContinuous;
pub use mountain_car::MountainCar;
pub use pendulum::Pendulum;

use super::Registered;
use crate::env::{Action, EnvError, EnvSpec, Snapshot, TimeLimit};

/// Registry entries of the classic-control environments, with Gymnasium's `max_episode_steps`.
pub(super) const ENTRIES: &[Registered] = &[
    Registered {
        id: cartpole::ID,
        description: "balance a pole on a cart by pushing it left or right (Barto, Sutton & Anderson 1983)",
        make: || Box::new(TimeLimit::new(CartPole::new(), 500)),
    },
    Registered {
        id: mountain_car::ID,
        description: "drive an underpowered car up a hill by rocking it, 3 discrete pushes (Moore 1990)",
        make: || Box::new(TimeLimit::new(MountainCar::new(), 200)),
    },
    Registered {
        id: continuous_mountain_car::ID,
        description: "mountain car with a continuous force in [-1, 1] and an energy penalty",
        make: || Box::new(TimeLimit::new(MountainCarContinuous::new(), 999)),
    },
    Registered {
        id: acrobot::ID,
        description:
            "swing a two-link underactuated arm above a height with torque on the elbow (Sutton 1996)",
        make: || Box::new(TimeLimit::new(Acrobot::new(), 500)),
    },
    Registered {
        id: pendulum::ID,
        description: "swing up and hold an inverted pendulum with a bounded torque",
        make: || Box::new(TimeLimit::new(Pendulum::new(), 200)),
    },
];

/// The scripted controller for a classic-control env id, if there is one (see [`heuristics`]).
///
/// ```
/// assert!(mimic::envs::classic::heuristic("CartPole-v1").is_some());
/// assert!(mimic::envs::classic::heuristic("Nope-v0").is_none());
/// ```
pub fn heuristic(id: &str) -> Option<Box<dyn crate::env::Policy>> {
    use heuristics::*;
    Some(match id {
        cartpole::ID => Box::new(CartPoleHeuristic),
        mountain_car::ID => Box::new(MountainCarHeuristic),
        continuous_mountain_car::ID => Box::new(MountainCarContinuousHeuristic),
        acrobot::ID => Box::new(AcrobotHeuristic),
        pendulum::ID => Box::new(PendulumHeuristic),
        _ => return None,
    })
}

/// NumPy's `x ** 2` on a float64 scalar: the C library's `pow(x, 2.0)`.
///
/// `black_box` keeps the compiler from rewriting `pow(x, 2.0)` as `x * x`, which differs from
/// glibc's `pow` in the last bit for about one argument in a thousand.
#[inline]
pub fn np_square(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// NumPy's `x ** 2` on a float32 scalar: the C library's `powf(x, 2.0f)`.
#[inline]
pub fn np_square_f32(x: f32) -> f32 {
    x.powf(std::hint::black_box(2.0))
}

/// The single number of a one-dimensional continuous action, which may lie outside the bounds
/// (the env clips it, as Gymnasium does) but must not be NaN, discrete or of another length.
fn continuous_scalar(spec: &EnvSpec, action: &Action) -> Result<f32, EnvError> {
    match action {
        Action::Continuous(v) if v.len() == 1 && !v[0].is_nan() => Ok(v[0]),
        _ => Err(EnvError::InvalidAction {
            env: spec.id.clone(),
            action: action.clone(),
            space: spec.action_space.clone(),
        }),
    }
}

/// Reject a snapshot made by another env or with the wrong state / extra length.
fn check_snapshot(
    spec: &EnvSpec,
    snapshot: &Snapshot,
    state_len: usize,
    extra_len: usize,
) -> Result<(), EnvError> {
    let bad = |why: String| Err(EnvError::BadSnapshot { env: spec.id.clone(), why });
    if snapshot.env_id != spec.id {
        return bad(format!("it was made by '{}'", snapshot.env_id));
    }
    if snapshot.state.len() != state_len {
        return bad(format!("state has length {}, expected {state_len}", snapshot.state.len()));
    }
    if snapshot.extra.len() != extra_len {
        return bad(format!("extra has length {}, expected {extra_len}", snapshot.extra.len()));
    }
    Ok(())
}

/// The error for `step` before the first `reset`.
fn needs_reset(spec: &EnvSpec) -> EnvError {
    EnvError::NeedsReset { env: spec.id.clone(), what: "step() called before reset()" }
}

/// Place `value` in `[lo, hi]` on a track of `width` cells (for `render_text`).
fn track_cell(value: f64, lo: f64, hi: f64, width: usize) -> usize {
    let t = ((value - lo) / (hi - lo)).clamp(0.0, 1.0);
    ((t * (width - 1) as f64).round() as usize).min(width - 1)
}

#[cfg(test)]
mod tests {
    //! Behaviour common to the five envs: registry, seeding, snapshots, action checks.
    use super::*;
    use crate::env::{Env, Simulator, Step};
    use crate::envs::make;

    const IDS: [&str; 5] =
        ["CartPole-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Acrobot-v1", "Pendulum-v1"];

    /// A fixed, valid action sequence element for each env.
    fn action(id: &str, t: usize) -> Action {
        match id {
            "CartPole-v1" => Action::Discrete(t % 2),
            "MountainCar-v0" | "Acrobot-v1" => Action::Discrete((t / 7) % 3),
            "MountainCarContinuous-v0" => Action::continuous(&[((t as f32) * 0.37).sin()]),
            _ => Action::continuous(&[2.5 * ((t as f32) * 0.21).cos()]),
        }
    }

    fn rollout(env: &mut dyn Simulator, from: usize, n: usize) -> Vec<(Vec<f32>, Step)> {
        let dim = env.spec().observation_space.flat_dim();
        let mut obs = vec![0.0; dim];
        (from..from + n)
            .map(|t| {
                let s = env.step(&action(env.spec().id.as_str(), t), &mut obs).unwrap();
                (obs.clone(), s)
            })
            .collect()
    }

    #[test]
    fn registry_limits_and_thresholds_match_gymnasium() {
        let want =
            [(500, Some(475.0)), (200, Some(-110.0)), (999, Some(90.0)), (500, Some(-100.0)), (200, None)];
        for (id, (steps, thr)) in IDS.iter().zip(want) {
            let env = make(id).unwrap();
            assert_eq!(env.spec().id, *id);
            assert_eq!(env.spec().max_episode_steps, Some(steps), "{id}");
            assert_eq!(env.spec().reward_threshold, thr, "{id}");
        }
    }

    #[test]
    fn same_seed_same_trajectory_and_snapshot_replays_future() {
        for id in IDS {
            let mut a = make(id).unwrap();
            let mut b = make(id).unwrap();
            let dim = a.spec().observation_space.flat_dim();
            let (mut oa, mut ob) = (vec![0.0; dim], vec![0.0; dim]);
            a.reset(Some(7), &mut oa).unwrap();
            b.reset(Some(7), &mut ob).unwrap();
            assert_eq!(oa, ob, "{id}");
            assert!(a.spec().observation_space.contains_obs(&oa), "{id}: {oa:?}");
            assert_eq!(rollout(&mut *a, 0, 40), rollout(&mut *b, 0, 40), "{id}");

            // snapshot, run on, restore: the same future, including the state and the rng
            let snap = a.snapshot();
            let state = a.state().to_vec();
            let future = rollout(&mut *a, 40, 60);
            a.restore(&snap).unwrap();
            assert_eq!(a.state(), &state[..], "{id}");
            assert_eq!(rollout(&mut *a, 40, 60), future, "{id}");
            // and a clone continues identically too
            a.restore(&snap).unwrap();
            let mut c = a.clone();
            assert_eq!(rollout(&mut *c, 40, 60), future, "{id}");

            // reset(None) continues the generator: both envs agree
            a.reset(None, &mut oa).unwrap();
            b.reset(None, &mut ob).unwrap();
            assert_eq!(oa, ob, "{id}");
        }
    }

    #[test]
    fn different_seeds_differ() {
        for id in IDS {
            let mut a = make(id).unwrap();
            let dim = a.spec().observation_space.flat_dim();
            let (mut o1, mut o2) = (vec![0.0; dim], vec![0.0; dim]);
            a.reset(Some(1), &mut o1).unwrap();
            a.reset(Some(2), &mut o2).unwrap();
            assert_ne!(o1, o2, "{id}");
        }
    }

    #[test]
    fn bad_snapshots_are_rejected() {
        let mut cp = make("CartPole-v1").unwrap();
        let mut mc = make("MountainCar-v0").unwrap();
        let mut o4 = [0.0; 4];
        let mut o2 = [0.0; 2];
        cp.reset(Some(0), &mut o4).unwrap();
        mc.reset(Some(0), &mut o2).unwrap();
        let err = cp.restore(&mc.snapshot()).unwrap_err();
        assert!(matches!(err, EnvError::BadSnapshot { .. }), "{err}");
        let mut s = cp.snapshot();
        s.state.push(0.0);
        assert!(matches!(cp.restore(&s), Err(EnvError::BadSnapshot { .. })));
        let mut s = cp.snapshot();
        s.extra.clear();
        assert!(matches!(cp.restore(&s), Err(EnvError::BadSnapshot { .. })));
    }

    #[test]
    fn invalid_actions_are_errors() {
        let bad: [(&str, Vec<Action>); 5] = [
            ("CartPole-v1", vec![Action::Discrete(2), Action::continuous(&[0.0])]),
            ("MountainCar-v0", vec![Action::Discrete(3), Action::continuous(&[1.0])]),
            (
                "MountainCarContinuous-v0",
                vec![
                    Action::Discrete(0),
                    Action::continuous(&[f32::NAN]),
                    Action::continuous(&[0.1, 0.2]),
                    Action::continuous(&[]),
                ],
            ),
            ("Acrobot-v1", vec![Action::Discrete(3), Action::Discrete(usize::MAX)]),
            (
                "Pendulum-v1",
                vec![Action::Discrete(1), Action::continuous(&[f32::NAN]), Action::continuous(&[1.0, 1.0])],
            ),
        ];
        for (id, actions) in bad {
            let mut env = make(id).unwrap();
            let mut obs = vec![0.0; env.spec().observation_space.flat_dim()];
            env.reset(Some(3), &mut obs).unwrap();
            let before = env.state().to_vec();
            for a in actions {
                let err = env.step(&a, &mut obs).unwrap_err();
                assert!(matches!(err, EnvError::InvalidAction { .. }), "{id}: {err}");
            }
            assert_eq!(env.state(), &before[..], "{id}: a rejected action must not move the state");
        }
    }

    #[test]
    fn out_of_bounds_continuous_actions_are_clipped() {
        for (id, hi) in [("MountainCarContinuous-v0", 1.0f32), ("Pendulum-v1", 2.0)] {
            let mut a = make(id).unwrap();
            let mut b = make(id).unwrap();
            let mut oa = vec![0.0; a.spec().observation_space.flat_dim()];
            let mut ob = oa.clone();
            a.reset(Some(5), &mut oa).unwrap();
            b.reset(Some(5), &mut ob).unwrap();
            for _ in 0..5 {
                a.step(&Action::continuous(&[f32::INFINITY]), &mut oa).unwrap();
                b.step(&Action::continuous(&[hi]), &mut ob).unwrap();
            }
            assert_eq!(oa, ob, "{id}");
        }
    }

    #[test]
    fn misuse_is_an_error_not_a_panic() {
        for id in IDS {
            let mut env = make(id).unwrap();
            let dim = env.spec().observation_space.flat_dim();
            let mut obs = vec![0.0; dim];
            assert!(matches!(env.reset(None, &mut obs), Err(EnvError::NeedsReset { .. })), "{id}");
            let a = action(id, 0);
            assert!(matches!(env.step(&a, &mut obs), Err(EnvError::NeedsReset { .. })), "{id}");
            let mut short = vec![0.0; dim - 1];
            assert!(matches!(env.reset(Some(0), &mut short), Err(EnvError::ObsBuffer { .. })), "{id}");
            env.reset(Some(0), &mut obs).unwrap();
            assert!(matches!(env.step(&a, &mut short), Err(EnvError::ObsBuffer { .. })), "{id}");
            assert!(!env.render_text().is_empty(), "{id}");
        }
        // The bare envs refuse to step before reset as well (no TimeLimit in front).
        let mut cp = CartPole::new();
        assert!(matches!(cp.step(&Action::Discrete(0), &mut [0.0; 4]), Err(EnvError::NeedsReset { .. })));
    }
}
