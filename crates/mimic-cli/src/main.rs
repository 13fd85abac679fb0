//! `mimic`: imitation learning and value-based RL from the command line.

mod cmd;
mod output;
mod plot;
mod progress;

use clap::{Parser, Subcommand};

/// mimic: imitation learning (BC, DAgger) and value-based RL with Gymnasium-exact environments.
#[derive(Parser)]
#[command(name = "mimic", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in environments: ids, spaces, time limits.
    Envs(cmd::envs::Args),
    /// Roll out a policy (random, heuristic, or a list of actions) and report returns.
    Rollout(cmd::rollout::Args),
    /// Summarise a trajectory file (Parquet, Minari layout).
    Inspect(cmd::inspect::Args),
    /// Solve a tabular environment exactly (value or policy iteration).
    Solve(cmd::solve::Args),
    /// The main job on built-in defaults (see README).
    Demo(cmd::demo::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Envs(a) => cmd::envs::run(a),
        Command::Rollout(a) => cmd::rollout::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Solve(a) => cmd::solve::run(a),
        Command::Demo(a) => cmd::demo::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
