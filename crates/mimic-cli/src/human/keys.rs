//! Which key means which action, per environment (docs/experts.md lists them).
//!
//! Hexadecimal digits pick the discrete action of that index: `0`–`9`, then `a`–`f` (or `A`–`F`)
//! for 10–15 (Racing-v0's `actions=discrete` has 15). The arrow keys follow the env's action
//! meanings:
//!
//! | env | ← | ↓ / space | → | ↑ |
//! | --- | --- | --- | --- | --- |
//! | `FrozenLake*`, `GridWorld-v0`, `DistributionShift-v0` | 0 left | 1 down | 2 right | 3 up |
//! | `CliffWalking*` | 3 left | 2 down | 1 right | 0 up |
//! | other `Discrete(2)` (CartPole, car on the hill) | 0 | – | 1 | – |
//! | other `Discrete(3)` (MountainCar, Acrobot, Tightrope) | 0 | 1 (none) | 2 | – |
//! | `Box` of one number (Pendulum, MountainCarContinuous) | low | 0 (clipped into the bounds) | high | – |
//!
//! Other `Discrete(n)` spaces take digits only; a `Discrete(n)` with more than 16 actions is
//! refused (no key would reach action 16 and up), and so is a `Box` of more than one number.

use anyhow::{bail, Result};
use crossterm::event::KeyCode;
use mimic::env::{Action, EnvSpec, Space};

/// The key map of one env.
#[derive(Clone, Debug)]
pub struct KeyMap {
    space: Space,
    /// Actions of ←, ↓ (and space), →, ↑.
    arrows: [Option<Action>; 4],
}

impl KeyMap {
    /// The map for `spec`, or an error for action spaces a keyboard cannot drive.
    pub fn for_env(spec: &EnvSpec) -> Result<Self> {
        let id = spec.id.as_str();
        let d = |i: usize| Some(Action::Discrete(i));
        let arrows = match &spec.action_space {
            Space::Discrete(s) => {
                let n = s.n();
                if n > 16 {
                    bail!(
                        "--expert human: {id} has {n} discrete actions; the keyboard reaches 16 \
                         (digits 0-9, a-f), so actions 16 and up could never be chosen"
                    );
                }
                if id.starts_with("FrozenLake") || id == "GridWorld-v0" || id == "DistributionShift-v0" {
                    [d(0), d(1), d(2), d(3)]
                } else if id.starts_with("CliffWalking") {
                    [d(3), d(2), d(1), d(0)]
                } else if n == 2 {
                    [d(0), None, d(1), None]
                } else if n == 3 {
                    [d(0), d(1), d(2), None]
                } else {
                    [None, None, None, None]
                }
            }
            Space::Box(b) if b.dim() == 1 => {
                let (lo, hi) = (b.low()[0], b.high()[0]);
                let zero = 0.0f32.clamp(lo, hi);
                let c = |x: f32| Some(Action::continuous(&[x]));
                [c(lo), c(zero), c(hi), None]
            }
            Space::Box(b) => bail!(
                "--expert human: {id} has a Box action space of {} numbers; the keyboard drives discrete actions \
                 and Box actions of one number only (docs/experts.md)",
                b.dim()
            ),
        };
        Ok(Self { space: spec.action_space.clone(), arrows })
    }

    /// The action of a key, if it has one.
    pub fn action(&self, key: KeyCode) -> Option<Action> {
        let a = match key {
            KeyCode::Left => self.arrows[0].clone(),
            KeyCode::Down | KeyCode::Char(' ') => self.arrows[1].clone(),
            KeyCode::Right => self.arrows[2].clone(),
            KeyCode::Up => self.arrows[3].clone(),
            KeyCode::Char(c) if c.is_ascii_hexdigit() => match &self.space {
                Space::Discrete(_) => Some(Action::Discrete(c.to_digit(16).expect("a hex digit") as usize)),
                Space::Box(_) => None,
            },
            _ => None,
        }?;
        self.space.contains(&a).then_some(a)
    }

