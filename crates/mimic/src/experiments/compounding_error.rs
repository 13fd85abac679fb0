//! Compounding error: behavior cloning's cost gap grows as `O(εT²)` with the horizon `T`,
//! DAgger's as `O(εT)` (Ross & Bagnell 2010, Theorem 2.1; Ross, Gordon & Bagnell 2011,
//! Theorem 3.1).
//!
//! On [`Tightrope`] (see its docs for the design) with gust probability `ε`, for every horizon
//! `T` of a grid and every seed, BC and DAgger are trained with the same learner class
//! ([`TabularErm`](super::TabularErm) over the position) and the same number of expert labels:
//! - BC: `M = (R+1)·m` expert episodes of `T` steps, ERM on all `M·T` labels;
//! - DAgger: round 0 is `m` expert episodes, then `R` rounds of `m` episodes of the current
//!   policy, labelled by the expert, with ERM on the aggregate after each round
//!   ([`run_dagger`](crate::experiments::dagger_regret::run_dagger)); the returned policy is the last one, trained on all `M·T` labels.
//!
//! The cost of each learned policy is computed exactly ([`Tightrope::expected_cost`]), and the
//! gap `J(π̂) − J(π*)` (with `J(π*)` the optimum by dynamic programming, 0) is fitted on a log-log
//! scale, `ln gap = c + k ln T`, over all seeds and horizons: `k ≈ 2` for BC, `k ≈ 1` for DAgger.
//! The learner's supervised error under the expert's distribution is `ε` at every horizon (the
//! gusts cannot be seen), so the exponent is the horizon's alone.
//!
//! Episode seeds ([`crate::seeds`]): seed `k` of the experiment is run seed `seed + k`, and every
//! episode is one of its training episodes ([`Purpose::Train`]), each with its own seed. The
//! horizons take consecutive blocks in grid order; in each, DAgger's run comes first (its
//! [`RegretDaggerConfig::train_episodes`]: its `R + 1` rounds, and the BC rollouts
//! [`run_dagger`](crate::experiments::dagger_regret::run_dagger) records beside them), then BC's `(R+1)·m` expert episodes. Nothing is
//! evaluated on episodes: the costs are exact.

use serde::{Deserialize, Serialize};

use super::dagger_regret::{collect, run_dagger_from, RegretDaggerConfig, RegretExpert};
use super::{fit_line, mean_std, ExperimentError, LineFit, SeedCursor};
use crate::env::{Simulator, TimeLimit};
use crate::envs::toytext::Tightrope;
use crate::seeds::{EpisodeSeeds, Purpose};

/// Settings of the compounding-error experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompoundingErrorConfig {
    /// Horizons `T` (steps per episode), spanning at least a decade. Default 10 to 1000.
    pub horizons: Vec<usize>,
    /// Expert labels per learner and horizon, the same for BC and DAgger (rounded down to a
    /// multiple of `(dagger_rounds + 1) · T`). Default 20 000.
    pub labels: usize,
    /// DAgger's online rounds `R` after the expert's round 0. Default 9.
    pub dagger_rounds: usize,
    /// Number of seeds per horizon. Default 20.
    pub seeds: usize,
    /// Gust probability `ε` of the rope (the learner's supervised error). Default 1e-3
    /// (`Tightrope-v0`).
    pub gust_prob: f64,
    /// Half-width `K` of the rope. Default 5 (`Tightrope-v0`).
    pub half_width: usize,
    /// First run seed; seed `k` runs with `seed + k` (module docs). Default 0.
    pub seed: u64,
}

impl Default for CompoundingErrorConfig {
    fn default() -> Self {
        Self {
            horizons: vec![10, 20, 50, 100, 200, 500, 1000],
            labels: 20_000,
            dagger_rounds: 9,
            seeds: 20,
            gust_prob: Tightrope::GUST_PROB,
            half_width: Tightrope::HALF_WIDTH,
            seed: 0,
        }
    }
}

impl CompoundingErrorConfig {
    /// A reduced run for the fast tests: three horizons over a decade, 3 seeds, ε = 0.005.
    pub fn quick() -> Self {
        Self {
            horizons: vec![10, 30, 100],
            labels: 4_000,
            dagger_rounds: 4,
            seeds: 3,
            gust_prob: 5e-3,
            ..Self::default()
        }
    }

