//! Online learning: Follow-the-Regularized-Leader, online gradient descent, regret. Imports only
//! `rng`; the DAgger-regret experiment builds on it.
//!
//! This module is the theory behind "DAgger is Follow-the-Regularized-Leader" (Ross, Gordon &
//! Bagnell, AISTATS 2011): DAgger aggregates all data seen so far and refits, which is exactly FTRL
//! run on the sequence of per-iteration losses, and FTRL is *no-regret*. Here the game is played
//! on the simplest instance, online linear regression:
//!
//! every round `t = 1..T`
//! 1. the learner picks `θ_t` in the Euclidean ball `Θ = {θ ∈ ℝ^d : ‖θ‖ ≤ D}` ([`Ball`]) using only
//!    rounds `1..t-1` ([`OnlineLearner::parameters`]);
//! 2. an adversary, possibly after seeing `θ_t`, picks `x_t` with `‖x_t‖ ≤ X` and `y_t` with
//!    `|y_t| ≤ Y` ([`DataBounds`], [`adversary`]);
//! 3. the learner suffers `ℓ_t(θ_t) = (θ_tᵀx_t − y_t)²` and updates ([`OnlineLearner::observe`]).
//!
//! The regret against the best fixed parameter in hindsight,
//! `R_T = Σ_t ℓ_t(θ_t) − min_{θ∈Θ} Σ_t ℓ_t(θ)` ([`regret`]), is sublinear for both learners
//! here, so the average regret `R_T/T → 0`:
//! - [`ftrl::Ftrl`]: `θ_t = argmin_{θ∈Θ} Σ_{i<t} ℓ_i(θ) + λ‖θ‖²`, the exact constrained leader;
//!   with a fixed λ, `O(d log T)` on the squared loss ([`ftrl::log_regret_bound`]); with λ tuned
//!   to `G√T/(D√2)` for Lipschitz losses, `O(√T)` by that bound but over-regularised;
//! - [`ogd::Ogd`]: `θ_{t+1} = Π_Θ(θ_t − η_t ∇ℓ_t(θ_t))`, `η_t = D/(G√t)` (Zinkevich 2003),
//!   `O(√T)`. (The `1/(μt)` steps of the `O(log T)` OGD need a μ-strongly convex loss; the
//!   squared loss of one rank-one observation is not, so they are not used.)
//!
//! Both use the gradient bound on the ball, `‖∇ℓ_t(θ)‖ = 2|θᵀx_t − y_t|·‖x_t‖ ≤ G = 2X(DX + Y)`
//! ([`DataBounds::gradient_bound`]). [`experiment::ftrl_regret`] plays every learner against every
//! adversary over a grid of horizons and seeds.
//!
//! Vectors are plain `&[f64]`; matrices are row-major `d·d` slices. `d` is meant to be small
//! (2..10): the dense `O(d²)`/`O(d³)` linear algebra here is written out by hand.

pub mod adversary;
pub mod experiment;
pub mod ftrl;
pub mod ogd;
pub mod regret;

pub use adversary::{Adaptive, Adversary, Drifting, Iid};
pub use experiment::{ftrl_regret, FtrlRegretConfig, FtrlRegretResult};
pub use ftrl::{BallQuadratic, Ftrl};
pub use ogd::Ogd;
pub use regret::{play, GameOutcome, RegretTracker};

use serde::{Deserialize, Serialize};

/// Errors of the online-learning module, reported instead of panicking.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OnlineError {
    /// A vector or matrix has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// which argument
        what: &'static str,
        /// expected length
        expected: usize,
        /// actual length
        got: usize,
    },
    /// A dimension that must be positive (or large enough) is not.
    #[error("dimension {dim} is invalid: {why}")]
    InvalidDimension {
        /// the dimension given
        dim: usize,
        /// why it is rejected
        why: &'static str,
    },
    /// A scalar parameter is out of its allowed range.
    #[error("{name} = {value} is invalid: {why}")]
    InvalidParameter {
        /// parameter name
        name: &'static str,
        /// the value given
        value: f64,
        /// the allowed range
        why: &'static str,
    },
    /// A data point contains NaN or infinity.
    #[error("{what} is not finite (contains {value})")]
    NonFinite {
        /// which argument
        what: &'static str,
        /// the first offending value
        value: f64,
    },
    /// An adversary produced data outside the bounds the regret bound relies on.
    #[error("round {round}: {what} = {value} exceeds its declared bound {bound}")]
    DataOutOfBounds {
        /// the round (1-based)
        round: usize,
        /// `"‖x‖"` or `"|y|"`
        what: &'static str,
        /// the offending magnitude
        value: f64,
        /// the declared bound
        bound: f64,
    },
    /// The configuration is inconsistent.
    #[error("invalid config: {0}")]
    InvalidConfig(String),
}

/// The decision set: the Euclidean ball `{θ : ‖θ‖ ≤ D}` of radius `D > 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ball {
    radius: f64,
}

