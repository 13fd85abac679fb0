//! The racing comparison's output, shared by `mimic experiment racing` and `mimic demo`:
//! the per-round table (results.md/csv), the crashes-per-lap plot and the track picture with the
//! expert's, BC's and DAgger's paths overlaid and crash points marked (PNG and SVG, plotters).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{anyhow, Result};
use mimic::experiments::racing::{RacingResult, RoundStats, Summary};
use plotters::prelude::*;
use serde_json::json;

use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Series};

fn pm(x: (f64, f64), d: usize) -> String {
    if x.0.is_nan() {
        "–".into()
    } else {
        format!("{:.d$} ± {:.d$}", x.0, x.1, d = d)
    }
}

/// One printed line per round (for progress output).
pub fn round_line(seed: u64, bc: &RoundStats, dg: &RoundStats) -> String {
    format!(
        "seed {seed} round {} labels {:>5} β {:.3} | BC crashes/lap {:.2} completion {:.2} | DAgger crashes/lap {:.2} completion {:.2} (training crashes {})",
        bc.round,
        bc.labels,
        dg.beta,
        bc.drive.crashes_per_lap,
        bc.drive.completion,
        dg.drive.crashes_per_lap,
        dg.drive.completion,
        dg.training_crashes
    )
}

fn row_md(s: &Summary) -> String {
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        s.learner,
        s.round,
        if s.learner == "expert" { "–".into() } else { s.labels.to_string() },
        pm(s.completion, 2),
        pm(s.crashes_per_lap, 2),
        pm(s.crashes_per_km, 1),
        pm(s.lap_time, 1),
        pm(s.mean_speed, 2),
        pm(s.disagreement, 2)
    )
}

