//! Run folders end to end: resume keeps history and equals an uninterrupted run, `--force` starts
//! from an empty folder, nothing is created before validation, one writer per folder, limits
//! before allocating, and the messages of issue 10 §2.13 (one test each).
//!
//! Interruptions are deterministic: `MIMIC_TEST_EXIT_AFTER=N` makes the binary exit with status
//! 137 (as kill -9) right after its N-th DQN checkpoint or DAgger round has been saved.

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn mimic_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mimic"));
    c.args(args).env("MIMIC_NO_PROGRESS", "1");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run mimic")
}

fn mimic(args: &[&str]) -> Output {
    mimic_env(args, &[])
}

fn ok(args: &[&str]) -> Output {
    let out = mimic(args);
    assert!(out.status.success(), "mimic {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn ok_json(args: &[&str]) -> serde_json::Value {
    let out = ok(args);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("mimic {args:?} did not print one JSON object ({e}): {}", String::from_utf8_lossy(&out.stdout))
    })
}

fn err_text(args: &[&str]) -> String {
    let out = mimic(args);
    assert!(
        !out.status.success(),
        "mimic {args:?} should have failed: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A CSV file without the named (wall-clock) columns.
fn csv_without(p: &Path, drop: &[&str]) -> String {
    let text = read(p);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len()).filter(|&i| !drop.contains(&header[i])).collect();
    assert_eq!(
        keep.len() + drop.len(),
        header.len(),
        "{}: columns {drop:?} expected in {header:?}",
        p.display()
    );
    std::iter::once(header.join(","))
        .chain(lines.map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
        }))
        .collect::<Vec<_>>()
        .join("\n")
}

fn same_bytes(a: &Path, b: &Path, name: &str) {
    let (x, y) = (std::fs::read(a.join(name)).unwrap(), std::fs::read(b.join(name)).unwrap());
    assert!(x == y, "{name} differs between {} and {}", a.display(), b.display());
}

const DQN: [&str; 18] = [
    "train",
    "dqn",
    "--env",
    "CartPole-v1",
    "--seed",
    "3",
    "--steps",
    "1536",
    "--checkpoint-every",
    "1100",
    "--eval-episodes",
    "2",
    "--set",
    "eval_freq=512",
    "--set",
    "n_eval_episodes=2",
    "--set",
    "log_interval=256",
];

/// §2.5: a DQN run killed after its first checkpoint and resumed writes the same files as the
/// uninterrupted run, wall-clock columns aside. Before the fix eval.csv lost the evaluation before
/// the checkpoint and the rows after it had empty loss and mean_q.
#[test]
fn a_resumed_dqn_run_equals_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let mut args = DQN.to_vec();
    args.extend(["--out", a.to_str().unwrap(), "--json"]);
    let whole = ok_json(&args);
    let mut args = DQN.to_vec();
    args.extend(["--out", b.to_str().unwrap(), "--json"]);
    let killed = mimic_env(&args, &[("MIMIC_TEST_EXIT_AFTER", "1")]);
    assert_eq!(killed.status.code(), Some(137), "{}", String::from_utf8_lossy(&killed.stderr));
    assert!(!b.join("model.safetensors").exists(), "the run stopped before its end");
    let resumed = ok_json(&["train", "--resume", b.to_str().unwrap(), "--json"]);
    assert_eq!(whole["timesteps"], resumed["timesteps"]);
    assert_eq!(whole["mean_return"], resumed["mean_return"]);
    assert_eq!(whole["best"], resumed["best"]);
    assert_eq!(read(&a.join("eval.csv")), read(&b.join("eval.csv")));
    assert_eq!(read(&a.join("eval.csv")).lines().count(), 4, "header and evaluations at 512, 1024, 1536");
    let (ma, mb) = (
        csv_without(&a.join("metrics.csv"), &["steps_per_s"]),
        csv_without(&b.join("metrics.csv"), &["steps_per_s"]),
    );
    assert_eq!(ma, mb);
    // Rows after the first report with a loss (zoo CartPole: learning starts at 1000 steps, the
    // first gradient steps and report at 1024, a report every 256 steps) carry the last report's
    // loss and mean Q, also between the checkpoint at 1100 and the next report at 1280.
    let late: Vec<Vec<&str>> = mb
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0].parse::<u64>().unwrap() > 1024)
        .collect();
    assert!(
        late.iter().any(|f| (1101..1280).contains(&f[0].parse::<u64>().unwrap())),
        "an episode ends between 1100 and 1280: {mb}"
    );
    assert!(late.iter().all(|f| !f[5].is_empty() && !f[6].is_empty()), "{mb}");
    for f in ["model.safetensors", "best.safetensors", "config.toml"] {
        same_bytes(&a, &b, f);
    }
    // run.toml records the resume.
    let info = read(&b.join("run.toml"));
    assert!(info.contains("resumed = [") && info.contains("--resume"), "{info}");
}

