//! FrozenLake, exactly as Gymnasium 1.x `toy_text/frozen_lake.py` builds it.
//!
//! Tiles: `S` start, `F` frozen, `H` hole (terminal, reward `reward_schedule[1]`), `G` goal
//! (terminal, reward `reward_schedule[0]`); every other move gives `reward_schedule[2]`. Actions
//! LEFT = 0, DOWN = 1, RIGHT = 2, UP = 3; moving off the grid stays in place. State
//! `row * ncol + col`. When slippery, action `a` moves in directions `(a − 1) mod 4`, `a`,
//! `(a + 1) mod 4` (in that order) with probabilities `fail, success_rate, fail`, where
//! `fail = (1 − success_rate) / 2`; otherwise in direction `a` with probability 1. From a hole or
//! the goal every action gives `(1.0, s, 0, True)`. The start state is drawn uniformly among the
//! `S` tiles.

use super::{forward_tabular_env, TabularEnv};
use crate::env::tabular::{GridLayout, Outcome, TabularError, TabularMdp};

const LEFT: usize = 0;
const DOWN: usize = 1;
const RIGHT: usize = 2;
const UP: usize = 3;

/// The FrozenLake environment (see the module docs).
#[derive(Clone, Debug)]
pub struct FrozenLake(TabularEnv);

forward_tabular_env!(FrozenLake);

