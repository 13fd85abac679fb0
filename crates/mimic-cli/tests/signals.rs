//! Issue 28 items 2 and 6 (unix): a signal (SIGTERM, SIGINT, SIGHUP) during `mimic collect` or `mimic
//! dagger` with a `cmd:` expert keeps what was gathered: the finished episodes are written, the
//! DAgger round in progress is saved for `--resume`, the message names the signal, and the
//! expert program (and its children) are gone afterwards. Before, the process died with nothing
//! written (exit 130/143). Driven with kill(2) on the real binary.

#![cfg(unix)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A slow CartPole expert (10 ms a label, always pushing left: episodes of about ten steps) that
/// records its pid and its child's, so the test can check both are gone.
fn slow_expert(dir: &Path) -> String {
    let script = dir.join("slow.sh");
    std::fs::write(
        &script,
        format!(
            "echo $$ > {d}/expert.pid\nsleep 300 &\necho $! > {d}/grandchild.pid\nwhile read l; do sleep 0.01; echo '{{\"action\": 0}}'; done\n",
            d = dir.display()
        ),
    )
    .unwrap();
    format!("cmd:sh {}", script.display())
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_mimic"))
        .env("MIMIC_NO_PROGRESS", "1")
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run mimic")
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) with a pid we spawned; no memory is involved.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

fn alive(pid_file: &Path) -> bool {
    let Ok(pid) = std::fs::read_to_string(pid_file).map(|s| s.trim().parse::<i32>().unwrap()) else {
        return false;
    };
    // Gone, or a zombie waiting for a parent that is gone too.
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    !stat.is_empty() && !stat.contains(") Z ")
}

fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < Duration::from_secs(60), "{what} did not happen within 60 s");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn finish(child: Child) -> (i32, String) {
    let out = child.wait_with_output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_signal_during_collect_writes_the_finished_episodes() {
    for (sig, name) in [(libc::SIGTERM, "SIGTERM"), (libc::SIGINT, "SIGINT"), (libc::SIGHUP, "SIGHUP")] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("demos.parquet");
        let child = spawn(&[
            "collect",
            "--env",
            "CartPole-v1",
            "--expert",
            &slow_expert(dir.path()),
            "--episodes",
            "100000",
            "--out",
            out.to_str().unwrap(),
        ]);
        // A few episodes (about 0.1 s each) first.
        wait_until("the expert's start", || dir.path().join("grandchild.pid").exists());
        std::thread::sleep(Duration::from_millis(800));
        signal(&child, sig);
        let (code, err) = finish(child);
        assert_ne!(code, 0, "{name}: an interrupted collection is not a success");
        assert!(err.contains(name) && err.contains("were written"), "{name}: {err}");
        let ds = mimic::data::read_dataset(&out).unwrap_or_else(|e| panic!("{name}: {e}\n{err}"));
        assert!(ds.total_episodes() >= 1, "{name}: {} episodes", ds.total_episodes());
        wait_until("the expert's exit", || !alive(&dir.path().join("expert.pid")));
        wait_until("the grandchild's exit", || !alive(&dir.path().join("grandchild.pid")));
    }
}

#[test]
fn a_signal_during_dagger_saves_the_round_in_progress() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    // min_steps keeps round 1 gathering labels for the whole test.
    let child = spawn(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        &slow_expert(dir.path()),
        "--rounds",
        "2",
        "--set",
        "min_steps=1000000",
        "--out",
        run.to_str().unwrap(),
    ]);
    wait_until("the expert's start", || dir.path().join("grandchild.pid").exists());
    std::thread::sleep(Duration::from_millis(800));
    signal(&child, libc::SIGTERM);
    let (code, err) = finish(child);
    assert_ne!(code, 0);
    assert!(err.contains("SIGTERM") && err.contains("--resume"), "{err}");
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("state.json")).unwrap()).unwrap();
    assert_eq!(state["rounds_done"], 0);
    let used = state["labels_used"].as_u64().unwrap();
    assert!(used >= 10, "the round in progress was saved with its labels: {used}\n{state}");
    wait_until("the expert's exit", || !alive(&dir.path().join("expert.pid")));
    wait_until("the grandchild's exit", || !alive(&dir.path().join("grandchild.pid")));
}