const DAGGER: [&str; 8] =
    ["dagger", "--env", "CartPole-v1", "--preset", "cartpole", "--set", "bc.epochs=5", "--rounds"];

fn dagger(out: &Path, rounds: &str, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let mut args = DAGGER.to_vec();
    args.extend([rounds, "--out", out.to_str().unwrap()]);
    args.extend(extra);
    mimic_env(&args, env)
}

fn same_dagger_runs(a: &Path, b: &Path) {
    assert_eq!(
        csv_without(&a.join("metrics.csv"), &["expert_secs_per_label"]),
        csv_without(&b.join("metrics.csv"), &["expert_secs_per_label"])
    );
    // policy.json holds the same weights as policy.safetensors, whose metadata order is not yet
    // deterministic (issue 10 §2.11, fixed elsewhere), so the JSON files are compared.
    for f in ["policy.json", "best_policy.json", "config.toml"] {
        same_bytes(a, b, f);
    }
}

/// §2.5 and §2.9 for DAgger: killed after round 1 and resumed, or run for 2 rounds and resumed
/// with `--rounds 3`, the run equals the uninterrupted 3-round run (before the fix `--rounds` was
/// ignored on resume); a changed seed, expert, env or config is refused naming both values.
#[test]
fn a_resumed_dagger_run_equals_the_uninterrupted_run_and_refuses_changes() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    assert!(dagger(&a, "3", &[], &[]).status.success());
    let killed = dagger(&b, "3", &[], &[("MIMIC_TEST_EXIT_AFTER", "1")]);
    assert_eq!(killed.status.code(), Some(137));
    let out = dagger(&b, "3", &["--resume"], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    same_dagger_runs(&a, &b);
    assert!(dagger(&c, "2", &[], &[]).status.success());
    let out = mimic(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--out",
        c.to_str().unwrap(),
        "--resume",
        "--rounds",
        "3",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["rounds"], 3, "{v}");
    same_dagger_runs(&a, &c);
    assert!(read(&c.join("config.toml")).contains("rounds = 3"), "config.toml records what ran");
    assert!(read(&c.join("run.toml")).contains("--rounds 3"), "run.toml records the resume");

    let o = c.to_str().unwrap();
    let e = err_text(&["dagger", "--env", "CartPole-v1", "--out", o, "--resume", "--seed", "5"]);
    assert!(e.contains("--seed 5") && e.contains("seed 0"), "{e}");
    let e = err_text(&["dagger", "--env", "CartPole-v1", "--out", o, "--resume", "--expert", "search:4"]);
    assert!(e.contains("--expert search:4") && e.contains("heuristic"), "{e}");
    let e = err_text(&["dagger", "--env", "Acrobot-v1", "--out", o, "--resume"]);
    assert!(e.contains("Acrobot-v1") && e.contains("CartPole-v1"), "{e}");
    let e = err_text(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--out",
        o,
        "--resume",
        "--preset",
        "cartpole",
        "--set",
        "bc.epochs=7",
    ]);
    assert!(e.contains("bc:") && e.contains("\"epochs\":5") && e.contains("\"epochs\":7"), "{e}");
    // The same config again is not a change.
    let out = mimic(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--out",
        o,
        "--resume",
        "--preset",
        "cartpole",
        "--set",
        "bc.epochs=5",
        "--seed",
        "0",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// §2.9 for DQN: more `--steps` are honoured on resume; another seed, env or config is refused.
#[test]
fn dqn_resume_honours_more_steps_and_refuses_changes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("d");
    let o = d.to_str().unwrap();
    ok_json(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--steps",
        "256",
        "--eval-episodes",
        "1",
        "--out",
        o,
        "--json",
    ]);
    let e = err_text(&["train", "--resume", o, "--seed", "5"]);
    assert!(e.contains("--seed 5") && e.contains("seed 0"), "{e}");
    let e = err_text(&["train", "--resume", o, "--env", "Acrobot-v1"]);
    assert!(e.contains("Acrobot-v1") && e.contains("CartPole-v1"), "{e}");
    let e = err_text(&["train", "--resume", o, "--set", "learning_rate=0.5"]);
    assert!(e.contains("learning_rate") && e.contains("0.5"), "{e}");
    let e = err_text(&["train", "--resume", o, "--steps", "100"]);
    assert!(e.contains("--steps 100") && e.contains("256"), "{e}");
    let v = ok_json(&["train", "--resume", o, "--steps", "512", "--json"]);
    assert_eq!(v["timesteps"], 512, "{v}");
    assert!(read(&d.join("config.toml")).contains("total_timesteps = 512"));
}

