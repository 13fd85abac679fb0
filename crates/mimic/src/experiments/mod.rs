//! The lecture's claims as experiments: pure data in, pure data out (the CLI prints and plots).
//! The top floor: may import anything below.
//!
//! - [`distribution_shift`]: the three-state MDP where behavior cloning's supervised error `ε`
//!   becomes a value gap `εγ/(1−γ)²`, exact and by Monte-Carlo;
//! - [`compounding_error`]: BC's cost gap grows as `O(εT²)` and DAgger's as `O(εT)` on
//!   [`Tightrope`](crate::envs::toytext::Tightrope), with fitted log-log exponents;
//! - [`dagger_regret`]: DAgger as Follow-the-Leader (Ross, Gordon & Bagnell 2011, §4): per-round
//!   online losses, the best policy in hindsight, average regret per round; exact with
//!   [`TabularErm`] on discrete observations, or through the main trainer
//!   ([`crate::algos::dagger::DaggerTrainer`], a learned policy) on any env with an expert.
//!
//! The learner of the tabular experiments is [`TabularErm`]: the tabular policy class over a discrete
//! observation, trained by empirical risk minimisation of the 0-1 loss (a weighted majority vote of
//! the expert's labels per observation). It is the smallest class in which the lecture's
//! arguments are exact; observations absent from the data get the majority label of the whole
//! data set (the class's tie-break, stated so that results are reproducible).
//!
//! Each experiment takes a serde config (`deny_unknown_fields`, a `default` preset and a `quick`
//! one for tests) and a progress callback `FnMut(done, total)`; randomness comes from
//! [`crate::rng::split`] of the config's seed, so the same config gives the same numbers.
//!
//! Episode seeds follow the library's scheme ([`crate::seeds`]): seed `k` of an experiment runs
//! with run seed `seed + k`; the episodes a learner trains on (expert demonstrations, DAgger's and
//! BC's rollouts) are consecutive [`Purpose::Train`](crate::seeds::Purpose::Train) episodes of
//! that run seed, and Monte-Carlo estimates that are reported are
//! [`Purpose::Report`](crate::seeds::Purpose::Report) episodes, each episode its own seed. Each
//! experiment's docs say which episode indices hold what.

pub mod car_on_hill;
pub mod compounding_error;
pub mod dagger_regret;
pub mod distribution_shift;
pub mod failure_modes;
pub mod racing;

use crate::numeric::argmax;

/// Errors of the experiments (bad configuration, or a failing environment or solver).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExperimentError {
    /// A configuration value out of its range.
    #[error("config: {0}")]
    Config(String),
    /// The environment failed (boxed: `EnvError` is large).
    #[error(transparent)]
    Env(Box<crate::env::EnvError>),
    /// Dynamic programming failed.
    #[error(transparent)]
    Dp(#[from] crate::env::dp::DpError),
    /// The DAgger trainer, its learner or its expert failed (the message of the error).
    #[error("DAgger: {0}")]
    Dagger(String),
}

impl From<crate::algos::dagger::DaggerError> for ExperimentError {
    fn from(e: crate::algos::dagger::DaggerError) -> Self {
        ExperimentError::Dagger(e.to_string())
    }
}

impl From<crate::seeds::SeedError> for ExperimentError {
    fn from(e: crate::seeds::SeedError) -> Self {
        ExperimentError::Config(e.to_string())
    }
}

/// Consecutive episodes of one purpose of a run's seed scheme, from a first index on: each
/// [`next`](Self::next) is the reset seed of the next episode.
#[derive(Clone, Debug)]
pub(crate) struct SeedCursor {
    seeds: crate::seeds::EpisodeSeeds,
    purpose: crate::seeds::Purpose,
    next: u64,
}

