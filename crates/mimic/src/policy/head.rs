//! Policy heads: how a policy turns the model's raw outputs into a distribution, a loss and its
//! gradient (categorical for `Discrete` actions, Gaussian or a mixture for `Box` ones), and actions.

use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use smallvec::SmallVec;

use super::*;
use crate::env::{Action, ActionVec, Space};
use crate::nn::Loss;
use crate::nn::{cross_entropy_row, gaussian_log_density, gaussian_nll_row, log_softmax_at};
use crate::numeric::argmax;
use crate::rng::Rng;

/// How a policy turns the model's raw outputs into an action distribution, a loss and actions
/// (see the module docs: a head is its width, its loss and gradient on the raw outputs, and
/// mode/sample/log-probability).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyHead {
    /// Logits of a categorical distribution (cross-entropy).
    Categorical,
    /// A Gaussian mean with σ = 1 (trained by MSE; sampling and log-probabilities use σ = 1).
    UnitGaussian,
    /// A diagonal Gaussian with a state-independent learned `log σ` (Gaussian NLL).
    Gaussian,
    /// A mixture of `k` diagonal Gaussians whose mixing logits, means and log-stds are all raw
    /// outputs ([`crate::policy::mixture`]), trained by its negative log-likelihood.
    Mixture {
        /// Number of components.
        k: usize,
    },
}

