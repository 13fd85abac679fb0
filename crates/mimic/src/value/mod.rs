//! Value functions for value-based RL: tabular and linear in features, the feature maps, and the
//! fitted-Q regressors (trees, k-NN, kernel, a network through `nn`). Floor 4: imports `nn`,
//! `data`, `env`; never `policy` or anything that trains.
//!
//! A [`ValueFunction`] estimates `v̂(s, w) ≈ v_π(s)` and a [`QFunction`] estimates
//! `q̂(s, a, w) ≈ q_π(s, a)`. Both learn by the *semi-gradient* update of Sutton & Barto (2018),
//! eq. 9.7 (state values) and §10.1, eq. 10.1 (action values):
//!
//! ```text
//! w ← w + α [U − q̂(S, A, w)] ∇_w q̂(S, A, w)
//! ```
//!
//! where the target `U` (Monte-Carlo return `G_t`, TD target `R + γ q̂(S', A', w)`, ...) is treated
//! as a constant: "semi" because the target's own dependence on `w` is ignored.
//! [`QFunction::update`] and [`ValueFunction::update`] take `U` and `α` and return the error
//! `δ = U − q̂` measured before the step.
//!
//! For a **linear** approximator `q̂(s, a, w) = w_aᵀ φ(s)` the gradient is the feature vector, so
//! the update is `w_a ← w_a + α δ φ(s)` (S&B §9.4). [`LinearQ`] keeps **one weight vector per
//! action** (one head per action) over state features `φ(s)` from a [`Features`] map, instead of
//! S&B's state-action features `x(s, a)` (§10.1). For discrete actions the two are the same model
//! (take `x(s, a)` = `φ(s)` placed in block `a`), and the per-action form computes all `q̂(s, ·)` from
//! one feature evaluation, which is what ε-greedy selection, Q-learning's max and Expected Sarsa
//! need.
//!
//! **Tabular** approximators ([`TabularQ`], [`TabularV`]) are the special case with one-hot
//! features ([`OneHot`]): the update becomes `Q(S,A) ← Q(S,A) + α [U − Q(S,A)]` (S&B eq. 6.8 form).
//!
//! Approximators keep a scratch feature buffer so that evaluation does not allocate; that is why
//! evaluation takes `&mut self`. Bad input (an observation of the wrong length, an index outside
//! `Discrete(n)`, an action `>= n_actions`, a non-finite target or step size) is an
//! [`ApproxError`], never a panic.
//!
//! [`FeatureSpec`] names an approximator in one string (`tabular`, `tiles:8x8x8`, `fourier:3`,
//! `poly:2`, `rbf:5`), and [`build_q`] / [`build_v`] / [`build_features`] make it for an
//! observation space, checking that it applies.
//!
//! ```
//! use mimic::value::{build_q, FeatureSpec, QFunction};
//! use mimic::env::Space;
//! let spec: FeatureSpec = "tiles:8x8x8".parse().unwrap();
//! let space = Space::flat_box(vec![-1.2, -0.07], vec![0.6, 0.07]); // MountainCar's box
//! let mut q = build_q(&spec, &space, 3, None).unwrap();
//! let obs = [-0.5f32, 0.0];
//! let before = q.q(&obs, 1).unwrap();
//! let delta = q.update(&obs, 1, -1.0, 0.5 / 8.0).unwrap();
//! assert_eq!(delta, -1.0 - before);
//! // 8 active tiles, each moved by α δ: q moves by 8 · (0.5/8) · δ = 0.5 δ.
//! assert!((q.q(&obs, 1).unwrap() - (before + 0.5 * delta)).abs() < 1e-12);
//! ```

pub mod features;
pub mod fitted_q;
pub mod kernel;
pub mod knn;
mod linear;
pub mod regressor;
mod tabular;
pub mod trees;
pub mod weights;

pub use features::{
    BoundsSpec, FeatureBuf, FeatureVec, Features, Fourier, Haar, OneHot, Polynomial, Rbf, Scaling, TileCoding,
};
pub use linear::{LinearQ, LinearV};
pub use tabular::{TabularQ, TabularV};

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::env::Space;

