//! A configurable grid world: map text, slip probability and step cost.
//!
//! The map is text, one line per row (surrounding whitespace and blank lines ignored), with
//! cells `S` start (exactly one), `G` goal, `H` hole, `#` wall and `.` free. State
//! `row * cols + col` for every cell, walls included (they are never entered). Actions, as in
//! FrozenLake: LEFT = 0, DOWN = 1, RIGHT = 2, UP = 3.
//!
//! Dynamics of action `a` from a free or start cell: with probability `1 − slip_prob` the agent
//! moves in direction `a`; with probability `slip_prob` it moves in one of the three *other*
//! directions, chosen uniformly (`slip_prob / 3` each). A move into a wall or off the grid leaves
//! it where it is. The outcome list is `[intended, then the other three directions in action
//! order]`, leaving out outcomes of probability zero (so `slip_prob = 0` gives one outcome).
//!
//! Reward of every step: `−step_cost`, plus 1 when the step enters `G`. Entering `G` or `H`
//! terminates. From `G`, `H` (and walls) every action gives `(1.0, s, 0, terminated)`, as
//! FrozenLake's terminal states.

use super::{forward_tabular_env, TabularEnv};
use crate::env::tabular::{GridLayout, Outcome, TabularError, TabularMdp};

/// (d_row, d_col) of LEFT, DOWN, RIGHT, UP.
const DELTAS: [(isize, isize); 4] = [(0, -1), (1, 0), (0, 1), (-1, 0)];

/// The grid world (see the module docs).
#[derive(Clone, Debug)]
pub struct GridWorld(TabularEnv);

forward_tabular_env!(GridWorld);

impl GridWorld {
    /// The map of `GridWorld-v0`: a 5x7 maze whose short way to the goal passes a hole.
    pub const DEFAULT_MAP: &'static str = "\
S..#...
.#.#.#.
.#...#.
...#H..
.#...#G";
    /// `GridWorld-v0`'s slip probability.
    pub const DEFAULT_SLIP: f64 = 0.1;
    /// `GridWorld-v0`'s step cost.
    pub const DEFAULT_STEP_COST: f64 = 0.01;

    /// Build from map text (see the module docs); `slip_prob` in `[0, 1]`, `step_cost` finite.
    ///
    /// ```
    /// # use mimic::envs::toytext::GridWorld;
    /// let env = GridWorld::from_text("S.G", 0.0, 0.1).unwrap();
    /// let o = env.mdp().outcomes(1, 2); // RIGHT from the middle enters the goal
    /// assert_eq!((o[0].next_state, o[0].reward, o[0].terminated), (2, 0.9, true));
    /// let err = GridWorld::from_text("S.\n.x", 0.0, 0.0).unwrap_err().to_string();
    /// assert!(err.contains("row 1, column 1"));
    /// ```
    pub fn from_text(map: &str, slip_prob: f64, step_cost: f64) -> Result<Self, TabularError> {
        let mdp = model(map, slip_prob, step_cost)?;
        Ok(Self(TabularEnv::new("GridWorld-v0", mdp)))
    }

    /// `GridWorld-v0`'s environment (without the time limit).
    pub fn default_map() -> Self {
        Self::from_text(Self::DEFAULT_MAP, Self::DEFAULT_SLIP, Self::DEFAULT_STEP_COST)
            .expect("the default map is valid")
    }
}

fn parse(map: &str) -> Result<Vec<Vec<char>>, TabularError> {
    let bad = |what: String| TabularError::BadMap { what };
    let rows: Vec<Vec<char>> =
        map.lines().map(str::trim).filter(|l| !l.is_empty()).map(|l| l.chars().collect()).collect();
    if rows.is_empty() {
        return Err(bad("the map has no rows".into()));
    }
    let cols = rows[0].len();
    let mut starts = Vec::new();
    for (r, row) in rows.iter().enumerate() {
        if row.len() != cols {
            return Err(bad(format!("row {r} has {} cells, row 0 has {cols}", row.len())));
        }
        for (c, &ch) in row.iter().enumerate() {
            match ch {
                'S' => starts.push((r, c)),
                'G' | 'H' | '#' | '.' => {}
                _ => {
                    return Err(bad(format!(
                        "row {r}, column {c}: unknown cell {ch:?} (cells are S, G, H, #, .)"
                    )))
                }
            }
        }
    }
    match starts.len() {
        1 => Ok(rows),
        0 => Err(bad("no start cell 'S'".into())),
        _ => Err(bad(format!("{} start cells 'S' (at {starts:?}), expected one", starts.len()))),
    }
}

