//! The report writer every experiment shares: mean ± std cells, the seeds line, and
//! `results.md`/`results.csv`/`--json` written into the run folder.

use anyhow::Result;
use serde_json::json;

use super::*;
use crate::output::{mean_std, Csv, RunDir};

/// `run seeds 0–4` (or `run seed 3`) for `n` seeds from `first`.
pub(super) fn run_seeds(first: u64, n: usize) -> String {
    if n <= 1 {
        format!("run seed {first}")
    } else {
        format!("run seeds {first}–{}", first + n as u64 - 1)
    }
}

pub(super) fn ms(xs: &[f64]) -> (f64, f64) {
    mean_std(xs)
}

pub(super) fn pm(x: (f64, f64), digits: usize) -> String {
    format!("{:.d$} ± {:.d$}", x.0, x.1, d = digits)
}

pub(super) fn finish(
    args: &Args,
    dir: &RunDir,
    md: String,
    csv: Csv,
    summary: serde_json::Value,
) -> Result<()> {
    dir.write("results.md", md.as_bytes())?;
    dir.write("results.csv", csv.as_str().as_bytes())?;
    if args.json {
        crate::cmd::print_json(&summary)?;
    } else {
        println!("{md}");
        eprintln!("wrote {}/results.md, results.csv and plots", dir.root().display());
    }
    Ok(())
}

/// One table cell: mean ± std of `xs` into the CSV and the JSON summary (key `part/learner/metric`).
pub(super) fn put(
    csv: &mut Csv,
    summary: &mut serde_json::Map<String, serde_json::Value>,
    part: &str,
    learner: &str,
    metric: &str,
    xs: &[f64],
) -> (f64, f64) {
    let m = ms(xs);
    csv.row(&[
        part.into(),
        learner.into(),
        metric.into(),
        m.0.to_string(),
        m.1.to_string(),
        xs.len().to_string(),
    ]);
    summary.insert(format!("{part}/{learner}/{metric}"), json!({"mean": m.0, "std": m.1, "values": xs}));
    m
}