/// The accepted [`FeatureSpec`] forms, quoted in parse errors.
pub const FEATURE_SPEC_FORMS: &str = "tabular, tiles:TILINGSxK1x...xKd[:HASH_SIZE] (or \
tiles:TILINGSxK for K tiles in every dimension), fourier:ORDER[:scaled], haar:LEVELS[:additive], poly:DEGREE, \
rbf:N[:sigma=S][:norm]";

/// Errors from building or using an approximator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ApproxError {
    /// A [`FeatureSpec`] string that does not parse.
    #[error("bad approximator spec '{spec}': {why}; expected one of {FEATURE_SPEC_FORMS}")]
    Spec {
        /// the text given
        spec: String,
        /// what was wrong
        why: String,
    },
    /// The approximator does not apply to this observation space.
    #[error("approximator '{spec}' cannot be used with observation space {space}: {why}")]
    Mismatch {
        /// the spec
        spec: String,
        /// the observation space, displayed
        space: String,
        /// why, and what to use instead
        why: String,
    },
    /// Bounds that cannot scale observations.
    #[error("bad observation bounds: {0}")]
    Bounds(String),
    /// An observation of the wrong length.
    #[error("observation has length {got}, expected {expected}")]
    ObsLen {
        /// length given
        got: usize,
        /// length expected
        expected: usize,
    },
    /// A Discrete observation that is not an index in `0..n`.
    #[error("observation {value} is not a state index in 0..{n}")]
    ObsIndex {
        /// the number given
        value: f32,
        /// number of states
        n: usize,
    },
    /// A non-finite observation component.
    #[error("observation component {index} is {value}, not a finite number")]
    ObsNotFinite {
        /// flat index
        index: usize,
        /// the value
        value: f32,
    },
    /// An action index outside `0..n_actions`.
    #[error("action {action} is out of range for {n_actions} actions")]
    Action {
        /// the action
        action: usize,
        /// number of actions
        n_actions: usize,
    },
    /// A buffer of the wrong length (e.g. for [`QFunction::q_values`]).
    #[error("{what} buffer has length {got}, expected {expected}")]
    BufLen {
        /// which buffer
        what: &'static str,
        /// length given
        got: usize,
        /// length expected
        expected: usize,
    },
    /// A target or step size that is NaN or infinite (or a negative step size).
    #[error("{what} is {value}; it must be finite{extra}")]
    BadNumber {
        /// which number
        what: &'static str,
        /// its value
        value: f64,
        /// extra rule
        extra: &'static str,
    },
    /// Constructor arguments out of range (zero sizes, too many features, ...).
    #[error("{0}")]
    Config(String),
}

/// The index an observation of a `Discrete(n)` space holds (one `f32`).
pub fn discrete_index(obs: &[f32], n: usize) -> Result<usize, ApproxError> {
    if obs.len() != 1 {
        return Err(ApproxError::ObsLen { got: obs.len(), expected: 1 });
    }
    let v = obs[0];
    if v.is_nan() || v < 0.0 || v.fract() != 0.0 || v as usize >= n {
        return Err(ApproxError::ObsIndex { value: v, n });
    }
    Ok(v as usize)
}

pub(crate) fn check_update(target: f64, step_size: f64) -> Result<(), ApproxError> {
    if !target.is_finite() {
        return Err(ApproxError::BadNumber { what: "target", value: target, extra: "" });
    }
    if !step_size.is_finite() || step_size < 0.0 {
        return Err(ApproxError::BadNumber { what: "step size", value: step_size, extra: " and >= 0" });
    }
    Ok(())
}

