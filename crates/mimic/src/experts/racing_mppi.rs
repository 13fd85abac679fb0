//! The `mppi-race` expert: information-theoretic MPPI (Williams et al., "Information theoretic
//! MPC for model-based reinforcement learning", ICRA 2017) on `Racing-v0`, run the way AutoRally
//! runs it, planning on the true vehicle model from the privileged state.
//!
//! At every label it reads the car's full state and the track from the env
//! ([`crate::envs::racing::racing_env`]; the learner's sensors play no part), then:
//! 1. samples `K` control sequences `v_k = clip(U + ε_k)` around the nominal plan `U` (`H` steps),
//!    `ε_k,t ~ N(0, diag(σ_steer², σ_throttle²))`; sample 0 is the nominal plan itself (ε = 0);
//! 2. rolls each out on the single-track model ([`crate::envs::racing::vehicle::step`], RK4 as
//!    the env integrates it, with 2 sub-steps per control step instead of the env's 5 unless
//!    `substeps` says otherwise) and sums the cost
//!    `S_k = Σ_t c(x_t) + λ Σ_t U_tᵀ Σ⁻¹ ε_k,t`, with AutoRally's state cost
//!    `c = w_speed (v − v_target)² + w_track m + w_slip β²`, where `m` is the track cost: 0 in the
//!    middle half of the track, rising linearly to 1 at the edge (AutoRally's costmap, zeroed below
//!    0.5); a rollout whose normalised offset reaches `crash_at` (or whose state stops being
//!    finite) crashes and is charged `crash_cost` for each remaining step (AutoRally charges its
//!    crash cost every step the crash indicator is on) and stopped; so is a rollout that comes
//!    within the env's hit radius plus `obstacle_margin` of a cone (`obstacles=`: the expert reads
//!    the cones' positions, privileged like the state);
//! 3. weights the samples `w_k ∝ exp(−(S_k − min S) / λ)` and moves the plan by the weighted
//!    noise, `U ← clip(U + Σ_k w_k ε_k)` (one iteration per control step, as AutoRally);
//! 4. returns `U_0` and keeps `U` shifted by one step (last step repeated) as the next warm
//!    start; [`Expert::reset`] drops it.
//!
//! Defaults ([`RacingMppiConfig`]): AutoRally's `K` ≈ 1,000 (1,200 for its neural model), 2 s
//! horizon (40 steps at the env's 20 Hz), `σ = 0.175` on both controls, `λ = 1 / 0.12 ≈ 8.3`,
//! weights 4.25 (speed), 100 (track), 250 (slip), 10,000 (crash); the target speed is the env's
//! `speed` kwarg.
//!
//! **Determinism.** The label's `rng` gives one `u64` per decision; sample `k` draws its noise
//! from its own ChaCha8 stream `k` of that seed, and the weighted sums run in sample order after
//! the parallel rollouts (rayon), so labels are bit-identical for any thread count.

