//! `--expert human` driven headless through tmux: the terminal UI runs in a detached tmux session
//! (`tmux new-session -d -x 100 -y 30`), keys go in with `tmux send-keys`, the screen comes back
//! with `tmux capture-pane -p`. Checked: the UI shows the frame and the counters, the written data
//! holds the actions the keys meant, `q` saves, `--resume` continues, a signal or a closed
//! terminal keeps the labels (docs/experts.md). Built with the `tui` feature (the default); needs
//! tmux (`apt-get install tmux`; .ci/run installs it) and fails without it, naming it.

#![cfg(all(unix, feature = "tui"))]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use mimic::env::{Action, Env};

/// Generous: the machine may be busy; a UI that never shows the text fails after this.
const WAIT: Duration = Duration::from_secs(90);

/// Panics with the fix when tmux is missing: a test that cannot run is not a pass.
fn require_tmux() {
    let ok = Command::new("tmux").arg("-V").output().is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "tmux is not installed: the terminal UI tests drive the UI through it (apt-get install tmux)"
    );
}

/// One mimic command in its own tmux server (socket), killed when dropped.
struct Tmux {
    socket: String,
    rc: PathBuf,
    err: PathBuf,
}

impl Tmux {
    /// Start `mimic ARGS` in a detached 100×30 session; its exit status goes to a file.
    fn start(dir: &Path, name: &str, args: &[&str]) -> Self {
        let socket = format!("mimic-test-{}-{name}", std::process::id());
        let (rc, err) = (dir.join(format!("{name}.rc")), dir.join(format!("{name}.err")));
        let _ = std::fs::remove_file(&rc);
        let quote = |s: &str| format!("'{}'", s.replace('\'', r"'\''"));
        let mut cmd = format!("MIMIC_NO_PROGRESS=1 {}", quote(env!("CARGO_BIN_EXE_mimic")));
        for a in args {
            cmd.push(' ');
            cmd.push_str(&quote(a));
        }
        // stderr to a file (stdout must stay the terminal); then keep the pane for a capture.
        let line = format!(
            "{cmd} 2> {}; echo $? > {}; sleep 120",
            quote(&err.display().to_string()),
            quote(&rc.display().to_string())
        );
        let st = Command::new("tmux")
            .args([
                "-u",
                "-L",
                &socket,
                "-f",
                "/dev/null",
                "new-session",
                "-d",
                "-x",
                "100",
                "-y",
                "30",
                "-s",
                "t",
                &line,
            ])
            .status()
            .expect("run tmux");
        assert!(st.success(), "tmux new-session failed");
        Self { socket, rc, err }
    }

