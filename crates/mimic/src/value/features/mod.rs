//! Feature maps `φ(s)` for linear approximators (Sutton & Barto 2018, §9.5).
//!
//! A [`Features`] map writes the features of a flat `f32` observation into a reusable
//! [`FeatureBuf`] and returns a borrowed [`FeatureVec`]: dense (`&[f64]`, one number per feature:
//! [`Polynomial`], [`Fourier`], [`Rbf`]) or sparse binary (`&[usize]`, the indices of the features
//! that are 1, the rest 0: [`TileCoding`], [`OneHot`]). After the first call nothing is allocated.
//! A sparse index may appear twice (hashed tile coding, rare collisions); it then counts twice,
//! both in [`FeatureVec::dot`] and in [`FeatureVec::add_scaled`], i.e. the feature's value is 2.
//!
//! The continuous maps work on the observation scaled into the unit box, `s_i = (x_i − low_i) /
//! (high_i − low_i)`, **clipped to [0, 1]** ([`Scaling`]). The bounds come from the `Box` space or,
//! where it is unbounded (CartPole's velocities are ±∞), from the caller ([`BoundsSpec`]); an
//! infinite bound without a replacement is an error.

mod fourier;
mod one_hot;
mod polynomial;
mod rbf;
mod tiles;
mod wavelet;

pub use fourier::Fourier;
pub use one_hot::OneHot;
pub use polynomial::Polynomial;
pub use rbf::Rbf;
pub use tiles::TileCoding;
pub use wavelet::Haar;

use std::fmt;
use std::str::FromStr;

use super::ApproxError;
use crate::env::BoxSpace;

/// A feature vector, borrowed from a [`FeatureBuf`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FeatureVec<'a> {
    /// Every feature's value.
    Dense(&'a [f64]),
    /// Indices of the features equal to 1 (all others are 0).
    Sparse(&'a [usize]),
}

impl FeatureVec<'_> {
    /// `wᵀ φ`. `w` must be at least as long as the feature dimension.
    pub fn dot(&self, w: &[f64]) -> f64 {
        match self {
            FeatureVec::Dense(x) => x.iter().zip(w).map(|(a, b)| a * b).sum(),
            FeatureVec::Sparse(idx) => idx.iter().map(|&i| w[i]).sum(),
        }
    }

    /// `w ← w + c φ`, or with per-feature step scales `w_i ← w_i + c · scale_i · φ_i`.
    pub fn add_scaled(&self, w: &mut [f64], c: f64, scales: Option<&[f64]>) {
        match (self, scales) {
            (FeatureVec::Dense(x), None) => {
                for (wi, xi) in w.iter_mut().zip(x.iter()) {
                    *wi += c * xi;
                }
            }
            (FeatureVec::Dense(x), Some(s)) => {
                for ((wi, xi), si) in w.iter_mut().zip(x.iter()).zip(s) {
                    *wi += c * si * xi;
                }
            }
            (FeatureVec::Sparse(idx), None) => {
                for &i in idx.iter() {
                    w[i] += c;
                }
            }
            (FeatureVec::Sparse(idx), Some(s)) => {
                for &i in idx.iter() {
                    w[i] += c * s[i];
                }
            }
        }
    }

    /// The dense vector of dimension `dim` (allocates: for tests and LSTD set-up, not hot paths).
    pub fn to_dense(&self, dim: usize) -> Vec<f64> {
        match self {
            FeatureVec::Dense(x) => x.to_vec(),
            FeatureVec::Sparse(idx) => {
                let mut v = vec![0.0; dim];
                for &i in idx.iter() {
                    v[i] += 1.0;
                }
                v
            }
        }
    }
}

/// Reusable storage that [`Features::eval`] writes into (output and scratch).
#[derive(Clone, Debug, Default)]
pub struct FeatureBuf {
    dense: Vec<f64>,
    active: Vec<usize>,
    scaled: Vec<f64>,
    ints: Vec<usize>,
}