/// §2.6: `--force` over an older run starts from an empty folder; before the fix the older run's
/// best.safetensors survived and `eval --model best` scored a network of another run. A folder
/// that is not a run folder is refused even with --force, and nothing in it is deleted.
#[test]
fn force_starts_from_an_empty_folder_and_never_deletes_other_files() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path().join("r");
    let o = r.to_str().unwrap();
    let base = [
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--steps",
        "256",
        "--eval-episodes",
        "1",
        "--out",
        o,
        "--json",
    ];
    let mut with_eval = base.to_vec();
    with_eval.extend(["--set", "eval_freq=128", "--set", "n_eval_episodes=1"]);
    ok_json(&with_eval);
    assert!(r.join("best.safetensors").exists() && r.join("eval.csv").exists());
    let mut forced = base.to_vec();
    forced.extend(["--set", "eval_freq=0", "--force"]);
    ok_json(&forced);
    assert!(!r.join("best.safetensors").exists(), "the older run's best network survived --force");
    let e = err_text(&["eval", "--run", o, "--model", "best", "--episodes", "1"]);
    assert!(e.contains("best.safetensors"), "{e}");
    // Not a run folder: refused with --force, the user's file intact.
    let u = dir.path().join("u");
    std::fs::create_dir(&u).unwrap();
    std::fs::write(u.join("notes.txt"), "mine").unwrap();
    let e = err_text(&[
        "train",
        "sarsa",
        "--env",
        "CliffWalking-v0",
        "--episodes",
        "5",
        "--out",
        u.to_str().unwrap(),
        "--force",
    ]);
    assert!(e.contains("not a mimic run folder") && e.contains("nothing was deleted"), "{e}");
    assert_eq!(read(&u.join("notes.txt")), "mine");
    assert_eq!(std::fs::read_dir(&u).unwrap().count(), 1, "nothing was added either");
}

/// §2.7: a config rejected at validation leaves no folder behind, and the next run into the same
/// `--out` is not refused as "not empty". Before the fix each of these left run.toml/config.toml.
#[test]
fn a_rejected_config_creates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos.parquet");
    let d = demos.to_str().unwrap();
    ok(&["collect", "--env", "CartPole-v1", "--expert", "heuristic", "--episodes", "1", "--out", d]);
    let out = dir.path().join("x");
    let o = out.to_str().unwrap();
    let rejected: [&[&str]; 7] = [
        &["bc", "--env", "CartPole-v1", "--demos", d, "--set", "batch_size=0", "--out", o],
        &["dagger", "--env", "CartPole-v1", "--rounds", "0", "--out", o],
        &["train", "fqi", "--env", "CartPole-v1", "--set", "net_arch=[0]", "--out", o],
        &["train", "online-q", "--env", "CartPole-v1", "--set", "net_arch=[0]", "--out", o],
        &["demo", "--env", "CartPole-v1", "--rounds", "0", "--out", o],
        // The CartPole demo runs one seed; Racing-v0's needs at least one.
        &["demo", "--env", "CartPole-v1", "--seeds", "2", "--out", o],
        &["demo", "--seeds", "0", "--out", o],
    ];
    for args in rejected {
        err_text(args);
        assert!(!out.exists(), "mimic {args:?} left {} behind", out.display());
    }
    ok(&[
        "bc",
        "--env",
        "CartPole-v1",
        "--demos",
        d,
        "--preset",
        "linear",
        "--set",
        "epochs=2",
        "--eval-episodes",
        "1",
        "--out",
        o,
    ]);
}

