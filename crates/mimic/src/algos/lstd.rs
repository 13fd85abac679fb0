//! LSTD(0): least-squares temporal-difference prediction (Bradtke & Barto 1996; Sutton & Barto
//! 2018, §9.8, eq. 9.20–9.21): the fixed point of linear semi-gradient TD(0) computed directly from
//! a batch of transitions instead of by stochastic steps.
//!
//! ```text
//! A = Σ_t φ_t (φ_t − γ φ'_t)ᵀ + λ I,   b = Σ_t R_{t+1} φ_t,   w = A⁻¹ b
//! ```
//!
//! with `φ_t = φ(S_t)`, `φ'_t = φ(S_{t+1})`, and `γφ'_t = 0` **only** when the transition
//! terminated (a truncated transition keeps `γφ'_t`: its state has a future). `λ ≥ 0` is a
//! ridge term: regularised LSTD (S&B §9.8 initialise `Â⁻¹ = ε⁻¹ I`, the same regularisation;
//! Bradtke & Barto's recursive form starts the same way). The default is `λ = 1e-3`, so that
//! features with no data do not make `A` singular: a state never left during the run (a hole or
//! goal of FrozenLake, the goal of CliffWalking, a state the policy never reached) has a zero row
//! in `A` and a zero entry in `b`, and gets the weight 0 (its value, for a terminal state). For
//! states with data the bias is of order `λ / (visits of the state)` relative (1e-5 after 100
//! visits); `λ = 0` is exact LSTD and reports a singular `A` as an error. The system is
//! solved by Gaussian elimination with partial pivoting, `O(d³)`; accumulation is `O(d²)` per
//! transition for dense features and `O(k·d)` for `k` active sparse ones.

use serde::{Deserialize, Serialize};

use crate::algos::common::{check_gamma, train_seed, train_seeds, TrainLog, ValueEpisode};
use crate::algos::AlgoError;
use crate::value::{FeatureBuf, FeatureVec, Features};
use crate::env::Env;
use crate::env::Policy;
use crate::rng::Rng;

/// The running sums `A` and `b` of LSTD(0) over transitions.
#[derive(Clone, Debug, PartialEq)]
pub struct LstdAccumulator {
    dim: usize,
    gamma: f64,
    /// `d × d`, row-major
    a: Vec<f64>,
    b: Vec<f64>,
    transitions: u64,
}

impl LstdAccumulator {
    /// Empty sums for `dim` features and discount `gamma ∈ [0, 1]`.
    pub fn new(dim: usize, gamma: f64) -> Result<Self, AlgoError> {
        check_gamma(gamma)?;
        if dim == 0 {
            return Err(AlgoError::Config("LSTD needs at least one feature".into()));
        }
        Ok(Self { dim, gamma, a: vec![0.0; dim * dim], b: vec![0.0; dim], transitions: 0 })
    }

    /// Transitions added so far.
    pub fn transitions(&self) -> u64 {
        self.transitions
    }

    /// Add one transition `(φ(S), R, φ(S'), terminated)`:
    /// `A += φ (φ − γφ')ᵀ` (with `γφ' = 0` if terminated), `b += R φ`.
    pub fn add(&mut self, phi: FeatureVec<'_>, reward: f64, phi_next: FeatureVec<'_>, terminated: bool) {
        let d = self.dim;
        let g = if terminated { 0.0 } else { self.gamma };
        let add_row = |i: usize, x: f64, a: &mut [f64]| {
            // row i of A += x · (φ − γφ')ᵀ
            let row = &mut a[i * d..(i + 1) * d];
            phi.add_scaled(row, x, None);
            if g != 0.0 {
                phi_next.add_scaled(row, -g * x, None);
            }
        };
        match phi {
            FeatureVec::Dense(x) => {
                for (i, &xi) in x.iter().enumerate() {
                    if xi != 0.0 {
                        add_row(i, xi, &mut self.a);
                        self.b[i] += reward * xi;
                    }
                }
            }
            FeatureVec::Sparse(idx) => {
                for &i in idx {
                    add_row(i, 1.0, &mut self.a);
                    self.b[i] += reward;
                }
            }
        }
        self.transitions += 1;
    }

    /// `w = (A + ridge·I)⁻¹ b`; an error if the matrix is singular (features never seen make it
    /// so: add a ridge).
    pub fn solve(&self, ridge: f64) -> Result<Vec<f64>, AlgoError> {
        if !(ridge.is_finite() && ridge >= 0.0) {
            return Err(AlgoError::Config(format!("ridge = {ridge} must be finite and >= 0")));
        }
        let d = self.dim;
        let mut m = self.a.clone();
        for i in 0..d {
            m[i * d + i] += ridge;
        }
        let mut w = self.b.clone();
        solve_in_place(&mut m, &mut w, d)?;
        Ok(w)
    }
}