/// Write results.md, results.csv, the plots and return (markdown, JSON summary).
pub fn write_results(dir: &RunDir, res: &RacingResult, command: &str) -> Result<(String, serde_json::Value)> {
    let cfg = &res.config;
    let mut md = String::new();
    writeln!(md, "# Racing-v0: BC vs DAgger at the same label budget (issue 12)\n")?;
    writeln!(md, "Command: `{command}`\n")?;
    let secs: Vec<f64> = res.seeds.iter().map(|s| s.expert_secs_per_label).collect();
    writeln!(
        md,
        "Env kwargs `{}` (track {:.1} m a lap); expert mppi-race with {} samples ({:.1} ms per label, \
         this machine); learner: {:?} (on the kwargs' `obs`), MSE. {} rounds of {} labels, β_i = {}^i (round 0: the \
         expert alone), safety check at {} of the half-width; BC: the expert's own laps, the same \
         labels. Mean ± std over {} seeds of {} report episodes each (up to {} laps, ending at a crash).\n",
        cfg.env_kwargs,
        res.track_length,
        cfg.expert_samples,
        1e3 * secs.iter().sum::<f64>() / secs.len().max(1) as f64,
        cfg.bc.policy,
        cfg.rounds,
        cfg.labels_per_round,
        cfg.beta0,
        cfg.safety_offset,
        cfg.seeds,
        cfg.eval_episodes,
        cfg.eval_laps
    )?;
    writeln!(
        md,
        "| learner | round | labels | completion | crashes/lap | crashes/km | lap time (s) | mean speed (m/s) | disagreement |"
    )?;
    writeln!(md, "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")?;
    for s in &res.summary {
        writeln!(md, "{}", row_md(s))?;
    }
    let mut csv = Csv::new(&[
        "seed",
        "learner",
        "round",
        "beta",
        "labels",
        "training_crashes",
        "completion",
        "crashes",
        "crashes_per_lap",
        "crashes_per_km",
        "lap_time",
        "mean_speed",
        "distance",
        "disagreement",
    ]);
    for s in &res.seeds {
        for (name, rows) in [("bc", &s.bc), ("dagger", &s.dagger)] {
            for r in rows {
                let d = &r.drive;
                csv.row(&[
                    s.seed.to_string(),
                    name.into(),
                    r.round.to_string(),
                    format!("{:.6}", r.beta),
                    r.labels.to_string(),
                    r.training_crashes.to_string(),
                    format!("{:.4}", d.completion),
                    d.crashes.to_string(),
                    format!("{:.4}", d.crashes_per_lap),
                    format!("{:.3}", d.crashes_per_km),
                    format!("{:.3}", d.lap_time),
                    format!("{:.3}", d.mean_speed),
                    format!("{:.2}", d.distance),
                    format!("{:.4}", d.disagreement),
                ]);
            }
        }
        if let Some(d) = &s.expert {
            csv.row(&[
                s.seed.to_string(),
                "expert".into(),
                (cfg.rounds - 1).to_string(),
                "1".into(),
                "0".into(),
                "0".into(),
                format!("{:.4}", d.completion),
                d.crashes.to_string(),
                format!("{:.4}", d.crashes_per_lap),
                format!("{:.3}", d.crashes_per_km),
                format!("{:.3}", d.lap_time),
                format!("{:.3}", d.mean_speed),
                format!("{:.2}", d.distance),
                "".into(),
            ]);
        }
    }
    dir.write("results.csv", csv.as_str().as_bytes())?;
    // Crashes per lap against labels.
    let series: Vec<Series> = ["bc", "dagger"]
        .iter()
        .map(|l| {
            let rows: Vec<&Summary> = res.summary.iter().filter(|s| s.learner == *l).collect();
            Series::with_band(
                if *l == "bc" { "BC (expert's laps)" } else { "DAgger (β = 0.6^i)" },
                rows.iter().map(|s| (s.labels as f64, s.crashes_per_lap.0)).collect(),
                rows.iter().map(|s| s.crashes_per_lap.1).collect(),
            )
        })
        .collect();
    write_plot(
        &dir.path("crashes_per_lap"),
        &Chart::linear(
            "Racing-v0: crashes per lap against expert labels",
            "expert labels",
            "crashes per lap",
        ),
        &series,
    )?;
    write_track_picture(&dir.path("paths"), res)?;
    writeln!(
        md,
        "\nPictures: `paths.png`/`paths.svg` (track, the first report episode of seed {} for the expert, BC and \
         DAgger in the last round, crashes marked ×), `crashes_per_lap.png`/`.svg` (mean ± std over seeds).",
        res.seeds[0].seed
    )?;
    dir.write("results.md", md.as_bytes())?;
    let last = cfg.rounds - 1;
    let get = |l: &str| res.row(l, last).cloned();
    let summary = json!({
        "experiment": "racing",
        "env_kwargs": cfg.env_kwargs,
        "seeds": cfg.seeds,
        "rounds": cfg.rounds,
        "labels": res.row("dagger", last).map(|s| s.labels),
        "bc_crashes_per_lap": res.last_crashes_per_lap("bc"),
        "dagger_crashes_per_lap": res.last_crashes_per_lap("dagger"),
        "expert_crashes_per_lap": res.last_crashes_per_lap("expert"),
        "bc_completion": get("bc").map(|s| s.completion.0),
        "dagger_completion": get("dagger").map(|s| s.completion.0),
        "expert_completion": get("expert").map(|s| s.completion.0),
        "expert_secs_per_label": secs.iter().sum::<f64>() / secs.len().max(1) as f64,
        "summary": res.summary,
    });
    Ok((md, summary))
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, res: &RacingResult) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: &dyn std::fmt::Display| anyhow!("plot: {e}");
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let all = res.track.iter().flatten();
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in all {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    // Equal scales on both axes: pad the shorter side.
    let (w, h) = (x1 - x0, y1 - y0);
    let (pw, ph) = root.dim_in_pixel();
    let aspect = (pw as f64 - 80.0) / (ph as f64 - 80.0);
    let (w2, h2) = if w / h > aspect { (w, w / aspect) } else { (h * aspect, h) };
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (x0, x1, y0, y1) = (cx - 0.55 * w2, cx + 0.55 * w2, cy - 0.55 * h2, cy + 0.55 * h2);
    let mut chart = ChartBuilder::on(&root)
        .caption("Racing-v0: paths in the last round (× = crash)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    let grey = RGBColor(120, 120, 120);
    for (i, line) in res.track.iter().enumerate() {
        let pts = line.iter().map(|p| (p[0], p[1]));
        if i == 0 {
            chart
                .draw_series(DashedLineSeries::new(pts, 4, 6, grey.mix(0.6).stroke_width(1)))
                .map_err(|x| e(&x))?;
        } else {
            chart.draw_series(LineSeries::new(pts, grey.stroke_width(2))).map_err(|x| e(&x))?;
        }
    }
    let s = &res.seeds[0];
    let colours = [RGBColor(214, 39, 40), RGBColor(31, 119, 180), RGBColor(44, 160, 44)];
    let names = ["BC", "DAgger", "expert"];
    for (k, path) in s.paths.iter().enumerate() {
        if path.xy.is_empty() {
            continue;
        }
        let c = colours[k];
        chart
            .draw_series(LineSeries::new(path.xy.iter().map(|p| (p[0], p[1])), c.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(names[k])
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        if let Some(p) = path.crash {
            chart
                .draw_series(std::iter::once(Cross::new((p[0], p[1]), 9, c.stroke_width(3))))
                .map_err(|x| e(&x))?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// `stem.png` and `stem.svg`: the track with the paths and crashes (temporary names, renamed).
pub fn write_track_picture(stem: &Path, res: &RacingResult) -> Result<()> {
    // Registers the bundled font (a no-op plot on a throwaway path would too; write_plot ran first).
    let size = (900u32, 700u32);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let tmp_png = stem.with_extension("tmp.png");
    let tmp_svg = stem.with_extension("tmp.svg");
    draw(BitMapBackend::new(&tmp_png, size).into_drawing_area(), res)?;
    draw(SVGBackend::new(&tmp_svg, size).into_drawing_area(), res)?;
    std::fs::rename(&tmp_png, &png)?;
    std::fs::rename(&tmp_svg, &svg)?;
    Ok(())
}
