//! `mimic experiment compounding-error`: BC's cost against the horizon (quadratic) and DAgger's (linear).

use std::fmt::Write as _;

use anyhow::Result;
use mimic::experiments::compounding_error::{self, CompoundingErrorConfig};
use serde_json::json;

use super::*;
use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Scale, Series};

pub(super) fn compounding_error_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    let cfg = CompoundingErrorConfig {
        seeds: args.seeds.unwrap_or(CompoundingErrorConfig::default().seeds),
        seed: args.seed,
        ..CompoundingErrorConfig::default()
    };
    let pb = progress_bar(cfg.horizons.len() * cfg.seeds, "compounding-error");
    let r = compounding_error::run(&cfg, &mut |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let mut md = String::new();
    writeln!(md, "# Compounding error: BC's O(εT²) against DAgger's O(εT)\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "`Tightrope-v0` (half-width {}, gust probability ε = {}); learner: tabular ERM over the \
         position; {} expert labels per learner and horizon (DAgger: round 0 from the expert + {} \
         rounds); cost J = expected steps off the centre in T steps, computed exactly; \
         gap = J(π̂) − J(π*), mean ± std over {} seeds. Episodes (`mimic::seeds`, {}): \
         training episodes of the run seed only, each used once: every horizon takes its own \
         block, DAgger's rollouts (and the BC rollouts its run records) first, then BC's expert \
         episodes; no episode is evaluated (the costs are exact).\n",
        cfg.half_width,
        cfg.gust_prob,
        cfg.labels,
        cfg.dagger_rounds,
        cfg.seeds,
        run_seeds(cfg.seed, cfg.seeds)
    )?;
    writeln!(md, "| T | labels | BC train error | BC gap | DAgger gap | εT²/2 | εT |")?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "horizon",
        "labels",
        "bc_train_error",
        "bc_gap_mean",
        "bc_gap_std",
        "dagger_gap_mean",
        "dagger_gap_std",
        "eps_t2",
        "eps_t",
        "seeds",
    ]);
    let (mut bc_pts, mut bc_band, mut dg_pts, mut dg_band, mut bc_fit_pts, mut dg_fit_pts) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for row in &r.rows {
        writeln!(
            md,
            "| {} | {} | {:.5} | {} | {} | {:.4} | {:.4} |",
            row.horizon,
            row.labels,
            row.bc_train_error,
            pm(row.bc_gap, 4),
            pm(row.dagger_gap, 4),
            row.eps_t2 / 2.0,
            row.eps_t
        )?;
        csv.row(&[
            row.horizon.to_string(),
            row.labels.to_string(),
            row.bc_train_error.to_string(),
            row.bc_gap.0.to_string(),
            row.bc_gap.1.to_string(),
            row.dagger_gap.0.to_string(),
            row.dagger_gap.1.to_string(),
            row.eps_t2.to_string(),
            row.eps_t.to_string(),
            cfg.seeds.to_string(),
        ]);
        let t = row.horizon as f64;
        bc_pts.push((t, row.bc_gap.0));
        bc_band.push(row.bc_gap.1);
        dg_pts.push((t, row.dagger_gap.0));
        dg_band.push(row.dagger_gap.1);
        bc_fit_pts.push((t, (r.bc_fit.intercept + r.bc_fit.slope * t.ln()).exp()));
        dg_fit_pts.push((t, (r.dagger_fit.intercept + r.dagger_fit.slope * t.ln()).exp()));
    }
    let (b, d) = (&r.bc_fit, &r.dagger_fit);
    writeln!(
        md,
        "\nFitted exponents (least squares of ln(mean gap) on ln T over the {} horizons): **BC {:.3}**, \
         **DAgger {:.3}**. {} The gaps are exact expectations, so the points carry no sampling noise; \
         the scatter of the {} points about the line (slope range [{:.3}, {:.3}] for BC, [{:.3}, {:.3}] \
         for DAgger, 95% Student t) measures curvature only (BC bends below T² once εT approaches 1).\n",
        b.n,
        b.slope,
        d.slope,
        if r.identical_across_seeds {
            "Every seed learned the same policies, so the table is one exact computation repeated, \
             not a sample: the std 0 and the exponents involve no sampling."
        } else {
            "The seeds learned different policies at some horizons (std > 0)."
        },
        b.n,
        b.slope_lo,
        b.slope_hi,
        d.slope_lo,
        d.slope_hi
    )?;
    writeln!(md, "![cost gap against horizon](gap_vs_horizon.png)")?;
    write_plot(
        &dir.path("gap_vs_horizon"),
        &Chart {
            title: "Compounding error on Tightrope-v0",
            x_label: "horizon T (steps)",
            y_label: "cost gap J(π̂) − J(π*) (steps off the centre)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &[
            Series::with_band("BC (mean ± std)", bc_pts, bc_band),
            Series::with_band("DAgger (mean ± std)", dg_pts, dg_band),
            Series { dashed: true, ..Series::line(format!("BC fit ∝ T^{:.2}", b.slope), bc_fit_pts) },
            Series { dashed: true, ..Series::line(format!("DAgger fit ∝ T^{:.2}", d.slope), dg_fit_pts) },
        ],
    )?;
    let summary = json!({
        "experiment": "compounding-error",
        "bc_exponent": r.bc_exponent(),
        "bc_exponent_ci": [b.slope_lo, b.slope_hi],
        "dagger_exponent": r.dagger_exponent(),
        "dagger_exponent_ci": [d.slope_lo, d.slope_hi],
        "identical_across_seeds": r.identical_across_seeds,
        "horizons": cfg.horizons,
        "bc_gap_mean": r.rows.iter().map(|x| x.bc_gap.0).collect::<Vec<_>>(),
        "dagger_gap_mean": r.rows.iter().map(|x| x.dagger_gap.0).collect::<Vec<_>>(),
        "seeds": cfg.seeds,
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}
