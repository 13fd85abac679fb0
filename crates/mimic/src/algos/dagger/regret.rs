//! DAgger as Follow-the-Regularized-Leader (Ross et al. 2011, §4): the regret of the sequence
//! of policies against the best policy in hindsight on the aggregate of all rounds' losses.

use serde::{Deserialize, Serialize};

use super::bc::{self, BcConfig, Demos};
use super::*;
use crate::policy::LearnedPolicy;
use crate::rng::Rng;

/// Settings of the best policy in hindsight ([`hindsight_regret`], [`DaggerTrainer::regret`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HindsightConfig {
    /// The learner of the hindsight minimiser; `None`: the run's own [`DaggerConfig::bc`] (same
    /// policy class, loss and optimiser as the player, so the comparison is within one class
    /// trained one way). Default `None`.
    pub bc: Option<BcConfig>,
    /// Start the minimiser of prefix `n` from that of prefix `n − 1` (true: more optimisation on the
    /// early rounds' data, a tighter estimate of the minimum) or from a fresh initialisation
    /// (false). Default true.
    pub warm_start: bool,
}

impl Default for HindsightConfig {
    fn default() -> Self {
        Self { bc: None, warm_start: true }
    }
}

/// The online-learning quantities after a prefix of `n` rounds (see [`hindsight_regret`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegretRound {
    /// `n`: the prefix is rounds `1..=n` (of those that collected data).
    pub round: usize,
    /// `|D_n|`, pairs of round `n`.
    pub labels: usize,
    /// `ℓ_n(π̂_n)`: the surrogate loss BC minimises (cross-entropy, MSE or Gaussian NLL) of the
    /// policy played in round `n`, on `D_n`.
    pub online_loss: f64,
    /// The 0-1 disagreement of `π̂_n` with the expert on `D_n`.
    pub online_disagreement: f64,
    /// `(1/n) Σ_{i≤n} ℓ_i(π̂_i)`, the player's mean online loss.
    pub mean_online_loss: f64,
    /// `(1/n) Σ_{i≤n}` of the online disagreements.
    pub mean_online_disagreement: f64,
    /// `(1/n) Σ_{i≤n} ℓ_i(π_n^hind)`: the surrogate loss of the best policy in hindsight.
    pub hindsight_loss: f64,
    /// `(1/n) Σ_{i≤n}` of `π_n^hind`'s disagreements on `D_i`.
    pub hindsight_disagreement: f64,
    /// `R_n / n = mean_online_loss − hindsight_loss` (surrogate loss).
    pub avg_regret: f64,
    /// `mean_online_disagreement − hindsight_disagreement` (0-1 loss).
    pub avg_regret_disagreement: f64,
}

/// Per-prefix regrets and the best policy in hindsight on all rounds.
#[derive(Clone, Debug)]
pub struct Hindsight {
    /// One entry per prefix `n = 1..=N`.
    pub rounds: Vec<RegretRound>,
    /// `π_N^hind`, the best policy in hindsight on all `N` rounds.
    pub policy: LearnedPolicy,
}

