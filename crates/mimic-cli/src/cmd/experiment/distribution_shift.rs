//! `mimic experiment distribution-shift`: the learner's state distribution against the expert's.

use std::fmt::Write as _;

use anyhow::Result;
use mimic::experiments::distribution_shift::{self, DistributionShiftConfig};
use serde_json::json;

use super::*;
use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Scale, Series};

pub(super) fn distribution_shift_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    let seeds = args.seeds.unwrap_or(5);
    let base = DistributionShiftConfig::default();
    let n_cells = base.cells().len();
    let pb = progress_bar(seeds * (n_cells + 1), "distribution-shift");
    let mut results = Vec::with_capacity(seeds);
    for k in 0..seeds {
        let cfg = DistributionShiftConfig { seed: args.seed + k as u64, ..base.clone() };
        let done_before = k * (n_cells + 1);
        results.push(distribution_shift::run(&cfg, &mut |d, _| pb.set_position((done_before + d) as u64))?);
    }
    pb.finish_and_clear();
    let first = &results[0];
    let mut csv = Csv::new(&[
        "epsilon",
        "gamma",
        "lecture_gap",
        "error_exact",
        "error_mc_mean",
        "error_mc_std",
        "error_ci_coverage",
        "value_exact",
        "value_lecture",
        "value_mc_mean",
        "value_mc_std",
        "value_ci_coverage",
        "gap_exact",
        "gap_mc_mean",
        "gap_mc_std",
        "seeds",
    ]);
    let mut md = String::new();
    writeln!(md, "# Distribution shift: supervised error ε, value gap εγ/(1−γ)²\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "The lecture's three-state MDP (`DistributionShift-v0`) and its cloned policy π̂ (a1 at s0 with \
         probability 1 − ε/(1−γ), a2 at s1 and s2). *Exact*: linear solves for d^π*_s0 and V^π̂. \
         *MC*: {} samples per cell and seed — the error from states drawn from d^π*_s0 by geometric \
         stopping, the value from discounted returns of rollouts truncated at γ^H/(1−γ) ≤ 1e-9; \
         mean ± std over {seeds} seeds, and in how many seeds the 99% interval (Wilson for the \
         error, normal for the value) contains the exact number. Episodes (`mimic::seeds`, {}): \
         cell i's error samples are report episodes 2i·n … (2i+1)·n − 1 of the run seed and its \
         value rollouts the next n (n = {}, each sample its own episode); BC's demonstrations are \
         training episodes 0 … {}.\n",
        first.config.episodes,
        run_seeds(args.seed, seeds),
        first.config.episodes,
        first.config.bc_episodes - 1
    )?;
    writeln!(
        md,
        "| ε | γ | εγ/(1−γ)² | error exact | error MC | in CI | V^π̂(s0) exact | lecture γ/(1−γ) − εγ/(1−γ)² | V^π̂(s0) MC | in CI | gap exact | gap MC |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    let (mut exact_pts, mut mc_pts, mut mc_band, mut lecture_pts) = (vec![], vec![], vec![], vec![]);
    let (mut err_exact_pts, mut err_mc_pts, mut err_band) = (vec![], vec![], vec![]);
    let (mut worst_err, mut worst_val) = (0.0f64, 0.0f64);
    let (mut cover_e, mut cover_v, mut cover_n) = (0usize, 0usize, 0usize);
    for (i, c) in first.cells.iter().enumerate() {
        let cells: Vec<_> = results.iter().map(|r| &r.cells[i]).collect();
        let err_mc = ms(&cells.iter().map(|c| c.error_mc).collect::<Vec<_>>());
        let val_mc = ms(&cells.iter().map(|c| c.value_mc).collect::<Vec<_>>());
        let gap_mc = ms(&cells.iter().map(|c| c.gap_mc).collect::<Vec<_>>());
        let ce = cells.iter().filter(|c| c.error_in_ci).count();
        let cv = cells.iter().filter(|c| c.value_in_ci).count();
        (cover_e, cover_v, cover_n) = (cover_e + ce, cover_v + cv, cover_n + seeds);
        worst_err = worst_err.max((c.error_exact - c.epsilon).abs());
        worst_val = worst_val.max((c.value_exact - c.value_lecture).abs());
        writeln!(
            md,
            "| {} | {} | {:.4} | {:.6} | {} | {ce}/{seeds} | {:.4} | {:.4} | {} | {cv}/{seeds} | {:.4} | {} |",
            c.epsilon,
            c.gamma,
            c.gap_lecture,
            c.error_exact,
            pm(err_mc, 5),
            c.value_exact,
            c.value_lecture,
            pm(val_mc, 3),
            c.gap_exact,
            pm(gap_mc, 3)
        )?;
        csv.row(&[
            c.epsilon.to_string(),
            c.gamma.to_string(),
            c.gap_lecture.to_string(),
            c.error_exact.to_string(),
            err_mc.0.to_string(),
            err_mc.1.to_string(),
            format!("{}", ce as f64 / seeds as f64),
            c.value_exact.to_string(),
            c.value_lecture.to_string(),
            val_mc.0.to_string(),
            val_mc.1.to_string(),
            format!("{}", cv as f64 / seeds as f64),
            c.gap_exact.to_string(),
            gap_mc.0.to_string(),
            gap_mc.1.to_string(),
            seeds.to_string(),
        ]);
        exact_pts.push((c.gap_lecture, c.gap_exact));
        lecture_pts.push((c.gap_lecture, c.gap_lecture));
        mc_pts.push((c.gap_lecture, gap_mc.0));
        mc_band.push(gap_mc.1);
        err_exact_pts.push((c.epsilon, c.error_exact));
        err_mc_pts.push((c.epsilon, err_mc.0));
        err_band.push(err_mc.1);
    }
    let bc = &first.bc;
    writeln!(
        md,
        "\nLargest |error exact − ε| = {worst_err:.1e}; largest |V^π̂ exact − lecture| = {worst_val:.1e}. \
         The 99% intervals contained the exact error in {cover_e}/{cover_n} and the exact value in \
         {cover_v}/{cover_n} (cell, seed) pairs.\n"
    )?;
    writeln!(
        md,
        "**Real BC** (tabular ERM on {} expert episodes of {} steps): training samples per state \
         s0 / s1 / s2 = {} / {} / **{}** — s2 never appears in BC's data. Learned policy {:?} (a1 = 0, \
         a2 = 1), expert {:?}, training error {}: BC copies the expert where it has data, and its \
         action at s2 is only the class's fallback, never checked against the expert.\n",
        first.config.bc_episodes,
        first.config.bc_horizon,
        bc.state_counts[0],
        bc.state_counts[1],
        bc.state_counts[2],
        bc.policy,
        bc.expert,
        bc.train_error
    )?;
    writeln!(md, "![value gap](value_gap.png)\n\n![supervised error](supervised_error.png)")?;
    // Sort by the x value so that lines read left to right.
    let sort = |pts: &mut Vec<(f64, f64)>, band: Option<&mut Vec<f64>>| {
        let mut idx: Vec<usize> = (0..pts.len()).collect();
        idx.sort_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0));
        let p2: Vec<_> = idx.iter().map(|&i| pts[i]).collect();
        if let Some(b) = band {
            let b2: Vec<_> = idx.iter().map(|&i| b[i]).collect();
            *b = b2;
        }
        *pts = p2;
    };
    sort(&mut exact_pts, None);
    sort(&mut lecture_pts, None);
    sort(&mut mc_pts, Some(&mut mc_band));
    write_plot(
        &dir.path("value_gap"),
        &Chart {
            title: "Distribution shift: value gap of the cloned policy",
            x_label: "lecture's bound εγ/(1−γ)² (reward units)",
            y_label: "V*(s0) − V^π̂(s0) (reward units)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &[
            Series::line("exact (policy evaluation)", exact_pts),
            Series::with_band(format!("Monte-Carlo, mean ± std over {seeds} seeds"), mc_pts, mc_band),
            Series { dashed: true, ..Series::line("y = εγ/(1−γ)² (lecture)", lecture_pts) },
        ],
    )?;
    sort(&mut err_exact_pts, None);
    sort(&mut err_mc_pts, Some(&mut err_band));
    let eps_line = err_exact_pts.iter().map(|&(e, _)| (e, e)).collect();
    write_plot(
        &dir.path("supervised_error"),
        &Chart {
            title: "Supervised error of π̂ under the expert's distribution d^π*_s0",
            x_label: "ε",
            y_label: "E_{s∼d^π*} P(π̂(s) ≠ π*(s))",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &[
            Series::line("exact (all γ)", err_exact_pts),
            Series::with_band(format!("Monte-Carlo, mean ± std over {seeds} seeds"), err_mc_pts, err_band),
            Series { dashed: true, ..Series::line("y = ε (lecture)", eps_line) },
        ],
    )?;
    let summary = json!({
        "experiment": "distribution-shift",
        "cells": first.cells.len(),
        "seeds": seeds,
        "max_abs_error_minus_epsilon": worst_err,
        "max_abs_value_minus_lecture": worst_val,
        "error_ci_coverage": cover_e as f64 / cover_n as f64,
        "value_ci_coverage": cover_v as f64 / cover_n as f64,
        "bc_state_counts": bc.state_counts,
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}
