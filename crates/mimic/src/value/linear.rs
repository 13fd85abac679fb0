//! Linear value functions over a [`Features`] map (Sutton & Barto 2018, §9.4, §10.1).
//!
//! `v̂(s, w) = wᵀφ(s)` and, with one head per action, `q̂(s, a, w) = w_aᵀφ(s)`. The gradient is
//! the feature vector, so the semi-gradient update (eq. 9.7 / 10.1) is
//! `w_a ← w_a + α [U − q̂(S, A, w)] φ(S)`, with per-feature step scales if the features have them
//! (Fourier's `α_i = α/‖c_i‖`).

use super::{check_update, ApproxError, FeatureBuf, FeatureVec, Features, QFunction, ValueFunction};

/// `q̂(s, a) = w_aᵀ φ(s)`: one weight vector per action over state features.
#[derive(Debug)]
pub struct LinearQ {
    features: Box<dyn Features>,
    n_actions: usize,
    /// `n_actions × dim`, head after head
    weights: Vec<f64>,
    buf: FeatureBuf,
}

impl LinearQ {
    /// Zero weights for `n_actions >= 1` heads.
    pub fn new(features: Box<dyn Features>, n_actions: usize) -> Result<Self, ApproxError> {
        if n_actions == 0 {
            return Err(ApproxError::Config("a Q function needs at least one action".into()));
        }
        let len = features.dim().checked_mul(n_actions).ok_or_else(|| {
            ApproxError::Config(format!("{} features x {n_actions} actions is too large", features.dim()))
        })?;
        Ok(Self { features, n_actions, weights: vec![0.0; len], buf: FeatureBuf::new() })
    }
    /// The feature map.
    pub fn features(&self) -> &dyn Features {
        &*self.features
    }
    /// The weights of head `a`.
    pub fn head(&self, a: usize) -> Option<&[f64]> {
        let d = self.features.dim();
        (a < self.n_actions).then(|| &self.weights[a * d..(a + 1) * d])
    }
    /// `∇_w_a q̂(obs, a) = φ(obs)`.
    pub fn gradient(&mut self, obs: &[f32]) -> Result<FeatureVec<'_>, ApproxError> {
        self.features.eval(obs, &mut self.buf)
    }
    fn check_action(&self, a: usize) -> Result<(), ApproxError> {
        if a >= self.n_actions {
            return Err(ApproxError::Action { action: a, n_actions: self.n_actions });
        }
        Ok(())
    }
}

impl QFunction for LinearQ {
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn q(&mut self, obs: &[f32], a: usize) -> Result<f64, ApproxError> {
        self.check_action(a)?;
        let d = self.features.dim();
        let phi = self.features.eval(obs, &mut self.buf)?;
        Ok(phi.dot(&self.weights[a * d..(a + 1) * d]))
    }
    fn q_values(&mut self, obs: &[f32], out: &mut [f64]) -> Result<(), ApproxError> {
        if out.len() != self.n_actions {
            return Err(ApproxError::BufLen { what: "q-values", got: out.len(), expected: self.n_actions });
        }
        let d = self.features.dim();
        let phi = self.features.eval(obs, &mut self.buf)?;
        for (a, o) in out.iter_mut().enumerate() {
            *o = phi.dot(&self.weights[a * d..(a + 1) * d]);
        }
        Ok(())
    }
    fn greedy(&mut self, obs: &[f32]) -> Result<usize, ApproxError> {
        let d = self.features.dim();
        let phi = self.features.eval(obs, &mut self.buf)?;
        // argmax with lowest-index ties, as `numeric::argmax`
        let (mut best, mut best_v) = (0, f64::NEG_INFINITY);
        let mut found = false;
        for a in 0..self.n_actions {
            let v = phi.dot(&self.weights[a * d..(a + 1) * d]);
            if !v.is_nan() && (!found || v > best_v) {
                (best, best_v, found) = (a, v, true);
            }
        }
        Ok(best)
    }
    fn update(&mut self, obs: &[f32], a: usize, target: f64, step_size: f64) -> Result<f64, ApproxError> {
        self.check_action(a)?;
        check_update(target, step_size)?;
        let d = self.features.dim();
        let phi = self.features.eval(obs, &mut self.buf)?;
        let w = &mut self.weights[a * d..(a + 1) * d];
        // S&B eq. 10.1: w_a ← w_a + α [U − q̂(S,A,w)] φ(S)
        let delta = target - phi.dot(w);
        phi.add_scaled(w, step_size * delta, self.features.step_scales());
        Ok(delta)
    }
    fn params(&self) -> &[f64] {
        &self.weights
    }
    fn params_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }
    fn name(&self) -> String {
        format!("linear({}, {} actions)", self.features.spec(), self.n_actions)
    }
}

/// `v̂(s) = wᵀ φ(s)`.
#[derive(Debug)]
pub struct LinearV {
    features: Box<dyn Features>,
    weights: Vec<f64>,
    buf: FeatureBuf,
}

impl LinearV {
    /// Zero weights.
    pub fn new(features: Box<dyn Features>) -> Self {
        let d = features.dim();
        Self { features, weights: vec![0.0; d], buf: FeatureBuf::new() }
    }
    /// The feature map.
    pub fn features(&self) -> &dyn Features {
        &*self.features
    }
    /// `∇_w v̂(obs) = φ(obs)`.
    pub fn gradient(&mut self, obs: &[f32]) -> Result<FeatureVec<'_>, ApproxError> {
        self.features.eval(obs, &mut self.buf)
    }
}

impl ValueFunction for LinearV {
    fn value(&mut self, obs: &[f32]) -> Result<f64, ApproxError> {
        let phi = self.features.eval(obs, &mut self.buf)?;
        Ok(phi.dot(&self.weights))
    }
    fn update(&mut self, obs: &[f32], target: f64, step_size: f64) -> Result<f64, ApproxError> {
        check_update(target, step_size)?;
        let phi = self.features.eval(obs, &mut self.buf)?;
        // S&B eq. 9.7: w ← w + α [U − v̂(S,w)] φ(S)
        let delta = target - phi.dot(&self.weights);
        phi.add_scaled(&mut self.weights, step_size * delta, self.features.step_scales());
        Ok(delta)
    }
    fn params(&self) -> &[f64] {
        &self.weights
    }
    fn params_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }
    fn name(&self) -> String {
        format!("linear({})", self.features.spec())
    }
}
