//! Scripted controllers for the classic-control envs: experts for imitation and baselines.
//!
//! Each is a deterministic [`Policy`] that reads only the observation (never the simulator state),
//! so a learner that sees the same observations can in principle imitate it. The control laws
//! are textbook ones: linear state feedback for CartPole, energy pumping for the mountain cars
//! and the Acrobot (push so that the actuator's power, force × velocity, is positive), energy
//! shaping plus a PD balance for the Pendulum (Åström & Furuta 2000, "Swinging up a pendulum by
//! energy control"). Their measured returns are asserted in the tests below (20 seeded episodes
//! each on the registered, time-limited envs).

use crate::env::Action;
use crate::env::Policy;
use crate::rng::Rng;

/// CartPole-v1: linear state feedback, push right when `x + 1.5ẋ + 18θ + 3θ̇ > 0`.
///
/// The gains have the signs and rough ratios of an LQR gain for the linearised cart-pole: the
/// pole terms (θ, θ̇) catch the fall, the smaller cart terms (x, ẋ) drift the cart back to the
/// centre (pushing *towards* the side the cart is on first tilts the pole back inward). Reaches
/// the 500-step limit on every one of seeds 0..20.
#[derive(Clone, Copy, Debug, Default)]
pub struct CartPoleHeuristic;

impl Policy for CartPoleHeuristic {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        let (x, x_dot, theta, theta_dot) = (obs[0], obs[1], obs[2], obs[3]);
        let s = x + 1.5 * x_dot + 18.0 * theta + 3.0 * theta_dot;
        Action::Discrete(usize::from(s > 0.0))
    }
    fn name(&self) -> String {
        "heuristic:CartPole-v1".into()
    }
}

/// MountainCar-v0: energy pumping, push right (2) when the velocity is ≥ 0, else left (0).
///
/// Pushing along the velocity makes the engine's power positive, so the car's mechanical energy
/// `½v² + g·sin(3p)/3` grows every step until it clears the right hill. Mean return over seeds
/// 0..20 is −120.15 (worst −124); the env's threshold is −110.
#[derive(Clone, Copy, Debug, Default)]
pub struct MountainCarHeuristic;

impl Policy for MountainCarHeuristic {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        Action::Discrete(if obs[1] >= 0.0 { 2 } else { 0 })
    }
    fn name(&self) -> String {
        "heuristic:MountainCar-v0".into()
    }
}

/// MountainCarContinuous-v0: energy pumping with a gentle force, `a = 0.3·sign(v)` (+0.3 at v = 0).
///
/// The same law as [`MountainCarHeuristic`]; the reward charges `0.1·a²` per step, and without
/// friction a small force still pumps enough energy, only over more swings, so a force of 0.3
/// costs far less than full throttle: mean return over seeds 0..20 is 97.69 (threshold 90;
/// full force gives ≈ 92).
#[derive(Clone, Copy, Debug, Default)]
pub struct MountainCarContinuousHeuristic;

/// The force magnitude of [`MountainCarContinuousHeuristic`].
const MCC_FORCE: f32 = 0.3;

impl Policy for MountainCarContinuousHeuristic {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        Action::continuous(&[if obs[1] >= 0.0 { MCC_FORCE } else { -MCC_FORCE }])
    }
    fn name(&self) -> String {
        "heuristic:MountainCarContinuous-v0".into()
    }
}

/// Acrobot-v1: energy pumping at the elbow, torque +1 when `θ̇₂ ≥ 0`, else −1.
///
/// The elbow motor's power is `τ·θ̇₂`, so choosing `τ = sign(θ̇₂)` puts in as much energy per step
/// as the ±1 torque allows; the swing grows until the tip clears the line. Mean return over
/// seeds 0..20 is −77.9 (worst −121; every episode ends before the 500-step limit); the env's
/// threshold is −100.
#[derive(Clone, Copy, Debug, Default)]
pub struct AcrobotHeuristic;

impl Policy for AcrobotHeuristic {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        Action::Discrete(if obs[5] >= 0.0 { 2 } else { 0 })
    }
    fn name(&self) -> String {
        "heuristic:Acrobot-v1".into()
    }
}