    fn screen(&self) -> String {
        let o = Command::new("tmux")
            .args(["-u", "-L", &self.socket, "capture-pane", "-p", "-t", "t"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).to_string()
    }

    /// Wait until the screen shows every one of `texts`; the screen then.
    fn wait_for(&self, texts: &[&str]) -> String {
        let t = Instant::now();
        loop {
            let s = self.screen();
            if texts.iter().all(|x| s.contains(x)) {
                return s;
            }
            if let Some(code) = self.exit_code() {
                panic!("mimic exited ({code}) before showing {texts:?}:\n{s}\nstderr: {}", self.stderr());
            }
            assert!(t.elapsed() < WAIT, "the UI did not show {texts:?} within {WAIT:?}; it shows:\n{s}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn keys(&self, keys: &[&str]) {
        let mut args = vec!["-L", &self.socket, "send-keys", "-t", "t"];
        args.extend_from_slice(keys);
        assert!(Command::new("tmux").args(&args).status().unwrap().success());
    }

    /// The pid of the mimic process in the pane (argv[0] is the binary, `marker` one of its args).
    fn mimic_pid(&self, marker: &str) -> i32 {
        let t = Instant::now();
        loop {
            for e in std::fs::read_dir("/proc").unwrap().flatten() {
                let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
                let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else { continue };
                let args: Vec<String> =
                    cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
                if args.first().is_some_and(|a| a.ends_with("/mimic")) && args.iter().any(|a| a == marker) {
                    return pid;
                }
            }
            assert!(t.elapsed() < WAIT, "no mimic process with {marker}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Close the terminal: kill the tmux server, which hangs up the pane (SIGHUP to its processes).
    fn close_terminal(&self) {
        let _ = Command::new("tmux").args(["-L", &self.socket, "kill-server"]).status();
    }

    fn exit_code(&self) -> Option<String> {
        std::fs::read_to_string(&self.rc).ok().map(|s| s.trim().to_string()).filter(|s| !s.is_empty())
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.err).unwrap_or_default()
    }

    /// Wait for mimic to exit (after `what`) and return its status.
    fn wait_exit(&self, what: &str) -> String {
        let t = Instant::now();
        loop {
            if let Some(code) = self.exit_code() {
                return code;
            }
            assert!(t.elapsed() < WAIT, "mimic did not exit after {what}:\n{}", self.screen());
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Wait for mimic to exit; its status must be 0.
    fn wait_exit_ok(&self) {
        let t = Instant::now();
        loop {
            if let Some(code) = self.exit_code() {
                assert_eq!(code, "0", "mimic failed: {}\n{}", self.stderr(), self.screen());
                return;
            }
            assert!(t.elapsed() < WAIT, "mimic did not exit after q:\n{}", self.screen());
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux").args(["-L", &self.socket, "kill-server"]).status();
    }
}

/// Steps until CartPole-v1 from `seed` ends when `action` is pushed every step.
fn steps_to_fall(seed: u64, action: usize) -> usize {
    let mut env = mimic::envs::make("CartPole-v1").unwrap();
    let mut obs = [0.0f32; 4];
    env.reset(Some(seed), &mut obs).unwrap();
    for t in 1..=500 {
        if env.step(&Action::Discrete(action), &mut obs).unwrap().done() {
            return t;
        }
    }
    500
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .unwrap()
}

/// The discrete labels of a DAgger state's round in progress.
fn progress_labels(state: &serde_json::Value) -> Vec<u64> {
    let l = &state["progress"]["data"]["labels"];
    let l = l.get("Discrete").or_else(|| l.get("discrete")).unwrap_or(l);
    l.as_array().unwrap_or_else(|| panic!("labels: {l}")).iter().map(|x| x.as_u64().unwrap()).collect()
}

/// `mimic collect --expert human`: two episodes driven by keys (→ until the pole falls, then ←),
/// a third begun and quit: the file holds the two finished episodes with exactly those actions.
#[test]
fn collect_writes_the_episodes_a_person_drove_with_the_keys() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("me.parquet");
    let (k0, k1) = (steps_to_fall(0, 1), steps_to_fall(1, 0));
    let tm = Tmux::start(
        dir.path(),
        "collect",
        &[
            "collect",
            "--env",
            "CartPole-v1",
            "--expert",
            "human",
            "--pace",
            "wait",
            "--episodes",
            "3",
            "--seed",
            "0",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    // The frame (CartPole's track and angle), the counters and the keys.
    let s = tm.wait_for(&[
        "episode 1",
        "step 0",
        "labels: 0 this session",
        "x=",
        "θ=",
        "keys:",
        "→ 1",
        "Drive mode",
    ]);
    assert!(s.contains("[....") && s.contains('|'), "the frame is drawn: {s}");
    tm.keys(&vec!["Right"; k0]);
    tm.wait_for(&["episode 2", "step 0", &format!("labels: {k0} this session")]);
    tm.keys(&vec!["Left"; k1]);
    tm.wait_for(&["episode 3", &format!("labels: {} this session", k0 + k1)]);
    tm.keys(&["Right", "Right"]);
    tm.wait_for(&["step 2", &format!("labels: {} this session", k0 + k1 + 2)]);
    tm.keys(&["q"]);
    tm.wait_exit_ok();
    let ds = mimic::data::read_dataset(&out).unwrap();
    assert_eq!(ds.total_episodes(), 2, "the two finished episodes; the third was dropped");
    let acts = |i: usize| -> Vec<Action> {
        let a = ds.trajectories()[i].actions();
        (0..a.len()).map(|t| a.get(t).unwrap()).collect()
    };
    assert_eq!(acts(0), vec![Action::Discrete(1); k0], "episode 1: → every step");
    assert_eq!(acts(1), vec![Action::Discrete(0); k1], "episode 2: ← every step");
    let h = json(&PathBuf::from(format!("{}.human.json", out.display())));
    assert_eq!(h["labels"], (k0 + k1 + 2) as u64, "{h}");
    assert!(h["labels_per_minute"].as_f64().unwrap() > 0.0, "{h}");
    assert_eq!(h["sessions"][0]["quit"], true, "{h}");
}

/// `mimic dagger --expert human` in label mode: three labels, quit (saved), resume, two more,
/// quit again: the round in progress holds all five, in order, and human.json both sessions.
#[test]
fn dagger_label_mode_quits_saves_and_resumes() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    // min_steps keeps round 1 open for the whole test.
    let tm = Tmux::start(
        dir.path(),
        "label1",
        &[
            "dagger",
            "--env",
            "CartPole-v1",
            "--expert",
            "human",
            "--rounds",
            "2",
            "--set",
            "min_steps=1000",
            "--out",
            r,
        ],
    );
    tm.wait_for(&["Label mode", "round 1", "β = 1.000", "learner proposes:", "episode 1", "x="]);
    tm.keys(&["Right", "Right", "Right"]);
    tm.wait_for(&["labels: 3 this session, 3 in all", "step 3"]);
    tm.keys(&["q"]);
    tm.wait_exit_ok();
    drop(tm);
    let state = json(&run.join("state.json"));
    assert_eq!(state["rounds_done"], 0);
    assert_eq!(progress_labels(&state), [1, 1, 1]);
    let tm = Tmux::start(
        dir.path(),
        "label2",
        &["dagger", "--env", "CartPole-v1", "--expert", "human", "--out", r, "--resume"],
    );
    tm.wait_for(&["Label mode", "round 1", "labels: 0 this session, 3 in all"]);
    tm.keys(&["Left", "Left"]);
    tm.wait_for(&["labels: 2 this session, 5 in all"]);
    tm.keys(&["q"]);
    tm.wait_exit_ok();
    let state = json(&run.join("state.json"));
    assert_eq!(progress_labels(&state), [1, 1, 1, 0, 0], "the labels accumulate across sessions");
    assert_eq!(state["labels_used"], 5);
    let h = json(&run.join("human.json"));
    assert_eq!(h["sessions"].as_array().unwrap().len(), 2, "{h}");
    assert_eq!(h["labels"], 5, "{h}");
    assert!(h["labels_per_minute"].as_f64().unwrap() > 0.0, "{h}");
}

/// Takeover mode (HG-DAgger): the learner takes two steps, the person takes over for two (→),
/// hands back, the learner takes one: only the person's two states are labelled, one takeover.
#[test]
fn dagger_takeover_labels_only_the_states_under_the_persons_control() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("hg");
    let tm = Tmux::start(
        dir.path(),
        "takeover",
        &[
            "dagger",
            "--env",
            "CartPole-v1",
            "--expert",
            "human",
            "--human-mode",
            "takeover",
            "--pace",
            "wait",
            "--set",
            "min_steps=1000",
            "--out",
            run.to_str().unwrap(),
        ],
    );
    tm.wait_for(&["Takeover mode", "control: the learner", "learner proposes:", "x="]);
    tm.keys(&["Enter", "Enter"]);
    tm.wait_for(&["step 2", "labels: 0 this session"]);
    tm.keys(&["t"]);
    tm.wait_for(&["control: YOU", "takeovers: 1"]);
    tm.keys(&["Right", "Right"]);
    tm.wait_for(&["step 4", "labels: 2 this session"]);
    tm.keys(&["t"]);
    tm.wait_for(&["control: the learner"]);
    tm.keys(&["Enter"]);
    tm.wait_for(&["step 5", "labels: 2 this session"]);
    tm.keys(&["q"]);
    tm.wait_exit_ok();
    let state = json(&run.join("state.json"));
    assert_eq!(progress_labels(&state), [1, 1], "only the states under control");
    assert_eq!(state["progress"]["steps"], 5, "{}", state["progress"]);
    assert_eq!(state["progress"]["expert_steps"], 2);
    let h = json(&run.join("human.json"));
    assert_eq!(h["takeovers"], 1, "{h}");
    assert_eq!(h["labels"], 2, "{h}");
}

/// Issue 28 item 3: SIGTERM during `collect --expert human` ends the UI, restores the terminal
/// (the shell's line after mimic is shown again), writes the finished episode and the session's
/// human.json; the terminal closing (SIGHUP) during `dagger --expert human` saves the round in
/// progress with every label given and records them in human.json, so `--resume` counts them.
#[test]
fn a_signal_or_a_closed_terminal_keeps_the_persons_labels() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    // SIGTERM during collect.
    let out = dir.path().join("sig.parquet");
    let k0 = steps_to_fall(0, 1);
    let o = out.to_str().unwrap();
    let args = [
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "human",
        "--pace",
        "wait",
        "--episodes",
        "3",
        "--seed",
        "0",
        "--out",
        o,
    ];
    let tm = Tmux::start(dir.path(), "sigterm", &args);
    tm.wait_for(&["episode 1", "step 0"]);
    tm.keys(&vec!["Right"; k0]);
    tm.wait_for(&["episode 2", &format!("labels: {k0} this session")]);
    tm.keys(&["Left", "Left"]);
    tm.wait_for(&[&format!("labels: {} this session", k0 + 2)]);
    // SAFETY: kill(2) on the pid of the mimic process found in /proc; no memory is involved.
    assert_eq!(unsafe { libc::kill(tm.mimic_pid(o), libc::SIGTERM) }, 0);
    assert_ne!(tm.wait_exit("SIGTERM"), "0");
    assert!(tm.stderr().contains("SIGTERM"), "{}", tm.stderr());
    let ds = mimic::data::read_dataset(&out).unwrap();
    assert_eq!(ds.total_episodes(), 1, "the finished episode");
    let h = json(&PathBuf::from(format!("{o}.human.json")));
    assert_eq!(h["labels"], (k0 + 2) as u64, "{h}");
    // The terminal is back in cooked mode: the pane's tty has icanon and echo again (raw mode
    // clears both), read with `stty -F` while the pane's shell sleeps after mimic.
    let tty = Command::new("tmux")
        .args(["-L", &tm.socket, "display", "-p", "-t", "t", "#{pane_tty}"])
        .output()
        .unwrap();
    let tty = String::from_utf8_lossy(&tty.stdout).trim().to_string();
    let st = Command::new("stty").args(["-F", &tty, "-a"]).output().unwrap();
    let modes: Vec<String> =
        String::from_utf8_lossy(&st.stdout).split_whitespace().map(str::to_string).collect();
    assert!(
        modes.iter().any(|m| m == "icanon") && modes.iter().any(|m| m == "echo"),
        "raw mode left on after SIGTERM ({tty}): {modes:?}"
    );
    drop(tm);

    // The terminal closes during dagger.
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    let args = [
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        "human",
        "--rounds",
        "2",
        "--set",
        "min_steps=1000",
        "--out",
        r,
    ];
    let tm = Tmux::start(dir.path(), "sighup", &args);
    tm.wait_for(&["Label mode", "round 1", "episode 1"]);
    tm.keys(&["Right", "Right", "Right", "Right"]);
    tm.wait_for(&["labels: 4 this session, 4 in all"]);
    let pid = tm.mimic_pid(r);
    tm.close_terminal();
    let t = Instant::now();
    while std::path::Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default().contains(") Z ")
    {
        assert!(t.elapsed() < WAIT, "mimic did not stop after its terminal closed");
        std::thread::sleep(Duration::from_millis(100));
    }
    let state = json(&run.join("state.json"));
    assert_eq!(progress_labels(&state), [1, 1, 1, 1], "the round in progress kept every label");
    let h = json(&run.join("human.json"));
    assert_eq!(h["labels"], 4, "human.json counts the labels the run holds: {h}");
}

/// Issue 28 item 4: on `q` the trainer's state is saved before `human.json` is written, so a
/// `human.json` that cannot be written (here a folder of that name) costs the session record but
/// not the labels: state.json holds them and the error names human.json.
#[test]
fn a_human_json_that_cannot_be_written_does_not_lose_the_round() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    let args = [
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        "human",
        "--rounds",
        "2",
        "--set",
        "min_steps=1000",
        "--out",
        r,
    ];
    let tm = Tmux::start(dir.path(), "nojson", &args);
    tm.wait_for(&["Label mode", "round 1", "episode 1"]);
    std::fs::create_dir(run.join("human.json")).unwrap();
    tm.keys(&["Right", "Right"]);
    tm.wait_for(&["labels: 2 this session"]);
    tm.keys(&["q"]);
    assert_ne!(tm.wait_exit("q"), "0", "a session record that could not be written is an error");
    assert!(tm.stderr().contains("human.json"), "{}", tm.stderr());
    let state = json(&run.join("state.json"));
    assert_eq!(progress_labels(&state), [1, 1], "the round in progress was saved first");
}

/// A terminal resized while the UI waits for a key is redrawn at the new size (issue 28 item 13:
/// the wait pacing did not redraw). The bordered panes span the window: after the resize the
/// first line ends with its corner at column 60; a screen that was not redrawn is the old
/// 100-column one clipped, whose first 60 columns hold no corner.
#[test]
fn a_resized_terminal_is_redrawn_while_the_ui_waits() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("me.parquet");
    let tm = Tmux::start(
        dir.path(),
        "resize",
        &[
            "collect", "--env", "CartPole-v1", "--expert", "human", "--pace", "wait", "--episodes", "1",
            "--out", out.to_str().unwrap(),
        ],
    );
    let before = tm.wait_for(&["episode 1", "step 0", "keys:"]);
    let first = |s: &str| s.lines().next().unwrap_or("").trim_end().to_string();
    assert_eq!(first(&before).chars().count(), 100, "drawn at 100 columns:\n{before}");
    let st = Command::new("tmux")
        .args(["-L", &tm.socket, "resize-window", "-t", "t", "-x", "60", "-y", "24"])
        .status()
        .unwrap();
    assert!(st.success(), "tmux resize-window failed");
    let t = Instant::now();
    loop {
        let s = tm.screen();
        let line = first(&s);
        if line.chars().count() == 60 && line.ends_with('┐') && s.contains("step 0") {
            break;
        }
        assert!(t.elapsed() < WAIT, "not redrawn at 60 columns after the resize:\n{s}");
        std::thread::sleep(Duration::from_millis(100));
    }
    tm.keys(&["q"]);
    tm.wait_exit_ok();
}

/// In fps pacing the last action key is held, but not across an episode's end (issue 28 item
/// 13): one press of → drives episode 1 until the pole falls; episode 2 then waits at step 0 for
/// a key, with no held action shown, instead of being driven by the old key.
#[test]
fn a_held_key_does_not_drive_the_next_episode() {
    require_tmux();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("me.parquet");
    let tm = Tmux::start(
        dir.path(),
        "held",
        &[
            "collect", "--env", "CartPole-v1", "--expert", "human", "--pace", "fps", "--fps", "50",
            "--episodes", "2", "--seed", "0", "--out", out.to_str().unwrap(),
        ],
    );
    tm.wait_for(&["episode 1", "step 0", "keys:"]);
    tm.keys(&["Right"]);
    let k0 = steps_to_fall(0, 1);
    tm.wait_for(&["episode 2", "step 0", &format!("labels: {k0} this session")]);
    // 25 frames at 50 fps: a held key would have taken steps by now.
    std::thread::sleep(Duration::from_millis(500));
    let s = tm.screen();
    assert!(s.contains("episode 2") && s.contains("step 0") && !s.contains("held action"), "{s}");
    tm.keys(&["q"]);
    tm.wait_exit_ok();
}