impl Ball {
    /// The ball of radius `radius` (must be finite and positive).
    pub fn new(radius: f64) -> Result<Self, OnlineError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(OnlineError::InvalidParameter {
                name: "radius",
                value: radius,
                why: "must be finite and > 0",
            });
        }
        Ok(Self { radius })
    }

    /// The radius `D`.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The Euclidean projection `Π(θ) = θ · min(1, D/‖θ‖)`, in place.
    ///
    /// ```
    /// let ball = mimic::online::Ball::new(1.0).unwrap();
    /// let mut v = [3.0, 4.0];
    /// ball.project(&mut v);
    /// assert!((v[0] - 0.6).abs() < 1e-15 && (v[1] - 0.8).abs() < 1e-15);
    /// ```
    pub fn project(&self, theta: &mut [f64]) {
        let n = norm(theta);
        if n > self.radius {
            let s = self.radius / n;
            theta.iter_mut().for_each(|v| *v *= s);
        }
    }

    /// Whether `‖θ‖ ≤ D·(1 + tol)`.
    pub fn contains(&self, theta: &[f64], tol: f64) -> bool {
        norm(theta) <= self.radius * (1.0 + tol)
    }
}

/// Bounds on the adversary's data: `‖x_t‖ ≤ X` (`x_max > 0`) and `|y_t| ≤ Y` (`y_max ≥ 0`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DataBounds {
    x_max: f64,
    y_max: f64,
}

impl DataBounds {
    /// Checked constructor: `x_max` finite and positive, `y_max` finite and non-negative.
    pub fn new(x_max: f64, y_max: f64) -> Result<Self, OnlineError> {
        if !(x_max.is_finite() && x_max > 0.0) {
            return Err(OnlineError::InvalidParameter {
                name: "x_max",
                value: x_max,
                why: "must be finite and > 0",
            });
        }
        if !(y_max.is_finite() && y_max >= 0.0) {
            return Err(OnlineError::InvalidParameter {
                name: "y_max",
                value: y_max,
                why: "must be finite and >= 0",
            });
        }
        Ok(Self { x_max, y_max })
    }

    /// `X`, the bound on `‖x_t‖`.
    pub fn x_max(&self) -> f64 {
        self.x_max
    }

    /// `Y`, the bound on `|y_t|`.
    pub fn y_max(&self) -> f64 {
        self.y_max
    }

    /// `G = 2X(DX + Y)`: for `‖θ‖ ≤ D`, `‖∇ℓ_t(θ)‖ = 2|θᵀx_t − y_t|·‖x_t‖ ≤ 2(DX + Y)·X`.
    ///
    /// It is also the Lipschitz constant of every `ℓ_t` on the ball, which is what the FTRL and
    /// OGD regret bounds use.
    ///
    /// ```
    /// let b = mimic::online::DataBounds::new(1.0, 1.0).unwrap();
    /// assert_eq!(b.gradient_bound(1.0), 4.0);
    /// ```
    pub fn gradient_bound(&self, radius: f64) -> f64 {
        2.0 * self.x_max * (radius * self.x_max + self.y_max)
    }
}

/// A learner for online linear regression with squared loss on a ball.
///
/// Protocol per round: read `θ_t` ([`parameters`](Self::parameters), or
/// [`predict`](Self::predict) `θ_tᵀx`), then reveal the round's data with
/// [`observe`](Self::observe), which moves the learner to `θ_{t+1}`.
pub trait OnlineLearner {
    /// A short name (`"ftrl"`, `"ogd"`).
    fn name(&self) -> &'static str;

    /// The dimension `d` of `θ` and `x`.
    fn dim(&self) -> usize;

    /// The decision set.
    fn ball(&self) -> Ball;

    /// The current decision `θ_t`, computed from rounds `1..t-1` only.
    fn parameters(&self) -> &[f64];

    /// The current prediction `θ_tᵀx`.
    fn predict(&self, x: &[f64]) -> f64 {
        dot(self.parameters(), x)
    }

    /// Reveal round `t`'s data `(x_t, y_t)`, i.e. the loss `ℓ_t(θ) = (θᵀx_t − y_t)²`, and update
    /// to `θ_{t+1}`.
    fn observe(&mut self, x: &[f64], y: f64) -> Result<(), OnlineError>;
}

/// The squared loss `ℓ(θ) = (θᵀx − y)²`.
pub fn squared_loss(theta: &[f64], x: &[f64], y: f64) -> f64 {
    let r = dot(theta, x) - y;
    r * r
}

/// `aᵀb` (over the shorter length).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(u, v)| u * v).sum()
}

/// `‖a‖₂`.
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Checks that `v` has length `dim` and finite entries.
pub(crate) fn check_vec(what: &'static str, v: &[f64], dim: usize) -> Result<(), OnlineError> {
    if v.len() != dim {
        return Err(OnlineError::DimensionMismatch { what, expected: dim, got: v.len() });
    }
    if let Some(&bad) = v.iter().find(|u| !u.is_finite()) {
        return Err(OnlineError::NonFinite { what, value: bad });
    }
    Ok(())
}

/// Checks a scalar is finite.
pub(crate) fn check_scalar(what: &'static str, v: f64) -> Result<(), OnlineError> {
    if !v.is_finite() {
        return Err(OnlineError::NonFinite { what, value: v });
    }
    Ok(())
}

/// Checks a dimension is at least 1.
pub(crate) fn check_dim(dim: usize) -> Result<(), OnlineError> {
    if dim == 0 {
        return Err(OnlineError::InvalidDimension { dim, why: "must be >= 1" });
    }
    Ok(())
}
