//! `mimic`: imitation learning and value-based RL from the command line.

mod cmd;
mod config;
mod output;
mod plot;
mod progress;
mod render;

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
    /// Record expert demonstrations as Minari-layout Parquet.
    Collect(cmd::imitate::CollectArgs),
    /// Behavior Cloning from demonstrations.
    Bc(cmd::imitate::BcArgs),
    /// DAgger with an expert that labels the states the learner visits.
    Dagger(cmd::imitate::DaggerArgs),
    /// The main job on built-in defaults (see README).
    Demo(cmd::demo::Args),
    /// Run one of the lecture's experiments (distribution-shift, compounding-error, dagger-regret).
    Experiment(cmd::experiment::Args),
    /// Train an agent into a run folder (sarsa, q-learning, expected-sarsa).
    Train(cmd::train::Args),
    /// Estimate the state values of a fixed policy (mc, td, lstd); exact comparison on tabular envs.
    Predict(cmd::predict::Args),
    /// Evaluate the policy of a run folder.
    Eval(cmd::eval::Args),
}

fn main() {
    // Training allocates and frees large tensors every step: keep freed memory (glibc).
    mimic::approx::nn::keep_freed_memory();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Envs(a) => cmd::envs::run(a),
        Command::Rollout(a) => cmd::rollout::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Solve(a) => cmd::solve::run(a),
        Command::Collect(a) => cmd::imitate::collect(a),
        Command::Bc(a) => cmd::imitate::bc(a),
        Command::Dagger(a) => cmd::imitate::dagger(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Experiment(a) => cmd::experiment::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Predict(a) => cmd::predict::run(a),
        Command::Eval(a) => cmd::eval::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
