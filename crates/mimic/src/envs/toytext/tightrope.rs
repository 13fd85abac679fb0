//! Tightrope: a walker on a rope where one mistake leads off the expert's state distribution —
//! the environment of the compounding-error experiment (Ross & Bagnell 2010, Theorem 2.1 vs.
//! Ross, Gordon & Bagnell 2011, Theorem 3.1).
//!
//! Positions `x ∈ {−K, …, K}` (offset from the rope's centre; observation index `x + K` in
//! `Discrete(2K+1)`), actions `0` = step left (−1), `1` = stay, `2` = step right (+1). Before every
//! step a gust `g ∈ {0, 1}` is drawn (`g = 1`, a push of one cell to the right, with probability
//! `ε` = `gust_prob`); it is part of the simulator state ([`Simulator::state`] = `[x, g]`) but
//! **not of the observation**. The step is
//!
//! `x' = clamp(x + (a − 1) + g, −K, K)`, and `|x| = K` (fallen) is absorbing;
//!
//! the reward is `−1` when `x' ≠ 0` (a step spent off the centre, or fallen) and `0` otherwise.
//! Nothing terminates: falling keeps costing one per step until the time limit, so the cost
//! `J(π) = E[Σ_{t=1}^{T} 1(x_t ≠ 0)]` over a horizon of `T` steps counts the steps spent off the
//! centre.
//!
//! Why it shows compounding error:
//! - the privileged expert ([`Tightrope::expert_action`]) sees the gust and leans against it, so it
//!   never leaves the centre: `J(π*) = 0`, and its demonstrations contain the centre only;
//! - a learner that sees the position only cannot predict the gust: at the centre the best it can
//!   do is "stay", wrong with probability `ε` — its supervised error under the expert's
//!   distribution is `ε`, in every horizon;
//! - behavior cloning never sees an off-centre position, so there it falls back to the majority
//!   label ("stay"): after its first mistake it never returns, and gusts push it further out
//!   (drift accumulates until it falls). Its cost is `Σ_{t=1}^{T} (1 − (1−ε)^t) ≈ εT²/2` — `O(εT²)`;
//! - DAgger visits the off-centre cells with its own policy, gets the expert's "step left" there and
//!   recovers after one step: its cost is about `εT` — `O(εT)`.
//!
//! The model is small (`2K+1` positions × 2 gusts), so the cost of any deterministic policy of the
//! observation is computed exactly by [`Tightrope::expected_cost`] (forward propagation of the
//! state distribution over `T` steps), without sampling noise.

use crate::env::seeding::GymRng;
use crate::env::{
    check_action, check_obs_buffer, reseed, Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Space, Step,
};

/// The tightrope (see the module docs).
#[derive(Clone, Debug)]
pub struct Tightrope {
    spec: EnvSpec,
    half_width: i64,
    gust_prob: f64,
    /// Position offset from the centre.
    x: i64,
    /// The gust that will act on the next step (0 or 1).
    gust: u8,
    /// `[x, gust]`.
    state: [f64; 2],
    rng: Option<GymRng>,
    started: bool,
}

impl Tightrope {
    /// Half-width `K` of `Tightrope-v0` (positions −5..=5; ±5 is fallen).
    pub const HALF_WIDTH: usize = 5;
    /// Gust probability `ε` of `Tightrope-v0`.
    pub const GUST_PROB: f64 = 1e-3;
    /// Time limit of `Tightrope-v0`.
    pub const TIME_LIMIT: usize = 100;
    /// Action "step left".
    pub const LEFT: usize = 0;
    /// Action "stay".
    pub const STAY: usize = 1;
    /// Action "step right".
    pub const RIGHT: usize = 2;

    /// A rope of half-width `half_width` (≥ 2) with gusts of probability `gust_prob` in `[0, 1]`.
    ///
    /// ```
    /// # use mimic::envs::toytext::Tightrope;
    /// let rope = Tightrope::new(5, 0.01).unwrap();
    /// assert_eq!(rope.n_positions(), 11);
    /// assert!(Tightrope::new(1, 0.01).is_err());
    /// assert!(Tightrope::new(5, 1.5).is_err());
    /// ```
    pub fn new(half_width: usize, gust_prob: f64) -> Result<Self, EnvError> {
        if half_width < 2 {
            return Err(EnvError::Make(format!("Tightrope: half_width {half_width} must be at least 2")));
        }
        if !(0.0..=1.0).contains(&gust_prob) {
            return Err(EnvError::Make(format!("Tightrope: gust_prob {gust_prob} is not in [0, 1]")));
        }
        let spec = EnvSpec {
            id: "Tightrope-v0".into(),
            observation_space: Space::discrete(2 * half_width + 1),
            action_space: Space::discrete(3),
            max_episode_steps: None,
            reward_threshold: None,
        };
        Ok(Self {
            spec,
            half_width: half_width as i64,
            gust_prob,
            x: 0,
            gust: 0,
            state: [0.0; 2],
            rng: None,
            started: false,
        })
    }

