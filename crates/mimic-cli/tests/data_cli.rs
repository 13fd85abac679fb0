//! Data files from the command line: episodes that end both terminated and truncated (issue 10
//! §2.3), collections that keep their episodes, corrupted files (§2.4), and same seed, same bytes
//! (§2.11).

use std::path::Path;
use crate::common;
use common::{mimic, ok_json};
use std::process::Output;

/// The exact command of the issue: the search expert balances CartPole until the pole falls on
/// step 500, which Gymnasium reports as terminated *and* truncated. It used to fail at the very
/// end ("an episode cannot be both terminated and truncated") and write nothing.
#[test]
fn collect_writes_episodes_that_end_terminated_and_truncated() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.parquet");
    let o = out.to_str().unwrap();
    let r = mimic(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "search",
        "--episodes",
        "2",
        "--seed",
        "0",
        "--out",
        o,
    ]);
    assert!(r.status.success(), "collect failed: {}", String::from_utf8_lossy(&r.stderr));
    assert!(out.is_file());
    let v = ok_json(&["inspect", o, "--json"]);
    assert_eq!(v["episodes"], 2, "{v}");
    assert!(v["terminated_and_truncated"].as_u64().unwrap() >= 1, "{v}");
    let both = v["terminated_and_truncated"].as_u64().unwrap();
    let (te, tr, un) = (
        v["terminated"].as_u64().unwrap(),
        v["truncated"].as_u64().unwrap(),
        v["unfinished"].as_u64().unwrap(),
    );
    assert_eq!(te + tr - both + un, 2, "{v}");
    let text = mimic(&["inspect", o]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("also truncated"), "{text}");
}

/// An expert whose name holds characters Minari's dataset ids do not take
/// (`optimal(gamma=0.99)`) still collects: the dataset id keeps the expert's kind only. It used
/// to fail with "dataset_id ... names must ... use letters, digits, '_' and '-'".
#[test]
fn collect_with_the_optimal_expert_names_a_valid_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fl.parquet");
    let o = out.to_str().unwrap();
    ok_json(&[
        "collect",
        "--env",
        "FrozenLake-v1",
        "--expert",
        "optimal",
        "--episodes",
        "2",
        "--out",
        o,
        "--json",
    ]);
    let v = ok_json(&["inspect", o, "--json"]);
    assert_eq!(v["dataset_id"].as_str(), Some("mimic/FrozenLake-v1/optimal-v0"), "{v}");
    assert!(v["algorithm"].as_str().unwrap().starts_with("optimal"), "{v}");
}

/// An expert that cannot be loaded fails before anything is collected (nothing is spent), names
/// its file, and writes nothing. (Failures part-way through a collection, which keep the episodes
/// before them, are tested in the library: `tests/data.rs`.)
#[test]
fn collect_with_a_broken_expert_writes_nothing_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    std::fs::create_dir(&run).unwrap();
    std::fs::write(run.join("policy.json"), b"{\"garbage\": 1}").unwrap();
    let out = dir.path().join("x.parquet");
    let spec = format!("policy:{}", run.display());
    let r = mimic(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        &spec,
        "--episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("policy.json"), "{e}");
    assert!(!out.exists());
}

/// Every one-bit flip of a Parquet file gives a clear error or a dataset, never a panic (no
/// "panicked at" / backtrace on stderr, exit code 1 rather than 101).
#[test]
fn inspect_on_bit_flipped_parquet_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.parquet");
    let g = good.to_str().unwrap();
    ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--episodes",
        "2",
        "--out",
        g,
        "--json",
    ]);
    let bytes = std::fs::read(&good).unwrap();
    let bad = dir.path().join("bad.parquet");
    // `caught`: flips that made the parquet decoder panic, reported as an error without a backtrace.
    let (mut runs, mut errors, mut caught) = (0, 0, 0);
    // 150 bytes spread evenly over the whole file, one bit each (deterministic).
    for (k, i) in (0..bytes.len()).step_by(bytes.len().div_ceil(150)).enumerate() {
        let mut m = bytes.clone();
        m[i] ^= 1 << (k % 8);
        std::fs::write(&bad, &m).unwrap();
        let r = mimic(&["inspect", bad.to_str().unwrap(), "--json"]);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(!stderr.contains("panicked"), "flip of byte {i}: {stderr}");
        if !r.status.success() {
            assert_eq!(r.status.code(), Some(1), "flip of byte {i}: {stderr}");
            assert!(stderr.contains("bad.parquet"), "flip of byte {i}: {stderr}");
            errors += 1;
            caught += usize::from(stderr.contains("decoder failed"));
        }
        runs += 1;
    }
    println!("inspect: {runs} one-bit flips, {errors} errors ({caught} decoder panics caught)");
    assert!(errors > 0);
}

