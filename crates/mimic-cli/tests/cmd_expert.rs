//! `--expert cmd:PROGRAM`: another program as the expert, end to end through `mimic collect` and
//! `mimic dagger` (docs/experts.md). The example expert `docs/examples/cartpole_expert.py` drives
//! both; programs that die, hang, answer garbage or answer an action outside the space are clear
//! errors that keep the labels gathered before them. Needs `python3` (fails, naming it, without).

use crate::common;

use std::path::{Path, PathBuf};

use common::{mimic, ok_json};

/// Panics with the fix when python3 is missing: a test that cannot run is not a pass.
fn require_python() {
    let ok =
        std::process::Command::new("python3").arg("--version").output().is_ok_and(|o| o.status.success());
    assert!(ok, "python3 is not on PATH: the cmd: expert tests run the example expert with it");
}

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/examples/cartpole_expert.py")
}

/// A CartPole expert (the heuristic) that misbehaves after `after` labels, while the file `flag`
/// exists (always when no flag is given): `die` (exit 3 with a message on stderr), `hang`,
/// `garbage` (a line that is not JSON), `outside` (action 7 of Discrete(2)).
const FAULTY: &str = r#"
import json, os, sys, time
mode, after = sys.argv[1], int(sys.argv[2])
flag = sys.argv[3] if len(sys.argv) > 3 else None
n = 0
for line in sys.stdin:
    x, xd, t, td = json.loads(line)["observation"]
    if n >= after and (flag is None or os.path.exists(flag)):
        if mode == "die":
            print("expert crashed: out of coffee", file=sys.stderr, flush=True)
            sys.exit(3)
        if mode == "hang":
            time.sleep(60)
        if mode == "garbage":
            print("the answer is 42", flush=True)
            continue
        if mode == "outside":
            print(json.dumps({"action": 7}), flush=True)
            continue
    n += 1
    print(json.dumps({"action": int(x + 1.5 * xd + 18 * t + 3 * td > 0)}), flush=True)
"#;

fn faulty(dir: &Path) -> String {
    let p = dir.join("faulty.py");
    std::fs::write(&p, FAULTY).unwrap();
    p.display().to_string()
}

/// `mimic collect --env CartPole-v1 --expert EXPERT --episodes N --out OUT --json`, which must
/// succeed.
fn collect_json(expert: &str, episodes: &str, out: &str) -> serde_json::Value {
    ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        expert,
        "--episodes",
        episodes,
        "--out",
        out,
        "--json",
    ])
}