/// An action-value function `q̂(s, a, w)` over `n_actions` discrete actions, learned by the
/// semi-gradient update (module docs).
pub trait QFunction: Send + fmt::Debug {
    /// Number of actions.
    fn n_actions(&self) -> usize;
    /// `q̂(obs, a)`.
    fn q(&mut self, obs: &[f32], a: usize) -> Result<f64, ApproxError>;
    /// `q̂(obs, a)` for every action, into `out` (length `n_actions`).
    fn q_values(&mut self, obs: &[f32], out: &mut [f64]) -> Result<(), ApproxError>;
    /// `argmax_a q̂(obs, a)`, the lowest index among ties (see [`argmax`](crate::numeric::argmax)).
    fn greedy(&mut self, obs: &[f32]) -> Result<usize, ApproxError>;
    /// Semi-gradient step towards `target` (S&B eq. 10.1):
    /// `w ← w + α (target − q̂(obs, a, w)) ∇_w q̂(obs, a, w)`, `α = step_size`.
    /// Returns `δ = target − q̂(obs, a, w)` before the step.
    fn update(&mut self, obs: &[f32], a: usize, target: f64, step_size: f64) -> Result<f64, ApproxError>;
    /// All parameters, flat (tabular: the table, row `s` = state; linear: head after head).
    fn params(&self) -> &[f64];
    /// All parameters, mutable (to initialise optimistically or load a checkpoint).
    fn params_mut(&mut self) -> &mut [f64];
    /// What it is, e.g. `tabular(16x4)` or `linear(tiles:8x8x8, 3 actions)`.
    fn name(&self) -> String;
}

/// A state-value function `v̂(s, w)`, learned by the semi-gradient update (S&B eq. 9.7):
/// `w ← w + α [U − v̂(S, w)] ∇_w v̂(S, w)`.
pub trait ValueFunction: Send + fmt::Debug {
    /// `v̂(obs)`.
    fn value(&mut self, obs: &[f32]) -> Result<f64, ApproxError>;
    /// Semi-gradient step towards `target`; returns `δ = target − v̂(obs)` before the step.
    fn update(&mut self, obs: &[f32], target: f64, step_size: f64) -> Result<f64, ApproxError>;
    /// All parameters, flat.
    fn params(&self) -> &[f64];
    /// All parameters, mutable.
    fn params_mut(&mut self) -> &mut [f64];
    /// What it is.
    fn name(&self) -> String;
}

impl<Q: QFunction + ?Sized> QFunction for Box<Q> {
    fn n_actions(&self) -> usize {
        (**self).n_actions()
    }
    fn q(&mut self, obs: &[f32], a: usize) -> Result<f64, ApproxError> {
        (**self).q(obs, a)
    }
    fn q_values(&mut self, obs: &[f32], out: &mut [f64]) -> Result<(), ApproxError> {
        (**self).q_values(obs, out)
    }
    fn greedy(&mut self, obs: &[f32]) -> Result<usize, ApproxError> {
        (**self).greedy(obs)
    }
    fn update(&mut self, obs: &[f32], a: usize, target: f64, step_size: f64) -> Result<f64, ApproxError> {
        (**self).update(obs, a, target, step_size)
    }
    fn params(&self) -> &[f64] {
        (**self).params()
    }
    fn params_mut(&mut self) -> &mut [f64] {
        (**self).params_mut()
    }
    fn name(&self) -> String {
        (**self).name()
    }
}

impl<V: ValueFunction + ?Sized> ValueFunction for Box<V> {
    fn value(&mut self, obs: &[f32]) -> Result<f64, ApproxError> {
        (**self).value(obs)
    }
    fn update(&mut self, obs: &[f32], target: f64, step_size: f64) -> Result<f64, ApproxError> {
        (**self).update(obs, target, step_size)
    }
    fn params(&self) -> &[f64] {
        (**self).params()
    }
    fn params_mut(&mut self) -> &mut [f64] {
        (**self).params_mut()
    }
    fn name(&self) -> String {
        (**self).name()
    }
}