use rand::{RngCore, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{unfit, Expert, ExpertError};
use crate::env::{Action, Simulator};
use crate::envs::racing::track::Track;
use crate::envs::racing::vehicle::{self, Controls, VehicleParams, VehicleState};
use crate::envs::racing::{racing_env, Obstacle, Racing, DISCRETE_STEER, DISCRETE_THROTTLE, ID};
use crate::rng::Rng;

/// Settings of the racing MPPI expert (defaults: AutoRally's, see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RacingMppiConfig {
    /// Sampled control sequences K per decision. Default 1,000 (AutoRally: 1,200).
    pub samples: usize,
    /// Horizon H in control steps. Default 40 (2 s at 20 Hz, AutoRally's 2 s).
    pub horizon: usize,
    /// Exploration noise std on the normalised steering. Default 0.175 (AutoRally).
    pub sigma_steer: f64,
    /// Exploration noise std on the normalised throttle. Default 0.175 (AutoRally).
    pub sigma_throttle: f64,
    /// Temperature λ (cost units). Default 8.3 (AutoRally's γ = 0.12 = 1/λ).
    pub temperature: f64,
    /// Weight of `(v − v_target)²` per step. Default 4.25 (AutoRally).
    pub w_speed: f64,
    /// Weight of the track cost per step. Default 100 (AutoRally).
    pub w_track: f64,
    /// Weight of `β²` (slip, rad²) per step. Default 250 (AutoRally).
    pub w_slip: f64,
    /// Cost per step after a crash. Default 10,000 (AutoRally).
    pub crash_cost: f64,
    /// Normalised offset (fraction of the half-width) at which a rollout counts as crashed.
    /// Default 0.8: the car's body (0.31 m wide) still on the 1.5 m track.
    pub crash_at: f64,
    /// Target speed (m/s); `None`: the env's `speed` kwarg.
    pub target_speed: Option<f64>,
    /// Physics (RK4) sub-steps per control step in the rollouts; `None`: the env's. Default 2
    /// (0.025 s at 20 Hz): laps as well as the env's 5 at 40 % of the cost (`benches/racing.rs`);
    /// RK4 on the yaw-rate mode is then stable above about 1 m/s. A rollout that diverges
    /// between 0.5 and 1 m/s (a hard start from rest does) either ends non-finite and counts as
    /// a crash, or grows to an astronomically large but finite slip whose cost alone gives it no
    /// weight; the discrete expert's grid rollouts therefore use the env's sub-steps
    /// (`best_grid_action`).
    pub substeps: Option<usize>,
    /// Throttle bounds of the samples (normalised). Default `[-1, 1]`.
    pub throttle_range: [f64; 2],
    /// Warm-start from the shifted last plan. Default true.
    pub warm_start: bool,
    /// Clearance (m) added to the env's cone hit radius in the rollouts, for the difference
    /// between the rollouts' 2 sub-steps and the env's 5. Default 0.05.
    #[serde(default = "default_obstacle_margin")]
    pub obstacle_margin: f64,
    /// Smooth the plan after each update with the 5-point quadratic Savitzky–Golay filter
    /// `(−3, 12, 17, 12, −3) / 35` over time, the last two applied controls padding its start
    /// and the last planned control its end, as AutoRally's `savitskyGolay()` does after every
    /// iteration. Default true. Without it the warm-started plan is a random walk of the weighted
    /// noise (each control is updated about H times before it is applied): two independent
    /// experts on the same states differed by 0.40 rms in normalised steering, more than the
    /// labels' own 0.34 rms (`docs/racing.md`, "The expert's labels").
    #[serde(default = "default_smooth")]
    pub smooth: bool,
}

fn default_obstacle_margin() -> f64 {
    0.05
}

fn default_smooth() -> bool {
    true
}

/// The 5-point quadratic Savitzky–Golay smoothing coefficients (AutoRally's).
const SAVITZKY_GOLAY: [f64; 5] = [-3.0 / 35.0, 12.0 / 35.0, 17.0 / 35.0, 12.0 / 35.0, -3.0 / 35.0];

/// Smooth `plan` in place with [`SAVITZKY_GOLAY`]: the sequence filtered is
/// `[history[0], history[1], plan…, last, last]`; `work` holds it (length `plan.len() + 4`).
fn savitzky_golay(plan: &mut [[f64; 2]], history: [[f64; 2]; 2], work: &mut [[f64; 2]]) {
    let h = plan.len();
    let Some(&last) = plan.last() else { return };
    work[0] = history[0];
    work[1] = history[1];
    work[2..2 + h].copy_from_slice(plan);
    work[2 + h] = last;
    work[3 + h] = last;
    for (t, u) in plan.iter_mut().enumerate() {
        let mut acc = [0.0; 2];
        for (j, c) in SAVITZKY_GOLAY.iter().enumerate() {
            acc[0] += c * work[t + j][0];
            acc[1] += c * work[t + j][1];
        }
        *u = acc;
    }
}