impl SeedCursor {
    /// Episodes `first, first + 1, …` of `purpose`.
    pub(crate) fn new(seeds: crate::seeds::EpisodeSeeds, purpose: crate::seeds::Purpose, first: u64) -> Self {
        Self { seeds, purpose, next: first }
    }
    /// The seed of the next episode (an error past the scheme's 10⁶ episodes per purpose).
    pub(crate) fn next_seed(&mut self) -> Result<u64, crate::seeds::SeedError> {
        let s = self.seeds.seed(self.purpose, self.next)?;
        self.next += 1;
        Ok(s)
    }
}

impl From<crate::env::EnvError> for ExperimentError {
    fn from(e: crate::env::EnvError) -> Self {
        ExperimentError::Env(Box::new(e))
    }
}

/// The tabular policy class over `Discrete(n_obs)` observations, trained by ERM of the 0-1 loss.
///
/// `fit` returns, for every observation, the action with the largest total label weight
/// (ties: the lowest action index); an observation with no data gets the majority label of the
/// whole data set. This minimises `Σ_k w_k 1(π(o_k) ≠ a_k)` over all deterministic tabular
/// policies exactly.
///
/// ```
/// # use mimic::experiments::TabularErm;
/// let mut erm = TabularErm::new(3, 2);
/// erm.add(0, 1, 1.0);
/// erm.add(0, 1, 1.0);
/// erm.add(0, 0, 1.0);
/// erm.add(1, 0, 0.5);
/// // obs 0: majority 1; obs 1: 0; obs 2 (unseen): the overall majority, 1.
/// assert_eq!(erm.fit(), vec![1, 0, 1]);
/// assert_eq!(erm.count(2), 0.0);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct TabularErm {
    n_obs: usize,
    n_actions: usize,
    /// `w[o * n_actions + a]`: total weight of label `a` at observation `o`.
    w: Vec<f64>,
}

impl TabularErm {
    /// An empty data set for `n_obs` observations and `n_actions` actions.
    pub fn new(n_obs: usize, n_actions: usize) -> Self {
        Self { n_obs, n_actions, w: vec![0.0; n_obs * n_actions] }
    }
    /// Add the expert's label `action` at observation `obs` with weight `weight`.
    ///
    /// Panics if `obs` or `action` are out of range (callers take them from the env's spaces).
    pub fn add(&mut self, obs: usize, action: usize, weight: f64) {
        assert!(obs < self.n_obs && action < self.n_actions, "label ({obs}, {action}) out of range");
        self.w[obs * self.n_actions + action] += weight;
    }
    /// Add every label of another data set.
    pub fn merge(&mut self, other: &TabularErm) {
        for (a, b) in self.w.iter_mut().zip(&other.w) {
            *a += b;
        }
    }
    /// Total weight of the labels at `obs`.
    pub fn count(&self, obs: usize) -> f64 {
        self.w[obs * self.n_actions..(obs + 1) * self.n_actions].iter().sum()
    }
    /// Total weight of all labels.
    pub fn total(&self) -> f64 {
        self.w.iter().sum()
    }
    /// The ERM policy (see the type's docs).
    pub fn fit(&self) -> Vec<usize> {
        let na = self.n_actions;
        let mut overall = vec![0.0; na];
        for row in self.w.chunks(na) {
            for (o, w) in overall.iter_mut().zip(row) {
                *o += w;
            }
        }
        let fallback = argmax(&overall);
        self.w
            .chunks(na)
            .map(|row| if row.iter().sum::<f64>() > 0.0 { argmax(row) } else { fallback })
            .collect()
    }
    /// The weighted 0-1 loss `Σ w 1(π(o) ≠ a) / Σ w` of `policy` on these labels (0 when empty).
    pub fn loss(&self, policy: &[usize]) -> f64 {
        let total = self.total();
        if total == 0.0 {
            return 0.0;
        }
        let na = self.n_actions;
        let wrong: f64 = self
            .w
            .chunks(na)
            .zip(policy)
            .map(|(row, &p)| row.iter().enumerate().filter(|(a, _)| *a != p).map(|(_, w)| w).sum::<f64>())
            .sum();
        wrong / total
    }
    /// This data set with every weight multiplied by `factor`.
    pub fn scaled(&self, factor: f64) -> Self {
        Self { n_obs: self.n_obs, n_actions: self.n_actions, w: self.w.iter().map(|w| w * factor).collect() }
    }
}