/// Pendulum-v1: energy-shaping swing-up, then a PD balance near the top.
///
/// With θ = atan2(sin θ, cos θ) (0 upright) the dynamics are `θ̈ = 15 sin θ + 3u`, whose energy
/// `E = ½θ̇² + 15 cos θ` is 15 at rest upright. Far from the top (cos θ ≤ 0.9) the controller
/// shapes the energy, `u = clip((15 − E)·θ̇, −2, 2)` (dE/dt = 3uθ̇: pumps while E < 15, brakes
/// above), with a push of +2 when θ̇ = 0 below the target energy (at rest at the bottom the law
/// would otherwise never start). Near the top (cos θ > 0.9) a PD law balances:
/// `u = clip(−(15θ + 4θ̇), −2, 2)`. Mean return over seeds 0..20 is −137.7 (the first
/// swing costs most of it); Gymnasium gives Pendulum no threshold.
#[derive(Clone, Copy, Debug, Default)]
pub struct PendulumHeuristic;

impl Policy for PendulumHeuristic {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        let (c, s, w) = (obs[0] as f64, obs[1] as f64, obs[2] as f64);
        let theta = s.atan2(c);
        let u = if c > 0.9 {
            -(15.0 * theta + 4.0 * w)
        } else {
            let energy = 0.5 * w * w + 15.0 * c;
            if w == 0.0 && energy < 15.0 {
                2.0
            } else {
                (15.0 - energy) * w
            }
        };
        Action::continuous(&[u.clamp(-2.0, 2.0) as f32])
    }
    fn name(&self) -> String {
        "heuristic:Pendulum-v1".into()
    }
}

#[cfg(test)]
mod tests {
    use crate::env::{Env, Simulator};
    use crate::envs::{heuristic, make};

    /// Returns of the registered (time-limited) env under its heuristic, seeds `0..n`.
    fn returns(id: &str, n: u64) -> Vec<f64> {
        let mut env: Box<dyn Simulator> = make(id).unwrap();
        let mut pi = heuristic(id).unwrap();
        let mut rng = crate::rng::split(0, "unused");
        let mut obs = vec![0.0; env.spec().observation_space.flat_dim()];
        (0..n)
            .map(|seed| {
                env.reset(Some(seed), &mut obs).unwrap();
                pi.reset();
                let mut ret = 0.0;
                loop {
                    let a = pi.act(&obs, &mut rng);
                    let s = env.step(&a, &mut obs).unwrap();
                    ret += s.reward;
                    if s.done() {
                        break ret;
                    }
                }
            })
            .collect()
    }

    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    // Thresholds: the task's targets (CartPole all 500; MountainCar better than −130;
    // MountainCarContinuous above Gymnasium's 90; Acrobot above Gymnasium's −100; Pendulum above
    // −200), over seeds 0..20. The controllers are deterministic, so these are exact replays.

    #[test]
    fn cartpole_heuristic_always_reaches_the_limit() {
        let r = returns("CartPole-v1", 20);
        assert!(r.iter().all(|&x| x == 500.0), "{r:?}");
    }

    #[test]
    fn mountain_car_heuristic_reaches_the_goal() {
        let r = returns("MountainCar-v0", 20);
        assert!(r.iter().all(|&x| x > -200.0), "some episode timed out: {r:?}");
        assert!(mean(&r) > -130.0, "mean {}", mean(&r));
    }

    #[test]
    fn mountain_car_continuous_heuristic_beats_the_threshold() {
        let r = returns("MountainCarContinuous-v0", 20);
        assert!(mean(&r) > 90.0, "mean {} {r:?}", mean(&r));
    }

    #[test]
    fn acrobot_heuristic_beats_the_threshold() {
        let r = returns("Acrobot-v1", 20);
        assert!(r.iter().all(|&x| x > -500.0), "some episode timed out: {r:?}");
        assert!(mean(&r) > -100.0, "mean {}", mean(&r));
    }

    #[test]
    fn pendulum_heuristic_swings_up_and_balances() {
        let r = returns("Pendulum-v1", 20);
        assert!(mean(&r) > -200.0, "mean {} {r:?}", mean(&r));
    }
}
