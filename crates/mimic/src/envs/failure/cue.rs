//! `Cue-v0`: a cue seen only at the start decides which of two goals is right (a non-Markovian
//! expert for a Markovian learner).
//!
//! A point starts at `(0, 0)` and moves forward by 0.25 per step; the action `a ∈ [−1, 1]` steers
//! it sideways, `y ← y + 0.25 a`. At reset the env draws the cue `c = ±1` 50/50 from its generator
//! (`random() < 0.5` → `+1`). The observation is `[x, y, cue]`, where `cue = c` in the first
//! observation only and 0 in every later one. Two goals lie on the line `x = 5`, at `y = ±2`; the
//! right one is `y = 2c`.
//!
//! The expert (who knows `c`: privileged state) holds `y = 0` for the first [`TURN_STEP`] = 4
//! steps and then steers to `y = 2c`, `a = clamp(2 (2c − y))`. At its turn the cue has left the
//! observation, so a learner that sees one observation cannot tell the two labels apart; a frame
//! stack of `k ≥ TURN_STEP + 1` observations still shows it ([`super::FrameStack`]).
//!
//! End (`terminated`) on reaching `x ≥ 5` (20 steps): reward +1 within 1 of the right goal, −1
//! within 1 of the wrong one, 0 in between. Time limit [`MAX_EPISODE_STEPS`] = 30. State
//! `[x, y, c, t]`.

use super::{clamp1, Model};
use crate::env::seeding::GymRng;
use crate::env::{Action, ActionVec, EnvSpec, Space};

/// Registered id.
pub const ID: &str = "Cue-v0";
/// Time limit.
pub const MAX_EPISODE_STEPS: usize = 30;
/// The expert turns at this step (the cue was seen at step 0).
pub const TURN_STEP: usize = 4;

/// The Cue model.
#[derive(Clone, Debug)]
pub struct Cue;

/// The expert's steering (module docs).
pub fn expert(state: &[f64]) -> ActionVec {
    let (y, c, t) = (state[1], state[2], state[3]);
    let a = if (t as usize) < TURN_STEP { clamp1(-2.0 * y) } else { clamp1(2.0 * (2.0 * c - y)) };
    ActionVec::from_slice(&[a as f32])
}

impl Model for Cue {
    fn id(&self) -> &'static str {
        ID
    }
    const STATE_LEN: usize = 4;
    fn spec() -> EnvSpec {
        EnvSpec {
            id: ID.into(),
            observation_space: Space::flat_box(vec![-1.0, -6.0, -1.0], vec![6.0, 6.0, 1.0]),
            action_space: Space::flat_box(vec![-1.0], vec![1.0]),
            max_episode_steps: None,
            reward_threshold: None,
        }
    }
    fn reset(&self, state: &mut [f64], rng: &mut GymRng) {
        let c = if rng.random() < 0.5 { 1.0 } else { -1.0 };
        state.copy_from_slice(&[0.0, 0.0, c, 0.0]);
    }
    fn step(&self, state: &mut [f64], action: &Action) -> (f64, bool) {
        let a = action.as_continuous().expect("checked: continuous")[0] as f64;
        state[0] += 0.25;
        state[1] += 0.25 * a;
        state[3] += 1.0;
        let (x, y, c) = (state[0], state[1], state[2]);
        if x >= 5.0 {
            let r = if (y - 2.0 * c).abs() < 1.0 {
                1.0
            } else if (y + 2.0 * c).abs() < 1.0 {
                -1.0
            } else {
                0.0
            };
            return (r, true);
        }
        (0.0, false)
    }
    fn observe(&self, state: &[f64], obs: &mut [f32]) {
        obs[0] = state[0] as f32;
        obs[1] = state[1] as f32;
        obs[2] = if state[3] == 0.0 { state[2] as f32 } else { 0.0 };
    }
    fn render(&self, state: &[f64]) -> String {
        format!("x={:+.2} y={:+.2} t={}", state[0], state[1], state[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, Simulator};

    #[test]
    fn the_cue_shows_once_and_the_expert_reaches_the_right_goal() {
        let mut env = crate::envs::make(ID).unwrap();
        let mut obs = [0.0f32; 3];
        for seed in 0..20 {
            env.reset(Some(seed), &mut obs).unwrap();
            let c = env.state()[2];
            assert_eq!(obs[2] as f64, c);
            let mut ret = 0.0;
            let mut t = 0;
            loop {
                // Before the turn the expert's action does not depend on the cue.
                let a = expert(env.state());
                if t < TURN_STEP {
                    assert_eq!(a[0], 0.0);
                }
                let s = env.step(&Action::Continuous(a), &mut obs).unwrap();
                assert_eq!(obs[2], 0.0);
                ret += s.reward;
                t += 1;
                if s.done() {
                    break;
                }
            }
            assert_eq!(ret, 1.0, "seed {seed}");
        }
    }
}