/// An approximator named in one string (see [`FEATURE_SPEC_FORMS`]).
///
/// - `tabular`: a table over a `Discrete` observation space ([`TabularQ`]; as features, [`OneHot`]).
/// - `tiles:T x K1 x ... x Kd[:HASH]`: [`TileCoding`] with **T tilings first**, then the number of
///   tiles per dimension; `tiles:TxK` gives every dimension K tiles. So `tiles:8x8x8` on
///   MountainCar's 2-d box is 8 tilings of 8x8 tiles. With `:HASH` the tiles are hashed into
///   `HASH` weights.
/// - `fourier:N[:scaled]`: the order-N [`Fourier`] basis; `:scaled` turns on the per-feature step
///   sizes `α_i = α / ‖c_i‖`.
/// - `poly:N`: [`Polynomial`] features, all monomials of total degree ≤ N.
/// - `rbf:N[:sigma=S][:norm]`: [`Rbf`] with N centres per dimension.
///
/// Serialized as its string.
///
/// ```
/// use mimic::value::FeatureSpec;
/// let s: FeatureSpec = "tiles:8x8x8".parse().unwrap();
/// assert_eq!(s, FeatureSpec::Tiles { tilings: 8, tiles: vec![8, 8], hash_size: None });
/// assert_eq!(s.to_string(), "tiles:8x8x8");
/// assert!("fourier:x".parse::<FeatureSpec>().unwrap_err().to_string().contains("fourier:ORDER"));
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum FeatureSpec {
    /// A table (Discrete observations only).
    Tabular,
    /// Tile coding.
    Tiles {
        /// number of tilings T
        tilings: usize,
        /// tiles per dimension; one entry means the same for every dimension
        tiles: Vec<usize>,
        /// hash the tiles into this many weights
        hash_size: Option<usize>,
    },
    /// Fourier basis.
    Fourier {
        /// order n: coefficients c ∈ {0..n}^d
        order: usize,
        /// per-feature step sizes α / ‖c‖
        scaled_step: bool,
    },
    /// Haar wavelets.
    Haar {
        /// levels L: 2^L cells per dimension
        levels: usize,
        /// tensor product over the dimensions (else additive, per dimension)
        tensor: bool,
    },
    /// Polynomial basis.
    Poly {
        /// maximal total degree
        degree: usize,
    },
    /// Gaussian radial basis functions.
    Rbf {
        /// centres per dimension
        per_dim: usize,
        /// width in the scaled unit box; default 1/(N−1), the grid spacing
        sigma: Option<f64>,
        /// divide by the sum of the features
        normalize: bool,
    },
}

impl fmt::Display for FeatureSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FeatureSpec::Tabular => write!(f, "tabular"),
            FeatureSpec::Tiles { tilings, tiles, hash_size } => {
                write!(f, "tiles:{tilings}")?;
                for k in tiles {
                    write!(f, "x{k}")?;
                }
                if let Some(h) = hash_size {
                    write!(f, ":{h}")?;
                }
                Ok(())
            }
            FeatureSpec::Fourier { order, scaled_step } => {
                write!(f, "fourier:{order}{}", if *scaled_step { ":scaled" } else { "" })
            }
            FeatureSpec::Haar { levels, tensor } => {
                write!(f, "haar:{levels}{}", if *tensor { "" } else { ":additive" })
            }
            FeatureSpec::Poly { degree } => write!(f, "poly:{degree}"),
            FeatureSpec::Rbf { per_dim, sigma, normalize } => {
                write!(f, "rbf:{per_dim}")?;
                if let Some(s) = sigma {
                    write!(f, ":sigma={s}")?;
                }
                if *normalize {
                    write!(f, ":norm")?;
                }
                Ok(())
            }
        }
    }
}

impl From<FeatureSpec> for String {
    fn from(s: FeatureSpec) -> String {
        s.to_string()
    }
}

impl TryFrom<String> for FeatureSpec {
    type Error = ApproxError;
    fn try_from(s: String) -> Result<Self, ApproxError> {
        s.parse()
    }
}

