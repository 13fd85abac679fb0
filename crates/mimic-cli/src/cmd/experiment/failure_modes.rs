//! `mimic experiment failure-modes`: multimodal and non-Markovian experts, gated DAgger (docs/failure-modes.md).

use std::fmt::Write as _;

use anyhow::Result;
use serde_json::json;

use super::*;
use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Series};

/// `mimic experiment failure-modes` (issue 13 §1, §2, §5): three tables, the plots and `--json`
/// with every number of the tables. `MIMIC_FAILURE_MODES_QUICK=1` runs the reduced config of the
/// tests.
pub(super) fn failure_modes_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    use mimic::experiments::failure_modes::{self, FailureModesConfig, HEADS};
    let mut cfg = if std::env::var("MIMIC_FAILURE_MODES_QUICK").is_ok_and(|v| v == "1") {
        FailureModesConfig::quick()
    } else {
        FailureModesConfig::default()
    };
    let n = args.seeds.unwrap_or(cfg.seeds.len().max(5));
    cfg.seeds = (args.seed..args.seed + n as u64).collect();
    if args.weaving {
        cfg.weaving = Some(failure_modes::WeavingConfig::default());
    }
    let total = n * (5 + cfg.history.len() + if args.weaving { HEADS.len() } else { 0 });
    let pb = progress_bar(total, "failure-modes");
    let mut base = 0usize;
    let mut last = 0usize;
    let r = failure_modes::run(&cfg, &mut |d, t| {
        if d < last {
            base += t.max(last);
        }
        last = d;
        pb.set_position((base + d) as u64)
    })?;
    pb.finish_and_clear();
    let mut md = String::new();
    let mut csv = Csv::new(&["part", "learner", "metric", "mean", "std", "seeds"]);
    let mut summary = serde_json::Map::new();
    writeln!(md, "# When imitation fails: multimodal and non-Markovian experts, gated DAgger\n")?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Mean ± std over {n} seeds ({}); every number from {} report episodes per learner. BC: {:?}, {} epochs, \
         {} expert demonstration episodes.\n",
        cfg.seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
        cfg.report_episodes,
        cfg.bc.policy,
        cfg.bc.epochs,
        cfg.demo_episodes
    )?;
    if !r.heads.is_empty() {
        writeln!(
            md,
            "## 1. Policy heads on a multimodal expert (`Obstacle2D-v0`)\n\nThe expert passes the obstacle on the \
             left or the right, 50/50. Heads: Gaussian/MSE, a mixture of {} Gaussians (NLL, σ in [e^-3, e^-1]; acts \
             by the component mean of highest mixture density), categorical over {} steering values.\n",
            cfg.obstacle_mixture_k, cfg.grid
        )?;
        writeln!(md, "| head | collision rate | goal rate | return | left share of passes (expert 0.5) |")?;
        writeln!(md, "|---|---|---|---|---|")?;
        for h in HEADS {
            let rows: Vec<_> = r.heads.iter().filter(|x| x.head == h).collect();
            let c = put(
                &mut csv,
                &mut summary,
                "obstacle",
                h,
                "collision_rate",
                &rows.iter().map(|x| x.collision_rate).collect::<Vec<_>>(),
            );
            let g = put(
                &mut csv,
                &mut summary,
                "obstacle",
                h,
                "goal_rate",
                &rows.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            let ret = put(
                &mut csv,
                &mut summary,
                "obstacle",
                h,
                "return",
                &rows.iter().map(|x| x.mean_return).collect::<Vec<_>>(),
            );
            let left: Vec<f64> = rows.iter().filter_map(|x| x.left_share).collect();
            let l = if left.is_empty() {
                "– (never passed)".to_string()
            } else {
                pm(put(&mut csv, &mut summary, "obstacle", h, "left_share", &left), 2)
            };
            writeln!(md, "| {h} | {} | {} | {} | {l} |", pm(c, 2), pm(g, 2), pm(ret, 2))?;
        }
        writeln!(
            md,
            "\n## 1b. Route shares on `MultiRoute-v0` (BeT's toy; expert 0.30 / 0.40 / 0.30)\n\nThe mixture and \
             categorical heads sample; the MSE head acts by its mean.\n"
        )?;
        writeln!(
            md,
            "| head | route 0 (right, up) | route 1 (diagonal) | route 2 (up, right) | goal rate |"
        )?;
        writeln!(md, "|---|---|---|---|---|")?;
        for h in HEADS {
            let rows: Vec<_> = r.routes.iter().filter(|x| x.head == h).collect();
            let mut cells = Vec::new();
            for k in 0..3 {
                cells.push(pm(
                    put(
                        &mut csv,
                        &mut summary,
                        "routes",
                        h,
                        &format!("route{k}_share"),
                        &rows.iter().map(|x| x.shares[k]).collect::<Vec<_>>(),
                    ),
                    2,
                ));
            }
            let g = put(
                &mut csv,
                &mut summary,
                "routes",
                h,
                "goal_rate",
                &rows.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            writeln!(md, "| {h} | {} | {} | {} | {} |", cells[0], cells[1], cells[2], pm(g, 2))?;
        }
        for h in ["expert", "mse", "mixture", "categorical"] {
            let paths: Vec<_> = r.paths.iter().filter(|p| p.head == h).collect();
            if paths.is_empty() {
                continue;
            }
            let mut series: Vec<Series> = paths
                .iter()
                .enumerate()
                .map(|(i, p)| Series::line(format!("episode {i}"), p.points.clone()))
                .collect();
            let oy = paths[0].obstacle_y;
            let circle: Vec<(f64, f64)> = (0..=48)
                .map(|i| {
                    let t = i as f64 / 48.0 * std::f64::consts::TAU;
                    (5.0 + t.cos(), oy + t.sin())
                })
                .collect();
            series.push(Series { dashed: true, ..Series::line("obstacle of episode 0", circle) });
            let title = format!("Paths over the obstacle: {h}");
            write_plot(&dir.path(&format!("paths_{h}")), &Chart::linear(&title, "x", "y"), &series)?;
            writeln!(md, "\n![paths of {h}](paths_{h}.png)")?;
        }
        writeln!(md)?;
    }
    if !r.history.is_empty() {
        writeln!(
            md,
            "## 2. History on a non-Markovian expert (`Cue-v0`)\n\nThe cue is in the first observation only; the \
             expert turns at step 4. BC (MSE head) on a frame stack of k observations, and a recurrent learner (a GRU \
             of {} units that sees one observation per step, BC through time on the same demonstrations; return +1 \
             at the right goal, −1 at the wrong one, 0 between).\n",
            cfg.gru.hidden
        )?;
        writeln!(md, "| learner | k | return | right-goal rate |")?;
        writeln!(md, "|---|---|---|---|")?;
        let (mut pts, mut band) = (Vec::new(), Vec::new());
        for &k in &cfg.history {
            let rows: Vec<_> = r.history.iter().filter(|x| x.k == k && x.learner == "mlp").collect();
            let ret = put(
                &mut csv,
                &mut summary,
                "history",
                &format!("k{k}"),
                "return",
                &rows.iter().map(|x| x.mean_return).collect::<Vec<_>>(),
            );
            let g = put(
                &mut csv,
                &mut summary,
                "history",
                &format!("k{k}"),
                "goal_rate",
                &rows.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            writeln!(md, "| MLP, frame stack | {k} | {} | {} |", pm(ret, 2), pm(g, 2))?;
            pts.push((k as f64, ret.0));
            band.push(ret.1);
        }
        let gru: Vec<_> = r.history.iter().filter(|x| x.learner == "gru").collect();
        let mut series =
            vec![Series::with_band("BC, MSE head, frame stack of k (mean ± std)", pts.clone(), band)];
        if !gru.is_empty() {
            let ret = put(
                &mut csv,
                &mut summary,
                "history",
                "gru",
                "return",
                &gru.iter().map(|x| x.mean_return).collect::<Vec<_>>(),
            );
            let g = put(
                &mut csv,
                &mut summary,
                "history",
                "gru",
                "goal_rate",
                &gru.iter().map(|x| x.goal_rate).collect::<Vec<_>>(),
            );
            writeln!(md, "| GRU (one observation per step) | 1 | {} | {} |", pm(ret, 2), pm(g, 2))?;
            let xs = pts.iter().map(|p| p.0);
            let (lo, hi) = (xs.clone().fold(f64::INFINITY, f64::min), xs.fold(f64::NEG_INFINITY, f64::max));
            series.push(Series {
                dashed: true,
                ..Series::line("GRU on single observations (mean)", vec![(lo, ret.0), (hi, ret.0)])
            });
        }
        write_plot(
            &dir.path("return_vs_history"),
            &Chart::linear("Cue-v0: return against history length", "frames stacked k", "return"),
            &series,
        )?;
        writeln!(md, "\n![return against k](return_vs_history.png)\n")?;
    }
    if !r.gates.is_empty() {
        let g = &cfg.gated;
        writeln!(
            md,
            "## 3. Gated DAgger against plain DAgger (`Obstacle2DGap-v0`)\n\nBoth from {} expert episodes, then {} \
             rounds × {} episodes. Plain: the learner acts (β = 0), every visited state is labelled. Gated: an \
             ensemble of {}, novelty gate at the {} quantile of the training doubts, safety gate with τ leaving {} \
             of D unsafe; the expert labels only while it controls. Crashes: training episodes ending in a \
             collision or off the road.\n",
            g.demo_episodes, g.rounds, g.episodes_per_round, g.ensemble, 1.0 - g.alpha, g.unsafe_fraction
        )?;
        writeln!(
            md,
            "| method | expert labels | control switches | crashes in training | final return | final collision rate \
             | best round | labels to the best round | best-round return |"
        )?;
        writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
        let mut series = Vec::new();
        for m in ["plain", "gated"] {
            let rows: Vec<_> = r.gates.iter().filter(|x| x.method == m).collect();
            let f = |v: &dyn Fn(&&failure_modes::GateRun) -> f64| rows.iter().map(v).collect::<Vec<f64>>();
            let l = put(&mut csv, &mut summary, "gates", m, "labels", &f(&|x| x.labels as f64));
            let s = put(&mut csv, &mut summary, "gates", m, "switches", &f(&|x| x.switches as f64));
            let c = put(&mut csv, &mut summary, "gates", m, "crashes", &f(&|x| x.crashes as f64));
            let ret = put(&mut csv, &mut summary, "gates", m, "final_return", &f(&|x| x.final_return));
            let col = put(
                &mut csv,
                &mut summary,
                "gates",
                m,
                "final_collision_rate",
                &f(&|x| x.final_collision_rate),
            );
            let br = put(&mut csv, &mut summary, "gates", m, "best_round", &f(&|x| x.best_round as f64));
            let bl = put(&mut csv, &mut summary, "gates", m, "best_labels", &f(&|x| x.best_labels as f64));
            let bret = put(&mut csv, &mut summary, "gates", m, "best_return", &f(&|x| x.best_return));
            writeln!(
                md,
                "| {m} | {} | {} | {} | {} | {} | {} | {} | {} |",
                pm(l, 0),
                pm(s, 1),
                pm(c, 1),
                pm(ret, 2),
                pm(col, 2),
                pm(br, 1),
                pm(bl, 0),
                pm(bret, 2)
            )?;
            let rounds = rows[0].curve.len();
            let pts: Vec<(f64, f64)> = (0..rounds)
                .map(|i| {
                    let lab = ms(&rows.iter().map(|x| x.curve[i].0 as f64).collect::<Vec<_>>()).0;
                    let ret = ms(&rows.iter().map(|x| x.curve[i].1).collect::<Vec<_>>()).0;
                    (lab, ret)
                })
                .collect();
            summary.insert(format!("gates/{m}/curve"), json!(pts));
            series.push(Series::line(format!("{m} DAgger (mean over seeds)"), pts));
        }
        write_plot(
            &dir.path("labels_vs_return"),
            &Chart::linear(
                "Obstacle2DGap-v0: expert labels against return",
                "expert labels",
                "selection return",
            ),
            &series,
        )?;
        writeln!(md, "\n![labels against return](labels_vs_return.png)\n")?;
    }
    if let (false, Some(w)) = (r.weaving.is_empty(), &cfg.weaving) {
        writeln!(
            md,
            "## 4. Weaving between cones on the race track (`Racing-v0`, `{}`)\n\nFor each head the racing comparison \
             (BC on the expert's laps and DAgger at equal labels, {} rounds of {} labels, the `mppi-race` expert); \
             the last round of each learner and the expert's own episodes. Heads: MSE, a mixture of {} Gaussians on \
             [steer, throttle], categorical over the env's 15 discrete actions (`actions=discrete`). Cone hit rate: \
             cones hit over cones reached; left share: middle-lane cones passed on the left over those passed.\n",
            w.racing.env_kwargs, w.racing.rounds, w.racing.labels_per_round, w.mixture_k
        )?;
        writeln!(md, "| head | learner | labels | completion | crashes/lap | cone hit rate | middle cones passed left |")?;
        writeln!(md, "|---|---|---|---|---|---|---|")?;
        for h in HEADS {
            for learner in ["bc", "dagger", "expert"] {
                let rows: Vec<_> = r.weaving.iter().filter(|x| x.head == h && x.learner == learner).collect();
                if rows.is_empty() {
                    continue;
                }
                let key = format!("{h}/{learner}");
                let col =
                    |m: &str,
                     f: &dyn Fn(&failure_modes::WeavingRun) -> Option<f64>,
                     csv: &mut Csv,
                     summary: &mut serde_json::Map<String, serde_json::Value>| {
                        let xs: Vec<f64> = rows.iter().filter_map(|x| f(x)).collect();
                        if xs.is_empty() {
                            "–".to_string()
                        } else {
                            pm(put(csv, summary, "weaving", &key, m, &xs), 2)
                        }
                    };
                let c = col("completion", &|x| Some(x.completion), &mut csv, &mut summary);
                let cpl = col("crashes_per_lap", &|x| Some(x.crashes_per_lap), &mut csv, &mut summary);
                let hit = col("cone_hit_rate", &|x| Some(x.cone_hit_rate), &mut csv, &mut summary);
                let left = col("left_share", &|x| x.left_share, &mut csv, &mut summary);
                let labels = if learner == "expert" { "–".to_string() } else { rows[0].labels.to_string() };
                writeln!(md, "| {h} | {learner} | {labels} | {c} | {cpl} | {hit} | {left} |")?;
            }
        }
        writeln!(md)?;
    }
    summary.insert("experiment".into(), json!("failure-modes"));
    summary.insert("seeds".into(), json!(cfg.seeds));
    summary.insert("out".into(), json!(dir.root()));
    finish(args, dir, md, csv, serde_json::Value::Object(summary))
}
