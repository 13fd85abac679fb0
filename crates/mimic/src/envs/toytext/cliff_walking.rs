//! CliffWalking, exactly as Gymnasium 1.x `toy_text/cliffwalking.py` builds it.
//!
//! Sutton & Barto (2018), Example 6.6: a 4x12 grid, start at `(3, 0)` (state 36), goal at
//! `(3, 11)` (state 47), cliff along `(3, 1..=10)`. Actions UP = 0, RIGHT = 1, DOWN = 2, LEFT = 3;
//! moves are clipped to the grid. Every step gives −1 and stepping onto the goal terminates;
//! stepping into the cliff gives −100 and sends the agent back to the start (not terminal).
//! When slippery, action `m` moves in directions `(m − 1) mod 4`, `m`, `(m + 1) mod 4` with
//! probability 1/3 each. As in Gymnasium, all 48 cells are states (the cliff cells and the goal
//! keep ordinary move transitions, never used: the cliff is never entered and the goal ends the
//! episode), and there is no time limit.

use super::{forward_tabular_env, TabularEnv};
use crate::env::tabular::{GridLayout, Outcome, TabularMdp};

const ROWS: usize = 4;
const COLS: usize = 12;
/// `POSITION_MAPPING`: UP, RIGHT, DOWN, LEFT as (d_row, d_col).
const DELTAS: [(isize, isize); 4] = [(-1, 0), (0, 1), (1, 0), (0, -1)];

/// The CliffWalking environment (see the module docs).
#[derive(Clone, Debug)]
pub struct CliffWalking(TabularEnv);

forward_tabular_env!(CliffWalking);

impl CliffWalking {
    /// Index of the start state `(3, 0)`.
    pub const START: usize = 36;
    /// Index of the goal state `(3, 11)`.
    pub const GOAL: usize = 47;

    /// `CliffWalkingEnv(is_slippery=is_slippery)`, with id `CliffWalking-v1`
    /// (`CliffWalkingSlippery-v1` when slippery).
    ///
    /// ```
    /// # use mimic::envs::toytext::CliffWalking;
    /// let env = CliffWalking::new(false);
    /// // stepping right from the start falls off the cliff: back to start, −100
    /// let o = env.mdp().outcomes(CliffWalking::START, 1);
    /// assert_eq!((o[0].next_state, o[0].reward, o[0].terminated), (36, -100.0, false));
    /// ```
    pub fn new(is_slippery: bool) -> Self {
        let id = if is_slippery { "CliffWalkingSlippery-v1" } else { "CliffWalking-v1" };
        Self(TabularEnv::new(id, model(is_slippery)))
    }
}

fn is_cliff(r: usize, c: usize) -> bool {
    r == 3 && (1..COLS - 1).contains(&c)
}

/// Gymnasium's `_calculate_transition_prob` for every state and move.
fn model(is_slippery: bool) -> TabularMdp {
    let mut p = Vec::with_capacity(ROWS * COLS);
    for s in 0..ROWS * COLS {
        let (r, c) = (s / COLS, s % COLS);
        let mut per_action = Vec::with_capacity(4);
        for m in 0..4 {
            let moves: Vec<usize> = if is_slippery { vec![(m + 3) % 4, m, (m + 1) % 4] } else { vec![m] };
            let prob = 1.0 / moves.len() as f64;
            let list = moves
                .into_iter()
                .map(|d| {
                    let (dr, dc) = DELTAS[d];
                    let nr = (r as isize + dr).clamp(0, ROWS as isize - 1) as usize;
                    let nc = (c as isize + dc).clamp(0, COLS as isize - 1) as usize;
                    if is_cliff(nr, nc) {
                        Outcome::new(prob, CliffWalking::START, -100.0, false)
                    } else {
                        let ns = nr * COLS + nc;
                        Outcome::new(prob, ns, -1.0, ns == CliffWalking::GOAL)
                    }
                })
                .collect();
            per_action.push(list);
        }
        p.push(per_action);
    }
    let mut initial = vec![0.0; ROWS * COLS];
    initial[CliffWalking::START] = 1.0;
    let cells = (0..ROWS * COLS)
        .map(|s| match s {
            CliffWalking::START => 'S',
            CliffWalking::GOAL => 'G',
            _ if is_cliff(s / COLS, s % COLS) => 'C',
            _ => '.',
        })
        .collect();
    let layout = GridLayout::new(ROWS, COLS, cells, vec!['↑', '→', '↓', '←']).expect("4x12 layout");
    TabularMdp::new(4, p, initial)
        .expect("CliffWalking's model is valid")
        .with_layout(layout)
        .expect("layout fits")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Action, Env};

    #[test]
    fn shortest_path_is_13_steps() {
        let mut env = CliffWalking::new(false);
        let mut obs = [0.0f32];
        env.reset(Some(0), &mut obs).unwrap();
        assert_eq!(obs[0], 36.0);
        let mut ret = 0.0;
        let plan = [0usize].into_iter().chain(std::iter::repeat_n(1, 11)).chain([2]);
        let mut last = None;
        for a in plan {
            let st = env.step(&Action::Discrete(a), &mut obs).unwrap();
            ret += st.reward;
            last = Some(st);
        }
        assert_eq!(ret, -13.0);
        assert!(last.unwrap().terminated);
        assert_eq!(obs[0], 47.0);
    }
}
