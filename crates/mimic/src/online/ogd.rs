//! Online (projected) gradient descent on the ball (Zinkevich, ICML 2003).
//!
//! `θ_1 = 0`, and after round `t`
//!
//! `θ_{t+1} = Π_Θ(θ_t − η_t ∇ℓ_t(θ_t))`, `∇ℓ_t(θ) = 2(θᵀx_t − y_t)x_t`, `η_t = D/(G√t)`,
//!
//! with `Π_Θ` the Euclidean projection onto `Θ = {‖θ‖ ≤ D}` and `G = 2X(DX + Y)` the gradient
//! bound on the ball ([`super::DataBounds::gradient_bound`]).
//!
//! **Regret bound** ([`regret_bound`]). Zinkevich (2003, Thm 1) / Hazan (2016, "Introduction to
//! Online Convex Optimization", Thm 3.1): with step sizes `η_t = c/√t` and a decision set of
//! *diameter* `Δ`, `R_T ≤ Δ²√T/(2c) + c·G²·√T` (from
//! `‖θ_{t+1} − u‖² ≤ ‖θ_t − u‖² − 2η_t∇ℓ_t(θ_t)ᵀ(θ_t − u) + η_t²G²`, convexity, telescoping, and
//! `Σ_t 1/√t ≤ 2√T`). Hazan's `(3/2)·Δ·G·√T` is the case `c = Δ/G`; the ball of *radius* `D` has
//! diameter `Δ = 2D`, and the step `c = D/G = Δ/(2G)` used here gives the same value,
//! `Δ·G·√T + (Δ/2)·G·√T = (3/2)·Δ·G·√T`, i.e.
//!
//! `R_T ≤ 3·D·G·√T`.
//!
//! (Writing `(3/2)·D·G·√T` with `D` the radius would be off by a factor of 2.)

use super::{check_dim, check_scalar, check_vec, dot, Ball, DataBounds, OnlineError, OnlineLearner};

/// The OGD regret bound for `η_t = D/(G√t)` on the radius-`D` ball: `3·D·G·√T`
/// (Hazan 2016, Thm 3.1, with diameter `2D`; see the module docs).
pub fn regret_bound(radius: f64, gradient_bound: f64, horizon: usize) -> f64 {
    3.0 * radius * gradient_bound * (horizon as f64).sqrt()
}

/// Projected online gradient descent with `η_t = D/(G√t)`.
///
/// ```
/// use mimic::online::{Ball, DataBounds, Ogd, OnlineLearner};
/// let mut o = Ogd::new(1, Ball::new(1.0).unwrap(), DataBounds::new(1.0, 1.0).unwrap()).unwrap();
/// assert_eq!(o.step_size(1), 0.25); // D/(G√1), G = 2·1·(1·1 + 1) = 4
/// o.observe(&[1.0], 1.0).unwrap();
/// // θ_2 = Π(0 − 0.25·2(0 − 1)·1) = 0.5
/// assert!((o.parameters()[0] - 0.5).abs() < 1e-15);
/// ```
#[derive(Debug, Clone)]
pub struct Ogd {
    d: usize,
    ball: Ball,
    bounds: DataBounds,
    g: f64,
    theta: Vec<f64>,
    rounds: usize,
}

impl Ogd {
    /// OGD in dimension `dim` on `ball`, with `G` derived from the adversary's `bounds`.
    pub fn new(dim: usize, ball: Ball, bounds: DataBounds) -> Result<Self, OnlineError> {
        check_dim(dim)?;
        Ok(Self {
            d: dim,
            ball,
            bounds,
            g: bounds.gradient_bound(ball.radius()),
            theta: vec![0.0; dim],
            rounds: 0,
        })
    }

    /// The gradient bound `G = 2X(DX + Y)`.
    pub fn gradient_bound(&self) -> f64 {
        self.g
    }

    /// The data bounds `G` was derived from.
    pub fn data_bounds(&self) -> DataBounds {
        self.bounds
    }

    /// `η_t = D/(G√t)` for round `t ≥ 1`.
    pub fn step_size(&self, t: usize) -> f64 {
        self.ball.radius() / (self.g * (t as f64).sqrt())
    }

    /// Rounds observed so far.
    pub fn rounds(&self) -> usize {
        self.rounds
    }
}

impl OnlineLearner for Ogd {
    fn name(&self) -> &'static str {
        "ogd"
    }

    fn dim(&self) -> usize {
        self.d
    }

    fn ball(&self) -> Ball {
        self.ball
    }

    fn parameters(&self) -> &[f64] {
        &self.theta
    }

    fn observe(&mut self, x: &[f64], y: f64) -> Result<(), OnlineError> {
        check_vec("x", x, self.d)?;
        check_scalar("y", y)?;
        self.rounds += 1;
        let t = self.rounds;
        // ∇ℓ_t(θ_t) = 2(θ_tᵀx_t − y_t)x_t.
        let scale = 2.0 * (dot(&self.theta, x) - y);
        // Zinkevich (2003) eq. 1: θ_{t+1} = Π(θ_t − η_t ∇ℓ_t(θ_t)), η_t = D/(G√t).
        let eta = self.step_size(t);
        for (th, xi) in self.theta.iter_mut().zip(x) {
            *th -= eta * scale * xi;
        }
        self.ball.project(&mut self.theta);
        Ok(())
    }
}