    /// `Tightrope-v0`'s rope: half-width [`Self::HALF_WIDTH`], gust probability [`Self::GUST_PROB`].
    pub fn v0() -> Self {
        Self::new(Self::HALF_WIDTH, Self::GUST_PROB).expect("the default tightrope is valid")
    }

    /// Number of positions `2K + 1` (the observation space's size).
    pub fn n_positions(&self) -> usize {
        2 * self.half_width as usize + 1
    }
    /// The gust probability `ε`.
    pub fn gust_prob(&self) -> f64 {
        self.gust_prob
    }
    /// The observation index of the centre, `K`.
    pub fn centre(&self) -> usize {
        self.half_width as usize
    }

    /// The deterministic transition `x' = clamp(x + (a − 1) + g, −K, K)`, fallen absorbing.
    fn next_x(&self, x: i64, a: usize, g: u8) -> i64 {
        let k = self.half_width;
        if x.abs() >= k {
            return x;
        }
        (x + a as i64 - 1 + g as i64).clamp(-k, k)
    }

    /// The optimal, privileged expert: the action that brings `x + (a − 1) + g` closest to the
    /// centre given the gust it sees, i.e. `a − 1 = clamp(−x − g, −1, 1)`; "stay" once fallen.
    /// `state` is [`Simulator::state`], `[x, g]`.
    ///
    /// ```
    /// # use mimic::envs::toytext::Tightrope;
    /// // At the centre: stay in calm air, lean left against a gust.
    /// assert_eq!(Tightrope::expert_action(&[0.0, 0.0], 5), Tightrope::STAY);
    /// assert_eq!(Tightrope::expert_action(&[0.0, 1.0], 5), Tightrope::LEFT);
    /// assert_eq!(Tightrope::expert_action(&[-2.0, 0.0], 5), Tightrope::RIGHT);
    /// ```
    pub fn expert_action(state: &[f64], half_width: usize) -> usize {
        let (x, g) = (state[0] as i64, state[1] as i64);
        if x.abs() >= half_width as i64 {
            return Self::STAY;
        }
        ((-x - g).clamp(-1, 1) + 1) as usize
    }

    /// The exact expected cost `J(π) = E[Σ_{t=1}^{T} 1(x_t ≠ 0)]` of the deterministic policy
    /// `policy[obs]` (one action per position index) over `horizon` steps from the centre.
    ///
    /// Forward propagation of the distribution of `(x, g)`: `O(T · K)`.
    pub fn expected_cost(&self, policy: &[usize], horizon: usize) -> Result<f64, EnvError> {
        let n = self.n_positions();
        if policy.len() != n || policy.iter().any(|&a| a > 2) {
            return Err(EnvError::Make(format!(
                "Tightrope::expected_cost: need one action in 0..3 for each of {n} positions, got {policy:?}"
            )));
        }
        let k = self.half_width;
        let eps = self.gust_prob;
        // p[i] = P(x_t = i − K); the gust of each step is independent of the position.
        let mut p = vec![0.0; n];
        let mut q = vec![0.0; n];
        p[self.centre()] = 1.0;
        let mut cost = 0.0;
        for _ in 0..horizon {
            q.iter_mut().for_each(|v| *v = 0.0);
            for (i, &pi) in p.iter().enumerate() {
                if pi == 0.0 {
                    continue;
                }
                let x = i as i64 - k;
                let a = policy[i];
                q[(self.next_x(x, a, 0) + k) as usize] += pi * (1.0 - eps);
                q[(self.next_x(x, a, 1) + k) as usize] += pi * eps;
            }
            std::mem::swap(&mut p, &mut q);
            cost += 1.0 - p[self.centre()];
        }
        Ok(cost)
    }

    /// The exact optimal cost over `horizon` steps by finite-horizon dynamic programming over the
    /// full state `(x, g)` (a planner that sees the gust, as the expert does):
    /// `V_t(x, g) = min_a [1(x' ≠ 0) + E_{g'} V_{t+1}(x', g')]`, `x' = x + (a − 1) + g`.
    /// Used to check that [`Self::expert_action`] is optimal (its cost is 0, and so is this).
    pub fn optimal_cost(&self, horizon: usize) -> f64 {
        let n = self.n_positions();
        let k = self.half_width;
        let eps = self.gust_prob;
        // w[i] = E_g V_{t+1}(i − K, g)
        let mut w = vec![0.0; n];
        let mut v = [vec![0.0; n], vec![0.0; n]];
        for _ in 0..horizon {
            for (g, vg) in v.iter_mut().enumerate() {
                for (i, vgi) in vg.iter_mut().enumerate() {
                    let (x, g) = (i as i64 - k, g as u8);
                    *vgi = (0..3)
                        .map(|a| {
                            let x2 = self.next_x(x, a, g);
                            (x2 != 0) as u8 as f64 + w[(x2 + k) as usize]
                        })
                        .fold(f64::INFINITY, f64::min);
                }
            }
            for (i, wi) in w.iter_mut().enumerate() {
                *wi = (1.0 - eps) * v[0][i] + eps * v[1][i];
            }
        }
        w[self.centre()]
    }

