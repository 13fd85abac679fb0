//! `mimic experiment ftrl-regret`: online learning's regret bounds (FTRL, OGD) against adversaries.

use std::fmt::Write as _;

use anyhow::Result;
use serde_json::json;

use super::*;
use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Scale, Series};

pub(super) fn ftrl_regret_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::online::experiment::{ftrl_regret, FtrlRegretConfig, LearnerKind};
    let cfg = FtrlRegretConfig {
        n_seeds: args.seeds.unwrap_or(FtrlRegretConfig::default().n_seeds),
        seed: args.seed,
        ..FtrlRegretConfig::standard()
    };
    // ftrl_regret runs as one call: the bar shows the games to play, finished at once.
    let games = cfg.learners.len() * cfg.adversaries.len() * cfg.horizons.len();
    let pb = progress_bar(games, "ftrl-regret");
    let r = ftrl_regret(&cfg)?;
    pb.set_position(games as u64);
    pb.finish_and_clear();
    let name = |l: LearnerKind| l.label();
    let adv =
        |a| serde_json::to_value(a).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
    let mut md = String::new();
    writeln!(md, "# FTRL and OGD are no-regret: FTRL O(d log T), OGD O(√T)\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Online linear regression with squared loss in d = {}, decisions in the ball ‖θ‖ ≤ {}, inputs \
         ‖x‖ ≤ {}, labels |y| ≤ {}; R_T = Σ_t ℓ_t(θ_t) − min_θ Σ_t ℓ_t(θ). Learners: FTRL with fixed \
         λ = {} (bound λD² + d(DX+Y)² ln(1 + TX²/(dλ)), O(d log T)); FTRL-tuned with λ = G√T/(D√2), the \
         tuning for Lipschitz losses (bound the smaller of D·G·√(2T) and the log bound); OGD with \
         η_t = D/(G√t) (bound 3DG√T). Mean ± std over {} games per cell.\n",
        cfg.dim, cfg.radius, cfg.x_max, cfg.y_max, cfg.ftrl_lambda, cfg.n_seeds
    )?;
    writeln!(md, "| learner | adversary | T | R_T | R_T/√T | R_T/T | bound | bound/T |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "learner",
        "adversary",
        "horizon",
        "regret_mean",
        "regret_std",
        "regret_over_sqrt_t_mean",
        "regret_over_sqrt_t_std",
        "average_regret_mean",
        "max_regret",
        "bound",
        "seeds",
    ]);
    let mut below = true;
    for row in &r.rows {
        let t = row.horizon as f64;
        below &= row.max_regret <= row.bound;
        writeln!(
            md,
            "| {} | {} | {} | {:.3} ± {:.3} | {:.4} ± {:.4} | {:.5} | {:.2} | {:.5} |",
            name(row.learner),
            adv(row.adversary),
            row.horizon,
            row.regret.mean,
            row.regret.std,
            row.regret_over_sqrt_t.mean,
            row.regret_over_sqrt_t.std,
            row.average_regret.mean,
            row.bound,
            row.bound / t
        )?;
        csv.row(&[
            name(row.learner).to_string(),
            adv(row.adversary),
            row.horizon.to_string(),
            row.regret.mean.to_string(),
            row.regret.std.to_string(),
            row.regret_over_sqrt_t.mean.to_string(),
            row.regret_over_sqrt_t.std.to_string(),
            row.average_regret.mean.to_string(),
            row.max_regret.to_string(),
            row.bound.to_string(),
            cfg.n_seeds.to_string(),
        ]);
    }
    writeln!(
        md,
        "\nEvery game's regret is {} its bound.\n",
        if below { "below" } else { "NOT always below" }
    )?;
    writeln!(
        md,
        "Fitted exponents p of R_T ∝ T^p (least squares of ln mean R_T on ln T, T ≥ 100; ½ is √T, \
         a log-T curve falls towards 0):\n"
    )?;
    for &l in &cfg.learners {
        let ps: Vec<String> = cfg
            .adversaries
            .iter()
            .map(|&a| {
                let p = mimic::online::experiment::regret_exponent(&r, l, a, 100);
                format!("{} {}", adv(a), p.map_or("n/a".to_string(), |p| format!("{p:.2}")))
            })
            .collect();
        writeln!(md, "- {}: {}", name(l), ps.join(", "))?;
    }
    writeln!(md, "\n![regret](regret.png)\n\n![regret over sqrt T](regret_over_sqrt_t.png)")?;
    let mut regret_series = Vec::new();
    let mut scaled_series = Vec::new();
    for &l in &cfg.learners {
        for &a in &cfg.adversaries {
            let rows: Vec<_> = r.rows.iter().filter(|x| x.learner == l && x.adversary == a).collect();
            let label = format!("{} vs {}", name(l), adv(a));
            regret_series.push(Series {
                band: Some(rows.iter().map(|x| x.regret.std).collect()),
                ..Series::line(
                    label.clone(),
                    rows.iter().map(|x| (x.horizon as f64, x.regret.mean.max(1e-6))).collect(),
                )
            });
            scaled_series.push(Series {
                band: Some(rows.iter().map(|x| x.regret_over_sqrt_t.std).collect()),
                ..Series::line(
                    label,
                    rows.iter().map(|x| (x.horizon as f64, x.regret_over_sqrt_t.mean)).collect(),
                )
            });
        }
        let rows: Vec<_> =
            r.rows.iter().filter(|x| x.learner == l && x.adversary == cfg.adversaries[0]).collect();
        regret_series.push(Series {
            dashed: true,
            ..Series::line(
                format!("{} bound", name(l)),
                rows.iter().map(|x| (x.horizon as f64, x.bound)).collect(),
            )
        });
        scaled_series.push(Series {
            dashed: true,
            ..Series::line(
                format!("{} bound / √T", name(l)),
                rows.iter().map(|x| (x.horizon as f64, x.bound / (x.horizon as f64).sqrt())).collect(),
            )
        });
    }
    write_plot(
        &dir.path("regret"),
        &Chart {
            title: "Regret of FTRL and OGD against three adversaries",
            x_label: "horizon T (rounds)",
            y_label: "regret R_T (squared-loss units)",
            x_scale: Scale::Log,
            y_scale: Scale::Log,
        },
        &regret_series,
    )?;
    write_plot(
        &dir.path("regret_over_sqrt_t"),
        &Chart {
            title: "Regret / √T: flat or falling means O(√T)",
            x_label: "horizon T (rounds)",
            y_label: "R_T / √T",
            x_scale: Scale::Log,
            y_scale: Scale::Linear,
        },
        &scaled_series,
    )?;
    let summary = json!({
        "experiment": "ftrl-regret",
        "all_below_bound": below,
        "rows": r.rows,
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}
