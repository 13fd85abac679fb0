//! The distribution-shift MDP of the interactive-imitation-learning lecture (after Ross &
//! Bagnell 2010): why behavior cloning's error compounds.
//!
//! States s0, s1, s2 (indices 0, 1, 2), actions a1 = 0, a2 = 1. From s0, a1 leads to s1 and a2 to
//! s2; s1 and s2 are absorbing under both actions. The reward is 1 for every step taken in s1
//! and 0 elsewhere; nothing terminates. The expert takes a1 at s0, so `V*(s0) = γ/(1−γ)`.
//!
//! The lecture's behavior-cloned policy takes a1 at s0 with probability `1 − ε/(1−γ)` (a2
//! otherwise) and a2 at s1 and s2. Its classification error under the expert's discounted state
//! distribution `d^{π*}_{s0} = (1−γ, γ, 0)` is `(1−γ)·ε/(1−γ) = ε` (it never errs at s1, where
//! both actions are equally good), but
//! `V^π̂(s0) = γ · (1 − ε/(1−γ)) · 1/(1−γ) = γ/(1−γ) − εγ/(1−γ)²`: quadratic in the horizon.
//!
//! Since it never terminates, [`crate::envs::make`] wraps it in a time limit of
//! [`DistributionShift::TIME_LIMIT`] = 100 steps for episodic use.

use super::{forward_tabular_env, TabularEnv};
use crate::env::tabular::{Outcome, TabularMdp};

/// The distribution-shift MDP (see the module docs).
#[derive(Clone, Debug)]
pub struct DistributionShift(TabularEnv);

forward_tabular_env!(DistributionShift);

impl DistributionShift {
    /// State s0 (start).
    pub const S0: usize = 0;
    /// State s1 (good, reward 1 per step).
    pub const S1: usize = 1;
    /// State s2 (bad, reward 0, never left).
    pub const S2: usize = 2;
    /// Action a1 (the expert's at s0).
    pub const A1: usize = 0;
    /// Action a2.
    pub const A2: usize = 1;
    /// Episode length used by `DistributionShift-v0`.
    pub const TIME_LIMIT: usize = 100;

    /// The MDP, with id `DistributionShift-v0`.
    ///
    /// ```
    /// # use mimic::envs::toytext::DistributionShift;
    /// let env = DistributionShift::new();
    /// assert_eq!(env.mdp().outcomes(0, DistributionShift::A2)[0].next_state, DistributionShift::S2);
    /// ```
    pub fn new() -> Self {
        let stay = |s: usize, r: f64| {
            vec![vec![Outcome::new(1.0, s, r, false)], vec![Outcome::new(1.0, s, r, false)]]
        };
        let p = vec![
            vec![
                vec![Outcome::new(1.0, Self::S1, 0.0, false)],
                vec![Outcome::new(1.0, Self::S2, 0.0, false)],
            ],
            stay(Self::S1, 1.0),
            stay(Self::S2, 0.0),
        ];
        let mdp = TabularMdp::new(2, p, vec![1.0, 0.0, 0.0]).expect("the distribution-shift MDP is valid");
        Self(TabularEnv::new("DistributionShift-v0", mdp))
    }

    /// The lecture's behavior-cloned policy as a table `π(a|s)` (row-major, 3 × 2): a1 with
    /// probability `1 − ε/(1−γ)` at s0, a2 at s1 and s2. `None` unless `0 ≤ ε ≤ 1 − γ` and
    /// `0 ≤ γ < 1` (so that it is a distribution).
    pub fn bc_policy(epsilon: f64, gamma: f64) -> Option<Vec<f64>> {
        if !((0.0..1.0).contains(&gamma) && epsilon >= 0.0 && epsilon <= 1.0 - gamma) {
            return None;
        }
        let mistake = epsilon / (1.0 - gamma);
        Some(vec![1.0 - mistake, mistake, 0.0, 1.0, 0.0, 1.0])
    }
}

impl Default for DistributionShift {
    fn default() -> Self {
        Self::new()
    }
}