/// §2.8: while one `train sarsa --out T` runs, a second one (with or without --force) fails at
/// once naming the other writer, and leaves the first one's files alone. Before the fix both
/// reported success and T mixed files of both runs.
#[test]
fn a_second_writer_of_one_folder_fails_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("T");
    let o = t.to_str().unwrap();
    // A run long enough to be still running when the second starts (it is killed below).
    let mut first = Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args([
            "train",
            "sarsa",
            "--env",
            "CliffWalking-v0",
            "--episodes",
            "1000000", // the most a run has (10⁶ training-episode seeds, mimic::seeds)
            "--seed",
            "1",
            "--out",
            o,
        ])
        .env("MIMIC_NO_PROGRESS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !t.join("config.toml").exists() {
        assert!(start.elapsed().as_secs() < 60, "the first run did not start");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let before = read(&t.join("run.toml"));
    for force in [false, true] {
        let mut args =
            vec!["train", "sarsa", "--env", "CliffWalking-v0", "--episodes", "5", "--seed", "2", "--out", o];
        if force {
            args.push("--force");
        }
        let e = err_text(&args);
        assert!(e.contains("being written by another mimic process"), "{e}");
    }
    assert!(first.try_wait().unwrap().is_none(), "the first run must still be running");
    assert_eq!(read(&t.join("run.toml")), before, "the second writer touched the first one's files");
    first.kill().unwrap();
    first.wait().unwrap();
    // Once the first has ended (even killed), the folder can be replaced with --force.
    ok(&[
        "train",
        "sarsa",
        "--env",
        "CliffWalking-v0",
        "--episodes",
        "5",
        "--seed",
        "2",
        "--out",
        o,
        "--force",
    ]);
    assert!(read(&t.join("run.toml")).contains("seed = 2"));
}

/// §2.12: limits are refused with a message before anything is allocated (before the fix the first
/// grew memory without bound, the second was killed by the kernel).
#[test]
fn limits_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let e = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "search:99999999999",
        "--out",
        dir.path().join("s.parquet").to_str().unwrap(),
    ]);
    assert!(e.contains("above the limit of 1000000") && e.contains("search:18"), "{e}");
    let e = err_text(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--set",
        "net_arch=[100000000]",
        "--out",
        dir.path().join("n").to_str().unwrap(),
    ]);
    assert!(e.contains("at most 50,000,000 parameters") && e.contains("100000000"), "{e}");
    assert!(!dir.path().join("n").exists());
}

// §2.13: one test per message.

#[test]
fn search_depth_zero_is_not_an_unknown_expert() {
    let e = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "search:0",
        "--out",
        "/nonexistent/x.parquet",
    ]);
    assert!(e.contains("search depth") && e.contains("at least 1") && !e.contains("unknown expert"), "{e}");
}

#[test]
fn a_bare_number_for_a_schedule_shows_the_schedule_forms() {
    let e = err_text(&[
        "train",
        "sarsa",
        "--env",
        "CliffWalking-v0",
        "--set",
        "alpha=0.5",
        "--out",
        "/nonexistent/x",
    ]);
    assert!(e.contains("alpha=0.5") && e.contains("const:0.5") && !e.contains("untagged"), "{e}");
}

#[test]
fn a_nan_setting_says_it_is_not_a_finite_number() {
    let e = err_text(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--set",
        "learning_rate=nan",
        "--out",
        "/nonexistent/x",
    ]);
    assert!(e.contains("learning_rate") && e.contains("not a finite number") && !e.contains("null"), "{e}");
}

#[test]
fn a_negative_count_says_what_the_option_takes() {
    let e = err_text(&["rollout", "--env", "CartPole-v1", "--episodes", "-1"]);
    assert!(
        e.contains("--episodes -1") && e.contains("0 or more") && !e.contains("unexpected argument"),
        "{e}"
    );
}