    fn check(&self) -> Result<(), ExperimentError> {
        let bad = |m: String| Err(ExperimentError::Config(m));
        if self.horizons.len() < 2 || self.horizons.contains(&0) {
            return bad(format!("need at least two positive horizons, got {:?}", self.horizons));
        }
        if self.seeds == 0 || self.dagger_rounds == 0 {
            return bad(format!(
                "seeds {} and dagger_rounds {} must be positive",
                self.seeds, self.dagger_rounds
            ));
        }
        let t_max = *self.horizons.iter().max().expect("non-empty");
        if self.labels < (self.dagger_rounds + 1) * t_max {
            return bad(format!(
                "labels {} is less than one episode per round at T = {t_max} ((dagger_rounds + 1) · T = {})",
                self.labels,
                (self.dagger_rounds + 1) * t_max
            ));
        }
        Ok(())
    }
}

/// Results at one horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HorizonRow {
    /// Horizon `T`.
    pub horizon: usize,
    /// Expert labels each learner got.
    pub labels: usize,
    /// Episodes per DAgger round `m` (BC got `(R+1)·m` expert episodes).
    pub episodes_per_round: usize,
    /// `J(π*)`, the optimal cost by dynamic programming (0).
    pub expert_cost: f64,
    /// BC's gap `J(π̂_BC) − J(π*)`, one per seed.
    pub bc_gaps: Vec<f64>,
    /// DAgger's gap, one per seed.
    pub dagger_gaps: Vec<f64>,
    /// Mean and sample std of `bc_gaps`.
    pub bc_gap: (f64, f64),
    /// Mean and sample std of `dagger_gaps`.
    pub dagger_gap: (f64, f64),
    /// Mean over seeds of BC's 0-1 loss on its training data (≈ ε).
    pub bc_train_error: f64,
    /// `ε T²`: the order of BC's bound.
    pub eps_t2: f64,
    /// `ε T`: the order of DAgger's bound.
    pub eps_t: f64,
}

/// Everything the experiment computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompoundingErrorResult {
    /// The configuration.
    pub config: CompoundingErrorConfig,
    /// One row per horizon.
    pub rows: Vec<HorizonRow>,
    /// Fit of `ln(mean BC gap)` on `ln T`, one point per horizon (`n` = number of horizons).
    /// The gaps are exact expectations (`Tightrope::expected_cost`), so the points carry no
    /// sampling noise of their own: the slope's interval measures how far they lie from a
    /// straight line (BC bends below `T²` once `εT` nears 1), not a sampling uncertainty.
    pub bc_fit: LineFit,
    /// Fit of `ln(mean DAgger gap)` on `ln T`, the same way.
    pub dagger_fit: LineFit,
    /// Every seed gave the same BC and DAgger gaps at every horizon (the seeds learned the same
    /// policies): the table is then one exact computation repeated, not a sample of size
    /// `seeds`, and the exponents are exact least-squares slopes over the horizons.
    pub identical_across_seeds: bool,
}

impl CompoundingErrorResult {
    /// BC's fitted exponent (about 2).
    pub fn bc_exponent(&self) -> f64 {
        self.bc_fit.slope
    }
    /// DAgger's fitted exponent (about 1).
    pub fn dagger_exponent(&self) -> f64 {
        self.dagger_fit.slope
    }
}

/// Fit `ln y = c + k ln x` on the points with `y > 0`.
fn log_log_fit(points: &[(f64, f64)], what: &str) -> Result<LineFit, ExperimentError> {
    let (x, y): (Vec<f64>, Vec<f64>) =
        points.iter().filter(|p| p.1 > 0.0).map(|&(t, g)| (t.ln(), g.ln())).unzip();
    fit_line(&x, &y).ok_or_else(|| {
        ExperimentError::Config(format!(
            "{what}: too few positive gaps at distinct horizons for a fit ({})",
            x.len()
        ))
    })
}