impl FrozenLake {
    /// Gymnasium's `MAPS["4x4"]`.
    pub const MAP_4X4: [&'static str; 4] = ["SFFF", "FHFH", "FFFH", "HFFG"];
    /// Gymnasium's `MAPS["8x8"]`.
    pub const MAP_8X8: [&'static str; 8] =
        ["SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF", "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG"];

    /// `FrozenLakeEnv(desc=map, is_slippery=is_slippery)` with the default success rate 1/3 and
    /// reward schedule (1, 0, 0).
    ///
    /// ```
    /// # use mimic::envs::toytext::FrozenLake;
    /// let env = FrozenLake::new(&FrozenLake::MAP_4X4, true).unwrap();
    /// assert_eq!(env.mdp().n_states(), 16);
    /// assert!(FrozenLake::new(&["SFX"], true).is_err());
    /// ```
    pub fn new(map: &[&str], is_slippery: bool) -> Result<Self, TabularError> {
        Self::with_options(map, is_slippery, 1.0 / 3.0, [1.0, 0.0, 0.0])
    }

    /// All of Gymnasium's arguments: `success_rate` in `[0, 1]` and
    /// `reward_schedule = (goal, hole, frozen)`.
    pub fn with_options(
        map: &[&str],
        is_slippery: bool,
        success_rate: f64,
        reward_schedule: [f64; 3],
    ) -> Result<Self, TabularError> {
        let mdp = model(map, is_slippery, success_rate, reward_schedule)?;
        Ok(Self(TabularEnv::new("FrozenLake-v1", mdp)))
    }

    /// The registered 4x4 map (`FrozenLake-v1`, or `FrozenLakeNotSlippery-v1`).
    pub fn v1_4x4(is_slippery: bool) -> Self {
        let env = Self::new(&Self::MAP_4X4, is_slippery).expect("Gymnasium's 4x4 map is valid");
        if is_slippery {
            Self(env.0.with_reward_threshold(Some(0.70)))
        } else {
            env.with_id("FrozenLakeNotSlippery-v1")
        }
    }
    /// The registered 8x8 map (`FrozenLake8x8-v1`, or `FrozenLake8x8NotSlippery-v1`).
    pub fn v1_8x8(is_slippery: bool) -> Self {
        let env = Self::new(&Self::MAP_8X8, is_slippery).expect("Gymnasium's 8x8 map is valid");
        if is_slippery {
            Self(env.0.with_id("FrozenLake8x8-v1").with_reward_threshold(Some(0.85)))
        } else {
            env.with_id("FrozenLake8x8NotSlippery-v1")
        }
    }
}

/// Gymnasium's `FrozenLakeEnv.__init__` model.
fn model(
    map: &[&str],
    is_slippery: bool,
    success_rate: f64,
    rs: [f64; 3],
) -> Result<TabularMdp, TabularError> {
    if !(0.0..=1.0).contains(&success_rate) {
        return Err(TabularError::BadParameter {
            name: "success_rate",
            value: success_rate,
            why: "must be in [0, 1]",
        });
    }
    if let Some(&r) = rs.iter().find(|r| !r.is_finite()) {
        return Err(TabularError::BadParameter { name: "reward_schedule", value: r, why: "must be finite" });
    }
    let desc = parse_map(map)?;
    let nrow = desc.len();
    let ncol = desc[0].len();
    let n_s = nrow * ncol;
    let fail_rate = (1.0 - success_rate) / 2.0;
    let inc = |row: usize, col: usize, a: usize| -> (usize, usize) {
        match a {
            LEFT => (row, col.saturating_sub(1)),
            DOWN => ((row + 1).min(nrow - 1), col),
            RIGHT => (row, (col + 1).min(ncol - 1)),
            UP => (row.saturating_sub(1), col),
            _ => (row, col),
        }
    };
    let update = |row: usize, col: usize, a: usize, prob: f64| -> Outcome {
        let (nr, nc) = inc(row, col, a);
        let letter = desc[nr][nc];
        let reward = match letter {
            'G' => rs[0],
            'H' => rs[1],
            _ => rs[2],
        };
        Outcome::new(prob, nr * ncol + nc, reward, letter == 'G' || letter == 'H')
    };
    let mut p = Vec::with_capacity(n_s);
    for (row, line) in desc.iter().enumerate() {
        for (col, &letter) in line.iter().enumerate() {
            let s = row * ncol + col;
            let mut per_action = Vec::with_capacity(4);
            for a in 0..4 {
                let li = if letter == 'G' || letter == 'H' {
                    vec![Outcome::new(1.0, s, 0.0, true)]
                } else if is_slippery {
                    [(a + 3) % 4, a, (a + 1) % 4]
                        .iter()
                        .map(|&b| update(row, col, b, if b == a { success_rate } else { fail_rate }))
                        .collect()
                } else {
                    vec![update(row, col, a, 1.0)]
                };
                per_action.push(li);
            }
            p.push(per_action);
        }
    }
    // initial_state_distrib = (desc == b"S") / count
    let n_start = desc.iter().flatten().filter(|&&c| c == 'S').count() as f64;
    let initial = desc.iter().flatten().map(|&c| if c == 'S' { 1.0 / n_start } else { 0.0 }).collect();
    let cells = desc.into_iter().flatten().collect();
    let layout = GridLayout::new(nrow, ncol, cells, vec!['←', '↓', '→', '↑'])?;
    TabularMdp::new(4, p, initial)?.with_layout(layout)
}

/// Check a FrozenLake map: rectangular, letters `SFHG`, at least one `S`.
fn parse_map(map: &[&str]) -> Result<Vec<Vec<char>>, TabularError> {
    let bad = |what: String| TabularError::BadMap { what };
    if map.is_empty() {
        return Err(bad("no rows".into()));
    }
    let desc: Vec<Vec<char>> = map.iter().map(|r| r.chars().collect()).collect();
    let ncol = desc[0].len();
    if ncol == 0 {
        return Err(bad("row 0 is empty".into()));
    }
    for (r, row) in desc.iter().enumerate() {
        if row.len() != ncol {
            return Err(bad(format!("row {r} has {} cells, row 0 has {ncol}", row.len())));
        }
        for (c, &ch) in row.iter().enumerate() {
            if !"SFHG".contains(ch) {
                return Err(bad(format!(
                    "row {r}, column {c}: unknown tile {ch:?} (FrozenLake tiles are S, F, H, G)"
                )));
            }
        }
    }
    if !desc.iter().flatten().any(|&c| c == 'S') {
        return Err(bad("no start tile 'S'".into()));
    }
    Ok(desc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slippery_outcomes_in_gymnasium_order() {
        let env = FrozenLake::v1_4x4(true);
        let o = env.mdp().outcomes(0, RIGHT);
        // directions (a-1)%4 = DOWN (to 4), RIGHT (to 1), (a+1)%4 = UP (stay); fail = (1 - 1/3) / 2
        assert_eq!(o.iter().map(|o| o.next_state).collect::<Vec<_>>(), vec![4, 1, 0]);
        assert_eq!(o[0].prob, (1.0 - 1.0 / 3.0) / 2.0);
        assert_eq!(o[1].prob, 1.0 / 3.0);
        // holes and goal absorb
        assert_eq!(env.mdp().outcomes(5, 0), &[Outcome::new(1.0, 5, 0.0, true)]);
        // entering the goal pays 1 and terminates
        assert!(env
            .mdp()
            .outcomes(14, RIGHT)
            .iter()
            .any(|o| o.next_state == 15 && o.reward == 1.0 && o.terminated));
    }

    #[test]
    fn bad_maps_name_the_cell() {
        let e = FrozenLake::new(&["SFF", "FXF"], true).unwrap_err().to_string();
        assert!(e.contains("row 1, column 1") && e.contains("'X'"), "{e}");
        let e = FrozenLake::new(&["SFF", "FF"], true).unwrap_err().to_string();
        assert!(e.contains("row 1 has 2 cells"), "{e}");
        assert!(FrozenLake::new(&["FFG"], true).is_err());
        assert!(FrozenLake::with_options(&["SG"], true, 1.5, [1.0, 0.0, 0.0]).is_err());
    }
}