/// `mimic dagger ... | cat`: stdout is a pipe and the per-round rows must be on it (before the fix
/// they went through the progress bar, which prints nothing when hidden and to stderr otherwise).
/// Also the expert's name is printed once (it was `heuristic:heuristic:CartPole-v1`).
#[test]
fn dagger_prints_its_rows_on_a_pipe_and_names_the_expert_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = dagger(&dir.path().join("g"), "2", &[], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = text.lines().filter(|l| l.trim_start().starts_with(['1', '2'])).collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert!(text.contains("with heuristic:") && !text.contains("heuristic:heuristic"), "{text}");
}

fn bc_run(dir: &Path, eval_episodes: &str) -> (std::path::PathBuf, serde_json::Value) {
    let demos = dir.join("demos.parquet");
    if !demos.exists() {
        ok(&[
            "collect",
            "--env",
            "CartPole-v1",
            "--expert",
            "heuristic",
            "--episodes",
            "1",
            "--out",
            demos.to_str().unwrap(),
        ]);
    }
    let run = dir.join(format!("bc{eval_episodes}"));
    let v = ok_json(&[
        "bc",
        "--env",
        "CartPole-v1",
        "--demos",
        demos.to_str().unwrap(),
        "--preset",
        "linear",
        "--set",
        "epochs=2",
        "--eval-episodes",
        eval_episodes,
        "--out",
        run.to_str().unwrap(),
        "--json",
    ]);
    (run, v)
}

#[test]
fn eval_model_best_on_a_bc_run_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (run, _) = bc_run(dir.path(), "1");
    let e = err_text(&["eval", "--run", run.to_str().unwrap(), "--model", "best", "--episodes", "1"]);
    assert!(e.contains("--model best") && e.contains("bc run") && e.contains("only dqn runs"), "{e}");
}

#[test]
fn zero_evaluation_episodes_report_no_number() {
    let dir = tempfile::tempdir().unwrap();
    let (_, v) = bc_run(dir.path(), "0");
    assert!(v["mean_return"].is_null(), "{v}");
    let out = ok(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--steps",
        "256",
        "--eval-episodes",
        "0",
        "--out",
        dir.path().join("d").to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("no evaluation (--eval-episodes 0)") && !text.contains("-0.00"), "{text}");
}

#[test]
fn demo_runs_every_round_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let v = ok_json(&[
        "demo",
        "--env",
        "CartPole-v1",
        "--rounds",
        "2",
        "--labels-per-round",
        "200",
        "--policy",
        "linear",
        "--episodes",
        "2",
        "--out",
        dir.path().join("demo").to_str().unwrap(),
        "--json",
    ]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{v}");
    assert_eq!((rows[0]["labels"].as_u64(), rows[1]["labels"].as_u64()), (Some(200), Some(400)), "{v}");
}

#[test]
fn dqn_says_when_it_runs_more_steps_than_asked() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--steps",
        "100",
        "--eval-episodes",
        "1",
        "--out",
        dir.path().join("d").to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["timesteps"].as_u64(), v["requested_timesteps"].as_u64()), (Some(256), Some(100)), "{v}");
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("ran 256 env steps, not 100") && e.contains("train_freq"), "{e}");
}

#[test]
fn an_action_outside_f32_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("a.json");
    std::fs::write(&f, "[[0.5], [1e300]]").unwrap();
    let e = err_text(&["rollout", "--env", "Pendulum-v1", "--policy", &format!("actions:{}", f.display())]);
    assert!(e.contains("action 1") && e.contains("outside the range of f32"), "{e}");
}

/// Issue 10 §2.7: a value run with more episodes than the seed scheme allows (10⁶ training
/// episodes a run) is refused before its run folder exists. Before the fix the folder and
/// `config.toml` were written first and the error came from the first training step.
#[test]
fn too_many_episodes_are_refused_before_the_run_folder_exists() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("T");
    let out = Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["train", "sarsa", "--env", "CliffWalking-v0", "--episodes", "100000000", "--out"])
        .arg(&t)
        .env("MIMIC_NO_PROGRESS", "1")
        .output()
        .unwrap();
    assert!(!out.status.success(), "10⁸ episodes were accepted");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("episodes = 100000000"), "{err}");
    assert!(!t.exists(), "the run folder was created before the check");
}
