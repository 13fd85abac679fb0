//! `Obstacle2D-v0`: pass an obstacle on the left or the right (a multimodal expert).
//!
//! A point starts at `(0, y₀)`, `y₀ ~ U(−0.05, 0.05)`, and moves forward by [`SPEED`] = 0.25 per
//! step; the action `a ∈ [−1, 1]` steers it sideways, `y ← y + 0.25 a`. A disc of radius [`RADIUS`]
//! = 1 centred at `(5, o_y)` blocks the way; the goal line is `x = 10`. Observation `[x, y, o_y]`
//! (float32 of the float64 state). In `Obstacle2D-v0` the obstacle is dead ahead, `o_y = 0`, so
//! the two sides are exactly symmetric; in `Obstacle2DGap-v0` `o_y ~ U(−0.5, 0.5)`.
//!
//! The expert holds the centre line `y = 0` until [`SWERVE_X`] = 3.25, then steers at full lock to
//! the side `s` (`y* = o_y + 1.6 s`), holds it past the obstacle and returns to `y = 0` after
//! `x = 6.5`. **Which side:** in `Obstacle2D-v0` the env draws `s = ±1` 50/50 at reset from its
//! generator (`random() < 0.5` → left, `s = +1`); it is privileged state, not in the observation.
//! Once the point is clearly on one side (`|y − o_y| > 0.3` after the swerve point) the expert
//! keeps that side, so that it labels a learner's states sensibly. In `Obstacle2DGap-v0` the side
//! is the wider gap, `s = −sign(o_y)` (`+1` at 0): a deterministic function of the observation.
//!
//! The two sides are equally right and their average (steering 0) runs into the obstacle. The
//! expert swerves as late as full lock allows: from `x = 3.25` it is `1.0` to the side at
//! `x = 4.25`, where the disc needs `0.66`, so a learner that hesitates a step or two at `y = 0`
//! (as a mean of "left" and "right" does, until the feedback of its own drift tips it) is too late.
//! Why these two choices (issue 13): with the swerve at `x = 3` and `o_y ~ U(−0.3, 0.3)` the
//! MSE head escaped in 85% of its episodes (a random `o_y` lets 20 coin flips correlate
//! spuriously with it, and four spare steps let a slow drift get round), so it did not show the
//! averaging that the lecture's example is about.
//!
//! Rewards and ends (all `terminated`): a collision (the point inside the disc after a step) −1;
//! leaving `|y| ≤ 4` −1; the goal line `x ≥ 10` +1 when `|y| < 1`, else 0. Every other step 0.
//! Time limit [`MAX_EPISODE_STEPS`] = 60 (the goal takes 40 steps). The state
//! `[x, y, o_y, s, passed, collided]` records the side the point passed the obstacle on
//! (`passed = sign(y − o_y)` when `x` crosses 5, 0 before) and whether it collided:
//! [`passed_side`], [`collided`].

use super::{clamp1, Model};
use crate::env::seeding::GymRng;
use crate::env::{Action, ActionVec, EnvSpec, Space};

/// Registered id of the multimodal task (side drawn 50/50).
pub const ID: &str = "Obstacle2D-v0";
/// Registered id of the variant whose side is the wider gap.
pub const GAP_ID: &str = "Obstacle2DGap-v0";
/// Time limit.
pub const MAX_EPISODE_STEPS: usize = 60;
/// Forward motion per step.
pub const SPEED: f64 = 0.25;
/// Sideways motion per unit of steering.
pub const LATERAL: f64 = 0.25;
/// The obstacle's centre x.
pub const OBSTACLE_X: f64 = 5.0;
/// The obstacle's radius.
pub const RADIUS: f64 = 1.0;
/// The goal line.
pub const GOAL_X: f64 = 10.0;
/// Where the expert starts to swerve: the latest grid point (steps of 0.25) from which full lock
/// clears the disc with `o_y` up to ±0.5 on the wider side (module docs).
pub const SWERVE_X: f64 = 3.25;
/// The expert's clearance target `|y* − o_y|`.
pub const CLEARANCE: f64 = 1.6;

/// How the expert's side is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SideRule {
    /// 50/50 per episode from the env's generator.
    Coin,
    /// The wider gap, `−sign(o_y)`.
    Gap,
}

/// The Obstacle2D model.
#[derive(Clone, Debug)]
pub struct Obstacle {
    /// The side rule.
    pub rule: SideRule,
}

impl Obstacle {
    /// `Obstacle2D-v0`.
    pub fn coin() -> Self {
        Self { rule: SideRule::Coin }
    }
    /// `Obstacle2DGap-v0`.
    pub fn gap() -> Self {
        Self { rule: SideRule::Gap }
    }
}

/// Whether the episode's point hit the obstacle (from the env's state).
pub fn collided(state: &[f64]) -> bool {
    state.get(5).is_some_and(|&c| c > 0.5)
}

/// The side the point passed the obstacle on: `Some(1)` left (y above it), `Some(-1)` right,
/// `None` not (yet) passed.
pub fn passed_side(state: &[f64]) -> Option<i8> {
    match state.get(4) {
        Some(&p) if p > 0.5 => Some(1),
        Some(&p) if p < -0.5 => Some(-1),
        _ => None,
    }
}