/// Run the experiment. `progress(done, total)` after each (horizon, seed).
pub fn run(
    cfg: &CompoundingErrorConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<CompoundingErrorResult, ExperimentError> {
    run_in(cfg, progress, &mut |env| env)
}

/// [`run`] with every horizon's environment passed through `wrap` (tests record the resets).
pub(crate) fn run_in(
    cfg: &CompoundingErrorConfig,
    progress: &mut dyn FnMut(usize, usize),
    wrap: &mut dyn FnMut(Box<dyn Simulator>) -> Box<dyn Simulator>,
) -> Result<CompoundingErrorResult, ExperimentError> {
    cfg.check()?;
    let rope = Tightrope::new(cfg.half_width, cfg.gust_prob)?;
    let expert = RegretExpert::Tightrope { half_width: cfg.half_width };
    let total = cfg.horizons.len() * cfg.seeds;
    let mut done = 0;
    let mut rows = Vec::with_capacity(cfg.horizons.len());
    let (mut bc_points, mut dagger_points) = (Vec::new(), Vec::new());
    let mut identical = true;
    let run_seeds: Vec<EpisodeSeeds> = (0..cfg.seeds)
        .map(|k| EpisodeSeeds::new(cfg.seed.wrapping_add(k as u64)))
        .collect::<Result<_, _>>()?;
    // First training episode of the current horizon's block (the same for every run seed).
    let mut first = 0u64;
    for &t in &cfg.horizons {
        let m = cfg.labels / ((cfg.dagger_rounds + 1) * t);
        let expert_cost = rope.optimal_cost(t);
        let mut env = wrap(Box::new(TimeLimit::new(rope.clone(), t)));
        let (mut bc_gaps, mut dagger_gaps, mut bc_err) = (Vec::new(), Vec::new(), Vec::new());
        let mut labels = 0;
        let bc_episodes = (cfg.dagger_rounds + 1) * m;
        for seeds in &run_seeds {
            // DAgger: round 0 (m expert episodes) + R rounds of m episodes.
            let dc = RegretDaggerConfig {
                rounds: cfg.dagger_rounds,
                episodes_per_round: m,
                expert_gamma: 0.99,
                seed: seeds.run_seed(),
            };
            seeds.check_count(Purpose::Train, first + dc.train_episodes() + bc_episodes as u64)?;
            let run = run_dagger_from(&mut *env, &expert, &dc, first)?;
            // BC: the same number of labels, all from the expert: (R+1)·m expert episodes, on the
            // training episodes after DAgger's.
            let mut bc_seeds = SeedCursor::new(*seeds, Purpose::Train, first + dc.train_episodes());
            let (bc_data, _) = collect(&mut *env, &expert, None, bc_episodes, &mut bc_seeds)?;
            let bc_policy = bc_data.fit();
            labels = run.labels;
            debug_assert_eq!(bc_data.total() as usize, run.labels);
            bc_err.push(bc_data.loss(&bc_policy));
            let j_bc = rope.expected_cost(&bc_policy, t)?;
            let j_dagger = rope.expected_cost(&run.final_policy, t)?;
            bc_gaps.push(j_bc - expert_cost);
            dagger_gaps.push(j_dagger - expert_cost);
            done += 1;
            progress(done, total);
        }
        // The next horizon's block: after this one's DAgger (2R + 1 rounds of m) and BC episodes.
        first += ((2 * cfg.dagger_rounds + 1) * m + bc_episodes) as u64;
        let eps = cfg.gust_prob;
        identical &= bc_gaps.iter().chain(&dagger_gaps).all(|g| g.is_finite())
            && bc_gaps.iter().all(|g| *g == bc_gaps[0])
            && dagger_gaps.iter().all(|g| *g == dagger_gaps[0]);
        bc_points.push((t as f64, mean_std(&bc_gaps).0));
        dagger_points.push((t as f64, mean_std(&dagger_gaps).0));
        rows.push(HorizonRow {
            horizon: t,
            labels,
            episodes_per_round: m,
            expert_cost,
            bc_gap: mean_std(&bc_gaps),
            dagger_gap: mean_std(&dagger_gaps),
            bc_gaps,
            dagger_gaps,
            bc_train_error: mean_std(&bc_err).0,
            eps_t2: eps * (t * t) as f64,
            eps_t: eps * t as f64,
        });
    }
    let bc_fit = log_log_fit(&bc_points, "BC")?;
    let dagger_fit = log_log_fit(&dagger_points, "DAgger")?;
    Ok(CompoundingErrorResult {
        config: cfg.clone(),
        rows,
        bc_fit,
        dagger_fit,
        identical_across_seeds: identical,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::{assert_distinct_in, SeedLog};
    use std::sync::{Arc, Mutex};

    #[test]
    fn every_episode_is_its_own_training_episode() {
        let cfg = CompoundingErrorConfig { seeds: 2, ..CompoundingErrorConfig::quick() };
        let log = Arc::new(Mutex::new(Vec::new()));
        let a = run_in(&cfg, &mut |_, _| {}, &mut |env| SeedLog::wrap(env, &log)).unwrap();
        let seeds = log.lock().unwrap().clone();
        // Both horizons, both run seeds, DAgger's and BC's episodes: training episodes, none twice.
        assert_distinct_in(&seeds, Purpose::Train, "compounding-error");
        // Per horizon and run seed: DAgger's 2R + 1 rounds of m episodes, BC's (R+1)·m.
        let r = cfg.dagger_rounds;
        let per_seed: usize = cfg.horizons.iter().map(|t| (3 * r + 2) * (cfg.labels / ((r + 1) * t))).sum();
        assert_eq!(seeds.len(), cfg.seeds * per_seed);
        assert_eq!(run(&cfg, &mut |_, _| {}).unwrap(), a, "the same config gives the same numbers");
    }
}