/// Mean and sample standard deviation (`n − 1` in the denominator; 0 for one value).
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = xs.iter().sum::<f64>() / n;
    if xs.len() == 1 {
        return (m, 0.0);
    }
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

/// The Wilson score interval of a binomial proportion: `(low, high)` for `k` successes in `n`
/// trials at normal quantile `z` (Wilson 1927). Unlike `p̂ ± z√(p̂(1−p̂)/n)` it stays honest when
/// `p̂` is 0 or 1.
///
/// ```
/// let (lo, hi) = mimic::experiments::wilson_interval(0, 100, 1.96);
/// assert_eq!(lo, 0.0);
/// assert!(hi > 0.03 && hi < 0.04);
/// ```
pub fn wilson_interval(k: usize, n: usize, z: f64) -> (f64, f64) {
    let n_f = n as f64;
    let p = k as f64 / n_f;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n_f)) / (1.0 + z2 / n_f);
    let half = z / (1.0 + z2 / n_f) * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// A least-squares line `y = intercept + slope · x` with the slope's confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineFit {
    /// Fitted slope.
    pub slope: f64,
    /// Fitted intercept.
    pub intercept: f64,
    /// Standard error of the slope.
    pub slope_se: f64,
    /// Lower end of the 95% confidence interval of the slope (Student t, `n − 2` degrees).
    pub slope_lo: f64,
    /// Upper end of the 95% confidence interval of the slope.
    pub slope_hi: f64,
    /// Number of points.
    pub n: usize,
}

/// Ordinary least squares of `y` on `x` (at least 3 points with distinct `x`).
///
/// ```
/// let f = mimic::experiments::fit_line(&[0.0, 1.0, 2.0], &[1.0, 3.0, 5.0]).unwrap();
/// assert!((f.slope - 2.0).abs() < 1e-12 && (f.intercept - 1.0).abs() < 1e-12);
/// ```
pub fn fit_line(x: &[f64], y: &[f64]) -> Option<LineFit> {
    let n = x.len();
    if n < 3 || y.len() != n {
        return None;
    }
    let nf = n as f64;
    let mx = x.iter().sum::<f64>() / nf;
    let my = y.iter().sum::<f64>() / nf;
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let sse: f64 = x.iter().zip(y).map(|(a, b)| (b - intercept - slope * a).powi(2)).sum();
    let slope_se = (sse / (nf - 2.0) / sxx).sqrt();
    let t = t975(n - 2);
    Some(LineFit {
        slope,
        intercept,
        slope_se,
        slope_lo: slope - t * slope_se,
        slope_hi: slope + t * slope_se,
        n,
    })
}

/// The 97.5% quantile of Student's t with `df` degrees of freedom (table to 30, then the
/// normal's 1.96 plus the first correction term `(z³ + z)/(4 df)`).
fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => T[df - 1],
        _ => {
            let z = 1.959964;
            z + (z * z * z + z) / (4.0 * df as f64)
        }
    }
}

/// Solve the dense `n × n` system `A x = b` (row-major) by Gaussian elimination with partial
/// pivoting; `None` if singular.
pub(crate) fn solve_dense(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))?;
        if a[piv * n + col].abs() < 1e-14 {
            return None;
        }
        if piv != col {
            for k in 0..n {
                a.swap(piv * n + k, col * n + k);
            }
            b.swap(piv, col);
        }
        for row in col + 1..n {
            let f = a[row * n + col] / a[col * n + col];
            if f != 0.0 {
                for k in col..n {
                    a[row * n + k] -= f * a[col * n + k];
                }
                b[row] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row * n + k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row * n + row];
    }
    Some(x)
}

/// A test wrapper that records every reset seed of the simulator it wraps (copies share the log).
#[cfg(test)]
pub(crate) struct SeedLog {
    inner: Box<dyn crate::env::Simulator>,
    log: std::sync::Arc<std::sync::Mutex<Vec<u64>>>,
}

