//! `MultiRoute-v0`: BeT's multi-route toy (Shafiullah et al. 2022): from `(0, 0)` to `(20, 20)`
//! by one of three routes, taken with probabilities 0.3 / 0.4 / 0.3.
//!
//! The point moves by the action, `p ← p + a`, `a ∈ [−1, 1]²`. At reset the env draws the route
//! from its generator (`u = random()`: route 0 if `u < 0.3`, route 1 if `u < 0.7`, else route 2);
//! it is privileged state. Route 0 goes right along `y = 0` to `(20, 0)` and then up; route 1
//! goes along the diagonal; route 2 goes up to `(0, 20)` and then right. The expert heads for
//! the route's corner (route 0 until `x ≥ 19`, route 2 until `y ≥ 19`) and then for the goal,
//! each coordinate of its step at most 1, plus Gaussian noise of standard deviation
//! [`NOISE`] = 0.25 on each coordinate (BeT's noise; drawn from the expert's generator), clipped
//! to `[−1, 1]`. Observation `[x, y]`.
//!
//! Ends (`terminated`): within distance 1 of the goal, reward +1; leaving `[−5, 25]²`, reward 0.
//! Every other step 0. Time limit [`MAX_EPISODE_STEPS`] = 80 (route 0 and 2 take 40 steps, route
//! 1 takes 20). The state `[x, y, route, max(x − y), max(y − x)]` records the route actually
//! taken: [`route_taken`] (0 when the point got 8 or more to the right of the diagonal, 2 when 8
//! or more above it, else 1).

use rand_distr::{Distribution, StandardNormal};

use super::{clamp1, Model};
use crate::env::seeding::GymRng;
use crate::env::{Action, ActionVec, EnvSpec, Space};
use crate::rng::Rng;

/// Registered id.
pub const ID: &str = "MultiRoute-v0";
/// Time limit.
pub const MAX_EPISODE_STEPS: usize = 80;
/// The expert's action noise (standard deviation, per coordinate).
pub const NOISE: f64 = 0.25;
/// The routes' probabilities.
pub const ROUTE_PROBS: [f64; 3] = [0.3, 0.4, 0.3];
const GOAL: [f64; 2] = [20.0, 20.0];

/// The MultiRoute model.
#[derive(Clone, Debug)]
pub struct MultiRoute;

/// The route a state's episode has taken so far (module docs).
pub fn route_taken(state: &[f64]) -> usize {
    if state[3] >= 8.0 {
        0
    } else if state[4] >= 8.0 {
        2
    } else {
        1
    }
}

/// The expert's noiseless step towards its route's next waypoint.
pub fn expert_mean(state: &[f64]) -> [f64; 2] {
    let (x, y, r) = (state[0], state[1], state[2] as usize);
    let target = match r {
        0 if x < 19.0 => [20.0, 0.0],
        2 if y < 19.0 => [0.0, 20.0],
        _ => GOAL,
    };
    let d = [target[0] - x, target[1] - y];
    let m = d[0].abs().max(d[1].abs()).max(1.0);
    [d[0] / m, d[1] / m]
}

/// The expert's noisy action (module docs).
pub fn expert(state: &[f64], rng: &mut Rng) -> ActionVec {
    let m = expert_mean(state);
    let mut a = ActionVec::new();
    for v in m {
        let e: f64 = StandardNormal.sample(rng);
        a.push(clamp1(v + NOISE * e) as f32);
    }
    a
}

impl Model for MultiRoute {
    fn id(&self) -> &'static str {
        ID
    }
    const STATE_LEN: usize = 5;
    fn spec() -> EnvSpec {
        EnvSpec {
            id: ID.into(),
            observation_space: Space::flat_box(vec![-6.0; 2], vec![26.0; 2]),
            action_space: Space::flat_box(vec![-1.0; 2], vec![1.0; 2]),
            max_episode_steps: None,
            reward_threshold: None,
        }
    }
    fn reset(&self, state: &mut [f64], rng: &mut GymRng) {
        let u = rng.random();
        let route = if u < ROUTE_PROBS[0] {
            0.0
        } else if u < ROUTE_PROBS[0] + ROUTE_PROBS[1] {
            1.0
        } else {
            2.0
        };
        state.copy_from_slice(&[0.0, 0.0, route, 0.0, 0.0]);
    }
    fn step(&self, state: &mut [f64], action: &Action) -> (f64, bool) {
        let a = action.as_continuous().expect("checked: continuous");
        state[0] += a[0] as f64;
        state[1] += a[1] as f64;
        let (x, y) = (state[0], state[1]);
        state[3] = state[3].max(x - y);
        state[4] = state[4].max(y - x);
        if (x - GOAL[0]).hypot(y - GOAL[1]) < 1.0 {
            return (1.0, true);
        }
        if !(-5.0..=25.0).contains(&x) || !(-5.0..=25.0).contains(&y) {
            return (0.0, true);
        }
        (0.0, false)
    }
    fn observe(&self, state: &[f64], obs: &mut [f32]) {
        obs[0] = state[0] as f32;
        obs[1] = state[1] as f32;
    }
    fn render(&self, state: &[f64]) -> String {
        format!("x={:+.2} y={:+.2} route so far {}", state[0], state[1], route_taken(state))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, Simulator};

    #[test]
    fn the_expert_takes_the_three_routes_with_their_probabilities() {
        let mut env = crate::envs::make(ID).unwrap();
        let mut obs = [0.0f32; 2];
        let rng = &mut crate::rng::split(0, "test");
        let mut counts = [0usize; 3];
        let n = 1000;
        for seed in 0..n {
            env.reset(Some(seed), &mut obs).unwrap();
            let drawn = env.state()[2] as usize;
            loop {
                let a = expert(env.state(), rng);
                let s = env.step(&Action::Continuous(a), &mut obs).unwrap();
                if s.done() {
                    assert_eq!(s.reward, 1.0, "seed {seed}: the expert reaches the goal");
                    break;
                }
            }
            assert_eq!(route_taken(env.state()), drawn, "seed {seed}");
            counts[drawn] += 1;
        }
        // Binomial standard deviation at n = 1000 is ≤ 0.016: 4σ bands.
        for (c, p) in counts.iter().zip(ROUTE_PROBS) {
            assert!((*c as f64 / n as f64 - p).abs() < 0.065, "{counts:?}");
        }
    }
}
