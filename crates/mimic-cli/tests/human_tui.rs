//! `--expert human` driven headless through tmux: the terminal UI runs in a detached tmux session
//! (`tmux new-session -d -x 100 -y 30`), keys go in with `tmux send-keys`, the screen comes back
//! with `tmux capture-pane -p`. Checked: the UI shows the frame and the counters, the written data
//! holds the actions the keys meant, `q` saves, `--resume` continues (docs/experts.md). Skips with
//! a message when tmux is not installed or the `tui` feature is off.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use mimic::env::{Action, Env};

/// Generous: the machine may be busy; a UI that never shows the text fails after this.
const WAIT: Duration = Duration::from_secs(90);

fn tmux_available() -> bool {
    if !cfg!(feature = "tui") {
        eprintln!(
            "SKIPPED: mimic-cli was built without its terminal UI (the default feature `tui`, \
             off in a --no-default-features build)"
        );
        return false;
    }
    let ok = Command::new("tmux").arg("-V").output().is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("SKIPPED: tmux is not installed; the terminal UI tests drive it through tmux");
    }
    ok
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

    fn exit_code(&self) -> Option<String> {
        std::fs::read_to_string(&self.rc).ok().map(|s| s.trim().to_string()).filter(|s| !s.is_empty())
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.err).unwrap_or_default()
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
    if !tmux_available() {
        return;
    }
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
    if !tmux_available() {
        return;
    }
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
    if !tmux_available() {
        return;
    }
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