fn files(dir: &Path, names: &[&str]) -> Vec<(String, Vec<u8>)> {
    names.iter().map(|n| (n.to_string(), std::fs::read(dir.join(n)).unwrap())).collect()
}

/// Same seed, same bytes: two `mimic bc` runs with one seed write identical policy files.
#[test]
fn bc_twice_with_one_seed_writes_identical_policy_files() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos.parquet");
    let d = demos.to_str().unwrap();
    ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--episodes",
        "2",
        "--out",
        d,
        "--json",
    ]);
    let mut runs = Vec::new();
    for name in ["a", "b"] {
        let out = dir.path().join(name);
        ok_json(&[
            "bc",
            "--env",
            "CartPole-v1",
            "--demos",
            d,
            "--preset",
            "linear",
            "--seed",
            "7",
            "--eval-episodes",
            "1",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        runs.push(files(&out, &["policy.safetensors", "policy.json", "config.toml"]));
    }
    for ((name, a), (_, b)) in runs[0].iter().zip(&runs[1]) {
        assert!(a == b, "{name} differs between two runs with one seed");
    }
}

/// Deterministic mutants of `bytes`: `flips` one-bit flips, then `cuts` truncations (a fixed LCG,
/// seed 10).
fn mutants(bytes: &[u8], flips: usize, cuts: usize) -> Vec<Vec<u8>> {
    let mut x: u64 = 10;
    let mut next = |n: usize| {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((x >> 33) as usize) % n
    };
    let mut out = Vec::new();
    for _ in 0..flips {
        let mut m = bytes.to_vec();
        let i = next(m.len());
        m[i] ^= 1 << next(8);
        out.push(m);
    }
    for _ in 0..cuts {
        out.push(bytes[..next(bytes.len())].to_vec());
    }
    out
}

/// `run.toml` and `--config` TOML files, corrupted: a clear error (exit code 1; for `run.toml`
/// naming the run folder) or a run, never a panic.
#[test]
fn corrupted_run_toml_and_config_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos.parquet");
    let d = demos.to_str().unwrap();
    ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--episodes",
        "1",
        "--out",
        d,
        "--json",
    ]);
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    ok_json(&[
        "bc",
        "--env",
        "CartPole-v1",
        "--demos",
        d,
        "--preset",
        "linear",
        "--eval-episodes",
        "1",
        "--out",
        r,
        "--json",
    ]);
    let check = |what: &str, out: &Output, file: &str| -> bool {
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "{what}: {stderr}");
        if out.status.success() {
            return false;
        }
        assert_eq!(out.status.code(), Some(1), "{what}: {stderr}");
        assert!(file.is_empty() || stderr.contains(file), "{what}: the error does not name {file}: {stderr}");
        true
    };
    let info = std::fs::read(run.join("run.toml")).unwrap();
    let (mut n, mut errors) = (0, 0);
    for m in mutants(&info, 60, 20) {
        std::fs::write(run.join("run.toml"), &m).unwrap();
        let out = mimic(&["eval", "--run", r, "--episodes", "1", "--json"]);
        errors += usize::from(check("run.toml", &out, r));
        n += 1;
    }
    std::fs::write(run.join("run.toml"), &info).unwrap();
    let config = std::fs::read(run.join("config.toml")).unwrap();
    let cfg = dir.path().join("bc.toml");
    for (k, m) in mutants(&config, 40, 10).into_iter().enumerate() {
        std::fs::write(&cfg, &m).unwrap();
        let out_dir = dir.path().join(format!("bc{k}"));
        let args = ["bc", "--env", "CartPole-v1", "--demos", d, "--config", cfg.to_str().unwrap()];
        let out = mimic(
            &[&args[..], &["--eval-episodes", "1", "--out", out_dir.to_str().unwrap(), "--json"]].concat(),
        );
        // A value the config rejects after parsing (e.g. `epochs = 0`) is named by its key, not
        // always by the file; parse errors name the file.
        errors += usize::from(check("config.toml", &out, ""));
        n += 1;
    }
    println!("run.toml and config.toml: {n} mutations, {errors} errors");
    assert!(errors > n / 4, "{errors} of {n}");
}