/// Solve `M x = y` in place (`y` becomes `x`) by Gaussian elimination with partial pivoting.
fn solve_in_place(m: &mut [f64], y: &mut [f64], d: usize) -> Result<(), AlgoError> {
    let scale = m.iter().fold(0.0f64, |s, v| s.max(v.abs())).max(f64::MIN_POSITIVE);
    for col in 0..d {
        let pivot =
            (col..d).max_by(|&i, &j| m[i * d + col].abs().total_cmp(&m[j * d + col].abs())).unwrap_or(col);
        if m[pivot * d + col].abs() <= 1e-12 * scale {
            return Err(AlgoError::Singular(format!(
                "the LSTD matrix A is singular (feature {col} has no independent data); \
                 collect more transitions or add a ridge (e.g. ridge = 1e-3)"
            )));
        }
        if pivot != col {
            for k in 0..d {
                m.swap(col * d + k, pivot * d + k);
            }
            y.swap(col, pivot);
        }
        let p = m[col * d + col];
        for r in col + 1..d {
            let f = m[r * d + col] / p;
            if f != 0.0 {
                for k in col..d {
                    m[r * d + k] -= f * m[col * d + k];
                }
                y[r] -= f * y[col];
            }
        }
    }
    for col in (0..d).rev() {
        let mut s = y[col];
        for k in col + 1..d {
            s -= m[col * d + k] * y[k];
        }
        y[col] = s / m[col * d + col];
    }
    Ok(())
}

/// LSTD(0) prediction's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LstdConfig {
    /// Episodes of experience to collect. Default 100.
    pub episodes: usize,
    /// Discount γ ∈ [0, 1]. Default 1 (episodic prediction).
    pub gamma: f64,
    /// Ridge λ added to A's diagonal (dimensionless, in units of one transition's `φφᵀ`).
    /// Default 1e-3: regularised LSTD (S&B §9.8's `Â⁻¹ = ε⁻¹I`), so that tabular envs with
    /// terminal or unvisited states (FrozenLake, CliffWalking, GridWorld) solve with the
    /// defaults; `0` is exact LSTD and reports a singular A as an error (see the module docs).
    pub ridge: f64,
    /// Run seed (below 10¹²): episode `k` is reset with the run's training episode seed `k`
    /// (`seed · 10⁶ + k`, [`crate::seeds`]). Default 0.
    pub seed: u64,
}

impl Default for LstdConfig {
    fn default() -> Self {
        Self { episodes: 100, gamma: 1.0, ridge: 1e-3, seed: 0 }
    }
}

/// Run `policy` on `env` for `cfg.episodes` episodes, accumulate LSTD(0)'s sums over `features`
/// and solve: the weights `w` of `v̂(s) = wᵀφ(s)` (e.g. for a [`LinearV`](crate::value::LinearV)).
pub fn predict(
    cfg: &LstdConfig,
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    features: &dyn Features,
    rng: &mut Rng,
    mut on_episode: impl FnMut(&ValueEpisode),
) -> Result<(Vec<f64>, TrainLog), AlgoError> {
    let seeds = train_seeds(cfg.seed, cfg.episodes)?;
    let mut acc = LstdAccumulator::new(features.dim(), cfg.gamma)?;
    let dim = env.spec().observation_space.flat_dim();
    let (mut obs, mut next_obs) = (vec![0.0f32; dim], vec![0.0f32; dim]);
    let (mut buf, mut buf_next) = (FeatureBuf::new(), FeatureBuf::new());
    let mut log = TrainLog::default();
    for episode in 0..cfg.episodes {
        env.reset(Some(train_seed(&seeds, episode)?), &mut obs)?;
        policy.reset();
        let (mut ret, mut length) = (0.0, 0);
        loop {
            let action = policy.act(&obs, rng);
            let step = env.step(&action, &mut next_obs)?;
            log.steps += 1;
            ret += step.reward;
            length += 1;
            // A += φ(S)(φ(S) − γφ(S'))ᵀ, γφ(S') = 0 after termination only; b += R φ(S)
            let phi = features.eval(&obs, &mut buf)?;
            let phi_next = features.eval(&next_obs, &mut buf_next)?;
            acc.add(phi, step.reward, phi_next, step.terminated);
            if step.done() {
                let stats = ValueEpisode {
                    episode,
                    ret,
                    length,
                    terminated: step.terminated,
                    epsilon: 0.0,
                    alpha: 0.0,
                };
                log.push(&stats);
                on_episode(&stats);
                break;
            }
            std::mem::swap(&mut obs, &mut next_obs);
        }
    }
    // w = A⁻¹ b
    Ok((acc.solve(cfg.ridge)?, log))
}