impl Default for RacingMppiConfig {
    fn default() -> Self {
        Self {
            samples: 1000,
            horizon: 40,
            sigma_steer: 0.175,
            sigma_throttle: 0.175,
            temperature: 1.0 / 0.12,
            w_speed: 4.25,
            w_track: 100.0,
            w_slip: 250.0,
            crash_cost: 10_000.0,
            crash_at: 0.8,
            target_speed: None,
            substeps: Some(2),
            throttle_range: [-1.0, 1.0],
            warm_start: true,
            obstacle_margin: default_obstacle_margin(),
            smooth: default_smooth(),
        }
    }
}

/// The racing MPPI expert (see the module docs).
pub struct RacingMppiExpert {
    cfg: RacingMppiConfig,
    plan: Vec<[f64; 2]>,
    noise: Vec<[f64; 2]>,
    costs: Vec<f64>,
    has_plan: bool,
    /// The last two controls returned (oldest first): the smoothing's left padding.
    history: [[f64; 2]; 2],
    /// The smoothing's padded sequence (`horizon + 4`).
    smooth_work: Vec<[f64; 2]>,
}

/// What one rollout needs, shared by the samples.
struct Model<'a> {
    params: &'a VehicleParams,
    track: &'a Track,
    substeps: usize,
    h: f64,
    v_target: f64,
    cones: &'a [Obstacle],
    /// Squared distance within which a rollout hits a cone.
    cone_r2: f64,
}

impl RacingMppiExpert {
    /// An expert for `env`, which must be `Racing-v0`.
    pub fn new(cfg: RacingMppiConfig, env: &dyn Simulator) -> Result<Self, ExpertError> {
        if racing_env(env).is_none() {
            return Err(unfit("mppi-race", &env.spec().id, format!("it plans on {ID}'s vehicle model only")));
        }
        if cfg.samples == 0 || cfg.horizon == 0 || !(cfg.temperature > 0.0) {
            return Err(unfit("mppi-race", ID, "samples, horizon and temperature must be positive"));
        }
        let (k, h) = (cfg.samples, cfg.horizon);
        Ok(Self {
            plan: vec![[0.0; 2]; h],
            noise: vec![[0.0; 2]; k.max(2) * h],
            costs: vec![0.0; k],
            has_plan: false,
            history: [[0.0; 2]; 2],
            smooth_work: vec![[0.0; 2]; h + 4],
            cfg,
        })
    }

    /// The settings.
    pub fn config(&self) -> &RacingMppiConfig {
        &self.cfg
    }

    /// The current nominal plan (normalised `[steer, throttle]` per step).
    pub fn plan(&self) -> &[[f64; 2]] {
        &self.plan
    }

    /// One MPPI iteration from `car` on `env`'s track; returns the controls to apply now.
    pub fn decide(&mut self, env: &Racing, car: VehicleState, seed: u64) -> [f64; 2] {
        let cfg = &self.cfg;
        let (h_len, k_len) = (cfg.horizon, cfg.samples);
        if !(self.has_plan && cfg.warm_start) {
            self.plan.iter_mut().for_each(|u| *u = [0.0, 0.0]);
        }
        let model = Model {
            params: env.params(),
            track: env.track(),
            substeps: cfg.substeps.unwrap_or(env.config().substeps()),
            h: env.config().dt() / cfg.substeps.unwrap_or(env.config().substeps()) as f64,
            v_target: cfg.target_speed.unwrap_or(env.config().target_speed),
            cones: env.obstacles(),
            cone_r2: (env.hit_radius() + cfg.obstacle_margin).powi(2),
        };
        let seg0 = env.segment();
        let plan = &self.plan;
        self.noise[..k_len * h_len]
            .par_chunks_mut(h_len)
            .zip(self.costs.par_iter_mut())
            .enumerate()
            .for_each(|(k, (eps, cost))| {
                let mut rng = Rng::seed_from_u64(seed);
                rng.set_stream(k as u64);
                *cost = rollout(cfg, &model, car, seg0, plan, eps, k == 0, &mut rng);
            });
        let min = self.costs.iter().cloned().fold(f64::INFINITY, f64::min);
        let mut total = 0.0;
        for c in self.costs.iter_mut() {
            *c = (-(*c - min) / cfg.temperature).exp();
            total += *c;
        }
        for t in 0..h_len {
            let (mut d0, mut d1) = (0.0, 0.0);
            for k in 0..k_len {
                let w = self.costs[k];
                let e = self.noise[k * h_len + t];
                d0 += w * e[0];
                d1 += w * e[1];
            }
            let u = &mut self.plan[t];
            u[0] = (u[0] + d0 / total).clamp(-1.0, 1.0);
            u[1] = (u[1] + d1 / total).clamp(cfg.throttle_range[0], cfg.throttle_range[1]);
        }
        if cfg.smooth {
            // AutoRally: the updated control sequence is smoothed before it is applied.
            savitzky_golay(&mut self.plan, self.history, &mut self.smooth_work);
            let lo = [-1.0, cfg.throttle_range[0]];
            let hi = [1.0, cfg.throttle_range[1]];
            for u in self.plan.iter_mut() {
                u[0] = u[0].clamp(lo[0], hi[0]);
                u[1] = u[1].clamp(lo[1], hi[1]);
            }
        }
        let now = self.plan[0];
        self.history = [self.history[1], now];
        self.plan.rotate_left(1);
        let last = self.plan[h_len.saturating_sub(2).min(h_len - 1)];
        self.plan[h_len - 1] = last;
        self.has_plan = true;
        now
    }
}

