//! `mimic experiment car-on-hill`: fitted Q-iteration with extra-trees on Ernst et al.'s Car on the Hill.

use std::fmt::Write as _;

use anyhow::Result;
use serde_json::json;

use super::*;
use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Series};

/// Ernst et al. (2005)'s extra-trees score on the car on the hill (FQI, one-step transitions
/// from random states; see docs/value-based.md for where it comes from).
pub(super) const PAPER_EXTRA_TREES: f64 = 0.295;

pub(super) fn car_on_hill_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::experiments::car_on_hill::{self, CarOnHillConfig};
    use mimic::value::fitted_q::RegressorKind;
    let mut cfg = CarOnHillConfig::default();
    if std::env::var("MIMIC_CAR_ON_HILL_QUICK").is_ok_and(|v| v == "1") {
        cfg = CarOnHillConfig { seeds: cfg.seeds.clone(), ..CarOnHillConfig::quick() };
        cfg.regressors =
            vec![RegressorKind::ExtraTrees, RegressorKind::Knn, RegressorKind::Kernel, RegressorKind::Mlp];
    }
    let n = args.seeds.unwrap_or(5);
    cfg.seeds = (args.seed..args.seed + n as u64).collect();
    let total = cfg.batch_sizes.len() * cfg.seeds.len() * cfg.regressors.len();
    let pb = progress_bar(total, "car-on-hill");
    let res = car_on_hill::run(&cfg, |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let big = *cfg.batch_sizes.iter().max().expect("validated");
    let n_it = cfg.iterations;
    let mut csv = Csv::new(&["regressor", "batch_size", "seed", "iteration", "score", "fit_seconds"]);
    for r in &res.rows {
        csv.row(&[
            r.regressor.name().to_string(),
            r.batch_size.to_string(),
            r.seed.to_string(),
            r.iteration.to_string(),
            format!("{:.6}", r.score),
            format!("{:.3}", r.fit_seconds),
        ]);
    }
    let mut md = String::new();
    writeln!(md, "# Car on the hill: fitted Q-iteration (Ernst, Geurts & Wehenkel 2005)\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Batches of one-step transitions from uniform random states and actions; FQI for N = {n_it} \
         iterations (γ = 0.95); score = the greedy policy's discounted return averaged over the \
         paper's 289-state grid. Mean ± std over {} seeds of batch generation ({:?}); the \
         uniformly random policy scores {:.3}.\n",
        cfg.seeds.len(),
        cfg.seeds,
        res.random_score
    )?;
    writeln!(md, "| regressor | batch | score (N = {n_it}) | paper | FQI seconds per run |")?;
    writeln!(md, "| --- | ---: | ---: | ---: | ---: |")?;
    let mut summary = serde_json::Map::new();
    for &k in &cfg.regressors {
        let Some((m, sd, _)) = car_on_hill::summary(&res, k, big, n_it) else { continue };
        let secs: Vec<f64> = res
            .rows
            .iter()
            .filter(|r| r.regressor == k && r.batch_size == big && r.iteration == n_it)
            .map(|r| r.fit_seconds)
            .collect();
        let paper =
            if k == RegressorKind::ExtraTrees { format!("{PAPER_EXTRA_TREES:.3}") } else { "–".into() };
        writeln!(md, "| {} | {big} | {} | {paper} | {:.1} |", k.name(), pm((m, sd), 3), ms(&secs).0)?;
        summary.insert(k.name().into(), json!({"mean": m, "std": sd}));
    }
    // Score against batch size (N fixed) and against N (largest batch).
    let mut by_size = Vec::new();
    let mut by_iter = Vec::new();
    for &k in &cfg.regressors {
        let mut pts = Vec::new();
        let mut band = Vec::new();
        for &b in &cfg.batch_sizes {
            if let Some((m, sd, _)) = car_on_hill::summary(&res, k, b, n_it) {
                pts.push((b as f64, m));
                band.push(sd);
            }
        }
        let mut s = Series::line(k.name(), pts);
        s.band = Some(band);
        by_size.push(s);
        if k != RegressorKind::Mlp {
            let mut its: Vec<usize> = cfg.score_at.iter().copied().filter(|&i| i <= n_it).collect();
            its.push(n_it);
            its.sort();
            its.dedup();
            let pts: Vec<(f64, f64)> = its
                .iter()
                .filter_map(|&i| car_on_hill::summary(&res, k, big, i).map(|(m, _, _)| (i as f64, m)))
                .collect();
            by_iter.push(Series::line(k.name(), pts));
        }
    }
    let flat =
        |name: &str, xs: &[f64]| Series::line(name, xs.iter().map(|&x| (x, res.random_score)).collect());
    let sizes: Vec<f64> = cfg.batch_sizes.iter().map(|&b| b as f64).collect();
    by_size.push(flat("random policy", &sizes));
    write_plot(
        &dir.path("score_vs_batch"),
        &Chart::linear(
            "Car on the hill: score against batch size",
            "one-step transitions in the batch",
            &format!("score after N = {n_it}"),
        ),
        &by_size,
    )?;
    by_iter.push(flat("random policy", &[1.0, n_it as f64]));
    write_plot(
        &dir.path("score_vs_iterations"),
        &Chart::linear(
            "Car on the hill: score against FQI iterations",
            "iterations N",
            &format!("score (batch of {big})"),
        ),
        &by_iter,
    )?;
    writeln!(md, "\nPlots: `score_vs_batch.png` (mean ± std over seeds), `score_vs_iterations.png` (mean).")?;
    finish(
        args,
        dir,
        md,
        csv,
        json!({"experiment": "car-on-hill", "random_score": res.random_score, "scores": summary}),
    )
}