impl PolicyHead {
    /// The head a loss implies on an action space (`None`: the loss does not fit it).
    pub fn for_loss(loss: Loss, space: &Space) -> Option<Self> {
        match (loss, space) {
            (Loss::CrossEntropy, Space::Discrete(_)) => Some(PolicyHead::Categorical),
            (Loss::Mse, Space::Box(_)) => Some(PolicyHead::UnitGaussian),
            (Loss::GaussianNll, Space::Box(_)) => Some(PolicyHead::Gaussian),
            (Loss::GaussianMixture { k }, Space::Box(_)) if k >= 1 => Some(PolicyHead::Mixture { k }),
            _ => None,
        }
    }
    /// Raw outputs the model must produce: actions (categorical) or action dimensions.
    pub fn width(self, space: &Space) -> usize {
        match (self, space) {
            (_, Space::Discrete(d)) => d.n(),
            (PolicyHead::Mixture { k }, Space::Box(b)) => crate::policy::mixture::width(k, b.dim()),
            (_, Space::Box(b)) => b.dim(),
        }
    }
    /// The head's own parameters after the network's (`log σ` of the Gaussian).
    pub fn n_params(self, width: usize) -> usize {
        match self {
            PolicyHead::Gaussian => width,
            PolicyHead::Categorical | PolicyHead::UnitGaussian | PolicyHead::Mixture { .. } => 0,
        }
    }
    /// The loss of one sample on its raw outputs `out`; with `grad = Some((d_out, d_head))` it
    /// also adds `scale · ∂ℓ/∂out` and `scale · ∂ℓ/∂head_params`. A label of the wrong kind gives
    /// NaN.
    pub fn loss_row(
        self,
        out: &[f32],
        label: LabelRef<'_>,
        head_params: &[f32],
        scale: f32,
        grad: Option<(&mut [f32], &mut [f32])>,
    ) -> f64 {
        let n = out.len();
        match (self, label) {
            (PolicyHead::Categorical, LabelRef::Class(c)) => match grad {
                Some((d, _)) => cross_entropy_row(out, c, scale, d),
                None => -log_softmax_at(out, c),
            },
            (PolicyHead::UnitGaussian, LabelRef::Vector(a)) => {
                if let Some((d, _)) = grad {
                    for k in 0..n {
                        d[k] += scale * 2.0 * (out[k] - a[k]) / n as f32;
                    }
                }
                (0..n).map(|j| (out[j] as f64 - a[j] as f64).powi(2)).sum::<f64>() / n as f64
            }
            (PolicyHead::Gaussian, LabelRef::Vector(a)) => match grad {
                Some((d, dh)) => gaussian_nll_row(out, a, head_params, scale, d, dh),
                None => -(0..n)
                    .map(|j| gaussian_log_density(a[j] as f64, out[j] as f64, head_params[j] as f64))
                    .sum::<f64>(),
            },
            (PolicyHead::Mixture { .. }, LabelRef::Vector(a)) => match grad {
                Some((d, _)) => {
                    // ∂ℓ/∂out into a stack buffer (no allocation for widths up to 64), then scaled.
                    let mut g: SmallVec<[f32; 64]> = SmallVec::from_elem(0.0, n);
                    let l = crate::policy::mixture::nll_and_grad(out, a, &mut g);
                    for (dk, gk) in d.iter_mut().zip(&g) {
                        *dk += scale * gk;
                    }
                    l as f64
                }
                None => crate::policy::mixture::nll(out, a),
            },
            _ => f64::NAN,
        }
    }
    /// The mode: the argmax action (lowest index on ties) or the mean clipped to the bounds.
    pub fn mode(self, out: &[f32], space: &Space) -> Action {
        match space {
            Space::Discrete(_) => Action::Discrete(argmax(out)),
            Space::Box(b) if matches!(self, PolicyHead::Mixture { .. }) => {
                let mut v = ActionVec::from_elem(0.0, b.dim());
                crate::policy::mixture::mode(out, &mut v);
                Action::Continuous(
                    v.iter()
                        .zip(b.low().iter().zip(b.high()))
                        .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
                        .collect(),
                )
            }
            Space::Box(b) => Action::Continuous(
                out.iter().zip(b.low().iter().zip(b.high())).map(|(x, (lo, hi))| x.clamp(*lo, *hi)).collect(),
            ),
        }
    }
    /// A draw: categorical on the softmax, or the Gaussian, clipped to the bounds.
    pub fn sample(self, out: &[f32], head_params: &[f32], space: &Space, rng: &mut Rng) -> Action {
        match space {
            Space::Discrete(_) => {
                let m = out.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
                let z: f64 = out.iter().map(|&x| (x as f64 - m).exp()).sum();
                let mut u = rng.random::<f64>() * z;
                for (i, &x) in out.iter().enumerate() {
                    u -= (x as f64 - m).exp();
                    if u < 0.0 {
                        return Action::Discrete(i);
                    }
                }
                Action::Discrete(out.len() - 1)
            }
            Space::Box(b) if matches!(self, PolicyHead::Mixture { .. }) => {
                let mut v = ActionVec::from_elem(0.0, b.dim());
                crate::policy::mixture::sample(out, rng, &mut v);
                Action::Continuous(
                    v.iter()
                        .zip(b.low().iter().zip(b.high()))
                        .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
                        .collect(),
                )
            }
            Space::Box(b) => {
                let v: ActionVec = (0..out.len())
                    .map(|j| {
                        let sigma =
                            if self == PolicyHead::Gaussian { (head_params[j] as f64).exp() } else { 1.0 };
                        let e: f64 = StandardNormal.sample(rng);
                        ((out[j] as f64 + sigma * e) as f32).clamp(b.low()[j], b.high()[j])
                    })
                    .collect();
                Action::Continuous(v)
            }
        }
    }
    /// `log π(a|s)` from the raw outputs; an action of the wrong kind or size gives `-∞`.
    pub fn log_prob(self, out: &[f32], head_params: &[f32], a: &Action) -> f64 {
        let n = out.len();
        match (self, a) {
            (PolicyHead::Categorical, Action::Discrete(i)) if *i < n => log_softmax_at(out, *i),
            (PolicyHead::Mixture { k }, Action::Continuous(x))
                if crate::policy::mixture::width(k, x.len()) == n =>
            {
                -crate::policy::mixture::nll(out, x)
            }
            (PolicyHead::UnitGaussian | PolicyHead::Gaussian, Action::Continuous(x)) if x.len() == n => (0
                ..n)
                .map(|j| {
                    let ls = if self == PolicyHead::Gaussian { head_params[j] as f64 } else { 0.0 };
                    gaussian_log_density(x[j] as f64, out[j] as f64, ls)
                })
                .sum(),
            _ => f64::NEG_INFINITY,
        }
    }
}