impl FromStr for FeatureSpec {
    type Err = ApproxError;
    fn from_str(text: &str) -> Result<Self, ApproxError> {
        let bad = |why: String| ApproxError::Spec { spec: text.to_string(), why };
        let positive = |s: &str, what: &str, form: &str| -> Result<usize, ApproxError> {
            match s.trim().parse::<usize>() {
                Ok(n) if n > 0 => Ok(n),
                _ => Err(bad(format!("{what} '{s}' is not a positive integer (form {form})"))),
            }
        };
        let parts: Vec<&str> = text.trim().split(':').collect();
        let kind = parts[0].trim();
        match kind {
            "tabular" => {
                if parts.len() != 1 {
                    return Err(bad("tabular takes no parameters".into()));
                }
                Ok(FeatureSpec::Tabular)
            }
            "tiles" => {
                let form = "tiles:TILINGSxK1x...xKd[:HASH_SIZE]";
                if parts.len() < 2 || parts.len() > 3 {
                    return Err(bad(format!("expected {form}")));
                }
                let nums = parts[1]
                    .split('x')
                    .map(|s| positive(s, "tile count", form))
                    .collect::<Result<Vec<_>, _>>()?;
                if nums.len() < 2 {
                    return Err(bad(format!(
                        "'{}' needs the number of tilings and tiles per dimension ({form})",
                        parts[1]
                    )));
                }
                let hash_size = match parts.get(2) {
                    Some(h) => Some(positive(h, "hash size", form)?),
                    None => None,
                };
                Ok(FeatureSpec::Tiles { tilings: nums[0], tiles: nums[1..].to_vec(), hash_size })
            }
            "fourier" => {
                let form = "fourier:ORDER[:scaled]";
                if parts.len() < 2 || parts.len() > 3 {
                    return Err(bad(format!("expected {form}")));
                }
                let order = parts[1].trim().parse::<usize>().map_err(|_| {
                    bad(format!("order '{}' is not a non-negative integer ({form})", parts[1]))
                })?;
                let scaled_step = match parts.get(2).map(|s| s.trim()) {
                    None => false,
                    Some("scaled") => true,
                    Some(o) => return Err(bad(format!("unknown option '{o}' ({form})"))),
                };
                Ok(FeatureSpec::Fourier { order, scaled_step })
            }
            "haar" => {
                let form = "haar:LEVELS[:additive]";
                if parts.len() < 2 || parts.len() > 3 {
                    return Err(bad(format!("expected {form}")));
                }
                let levels = parts[1].trim().parse::<usize>().map_err(|_| {
                    bad(format!("levels '{}' is not a non-negative integer ({form})", parts[1]))
                })?;
                let tensor = match parts.get(2).map(|s| s.trim()) {
                    None => true,
                    Some("additive") => false,
                    Some(o) => return Err(bad(format!("unknown option '{o}' ({form})"))),
                };
                Ok(FeatureSpec::Haar { levels, tensor })
            }
            "poly" => {
                let form = "poly:DEGREE";
                if parts.len() != 2 {
                    return Err(bad(format!("expected {form}")));
                }
                let degree = parts[1].trim().parse::<usize>().map_err(|_| {
                    bad(format!("degree '{}' is not a non-negative integer ({form})", parts[1]))
                })?;
                Ok(FeatureSpec::Poly { degree })
            }
            "rbf" => {
                let form = "rbf:N[:sigma=S][:norm]";
                if parts.len() < 2 {
                    return Err(bad(format!("expected {form}")));
                }
                let per_dim = positive(parts[1], "centres per dimension", form)?;
                if per_dim < 2 {
                    return Err(bad(format!("rbf needs N >= 2 centres per dimension ({form})")));
                }
                let (mut sigma, mut normalize) = (None, false);
                for opt in &parts[2..] {
                    let opt = opt.trim();
                    if opt == "norm" && !normalize {
                        normalize = true;
                    } else if let Some(v) = opt.strip_prefix("sigma=").filter(|_| sigma.is_none()) {
                        match v.parse::<f64>() {
                            Ok(s) if s.is_finite() && s > 0.0 => sigma = Some(s),
                            _ => return Err(bad(format!("sigma '{v}' is not a positive number"))),
                        }
                    } else {
                        return Err(bad(format!("unknown or repeated option '{opt}' ({form})")));
                    }
                }
                Ok(FeatureSpec::Rbf { per_dim, sigma, normalize })
            }
            other => Err(bad(format!("unknown approximator '{other}'"))),
        }
    }
}