impl RacingMppiExpert {
    /// For `actions=discrete`: the grid action that, followed by the rest of the plan, has the
    /// lowest cost (one noise-free rollout per grid action). Rounding the plan's first control to
    /// the nearest grid point instead loses the throttle (a planned 0.4 rounds to coasting).
    ///
    /// These 15 rollouts integrate as the env does (its sub-steps, not `substeps`): with the
    /// samples' 2 sub-steps a full-throttle start from rest passes through the speeds (about 0.5
    /// to 1 m/s) where RK4 at 0.025 s is unstable on the yaw-rate mode, the rollout's slip grows
    /// to 1e80 while staying finite, and "coast" won: the discrete expert labelled coasting at
    /// rest and a learner that stopped never started again (found through issue 13's weaving
    /// runs; test `discrete_expert_pulls_away_from_rest`). The samples keep 2 sub-steps: a
    /// diverged sample's weight is 0 either way.
    fn best_grid_action(&mut self, env: &Racing) -> usize {
        let cfg = &self.cfg;
        let sub = env.config().substeps();
        let model = Model {
            params: env.params(),
            track: env.track(),
            substeps: sub,
            h: env.config().dt() / sub as f64,
            v_target: cfg.target_speed.unwrap_or(env.config().target_speed),
            cones: env.obstacles(),
            cone_r2: (env.hit_radius() + cfg.obstacle_margin).powi(2),
        };
        // `decide` has shifted the plan: the applied control is gone, plan[0] is the next one.
        let h_len = self.plan.len();
        let mut trial = std::mem::take(&mut self.noise);
        let (head, eps) = trial.split_at_mut(h_len);
        let mut best = (f64::INFINITY, 0);
        for (i, s) in DISCRETE_STEER.iter().enumerate() {
            for (j, t) in DISCRETE_THROTTLE.iter().enumerate() {
                head[0] = [*s, *t];
                head[1..].copy_from_slice(&self.plan[..h_len - 1]);
                let mut rng = Rng::seed_from_u64(0);
                let c =
                    rollout(cfg, &model, env.car(), env.segment(), head, &mut eps[..h_len], true, &mut rng);
                if c < best.0 {
                    best = (c, i * DISCRETE_THROTTLE.len() + j);
                }
            }
        }
        self.noise = trial;
        best.1
    }
}