impl FeatureBuf {
    /// An empty buffer; it grows on the first evaluation and is reused after.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A feature map `φ: observation → ℝ^dim`.
pub trait Features: Send + Sync + fmt::Debug {
    /// Number of features (weights per action head).
    fn dim(&self) -> usize;
    /// Length of the flat observations it takes.
    fn obs_dim(&self) -> usize;
    /// Whether [`Features::eval`] returns [`FeatureVec::Sparse`].
    fn is_sparse(&self) -> bool;
    /// `φ(obs)`, written into `buf`.
    fn eval<'b>(&self, obs: &[f32], buf: &'b mut FeatureBuf) -> Result<FeatureVec<'b>, ApproxError>;
    /// Per-feature step-size multipliers (e.g. Fourier's `1 / ‖c_i‖`), if any: the linear update
    /// becomes `w_i ← w_i + α · scale_i · δ · φ_i`.
    fn step_scales(&self) -> Option<&[f64]> {
        None
    }
    /// The spec string that builds it, e.g. `fourier:3`.
    fn spec(&self) -> String;
}

/// Parsed bounds for scaling Box observations: one entry per flat dimension, `LOW:HIGH` or `_`
/// for "take the space's bound", separated by commas.
///
/// ```
/// use mimic::value::BoundsSpec;
/// // CartPole: keep the bounded x and θ from the space, give the velocities.
/// let b: BoundsSpec = "_,-3:3,_,-3.5:3.5".parse().unwrap();
/// assert_eq!(b.dims(), &[None, Some((-3.0, 3.0)), None, Some((-3.5, 3.5))]);
/// assert!("1:0".parse::<BoundsSpec>().is_err());
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct BoundsSpec {
    dims: Vec<Option<(f64, f64)>>,
}

impl BoundsSpec {
    /// Bounds per dimension; `None` keeps the space's bound. Each given pair must be finite with
    /// `low < high`.
    pub fn new(dims: Vec<Option<(f64, f64)>>) -> Result<Self, ApproxError> {
        for (i, d) in dims.iter().enumerate() {
            if let Some((lo, hi)) = *d {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(ApproxError::Bounds(format!(
                        "dimension {i}: bounds {lo}:{hi} must be finite with low < high"
                    )));
                }
            }
        }
        Ok(Self { dims })
    }
    /// Explicit bounds for every dimension.
    pub fn all(low: &[f64], high: &[f64]) -> Result<Self, ApproxError> {
        if low.len() != high.len() {
            return Err(ApproxError::Bounds(format!("{} lower and {} upper bounds", low.len(), high.len())));
        }
        Self::new(low.iter().zip(high).map(|(&l, &h)| Some((l, h))).collect())
    }
    /// The entries.
    pub fn dims(&self) -> &[Option<(f64, f64)>] {
        &self.dims
    }
}

impl FromStr for BoundsSpec {
    type Err = ApproxError;
    fn from_str(text: &str) -> Result<Self, ApproxError> {
        let mut dims = Vec::new();
        for (i, part) in text.split(',').enumerate() {
            let part = part.trim();
            if part == "_" {
                dims.push(None);
                continue;
            }
            let pair: Vec<&str> = part.split(':').collect();
            let parsed = if pair.len() == 2 {
                pair[0].trim().parse::<f64>().ok().zip(pair[1].trim().parse::<f64>().ok())
            } else {
                None
            };
            match parsed {
                Some(p) => dims.push(Some(p)),
                None => {
                    return Err(ApproxError::Bounds(format!(
                        "entry {i} '{part}' is neither LOW:HIGH nor _ (expected e.g. \
                         '_,-3:3,_,-3.5:3.5', one entry per observation dimension)"
                    )))
                }
            }
        }
        Self::new(dims)
    }
}

impl fmt::Display for BoundsSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.dims.iter().enumerate() {
            if i > 0 {
                write!(f, ",")?;
            }
            match d {
                Some((lo, hi)) => write!(f, "{lo}:{hi}")?,
                None => write!(f, "_")?,
            }
        }
        Ok(())
    }
}

/// Affine map of a Box observation into the unit box, clipped: `s_i = clip((x_i − low_i) /
/// (high_i − low_i), 0, 1)`. Invariant: finite bounds with `low < high`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scaling {
    low: Vec<f64>,
    high: Vec<f64>,
}

