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
    let gif = write_lap_gif(&dir.path("lap.gif"), res)?;
    writeln!(
        md,
        "\nPictures: `paths.png`/`paths.svg` (track, the first report episode of seed {} for the expert, BC and \
         DAgger in the last round, crashes marked ×), `crashes_per_lap.png`/`.svg` (mean ± std over seeds).",
        res.seeds[0].seed
    )?;
    if gif {
        writeln!(
            md,
            "`lap.gif`: DAgger's last-round camera learner on that episode (its first lap, or up to its \
             crash; real time), the track with its trail on the left and the camera image it drives from on the right."
        )?;
    }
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
    crate::plot::write_png(&tmp_png, size, |area| draw(area, res))?;
    draw(SVGBackend::new(&tmp_svg, size).into_drawing_area(), res)?;
    std::fs::rename(&tmp_png, &png)?;
    std::fs::rename(&tmp_svg, &svg)?;
    Ok(())
}

/// `lap.gif` for a camera run (`obs=camera`): DAgger's last-round path of the first seed's first
/// report episode (its first lap, or up to its crash; every second control step, so 10 frames a second is real
/// time at 20 Hz), the track seen from above with the car and its trail on the left, and the
/// camera image the learner acted on at that pose on the right (re-rendered from the recorded
/// pose with the env's own camera). Returns whether it wrote one (not for lidar or state runs).
pub fn write_lap_gif(path: &Path, res: &RacingResult) -> Result<bool> {
    let kw: mimic::envs::EnvKwargs = res.config.env_kwargs.parse()?;
    let sim = mimic::envs::make_with(mimic::envs::racing::ID, &kw)?;
    let env = mimic::envs::racing::racing_env(&*sim).ok_or_else(|| anyhow!("not a Racing-v0 env"))?;
    let cfg = env.config();
    let Some(seed) = res.seeds.first() else { return Ok(false) };
    let p = &seed.paths[1];
    if cfg.obs != mimic::envs::racing::ObsKind::Camera || p.xy.is_empty() || p.yaw.len() != p.xy.len() {
        return Ok(false);
    }
    // The first lap: until the path has covered the track length (or the episode's end).
    let length = res.track_length;
    let mut end = p.xy.len();
    let mut dist = 0.0;
    for k in 1..p.xy.len() {
        dist += ((p.xy[k][0] - p.xy[k - 1][0]).powi(2) + (p.xy[k][1] - p.xy[k - 1][1]).powi(2)).sqrt();
        if dist >= length {
            end = k + 1;
            break;
        }
    }
    const SIDE: usize = 192;
    let (w, h) = (2 * SIDE + 8, SIDE);
    // Palette: 0 background, 1 road, 2 trail, 3 car, 4 crash, 5.. 16 greys for the camera.
    let mut palette = vec![24u8, 24, 28, 105, 105, 110, 70, 150, 255, 255, 60, 60, 255, 200, 0];
    for g in 0..16u8 {
        let v = g * 17;
        palette.extend_from_slice(&[v, v, v]);
    }
    let track = env.track();
    let bb = track.bbox();
    let margin = 1.0;
    let span = (bb[2] - bb[0]).max(bb[3] - bb[1]) + 2.0 * margin;
    let scale = SIDE as f64 / span;
    let to_px = |x: f64, y: f64| -> (isize, isize) {
        (((x - bb[0] + margin) * scale) as isize, (SIDE as f64 - (y - bb[1] + margin) * scale) as isize)
    };
    // The static left panel: road where the raster says on-track.
    let mut base = vec![0u8; w * h];
    for py in 0..SIDE {
        for px in 0..SIDE {
            let x = bb[0] - margin + (px as f64 + 0.5) / scale;
            let y = bb[1] - margin + (SIDE as f64 - py as f64 - 0.5) / scale;
            let (gx, gy) = track.raster().to_grid(x, y);
            if track.raster().on_track_grid(gx, gy) {
                base[py * w + px] = 1;
            }
        }
    }
    let put = |buf: &mut [u8], (x, y): (isize, isize), c: u8| {
        if x >= 0 && y >= 0 && (x as usize) < SIDE && (y as usize) < SIDE {
            buf[y as usize * w + x as usize] = c;
        }
    };
    let mut bytes = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut bytes, w as u16, h as u16, &palette)?;
        enc.set_repeat(gif::Repeat::Infinite)?;
        let size = cfg.camera;
        let mut cam = vec![0.0f32; size * size];
        let cell = SIDE / size;
        let off = (SIDE - cell * size) / 2;
        let mut frame_buf = base.clone();
        for k in (0..end).step_by(2) {
            frame_buf.copy_from_slice(&base);
            for q in p.xy[..=k].iter() {
                put(&mut frame_buf, to_px(q[0], q[1]), 2);
            }
            let [x, y] = p.xy[k];
            let (cx, cy) = to_px(x, y);
            for dy in -2..=2 {
                for dx in -2..=2 {
                    put(&mut frame_buf, (cx + dx, cy + dy), 3);
                }
            }
            // Heading: a short line ahead of the car.
            for t in 3..8 {
                let (hx, hy) = (x + t as f64 / scale * p.yaw[k].cos(), y + t as f64 / scale * p.yaw[k].sin());
                put(&mut frame_buf, to_px(hx, hy), 3);
            }
            if k + 2 >= end {
                if let Some([x, y]) = p.crash {
                    let (cx, cy) = to_px(x, y);
                    for d in -4..=4 {
                        put(&mut frame_buf, (cx + d, cy + d), 4);
                        put(&mut frame_buf, (cx + d, cy - d), 4);
                    }
                }
            }
            // The camera image, nearest-neighbour upscaled into the right panel.
            mimic::envs::racing::sensors::camera(
                track.raster(),
                x,
                y,
                p.yaw[k],
                cfg.camera_depth,
                size,
                &mut cam,
            );
            for (r, row) in cam.chunks_exact(size).enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    let g = 5 + (v.clamp(0.0, 1.0) * 15.0).round() as u8;
                    for yy in 0..cell {
                        let line = (off + r * cell + yy) * w + SIDE + 8 + off + c * cell;
                        frame_buf[line..line + cell].fill(g);
                    }
                }
            }
            let mut frame = gif::Frame::from_indexed_pixels(w as u16, h as u16, frame_buf.clone(), None);
            frame.delay = 10;
            enc.write_frame(&frame)?;
        }
    }
    crate::output::write_atomic(path, &bytes)?;
    Ok(true)
}