fn stderr_of(args: &[&str]) -> String {
    let out = mimic(args);
    assert!(!out.status.success(), "mimic {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// The example expert is the CartPole heuristic, so collecting with it gives the heuristic's
/// dataset: every episode reaches the 500-step limit, and the actions are the same.
#[test]
fn the_example_expert_collects_the_heuristics_demonstrations() {
    require_python();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("cmd.parquet"), dir.path().join("heuristic.parquet"));
    let spec = format!("cmd:python3 '{}'", example().display());
    let v = collect_json(&spec, "3", a.to_str().unwrap());
    assert_eq!(v["episodes"], 3, "{v}");
    assert_eq!(v["mean_return"], 500.0, "{v}");
    collect_json("heuristic", "3", b.to_str().unwrap());
    let (da, db) = (mimic::data::read_dataset(&a).unwrap(), mimic::data::read_dataset(&b).unwrap());
    for (ta, tb) in da.trajectories().iter().zip(db.trajectories()) {
        assert_eq!(ta.actions(), tb.actions());
    }
    // The handshake option: the example reads and skips the first line.
    let c = dir.path().join("hs.parquet");
    let spec = format!("cmd[handshake,timeout=30]:python3 '{}'", example().display());
    let v = collect_json(&spec, "1", c.to_str().unwrap());
    assert_eq!(v["mean_return"], 500.0, "{v}");
}

/// The example expert drives a DAgger run to a learner that balances the pole.
#[test]
fn the_example_expert_drives_a_dagger_run() {
    require_python();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dagger");
    let spec = format!("cmd:python3 '{}'", example().display());
    let v = ok_json(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        &spec,
        "--seed",
        "0",
        "--rounds",
        "4",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(v["rounds"], 4, "{v}");
    assert!(v["labels_used"].as_u64().unwrap() >= 2000, "{v}");
    // Seed 0. CartPole-v1's reward threshold is 475; a random policy averages about 22 and the
    // heuristic this expert is scores 500, so 475 on the report episodes means the learner
    // imitates the program (the same run with `--expert heuristic` reaches it too).
    let r = v["report_return_last"].as_f64().unwrap();
    assert!(r >= 475.0, "the learner's report return {r} is below 475: {v}");
}

/// Each failure is a clear error naming what happened; the episodes finished before it are written.
#[test]
fn failing_programs_are_clear_errors_that_keep_the_finished_episodes() {
    require_python();
    let dir = tempfile::tempdir().unwrap();
    let prog = faulty(dir.path());
    for (mode, opts, want) in [
        ("die", "", vec!["exit status: 3", "out of coffee"]),
        // 3 s: long enough for Python to start on a loaded machine, short for a test.
        ("hang", "[timeout=3]", vec!["no answer within 3 s", "killed"]),
        ("garbage", "", vec!["not JSON", "the answer is 42"]),
        ("outside", "", vec!["outside the action space", "{\"action\": 7}"]),
    ] {
        let out = dir.path().join(format!("{mode}.parquet"));
        // Episode 1 takes 500 labels; the program misbehaves at label 701, in episode 2.
        let spec = format!("cmd{opts}:python3 '{prog}' {mode} 700");
        let t = std::time::Instant::now();
        let err = stderr_of(&[
            "collect",
            "--env",
            "CartPole-v1",
            "--expert",
            &spec,
            "--episodes",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]);
        for w in &want {
            assert!(err.contains(w), "{mode}: the error lacks '{w}': {err}");
        }
        assert!(err.contains("episode 1") || err.contains("1 episodes finished"), "{mode}: {err}");
        let ds = mimic::data::read_dataset(&out).unwrap_or_else(|e| panic!("{mode}: nothing written: {e}"));
        assert_eq!((ds.total_episodes(), ds.total_steps()), (1, 500), "{mode}");
        if mode == "hang" {
            assert!(t.elapsed().as_secs() < 30, "{mode}: the timeout did not end the wait");
        }
    }
}

/// A program that dies mid-round in `mimic dagger`: the run saves its state with the round's
/// labels so far, and `--resume` continues the round and ends the run.
#[test]
fn a_dagger_run_keeps_the_round_in_progress_when_its_expert_dies() {
    require_python();
    let dir = tempfile::tempdir().unwrap();
    let prog = faulty(dir.path());
    let flag = dir.path().join("fail-now");
    std::fs::write(&flag, "").unwrap();
    let out = dir.path().join("dagger");
    let o = out.to_str().unwrap();
    // Round 1 (β = 1, the expert acts) takes 2 episodes × 500 labels; label 1301 is in round 2.
    let spec = format!("cmd:python3 '{prog}' die 1300 '{}'", flag.display());
    let args = ["dagger", "--env", "CartPole-v1", "--expert", &spec, "--rounds", "3", "--out", o, "--json"];
    let err = stderr_of(&args);
    assert!(err.contains("round 2") && err.contains("--resume") && err.contains("out of coffee"), "{err}");
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("state.json")).unwrap()).unwrap();
    assert_eq!(state["rounds_done"], 1);
    assert_eq!(state["labels_used"], 1300, "the labels of round 2 so far are kept");
    let f32s = |v: &serde_json::Value| -> Vec<f32> {
        v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
    };
    let kept = f32s(&state["progress"]["data"]["obs"]);
    assert_eq!(kept.len(), 300 * 4, "the round in progress holds its 300 labelled states");
    // The program works again: the run resumes in round 2 and finishes.
    std::fs::remove_file(&flag).unwrap();
    // Issue 28 item 13: the same program with a longer timeout and other spacing is the same
    // expert (a resume could not raise the timeout before).
    let longer = format!("cmd[timeout=30]:python3   '{prog}' die 1300 '{}'", flag.display());
    let resumed = [
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        &longer,
        "--rounds",
        "3",
        "--out",
        o,
        "--json",
        "--resume",
    ];
    let other = format!("cmd:python3 '{prog}' die 1301 '{}'", flag.display());
    let refused =
        ["dagger", "--env", "CartPole-v1", "--expert", &other, "--rounds", "3", "--out", o, "--resume"];
    assert!(stderr_of(&refused).contains("keeps its expert"), "another program is another expert");
    let v = ok_json(&resumed);
    assert_eq!(v["rounds"], 3, "{v}");
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("state.json")).unwrap()).unwrap();
    assert!(state["progress"].is_null(), "no round is left in progress");
    // D_2 begins with the states labelled before the program died.
    let r2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("round-002.json")).unwrap()).unwrap();
    // (round files hold the numbers as f64: compare as the f32s they are)
    let d2 = f32s(&r2["data"]["obs"]);
    assert!(
        d2.len() > kept.len() && d2[..kept.len()] == kept[..],
        "round 2 keeps the labels gathered before the error"
    );
}