    /// One line of help: which keys act, e.g. `← 0  → 1  digits 0-1`.
    pub fn help(&self) -> String {
        let mut parts = Vec::new();
        for (k, a) in ["←", "↓/space", "→", "↑"].iter().zip(&self.arrows) {
            if let Some(a) = a {
                parts.push(format!("{k} {}", show(a)));
            }
        }
        if let Space::Discrete(s) = &self.space {
            let n = s.n();
            if n > 10 {
                let last = char::from_digit(n as u32 - 1, 16).expect("n ≤ 16");
                parts.push(format!("keys 0-9 a-{last}"));
            } else {
                parts.push(format!("digits 0-{}", n - 1));
            }
        }
        parts.join("  ")
    }
}

/// An action as the UI shows it: `1` or `[-2.000]`.
pub fn show(a: &Action) -> String {
    match a {
        Action::Discrete(i) => i.to_string(),
        Action::Continuous(v) => {
            let xs: Vec<String> = v.iter().map(|x| format!("{x:.3}")).collect();
            format!("[{}]", xs.join(", "))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(id: &str) -> KeyMap {
        KeyMap::for_env(mimic::envs::make(id).unwrap().spec()).unwrap()
    }

    /// Issue 28 item 10: every one of Racing-v0's 15 discrete actions has a key (10-14 were
    /// unreachable with digits alone), the help says so, and 'q'/'t' stay the UI's keys.
    #[test]
    fn every_discrete_racing_action_has_a_key() {
        let env = mimic::envs::make_with("Racing-v0", &"actions=discrete".parse().unwrap()).unwrap();
        let m = KeyMap::for_env(env.spec()).unwrap();
        let n = match &env.spec().action_space {
            Space::Discrete(s) => s.n(),
            other => panic!("{other:?}"),
        };
        assert_eq!(n, 15);
        let keys = "0123456789abcde";
        for (i, c) in keys.chars().enumerate() {
            assert_eq!(m.action(KeyCode::Char(c)), Some(Action::Discrete(i)), "{c}");
            assert_eq!(m.action(KeyCode::Char(c.to_ascii_uppercase())), Some(Action::Discrete(i)), "{c}");
        }
        assert_eq!(m.action(KeyCode::Char('f')), None, "outside Discrete(15)");
        assert_eq!(m.action(KeyCode::Char('q')), None);
        assert_eq!(m.action(KeyCode::Char('t')), None);
        assert!(m.help().contains("0-9 a-e"), "{}", m.help());
        // Above 16 actions no key map is possible: refused with a message.
        let mut spec = env.spec().clone();
        spec.action_space = Space::discrete(17);
        assert!(KeyMap::for_env(&spec).unwrap_err().to_string().contains("16"));
    }

    #[test]
    fn arrows_follow_each_envs_action_meanings() {
        let cp = map("CartPole-v1");
        assert_eq!(cp.action(KeyCode::Left), Some(Action::Discrete(0)));
        assert_eq!(cp.action(KeyCode::Right), Some(Action::Discrete(1)));
        assert_eq!(cp.action(KeyCode::Down), None);
        assert_eq!(cp.action(KeyCode::Char('2')), None, "outside Discrete(2)");
        let mc = map("MountainCar-v0");
        assert_eq!(mc.action(KeyCode::Down), Some(Action::Discrete(1)));
        assert_eq!(mc.action(KeyCode::Right), Some(Action::Discrete(2)));
        let fl = map("FrozenLake-v1");
        assert_eq!(fl.action(KeyCode::Up), Some(Action::Discrete(3)));
        assert_eq!(fl.action(KeyCode::Down), Some(Action::Discrete(1)));
        let cw = map("CliffWalking-v1");
        assert_eq!(cw.action(KeyCode::Up), Some(Action::Discrete(0)));
        assert_eq!(cw.action(KeyCode::Left), Some(Action::Discrete(3)));
        let pd = map("Pendulum-v1");
        assert_eq!(pd.action(KeyCode::Left), Some(Action::continuous(&[-2.0])));
        assert_eq!(pd.action(KeyCode::Char(' ')), Some(Action::continuous(&[0.0])));
        assert_eq!(pd.action(KeyCode::Right), Some(Action::continuous(&[2.0])));
        assert!(cp.help().contains("← 0") && cp.help().contains("→ 1"), "{}", cp.help());
    }
}