#[cfg(test)]
impl SeedLog {
    /// Wrap `inner`; `log` receives the seed of every `reset(Some(seed))`.
    pub(crate) fn wrap(
        inner: Box<dyn crate::env::Simulator>,
        log: &std::sync::Arc<std::sync::Mutex<Vec<u64>>>,
    ) -> Box<dyn crate::env::Simulator> {
        Box::new(Self { inner, log: log.clone() })
    }
}

#[cfg(test)]
impl crate::env::Env for SeedLog {
    fn spec(&self) -> &crate::env::EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), crate::env::EnvError> {
        if let Some(s) = seed {
            self.log.lock().unwrap().push(s);
        }
        self.inner.reset(seed, obs)
    }
    fn step(
        &mut self,
        action: &crate::env::Action,
        obs: &mut [f32],
    ) -> Result<crate::env::Step, crate::env::EnvError> {
        self.inner.step(action, obs)
    }
    fn tabular(&self) -> Option<&crate::env::tabular::TabularMdp> {
        self.inner.tabular()
    }
}

#[cfg(test)]
impl crate::env::Simulator for SeedLog {
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn snapshot(&self) -> crate::env::Snapshot {
        self.inner.snapshot()
    }
    fn restore(&mut self, snapshot: &crate::env::Snapshot) -> Result<(), crate::env::EnvError> {
        self.inner.restore(snapshot)
    }
    fn boxed_clone(&self) -> Box<dyn crate::env::Simulator> {
        Box::new(Self { inner: self.inner.boxed_clone(), log: self.log.clone() })
    }
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        self.inner.as_any()
    }
}

/// Test helper: every seed lies in `purpose`'s range and no seed repeats.
#[cfg(test)]
pub(crate) fn assert_distinct_in(seeds: &[u64], purpose: crate::seeds::Purpose, what: &str) {
    assert!(!seeds.is_empty(), "{what}: no seeded reset");
    for &s in seeds {
        assert_eq!(crate::seeds::EpisodeSeeds::purpose_of(s), Some(purpose), "{what}: seed {s}");
    }
    let set: std::collections::HashSet<u64> = seeds.iter().copied().collect();
    assert_eq!(set.len(), seeds.len(), "{what}: an episode seed was used twice");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erm_minimises_the_weighted_loss() {
        let mut erm = TabularErm::new(2, 3);
        erm.add(0, 2, 2.0);
        erm.add(0, 0, 1.5);
        erm.add(1, 1, 1.0);
        let p = erm.fit();
        assert_eq!(p, vec![2, 1]);
        // Every other deterministic policy has at least the ERM's loss.
        for a0 in 0..3 {
            for a1 in 0..3 {
                assert!(erm.loss(&[a0, a1]) >= erm.loss(&p) - 1e-15);
            }
        }
        assert!((erm.loss(&p) - 1.5 / 4.5).abs() < 1e-15);
    }

    #[test]
    fn dense_solver_and_t_quantiles() {
        let x = solve_dense(vec![2.0, 1.0, 1.0, 3.0], vec![3.0, 5.0], 2).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-12 && (x[1] - 1.4).abs() < 1e-12);
        assert!(solve_dense(vec![1.0, 2.0, 2.0, 4.0], vec![1.0, 1.0], 2).is_none());
        assert_eq!(t975(10), 2.228);
        assert!((t975(1000) - 1.962).abs() < 1e-3);
    }

    #[test]
    fn line_fit_interval_covers_a_noisy_slope() {
        let x: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let y: Vec<f64> =
            x.iter().map(|v| 1.5 * v + if (*v as usize) % 2 == 0 { 0.3 } else { -0.3 }).collect();
        let f = fit_line(&x, &y).unwrap();
        assert!(f.slope_lo < 1.5 && 1.5 < f.slope_hi, "{f:?}");
        assert!(fit_line(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).is_none());
    }
}
