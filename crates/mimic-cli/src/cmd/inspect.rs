//! `mimic inspect`: what a trajectory file holds.

use std::path::PathBuf;

use anyhow::Result;
use serde::Serialize;

/// Arguments of `mimic inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// A `.parquet` file or a Minari dataset folder written by mimic (or Minari's Arrow layout).
    file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    file: String,
    dataset_id: String,
    env_id: String,
    /// The kwargs the env was made with (`key=value,...`; empty for none).
    env_kwargs: String,
    algorithm: Option<String>,
    observation_space: String,
    action_space: String,
    episodes: usize,
    steps: usize,
    /// Episodes whose last step reached a terminal state (including those also truncated).
    terminated: usize,
    /// Episodes whose last step was the time limit's (including those also terminated).
    truncated: usize,
    /// Episodes both terminated and truncated (a terminal state on the time limit's last step).
    terminated_and_truncated: usize,
    /// Episodes with neither flag (the recording stopped).
    unfinished: usize,
    mean_return: f64,
    std_return: f64,
    min_return: f64,
    max_return: f64,
    mean_length: f64,
}

pub fn run(args: Args) -> Result<()> {
    let ds = mimic::data::read_dataset(&args.file)?;
    let trajs = ds.trajectories();
    let stats = mimic::eval::ReturnStats::from_trajectories(trajs).unwrap_or(mimic::eval::ReturnStats {
        episodes: 0,
        mean_return: f64::NAN,
        std_return: f64::NAN,
        mean_length: 0.0,
        min_return: f64::NAN,
        max_return: f64::NAN,
    });
    let meta = ds.meta();
    let r = Report {
        file: args.file.display().to_string(),
        dataset_id: meta.dataset_id.clone(),
        env_id: meta.env_id.clone(),
        env_kwargs: meta.env_kwargs.clone(),
        algorithm: meta.algorithm_name.clone(),
        observation_space: meta.observation_space.to_string(),
        action_space: meta.action_space.to_string(),
        episodes: stats.episodes,
        steps: ds.total_steps(),
        terminated: trajs.iter().filter(|t| t.terminated()).count(),
        truncated: trajs.iter().filter(|t| t.truncated()).count(),
        terminated_and_truncated: trajs.iter().filter(|t| t.terminated() && t.truncated()).count(),
        unfinished: trajs.iter().filter(|t| !t.is_finished()).count(),
        mean_return: stats.mean_return,
        std_return: stats.std_return,
        min_return: stats.min_return,
        max_return: stats.max_return,
        mean_length: stats.mean_length,
    };
    if args.json {
        return super::print_json(&r);
    }
    println!("{}", r.file);
    println!("  dataset      {}", r.dataset_id);
    if r.env_kwargs.is_empty() {
        println!("  env          {}", r.env_id);
    } else {
        println!("  env          {} ({})", r.env_id, r.env_kwargs);
    }
    if let Some(a) = &r.algorithm {
        println!("  collected by {a}");
    }
    println!("  observations {}", r.observation_space);
    println!("  actions      {}", r.action_space);
    let both = if r.terminated_and_truncated > 0 {
        format!(
            " ({} of them also truncated: terminal on the time limit's last step)",
            r.terminated_and_truncated
        )
    } else {
        String::new()
    };
    println!(
        "  episodes     {} ({} terminated{both}, {} truncated only, {} unfinished)",
        r.episodes,
        r.terminated,
        r.truncated - r.terminated_and_truncated,
        r.unfinished
    );
    println!("  steps        {}", r.steps);
    println!(
        "  return       {:.3} ± {:.3} (min {:.3}, max {:.3})",
        r.mean_return, r.std_return, r.min_return, r.max_return
    );
    println!("  length       {:.1}", r.mean_length);
    Ok(())
}