impl Scaling {
    /// Explicit finite bounds with `low_i < high_i`.
    pub fn new(low: Vec<f64>, high: Vec<f64>) -> Result<Self, ApproxError> {
        if low.len() != high.len() || low.is_empty() {
            return Err(ApproxError::Bounds(format!(
                "{} lower and {} upper bounds (need the same positive number)",
                low.len(),
                high.len()
            )));
        }
        for i in 0..low.len() {
            if !(low[i].is_finite() && high[i].is_finite() && low[i] < high[i]) {
                return Err(ApproxError::Bounds(format!(
                    "dimension {i}: [{}, {}] must be finite with low < high",
                    low[i], high[i]
                )));
            }
        }
        Ok(Self { low, high })
    }

    /// Bounds from a Box space, with `overrides` replacing the space's bounds where given.
    /// Errors name the first dimension left infinite (or degenerate, `low == high`).
    pub fn from_space(space: &BoxSpace, overrides: Option<&BoundsSpec>) -> Result<Self, ApproxError> {
        let d = space.dim();
        if let Some(o) = overrides {
            if o.dims.len() != d {
                return Err(ApproxError::Bounds(format!(
                    "{} bounds given ('{o}') for a {d}-dimensional observation space",
                    o.dims.len()
                )));
            }
        }
        let (mut low, mut high) = (Vec::with_capacity(d), Vec::with_capacity(d));
        for i in 0..d {
            let given = overrides.and_then(|o| o.dims[i]);
            let (lo, hi) = given.unwrap_or((space.low()[i] as f64, space.high()[i] as f64));
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(ApproxError::Bounds(format!(
                    "observation dimension {i} is unbounded ([{lo}, {hi}]); give explicit bounds \
                     for it, e.g. '{}'",
                    example_bounds(space, i)
                )));
            }
            if lo >= hi {
                return Err(ApproxError::Bounds(format!(
                    "observation dimension {i} has empty range [{lo}, {hi}]; give bounds with low < high"
                )));
            }
            low.push(lo);
            high.push(hi);
        }
        Self::new(low, high)
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }
    /// Lower bounds.
    pub fn low(&self) -> &[f64] {
        &self.low
    }
    /// Upper bounds.
    pub fn high(&self) -> &[f64] {
        &self.high
    }

    /// Scale `obs` into `out` (resized to the dimension; no allocation once it has the capacity).
    pub fn scale_into(&self, obs: &[f32], out: &mut Vec<f64>) -> Result<(), ApproxError> {
        if obs.len() != self.low.len() {
            return Err(ApproxError::ObsLen { got: obs.len(), expected: self.low.len() });
        }
        out.clear();
        for (i, &x) in obs.iter().enumerate() {
            if !x.is_finite() {
                return Err(ApproxError::ObsNotFinite { index: i, value: x });
            }
            let s = (x as f64 - self.low[i]) / (self.high[i] - self.low[i]);
            out.push(s.clamp(0.0, 1.0));
        }
        Ok(())
    }
}

fn example_bounds(space: &BoxSpace, missing: usize) -> String {
    (0..space.dim())
        .map(|i| {
            let (lo, hi) = (space.low()[i], space.high()[i]);
            if i == missing || !(lo.is_finite() && hi.is_finite()) {
                "LOW:HIGH".to_string()
            } else {
                "_".to_string()
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// `(n+1)^d` or an error when it exceeds `limit`.
pub(super) fn checked_pow(base: usize, d: usize, limit: usize, what: &str) -> Result<usize, ApproxError> {
    let mut n: usize = 1;
    for _ in 0..d {
        n = n
            .checked_mul(base)
            .filter(|&n| n <= limit)
            .ok_or_else(|| ApproxError::Config(format!("{what} would have more than {limit} features")))?;
    }
    Ok(n)
}

/// Most features a dense basis may have (Fourier, RBF, polynomial): 2^22.
pub const MAX_DENSE_FEATURES: usize = 1 << 22;
