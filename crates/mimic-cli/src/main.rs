//! `mimic`: imitation learning and value-based RL from the command line.

mod cmd;
mod config;
mod human;
mod output;
mod plot;
mod progress;
mod render;
mod signals;

use clap::error::{ContextKind, ContextValue, ErrorKind};
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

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
    /// Run one of the lecture's experiments (distribution-shift, compounding-error, ftrl-regret,
    /// dagger-regret, car-on-hill, failure-modes, racing).
    Experiment(cmd::experiment::Args),
    /// Train an agent into a run folder (sarsa, q-learning, expected-sarsa).
    Train(cmd::train::Args),
    /// Estimate the state values of a fixed policy (mc, td, lstd); exact comparison on tabular envs.
    Predict(cmd::predict::Args),
    /// Evaluate the policy of a run folder.
    Eval(cmd::eval::Args),
}

/// Every option of every subcommand takes a value that starts with `-` (so `--episodes -1` is a
/// value to refuse, not an unknown flag `-1`).
fn negative_values_are_values(cmd: clap::Command) -> clap::Command {
    cmd.mut_args(|a| if a.get_action().takes_values() { a.allow_negative_numbers(true) } else { a })
        .mut_subcommands(negative_values_are_values)
}

/// Parse the command line; a negative count (`--episodes -1`) says what the option takes instead
/// of clap's "unexpected argument '-1'" or "invalid digit found in string".
fn parse() -> Cli {
    let cmd = negative_values_are_values(Cli::command());
    let matches = cmd.try_get_matches().unwrap_or_else(|e| exit_with(e));
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| exit_with(e))
}

fn exit_with(e: clap::Error) -> ! {
    if e.kind() == ErrorKind::ValueValidation {
        let ctx = |k| match e.get(k) {
            Some(ContextValue::String(s)) => Some(s.clone()),
            _ => None,
        };
        if let (Some(arg), Some(value)) = (ctx(ContextKind::InvalidArg), ctx(ContextKind::InvalidValue)) {
            if value.starts_with('-') && value[1..].parse::<f64>().is_ok() {
                let name = arg.split_whitespace().next().unwrap_or(&arg).to_string();
                eprintln!("error: {name} {value}: {name} takes a whole number, 0 or more (a count, seed or size cannot be negative)");
                std::process::exit(2);
            }
        }
    }
    e.exit()
}

fn main() {
    // Training allocates and frees large tensors every step: keep freed memory (glibc).
    mimic::nn::keep_freed_memory();
    let cli = parse();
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