    fn draw_gust(&mut self) {
        let rng = self.rng.as_mut().expect("reset leaves a generator");
        self.gust = (rng.random() < self.gust_prob) as u8;
        self.state = [self.x as f64, self.gust as f64];
    }
}

impl Env for Tightrope {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        reseed(&mut self.rng, seed, &self.spec.id)?;
        self.x = 0;
        self.started = true;
        // The first gust is drawn now, so that the expert can see it before acting.
        self.draw_gust();
        obs[0] = (self.x + self.half_width) as f32;
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        check_action(&self.spec, action)?;
        if !self.started {
            return Err(EnvError::NeedsReset {
                env: self.spec.id.clone(),
                what: "step() called before reset()",
            });
        }
        let a = action.as_discrete().expect("checked against a Discrete space");
        // x' = clamp(x + (a − 1) + g, −K, K); fallen (|x| = K) is absorbing.
        self.x = self.next_x(self.x, a, self.gust);
        let reward = if self.x != 0 { -1.0 } else { 0.0 };
        self.draw_gust();
        obs[0] = (self.x + self.half_width) as f32;
        Ok(Step { reward, terminated: false, truncated: false })
    }
    fn render_text(&self) -> String {
        let k = self.half_width;
        let mut s: String = (-k..=k)
            .map(|x| {
                if x == self.x && self.started {
                    '@'
                } else if x.abs() == k {
                    '|'
                } else if x == 0 {
                    '+'
                } else {
                    '-'
                }
            })
            .collect();
        if self.gust == 1 {
            s.push_str("  (gust →)");
        }
        s.push('\n');
        s
    }
}

impl Simulator for Tightrope {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            env_id: self.spec.id.clone(),
            state: self.state.to_vec(),
            extra: vec![],
            rng: self.rng.clone(),
            elapsed_steps: 0,
            started: self.started,
        }
    }
    fn restore(&mut self, snap: &Snapshot) -> Result<(), EnvError> {
        let bad = |why: String| EnvError::BadSnapshot { env: self.spec.id.clone(), why };
        if snap.env_id != self.spec.id {
            return Err(bad(format!("it was made by {}", snap.env_id)));
        }
        if snap.state.len() != 2 || !snap.extra.is_empty() {
            return Err(bad(format!(
                "state has {} numbers and extra {}, expected 2 and 0",
                snap.state.len(),
                snap.extra.len()
            )));
        }
        let (x, g) = (snap.state[0], snap.state[1]);
        let k = self.half_width as f64;
        if !(x.fract() == 0.0 && x.abs() <= k) {
            return Err(bad(format!("position {x} is not an integer in [-{k}, {k}]")));
        }
        if g != 0.0 && g != 1.0 {
            return Err(bad(format!("gust {g} is not 0 or 1")));
        }
        if snap.started && snap.rng.is_none() {
            return Err(bad("an episode is under way but there is no generator".into()));
        }
        self.x = x as i64;
        self.gust = g as u8;
        self.state = [x, g];
        self.rng = snap.rng.clone();
        self.started = snap.started;
        Ok(())
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expert_is_optimal_and_never_leaves_the_centre() {
        let rope = Tightrope::new(5, 0.2).unwrap();
        assert_eq!(rope.optimal_cost(50), 0.0);
        let mut env = rope.clone();
        let mut obs = [0.0f32];
        env.reset(Some(3), &mut obs).unwrap();
        let mut gusts = 0;
        for _ in 0..500 {
            gusts += env.state()[1] as usize;
            let a = Tightrope::expert_action(env.state(), 5);
            let s = env.step(&Action::Discrete(a), &mut obs).unwrap();
            assert_eq!((obs[0], s.reward), (5.0, 0.0));
        }
        assert!(gusts > 50, "the test must see gusts: {gusts}");
    }

    #[test]
    fn always_stay_costs_the_closed_form() {
        // Staying everywhere: off the centre after the first gust and never back, so
        // J = Σ_{t=1}^{T} (1 − (1−ε)^t).
        let (eps, t) = (0.01, 200);
        let rope = Tightrope::new(50, eps).unwrap();
        let j = rope.expected_cost(&vec![Tightrope::STAY; rope.n_positions()], t).unwrap();
        let closed: f64 = (1..=t).map(|k| 1.0 - (1.0 - eps).powi(k as i32)).sum();
        assert!((j - closed).abs() < 1e-9, "{j} vs {closed}");
        assert!(rope.expected_cost(&[1, 2], 3).is_err());
    }
}