/// The expert's steering for a state (module docs).
pub fn expert(state: &[f64]) -> ActionVec {
    let (x, y, oy, s) = (state[0], state[1], state[2], state[3]);
    let a = if x < SWERVE_X || x >= OBSTACLE_X + RADIUS + 0.5 {
        clamp1(-2.0 * y)
    } else {
        let side = if (y - oy).abs() > 0.3 { (y - oy).signum() } else { s };
        clamp1(4.0 * (oy + CLEARANCE * side - y))
    };
    ActionVec::from_slice(&[a as f32])
}

impl Model for Obstacle {
    fn id(&self) -> &'static str {
        match self.rule {
            SideRule::Coin => ID,
            SideRule::Gap => GAP_ID,
        }
    }
    const STATE_LEN: usize = 6;
    fn spec() -> EnvSpec {
        EnvSpec {
            id: ID.into(),
            observation_space: Space::flat_box(vec![-1.0, -5.0, -0.5], vec![11.0, 5.0, 0.5]),
            action_space: Space::flat_box(vec![-1.0], vec![1.0]),
            max_episode_steps: None,
            reward_threshold: None,
        }
    }
    fn reset(&self, state: &mut [f64], rng: &mut GymRng) {
        let y0 = rng.uniform(-0.05, 0.05);
        let (oy, side) = match self.rule {
            SideRule::Coin => (0.0, if rng.random() < 0.5 { 1.0 } else { -1.0 }),
            SideRule::Gap => {
                let oy = rng.uniform(-0.5, 0.5);
                (oy, if oy > 0.0 { -1.0 } else { 1.0 })
            }
        };
        state.copy_from_slice(&[0.0, y0, oy, side, 0.0, 0.0]);
    }
    fn step(&self, state: &mut [f64], action: &Action) -> (f64, bool) {
        let a = action.as_continuous().expect("checked: continuous")[0] as f64;
        let (x0, oy) = (state[0], state[2]);
        state[0] += SPEED;
        state[1] += LATERAL * a;
        let (x, y) = (state[0], state[1]);
        if x0 < OBSTACLE_X && x >= OBSTACLE_X {
            state[4] = (y - oy).signum();
        }
        if (x - OBSTACLE_X).powi(2) + (y - oy).powi(2) < RADIUS * RADIUS {
            state[5] = 1.0;
            return (-1.0, true);
        }
        if y.abs() > 4.0 {
            return (-1.0, true);
        }
        if x >= GOAL_X {
            return (if y.abs() < 1.0 { 1.0 } else { 0.0 }, true);
        }
        (0.0, false)
    }
    fn observe(&self, state: &[f64], obs: &mut [f32]) {
        obs[0] = state[0] as f32;
        obs[1] = state[1] as f32;
        obs[2] = state[2] as f32;
    }
    fn render(&self, state: &[f64]) -> String {
        format!(
            "x={:+.2} y={:+.2} obstacle y={:+.2}{}",
            state[0],
            state[1],
            state[2],
            if collided(state) { " COLLIDED" } else { "" }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Simulator;

    fn run(rule: SideRule, seed: u64, policy: impl Fn(&[f64]) -> f32) -> (f64, Vec<f64>) {
        let mut env = crate::env::TimeLimit::new(super::super::PointEnv::new(Obstacle { rule }), 60);
        let mut obs = [0.0f32; 3];
        use crate::env::Env;
        env.reset(Some(seed), &mut obs).unwrap();
        let mut ret = 0.0;
        loop {
            let a = policy(env.state());
            let s = env.step(&Action::continuous(&[a]), &mut obs).unwrap();
            ret += s.reward;
            if s.done() {
                return (ret, env.state().to_vec());
            }
        }
    }

    #[test]
    fn the_expert_passes_on_its_side_and_straight_ahead_collides() {
        let mut sides = [0usize; 2];
        for seed in 0..40 {
            let (ret, st) = run(SideRule::Coin, seed, |s| expert(s)[0]);
            assert_eq!(ret, 1.0, "seed {seed}: the expert reaches the goal");
            assert!(!collided(&st));
            let side = passed_side(&st).unwrap();
            assert_eq!(side as f64, st[3], "it passes on the side drawn");
            sides[(side > 0) as usize] += 1;
            // Steering 0 (the average of the two sides) runs into the obstacle.
            let (ret, st) = run(SideRule::Coin, seed, |_| 0.0);
            assert!(ret == -1.0 && collided(&st), "seed {seed}");
        }
        assert!(sides[0] >= 10 && sides[1] >= 10, "both sides drawn: {sides:?}");
        for seed in 0..20 {
            let (ret, st) = run(SideRule::Gap, seed, |s| expert(s)[0]);
            assert_eq!(ret, 1.0);
            assert_eq!(passed_side(&st).unwrap() as f64, if st[2] > 0.0 { -1.0 } else { 1.0 });
        }
    }
}