fn model(map: &str, slip_prob: f64, step_cost: f64) -> Result<TabularMdp, TabularError> {
    if !(0.0..=1.0).contains(&slip_prob) {
        return Err(TabularError::BadParameter {
            name: "slip_prob",
            value: slip_prob,
            why: "must be in [0, 1]",
        });
    }
    if !step_cost.is_finite() {
        return Err(TabularError::BadParameter {
            name: "step_cost",
            value: step_cost,
            why: "must be finite",
        });
    }
    let grid = parse(map)?;
    let (rows, cols) = (grid.len(), grid[0].len());
    let n = rows * cols;
    let target = |r: usize, c: usize, d: usize| -> (usize, usize) {
        let (dr, dc) = DELTAS[d];
        let (nr, nc) = (r as isize + dr, c as isize + dc);
        if nr < 0
            || nc < 0
            || nr >= rows as isize
            || nc >= cols as isize
            || grid[nr as usize][nc as usize] == '#'
        {
            (r, c) // bump: stay
        } else {
            (nr as usize, nc as usize)
        }
    };
    let mut p = Vec::with_capacity(n);
    let mut initial = vec![0.0; n];
    for r in 0..rows {
        for c in 0..cols {
            let s = r * cols + c;
            let cell = grid[r][c];
            if cell == 'S' {
                initial[s] = 1.0;
            }
            let mut per_action = Vec::with_capacity(4);
            for a in 0..4 {
                if matches!(cell, 'G' | 'H' | '#') {
                    per_action.push(vec![Outcome::new(1.0, s, 0.0, true)]);
                    continue;
                }
                let dirs = std::iter::once((a, 1.0 - slip_prob))
                    .chain((0..4).filter(|&d| d != a).map(|d| (d, slip_prob / 3.0)));
                let list = dirs
                    .filter(|&(_, prob)| prob > 0.0)
                    .map(|(d, prob)| {
                        let (nr, nc) = target(r, c, d);
                        let next = grid[nr][nc];
                        let reward = -step_cost + if next == 'G' { 1.0 } else { 0.0 };
                        Outcome::new(prob, nr * cols + nc, reward, next == 'G' || next == 'H')
                    })
                    .collect();
                per_action.push(list);
            }
            p.push(per_action);
        }
    }
    let layout = GridLayout::new(rows, cols, grid.into_iter().flatten().collect(), vec!['←', '↓', '→', '↑'])?;
    TabularMdp::new(4, p, initial)?.with_layout(layout)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slip_and_walls() {
        let env = GridWorld::from_text("S#\n.G", 0.3, 0.0).unwrap();
        // RIGHT from S bumps the wall (stay) with 0.7; slips LEFT (stay), DOWN (to 2), UP (stay)
        let o = env.mdp().outcomes(0, 2);
        assert_eq!(o.len(), 4);
        assert_eq!(o.iter().map(|o| o.next_state).collect::<Vec<_>>(), vec![0, 0, 2, 0]);
        assert!((o[0].prob - 0.7).abs() < 1e-15 && (o[2].prob - 0.1).abs() < 1e-15);
        // entering G from below-left pays 1 and terminates
        let o = env.mdp().outcomes(2, 2);
        assert!(o[0].next_state == 3 && o[0].reward == 1.0 && o[0].terminated);
        assert_eq!(env.mdp().initial_distribution(), &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(env.mdp().render_policy(&[1, 0, 2, 0]).unwrap(), "↓#\n→G\n");
    }

    #[test]
    fn bad_maps_and_parameters() {
        for (map, needle) in [
            ("S.\n.?", "row 1, column 1: unknown cell '?'"),
            ("S..\n..", "row 1 has 2 cells"),
            ("...", "no start"),
            ("S.S", "2 start cells"),
            ("\n  \n", "no rows"),
        ] {
            let e = GridWorld::from_text(map, 0.0, 0.0).unwrap_err().to_string();
            assert!(e.contains(needle), "{map:?}: {e}");
        }
        assert!(GridWorld::from_text("SG", -0.1, 0.0).is_err());
        assert!(GridWorld::from_text("SG", 0.0, f64::INFINITY).is_err());
        // indentation and blank lines are ignored
        assert!(GridWorld::from_text("\n  S.\n  .G\n", 0.0, 0.0).is_ok());
    }
}