fn mismatch(spec: &FeatureSpec, space: &Space, why: &str) -> ApproxError {
    ApproxError::Mismatch { spec: spec.to_string(), space: space.to_string(), why: why.to_string() }
}

/// The feature map a spec names, for `obs_space`.
///
/// `tabular` needs a `Discrete` space (it gives [`OneHot`]); the others need a `Box` space whose
/// bounds are finite or given in `bounds` (see [`BoundsSpec`]). `bounds` with a `Discrete` space is
/// an error.
pub fn build_features(
    spec: &FeatureSpec,
    obs_space: &Space,
    bounds: Option<&BoundsSpec>,
) -> Result<Box<dyn Features>, ApproxError> {
    match (spec, obs_space) {
        (FeatureSpec::Tabular, Space::Discrete(d)) => {
            if bounds.is_some() {
                return Err(mismatch(spec, obs_space, "bounds apply to Box observation spaces only"));
            }
            Ok(Box::new(OneHot::new(d.n())?))
        }
        (FeatureSpec::Tabular, Space::Box(_)) => Err(mismatch(
            spec,
            obs_space,
            "tabular needs a Discrete observation space; use tiles:..., fourier:..., rbf:... \
             (or poly:...) for Box spaces",
        )),
        (_, Space::Discrete(_)) => Err(mismatch(
            spec,
            obs_space,
            "tiles/fourier/rbf/poly features need a Box observation space; use tabular for \
             Discrete spaces",
        )),
        (_, Space::Box(b)) => {
            let scaling = Scaling::from_space(b, bounds)?;
            Ok(match spec {
                FeatureSpec::Tiles { tilings, tiles, hash_size } => {
                    let per_dim = if tiles.len() == 1 {
                        vec![tiles[0]; b.dim()]
                    } else if tiles.len() == b.dim() {
                        tiles.clone()
                    } else {
                        return Err(mismatch(
                            spec,
                            obs_space,
                            &format!(
                                "{} tile counts given for a {}-dimensional observation; give one \
                                 (the same for every dimension) or {} after the number of tilings",
                                tiles.len(),
                                b.dim(),
                                b.dim()
                            ),
                        ));
                    };
                    Box::new(TileCoding::new(scaling, *tilings, per_dim, *hash_size)?)
                }
                FeatureSpec::Fourier { order, scaled_step } => {
                    Box::new(Fourier::new(scaling, *order, *scaled_step)?)
                }
                FeatureSpec::Haar { levels, tensor } => Box::new(Haar::new(scaling, *levels, *tensor)?),
                FeatureSpec::Poly { degree } => Box::new(Polynomial::new(scaling, *degree)?),
                FeatureSpec::Rbf { per_dim, sigma, normalize } => {
                    Box::new(Rbf::new(scaling, *per_dim, *sigma, *normalize)?)
                }
                FeatureSpec::Tabular => unreachable!("handled above"),
            })
        }
    }
}

/// The action-value function a spec names: [`TabularQ`] for `tabular`, else [`LinearQ`] over
/// [`build_features`]. Weights start at zero.
pub fn build_q(
    spec: &FeatureSpec,
    obs_space: &Space,
    n_actions: usize,
    bounds: Option<&BoundsSpec>,
) -> Result<Box<dyn QFunction>, ApproxError> {
    let features = build_features(spec, obs_space, bounds)?;
    match spec {
        FeatureSpec::Tabular => Ok(Box::new(TabularQ::new(features.dim(), n_actions, 0.0)?)),
        _ => Ok(Box::new(LinearQ::new(features, n_actions)?)),
    }
}

/// The state-value function a spec names: [`TabularV`] for `tabular`, else [`LinearV`].
pub fn build_v(
    spec: &FeatureSpec,
    obs_space: &Space,
    bounds: Option<&BoundsSpec>,
) -> Result<Box<dyn ValueFunction>, ApproxError> {
    let features = build_features(spec, obs_space, bounds)?;
    match spec {
        FeatureSpec::Tabular => Ok(Box::new(TabularV::new(features.dim(), 0.0)?)),
        _ => Ok(Box::new(LinearV::new(features))),
    }
}
