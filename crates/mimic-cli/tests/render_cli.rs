//! End-to-end tests of `--render` (`mimic rollout`, `mimic eval`) and of `policy:RUN` for
//! tabular value runs in `mimic rollout` and `mimic collect`.

use std::path::Path;
use std::process::{Command, Output};

fn mimic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mimic"))
        .env("MIMIC_NO_PROGRESS", "1")
        .args(args)
        .output()
        .expect("run mimic")
}

/// stdout and stderr of a successful run.
fn ok(args: &[&str]) -> (String, String) {
    let out = mimic(args);
    assert!(out.status.success(), "mimic {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn ok_json(args: &[&str]) -> serde_json::Value {
    let (stdout, _) = ok(args);
    serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("mimic {args:?} did not print one JSON object ({e}): {stdout}"))
}

fn err_text(args: &[&str]) -> String {
    let out = mimic(args);
    assert!(!out.status.success(), "mimic {args:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The frame header lines of episode `k` (1-based) in rendered output.
fn frames(text: &str, k: usize) -> Vec<&str> {
    let head = format!("episode {k} ");
    text.lines().filter(|l| l.starts_with(&head) && l.contains(" step ")).collect()
}

#[test]
fn rollout_render_prints_one_frame_more_than_steps() {
    let base = ["rollout", "--env", "CartPole-v1", "--policy", "heuristic", "--episodes", "1"];
    let plain = ok_json(&[&base[..], &["--json"]].concat());
    let steps = plain["steps"].as_u64().unwrap() as usize;
    assert!(steps > 0);
    // Not a terminal: frames one after another on stdout, then the report.
    let (out, _) = ok(&[&base[..], &["--render"]].concat());
    let f = frames(&out, 1);
    assert_eq!(f.len(), steps + 1, "the reset frame and one per step:\n{out}");
    assert_eq!(f[0], "episode 1 (seed 0) step 0: reset");
    assert!(f[1].starts_with("episode 1 (seed 0) step 1: action ") && f[1].contains("reward 1"), "{}", f[1]);
    assert_eq!(out.matches("x=").count(), steps + 1, "every frame has the cart's picture");
    assert!(!out.contains('\x1b'), "no ANSI codes when stdout is not a terminal");
    assert!(out.contains(&format!("episode 1 (seed 0): return 500 in {steps} steps (truncated)")), "{out}");
    // With --json the frames go to stderr and stdout stays the same JSON object.
    let out = mimic(&[&base[..], &["--render", "--json"]].concat());
    assert!(out.status.success());
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap(), plain);
    assert_eq!(frames(&String::from_utf8_lossy(&out.stderr), 1).len(), steps + 1);
    // --render-episodes N draws the first N episodes only.
    let (out, _) =
        ok(&["rollout", "--env", "MountainCar-v0", "--episodes", "3", "--render", "--render-episodes", "2"]);
    assert_eq!(frames(&out, 1).len(), 201);
    assert_eq!(frames(&out, 2).len(), 201);
    assert!(frames(&out, 3).is_empty());
    // Bad flags are clear errors.
    let e = err_text(&[&base[..], &["--render", "--fps", "0"]].concat());
    assert!(e.contains("--fps"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let acts = dir.path().join("a.json");
    std::fs::write(&acts, "[0, 1]").unwrap();
    let e = err_text(&[
        "rollout",
        "--env",
        "CartPole-v1",
        "--policy",
        &format!("actions:{}", s(&acts)),
        "--render",
    ]);
    assert!(e.contains("--render") && e.contains("actions"), "{e}");
}

/// `mimic eval --render` for a run: the same JSON with and without it, and in text the same
/// report after the frames of the first episode.
fn eval_renders_without_changing_numbers(run: &str) {
    let base = ["eval", "--run", run, "--episodes", "2"];
    let plain = ok_json(&[&base[..], &["--json"]].concat());
    let out = mimic(&[&base[..], &["--json", "--render"]].concat());
    assert!(out.status.success());
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap(), plain, "{run}");
    let (text_plain, _) = ok(&base);
    let (text, _) = ok(&[&base[..], &["--render"]].concat());
    assert!(text.ends_with(&text_plain), "the report follows the frames unchanged:\n{text}");
    // Episode 1 is drawn (reset + one frame per step, and its return line), episode 2 is not.
    let seed = plain["seed"].as_u64().unwrap();
    let end = text
        .lines()
        .find(|l| l.starts_with(&format!("episode 1 (seed {seed}): return ")))
        .unwrap_or_else(|| panic!("no return line:\n{text}"));
    let length: usize = end.split(" in ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert_eq!(frames(&text, 1).len(), length + 1, "{text}");
    assert!(frames(&text, 2).is_empty());
    // The drawn episode's return is one of the evaluated ones.
    let ret: f64 = end.split("return ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    let (lo, hi) = (plain["min_return"].as_f64().unwrap(), plain["max_return"].as_f64().unwrap());
    assert!(lo <= ret && ret <= hi, "{ret} not in [{lo}, {hi}]");
    let mean = plain["mean_return"].as_f64().unwrap();
    assert!(text_plain.contains(&format!("return {mean:.2}")), "{text_plain}");
}

#[test]
fn eval_render_for_a_value_run_and_a_dqn_run() {
    let dir = tempfile::tempdir().unwrap();
    let ql = dir.path().join("ql");
    ok_json(&[
        "train",
        "q-learning",
        "--env",
        "FrozenLake-v1",
        "--approx",
        "tabular",
        "--episodes",
        "200",
        "--out",
        s(&ql),
        "--json",
    ]);
    eval_renders_without_changing_numbers(s(&ql));
    let dqn = dir.path().join("dqn");
    ok_json(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--seed",
        "1",
        "--steps",
        "300",
        "--eval-episodes",
        "1",
        "--out",
        s(&dqn),
        "--json",
    ]);
    eval_renders_without_changing_numbers(s(&dqn));
}

#[test]
fn a_tabular_run_is_a_policy_for_rollout_collect_and_eval() {
    // Q-learning on CliffWalking-v0 with the cliff-walking preset, seed 0, 500 episodes: its
    // greedy path is the optimal one along the cliff, return −13 (S&B Example 6.6; see
    // value_cli.rs).
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("ql");
    ok_json(&[
        "train",
        "q-learning",
        "--env",
        "CliffWalking-v0",
        "--episodes",
        "500",
        "--seed",
        "0",
        "--out",
        s(&run),
        "--json",
    ]);
    let policy = format!("policy:{}", s(&run));
    let r = ok_json(&[
        "rollout",
        "--env",
        "CliffWalking-v0",
        "--policy",
        &policy,
        "--episodes",
        "3",
        "--seed",
        "5",
        "--json",
    ]);
    assert_eq!(r["mean_return"], -13.0, "{r}");
    assert_eq!(r["steps"], 39, "{r}");
    assert!(r["policy"].as_str().unwrap().contains("weights.safetensors"), "{r}");
    let demos = dir.path().join("demos.parquet");
    let c = ok_json(&[
        "collect",
        "--env",
        "CliffWalking-v0",
        "--expert",
        &policy,
        "--episodes",
        "3",
        "--seed",
        "5",
        "--out",
        s(&demos),
        "--json",
    ]);
    assert_eq!(
        (&c["mean_return"], &c["steps"]),
        (&r["mean_return"], &r["steps"]),
        "collect {c} vs rollout {r}"
    );
    assert!(c["expert"].as_str().unwrap().contains("q-learning"), "{c}");
    // eval runs the same loader on the same seeds.
    let e = ok_json(&["eval", "--run", s(&run), "--episodes", "3", "--seed", "5", "--json"]);
    assert_eq!(e["mean_return"], r["mean_return"]);
    assert_eq!(e["mean_length"], r["mean_length"]);
    // Rendering a rollout of it draws the grid.
    let (out, _) =
        ok(&["rollout", "--env", "CliffWalking-v0", "--policy", &policy, "--episodes", "1", "--render"]);
    assert_eq!(frames(&out, 1).len(), 14, "{out}");
    assert!(out.contains("episode 1 (seed 0): return -13 in 13 steps (terminated)"), "{out}");
    // The run is for CliffWalking-v0: another env is a clear error naming both.
    let e = err_text(&["rollout", "--env", "FrozenLake-v1", "--policy", &policy]);
    assert!(e.contains("CliffWalking-v0") && e.contains("FrozenLake-v1"), "{e}");
    let e = err_text(&[
        "collect",
        "--env",
        "CliffWalking-v1",
        "--expert",
        &policy,
        "--out",
        s(&dir.path().join("x.parquet")),
    ]);
    assert!(e.contains("trained on CliffWalking-v0, not CliffWalking-v1"), "{e}");
    // A greedy policy that loops (α = 0: Q stays 0, argmax picks ↑ and stays in the corner) ends
    // at the step cap, 4 × 48 states, in rollout as in eval (CliffWalking has no time limit).
    let stuck = dir.path().join("stuck");
    ok_json(&[
        "train",
        "q-learning",
        "--env",
        "CliffWalking-v0",
        "--episodes",
        "1",
        "--set",
        "alpha=const:0",
        "--out",
        s(&stuck),
        "--json",
    ]);
    let policy = format!("policy:{}", s(&stuck));
    let r =
        ok_json(&["rollout", "--env", "CliffWalking-v0", "--policy", &policy, "--episodes", "2", "--json"]);
    assert_eq!(
        (&r["steps"], &r["mean_return"]),
        (&serde_json::json!(384), &serde_json::json!(-192.0)),
        "{r}"
    );
    let e = ok_json(&["eval", "--run", s(&stuck), "--episodes", "2", "--json"]);
    assert_eq!((&e["capped"], &e["mean_return"]), (&serde_json::json!(2), &serde_json::json!(-192.0)), "{e}");
}