/// One sampled rollout: fills `eps` with the noise actually applied (after clipping) and returns
/// its cost.
#[allow(clippy::too_many_arguments)]
fn rollout(
    cfg: &RacingMppiConfig,
    m: &Model<'_>,
    car: VehicleState,
    seg0: usize,
    plan: &[[f64; 2]],
    eps: &mut [[f64; 2]],
    nominal: bool,
    rng: &mut Rng,
) -> f64 {
    let (s0, s1) = (cfg.sigma_steer, cfg.sigma_throttle);
    let (mut x, mut seg, mut cost) = (car, seg0, 0.0);
    let h_len = plan.len();
    for t in 0..h_len {
        let u = plan[t];
        let (e0, e1) = if nominal {
            (0.0, 0.0)
        } else {
            let a: f64 = StandardNormal.sample(rng);
            let b: f64 = StandardNormal.sample(rng);
            (a * s0, b * s1)
        };
        let steer = (u[0] + e0).clamp(-1.0, 1.0);
        let throttle = (u[1] + e1).clamp(cfg.throttle_range[0], cfg.throttle_range[1]);
        let e = [steer - u[0], throttle - u[1]];
        eps[t] = e;
        cost += cfg.temperature * (u[0] * e[0] / (s0 * s0) + u[1] * e[1] / (s1 * s1));
        x = vehicle::step(m.params, &x, Controls { steer, throttle }, m.substeps, m.h);
        let p = m.track.project(x.x, x.y, seg);
        seg = p.segment;
        let n = p.normalised_offset();
        let hit = m.cones.iter().any(|o| (o.x - x.x).powi(2) + (o.y - x.y).powi(2) < m.cone_r2);
        if !x.is_finite() || n >= cfg.crash_at || hit {
            cost += cfg.crash_cost * (h_len - t) as f64;
            eps[t + 1..].iter_mut().for_each(|e| *e = [0.0, 0.0]);
            return cost;
        }
        let dv = x.v - m.v_target;
        cost +=
            cfg.w_speed * dv * dv + cfg.w_track * ((n - 0.5).max(0.0) * 2.0) + cfg.w_slip * x.slip * x.slip;
    }
    cost
}

impl Expert for RacingMppiExpert {
    fn label(&mut self, sim: &dyn Simulator, _obs: &[f32], rng: &mut Rng) -> Result<Action, ExpertError> {
        let env = racing_env(sim).ok_or_else(|| unfit("mppi-race", &sim.spec().id, format!("not {ID}")))?;
        let u = self.decide(env, env.car(), rng.next_u64());
        if env.config().discrete {
            return Ok(Action::Discrete(self.best_grid_action(env)));
        }
        Ok(Action::continuous(&[u[0] as f32, u[1] as f32]))
    }

    fn reset(&mut self) {
        self.has_plan = false;
        self.history = [[0.0; 2]; 2];
    }

    fn name(&self) -> String {
        "mppi-race".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn savitzky_golay_keeps_cubics_inside_and_shrinks_white_noise_by_17_over_35() {
        // Away from the padded ends the 5-point quadratic filter reproduces any cubic exactly.
        let f = |t: f64| 0.3 - 0.2 * t + 0.05 * t * t - 0.004 * t * t * t;
        let h = 12;
        let mut plan: Vec<[f64; 2]> = (0..h).map(|t| [f(t as f64), -f(t as f64)]).collect();
        let history = [[f(-2.0), -f(-2.0)], [f(-1.0), -f(-1.0)]];
        let mut work = vec![[0.0; 2]; h + 4];
        savitzky_golay(&mut plan, history, &mut work);
        for (t, u) in plan.iter().enumerate().take(h - 2) {
            assert!((u[0] - f(t as f64)).abs() < 1e-12 && (u[1] + f(t as f64)).abs() < 1e-12, "t {t}: {u:?}");
        }
        // Independent unit-variance noise leaves with variance Σ c² = 595 / 1225 = 17 / 35.
        let sum_sq: f64 = SAVITZKY_GOLAY.iter().map(|c| c * c).sum();
        assert!((sum_sq - 17.0 / 35.0).abs() < 1e-15);
        assert!((SAVITZKY_GOLAY.iter().sum::<f64>() - 1.0).abs() < 1e-15, "a constant passes");
    }
}
