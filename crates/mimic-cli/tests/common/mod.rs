//! Helpers shared by the CLI tests (`use crate::common;` in a test file; declared in `main.rs`): run the built `mimic` binary
//! with progress bars off, and read its `--json` output.

use std::process::{Command, Output};

/// Run `mimic ARGS` (progress bars off) and return what it did.
pub fn mimic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mimic"))
        .env("MIMIC_NO_PROGRESS", "1")
        .args(args)
        .output()
        .expect("run mimic")
}

/// Run `mimic ARGS`, require success, and parse the one JSON object it printed.
#[allow(dead_code)]
pub fn ok_json(args: &[&str]) -> serde_json::Value {
    let out = mimic(args);
    assert!(out.status.success(), "mimic {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("mimic {args:?} did not print one JSON object ({e}): {}", String::from_utf8_lossy(&out.stdout))
    })
}