/// The best policy in hindsight and the average regret of a player, for every prefix of rounds.
///
/// `rounds[i − 1]` is `D_i`, the pairs of round `i` (the expert's labels on the states the player
/// visited), and `online[i − 1] = (ℓ_i(π̂_i), 0-1 disagreement of π̂_i on D_i)` what the player
/// suffered there. The online game's loss of round `i` is the mean over `D_i`,
/// `ℓ_i(π) = (1/|D_i|) Σ_{(s,a*)∈D_i} ℓ(π(s), a*)`, so for each prefix `n`
///
/// `min_{π∈Π} (1/n) Σ_{i≤n} ℓ_i(π) = min_{π∈Π} Σ_{i≤n} Σ_{(s,a*)∈D_i} (1/|D_i|) ℓ(π(s), a*) / n`
///
/// is weighted behavior cloning ([`bc::train_weighted`]) on `D_1 ∪ … ∪ D_n` with every pair of
/// round `i` weighted `1/|D_i|` (unweighted ERM on the union would weight the rounds by their
/// sizes instead, which differ: a round ends after its last full episode). The minimiser is
/// trained with `bc` (or [`HindsightConfig::bc`]), drawing its initialisation, split and
/// minibatches from `rng`.
///
/// Honest caveats: BC's minimisation is stochastic and, for a non-convex class (an MLP) or a
/// finite number of epochs, approximate, so `hindsight_loss` is an upper bound on the true
/// minimum and a small negative regret can be optimisation error. (Negative average regret is
/// also possible in truth: the comparator is one fixed policy, the player changes every round.)
/// The 0-1 column evaluates the surrogate's minimiser, not the 0-1 minimiser (NP-hard in
/// general), so the 0-1 "hindsight" disagreement is an upper bound on the best fixed policy's,
/// and the 0-1 regret reported a lower bound on the 0-1 regret against Π.
pub fn hindsight_regret(
    bc_cfg: &BcConfig,
    rounds: &[Demos],
    online: &[(f64, f64)],
    cfg: &HindsightConfig,
    rng: &mut Rng,
) -> Result<Hindsight, DaggerError> {
    let bc_cfg = cfg.bc.as_ref().unwrap_or(bc_cfg);
    if rounds.is_empty() || rounds.len() != online.len() {
        return Err(DaggerError::Config(format!(
            "hindsight needs at least one round and one online loss per round, got {} rounds and {} losses",
            rounds.len(),
            online.len()
        )));
    }
    if let Some(i) = rounds.iter().position(Demos::is_empty) {
        return Err(DaggerError::Config(format!("round {} has no data: ℓ_{} is undefined", i + 1, i + 1)));
    }
    let mut union = Demos::new(rounds[0].observation_space(), rounds[0].action_space());
    let mut weights: Vec<f64> = Vec::new();
    let mut policy: Option<LearnedPolicy> = None;
    let (mut sum_loss, mut sum_dis) = (0.0, 0.0);
    let mut out = Vec::with_capacity(rounds.len());
    for (k, (d_n, &(loss_n, dis_n))) in rounds.iter().zip(online).enumerate() {
        let n = k + 1;
        // D_1 ∪ … ∪ D_n, each pair of round i weighted 1/|D_i|.
        union.extend(d_n)?;
        weights.extend(std::iter::repeat_n(1.0 / d_n.len() as f64, d_n.len()));
        // π_n^hind ≈ argmin_π (1/n) Σ_{i≤n} ℓ_i(π).
        let init = if cfg.warm_start { policy.take() } else { None };
        let (mut p, _) = bc::train_weighted(bc_cfg, &union, Some(&weights), init, rng, |_| {})?;
        // The player's (1/n) Σ ℓ_i(π̂_i) and the comparator's (1/n) Σ ℓ_i(π_n^hind).
        sum_loss += loss_n;
        sum_dis += dis_n;
        let (mut h_loss, mut h_dis) = (0.0, 0.0);
        for d_i in &rounds[..n] {
            h_loss += p.mean_loss(d_i.obs(), d_i.labels(), None);
            h_dis += p.disagreement(d_i.obs(), d_i.labels(), None, bc_cfg.disagreement_tol);
        }
        let nf = n as f64;
        let (mean_online_loss, mean_online_disagreement) = (sum_loss / nf, sum_dis / nf);
        let (hindsight_loss, hindsight_disagreement) = (h_loss / nf, h_dis / nf);
        out.push(RegretRound {
            round: n,
            labels: d_n.len(),
            online_loss: loss_n,
            online_disagreement: dis_n,
            mean_online_loss,
            mean_online_disagreement,
            hindsight_loss,
            hindsight_disagreement,
            // R_n / n = (1/n) Σ ℓ_i(π̂_i) − min_π (1/n) Σ ℓ_i(π)
            avg_regret: mean_online_loss - hindsight_loss,
            avg_regret_disagreement: mean_online_disagreement - hindsight_disagreement,
        });
        policy = Some(p);
    }
    Ok(Hindsight { rounds: out, policy: policy.expect("at least one round") })
}
