//! The CLI's integration tests: one test binary (issue 27: one link instead of 11, and the files' tests share
//! one pool of test threads instead of running file after file). Each file beside this one is a
//! module: `cargo test --release -p mimic-cli --test integration <file>::` runs one file's tests.

mod common;

mod cli;
mod cmd_expert;
mod data_cli;
mod eval_seeds_cli;
mod fqi_cli;
mod human_tui;
mod racing_cli;
mod render_cli;
mod run_folders;
mod signals;
mod value_cli;
