//! `cmd:PROGRAM ARGS`: any program as the expert, spoken to in JSON lines.
//!
//! The program is started once (split like a shell splits a command line: spaces separate
//! words, `'…'` and `"…"` quote, `\` escapes; no shell is invoked, so no pipes, globs or `$VAR`)
//! and kept running. For every state to label mimic writes one JSON object on one line to the
//! program's stdin and reads one line back from its stdout:
//!
//! ```text
//! → {"observation": [0.0273, -0.0061, 0.0359, 0.0197], "state": [0.0273, -0.0061, 0.0359, 0.0197]}
//! ← {"action": 1}
//! ```
//!
//! `observation` is the learner's flat observation (a `Discrete(n)` observation is one number
//! holding the index); `state` is the simulator's full state ([`Simulator::state`], the privileged
//! information a planner or scripted controller may use; for the classic-control envs it equals
//! the observation, for toy-text envs it is the cell index, for envs with hidden variables it holds
//! them). The answer is `{"action": K}` with an integer `0 ≤ K < n` for a `Discrete(n)` action
//! space, or `{"action": [a_1, …, a_d]}` for a `Box` (a bare number is taken for a 1-d `Box`);
//! other keys are ignored. The action must lie in the space: mimic never clips it.
//!
//! Options go in brackets before the colon, comma-separated: `cmd[timeout=SECS,handshake]:PROGRAM`.
//! - `timeout=SECS` (default [`DEFAULT_TIMEOUT_SECS`] = 10 s): how long to wait for each answer
//!   (the first includes the program's start-up);
//! - `handshake`: before the first state, send one line describing the env,
//!   `{"handshake": {"env": "CartPole-v1", "observation_space": …, "action_space": …}}` (spaces as
//!   mimic serialises them, e.g. `{"type": "discrete", "n": 2}`); the program reads it and does
//!   not answer it. Without the option no handshake is sent.
//!
//! Every failure is an [`ExpertError::Command`] that names the command: the program cannot be
//! started; it exits or closes its stdout (the message gives its exit status and the last lines of
//! its stderr); it does not answer within the timeout (it is killed); it answers a line that is not
//! such a JSON object (the line is quoted); or its action is outside the space. Callers keep the
//! labels gathered before the error (`mimic collect` writes the finished episodes, `mimic dagger`
//! saves the round in progress for `--resume`). The program is killed when the expert is dropped.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::{Expert, ExpertError};
use crate::env::{Action, EnvSpec, Simulator, Space};
use crate::rng::Rng;

/// Seconds to wait for each answer unless `timeout=SECS` says otherwise.
pub const DEFAULT_TIMEOUT_SECS: f64 = 10.0;

/// Bytes of the program's stderr kept for error messages (the tail).
const STDERR_TAIL: usize = 2000;

/// How to run a `cmd:` expert: the parsed form of `cmd[OPTIONS]:PROGRAM ARGS`.
#[derive(Clone, Debug, PartialEq)]
pub struct CommandConfig {
    /// The program and its arguments, split like a shell would (see [`split_command`]).
    pub argv: Vec<String>,
    /// Seconds to wait for each answer. Default [`DEFAULT_TIMEOUT_SECS`].
    pub timeout_secs: f64,
    /// Send a first line describing the env. Default false.
    pub handshake: bool,
}

impl CommandConfig {
    /// Parse the part after `cmd`: `[OPTIONS]:PROGRAM ARGS` or `:PROGRAM ARGS` (`rest` starts with
    /// `[` or `:`). `spec` is the whole string, for messages.
    pub(crate) fn parse(spec: &str, rest: &str) -> Result<Self, ExpertError> {
        let bad = |why: String| ExpertError::BadArg { spec: spec.to_string(), why };
        let (opts, cmd) = if let Some(r) = rest.strip_prefix('[') {
            let (o, c) = r.split_once("]:").ok_or_else(|| {
                bad("options go in brackets before the colon: cmd[timeout=SECS,handshake]:PROGRAM".into())
            })?;
            (o, c)
        } else if let Some(c) = rest.strip_prefix(':') {
            ("", c)
        } else {
            return Err(ExpertError::Parse(spec.to_string()));
        };
        let mut cfg =
            CommandConfig { argv: Vec::new(), timeout_secs: DEFAULT_TIMEOUT_SECS, handshake: false };
        for o in opts.split(',').map(str::trim).filter(|o| !o.is_empty()) {
            match o.split_once('=') {
                Some(("timeout", v)) => match v.trim().parse::<f64>() {
                    Ok(t) if t > 0.0 && t.is_finite() => cfg.timeout_secs = t,
                    _ => return Err(bad(format!("timeout is a positive number of seconds, not '{v}'"))),
                },
                None if o == "handshake" => cfg.handshake = true,
                _ => {
                    return Err(bad(format!(
                        "unknown option '{o}': the options are timeout=SECS and handshake"
                    )))
                }
            }
        }
        cfg.argv = split_command(cmd).map_err(bad)?;
        if cfg.argv.is_empty() {
            return Err(bad("no program given: cmd:PROGRAM ARGS, e.g. cmd:\"python3 expert.py\"".into()));
        }
        Ok(cfg)
    }
}

impl std::fmt::Display for CommandConfig {
    /// The spec string back: `cmd:` or `cmd[…]:`, then the words, quoted where needed.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut opts = Vec::new();
        if self.timeout_secs != DEFAULT_TIMEOUT_SECS {
            opts.push(format!("timeout={}", self.timeout_secs));
        }
        if self.handshake {
            opts.push("handshake".to_string());
        }
        write!(f, "cmd")?;
        if !opts.is_empty() {
            write!(f, "[{}]", opts.join(","))?;
        }
        write!(f, ":")?;
        for (i, w) in self.argv.iter().enumerate() {
            if i > 0 {
                write!(f, " ")?;
            }
            if !w.is_empty() && w.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
                write!(f, "{w}")?;
            } else {
                write!(f, "'{}'", w.replace('\'', r"'\''"))?;
            }
        }
        Ok(())
    }
}

/// Split a command line into words as a POSIX shell does, without running one: whitespace
/// separates words; `'…'` keeps everything literally; `"…"` keeps everything but `\"` and `\\`;
/// a `\` outside quotes escapes the next character. An unclosed quote is an error.
///
/// ```
/// use mimic::experts::command::split_command;
/// assert_eq!(split_command(r#"python3 -c 'print("a b")' "x y" z\ w"#).unwrap(),
///            ["python3", "-c", r#"print("a b")"#, "x y", "z w"]);
/// assert!(split_command("python3 'unclosed").is_err());
/// ```
pub fn split_command(s: &str) -> Result<Vec<String>, String> {
    let mut words = Vec::new();
    let mut cur = String::new();
    let mut in_word = false;
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        match c {
            c if c.is_whitespace() => {
                if in_word {
                    words.push(std::mem::take(&mut cur));
                    in_word = false;
                }
            }
            '\'' => {
                in_word = true;
                loop {
                    match chars.next() {
                        Some('\'') => break,
                        Some(c) => cur.push(c),
                        None => return Err(format!("unclosed ' in the command '{s}'")),
                    }
                }
            }
            '"' => {
                in_word = true;
                loop {
                    match chars.next() {
                        Some('"') => break,
                        Some('\\') => match chars.next() {
                            Some(c @ ('"' | '\\')) => cur.push(c),
                            Some(c) => {
                                cur.push('\\');
                                cur.push(c);
                            }
                            None => return Err(format!("unclosed \" in the command '{s}'")),
                        },
                        Some(c) => cur.push(c),
                        None => return Err(format!("unclosed \" in the command '{s}'")),
                    }
                }
            }
            '\\' => {
                in_word = true;
                match chars.next() {
                    Some(c) => cur.push(c),
                    None => return Err(format!("a trailing \\ in the command '{s}'")),
                }
            }
            c => {
                in_word = true;
                cur.push(c);
            }
        }
    }
    if in_word {
        words.push(cur);
    }
    Ok(words)
}

/// A running program that labels states (see the module docs).
pub struct CommandExpert {
    cfg: CommandConfig,
    spec: EnvSpec,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
    stderr: Arc<Mutex<Vec<u8>>>,
    stderr_done: Receiver<()>,
    /// The request line, reused.
    buf: String,
    /// Set once the program failed: later labels repeat the error without talking to it.
    failed: Option<ExpertError>,
}

impl CommandExpert {
    /// Start the program for an env of `spec` (and send the handshake if asked for).
    pub fn start(cfg: CommandConfig, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let name = cfg.to_string();
        let mut child = Command::new(&cfg.argv[0])
            .args(&cfg.argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| ExpertError::Command {
                command: name.clone(),
                why: format!("cannot start '{}': {e}", cfg.argv[0]),
            })?;
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let stop = line.is_err();
                if tx.send(line).is_err() || stop {
                    break;
                }
            }
        });
        let mut err_pipe = child.stderr.take().expect("piped stderr");
        let stderr = Arc::new(Mutex::new(Vec::new()));
        let (done_tx, stderr_done) = mpsc::channel();
        let tail = Arc::clone(&stderr);
        std::thread::spawn(move || {
            let mut chunk = [0u8; 1024];
            while let Ok(n) = err_pipe.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                let mut t = tail.lock().unwrap_or_else(|p| p.into_inner());
                t.extend_from_slice(&chunk[..n]);
                if t.len() > 4 * STDERR_TAIL {
                    let cut = t.len() - STDERR_TAIL;
                    t.drain(..cut);
                }
            }
            let _ = done_tx.send(());
        });
        let stdin = child.stdin.take();
        let mut e = Self {
            cfg,
            spec: spec.clone(),
            child,
            stdin,
            lines,
            stderr,
            stderr_done,
            buf: String::new(),
            failed: None,
        };
        if e.cfg.handshake {
            let hello = serde_json::json!({ "handshake": {
                "env": spec.id,
                "observation_space": spec.observation_space,
                "action_space": spec.action_space,
            }});
            e.buf = hello.to_string();
            if let Err(err) = e.send() {
                return Err(err);
            }
        }
        Ok(e)
    }

    fn error(&self, why: String) -> ExpertError {
        ExpertError::Command { command: self.cfg.to_string(), why }
    }

    /// The program is gone (or closed its pipes): its exit status and the tail of its stderr.
    fn died(&mut self, what: &str) -> ExpertError {
        // Give it a moment to exit, then stop waiting (it may have closed stdout and lived on).
        let mut status = None;
        for _ in 0..50 {
            if let Ok(Some(s)) = self.child.try_wait() {
                status = Some(s);
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        if status.is_none() {
            let _ = self.child.kill();
            status = self.child.wait().ok();
        }
        let _ = self.stderr_done.recv_timeout(Duration::from_millis(500));
        let exit = match status {
            Some(s) => format!("it exited with {s}"),
            None => "its exit status is unknown".to_string(),
        };
        self.error(format!("{what}; {exit}{}", self.stderr_tail()))
    }

    fn stderr_tail(&self) -> String {
        let t = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        let text = String::from_utf8_lossy(&t[t.len().saturating_sub(STDERR_TAIL)..]).to_string();
        let text = text.trim_end();
        if text.is_empty() {
            "; its stderr was empty".to_string()
        } else {
            let lines: Vec<&str> = text.lines().collect();
            let last = &lines[lines.len().saturating_sub(10)..];
            format!("; the end of its stderr:\n  {}", last.join("\n  "))
        }
    }

    /// Write `self.buf` and a newline to the program.
    fn send(&mut self) -> Result<(), ExpertError> {
        let ok = match self.stdin.as_mut() {
            Some(w) => {
                self.buf.push('\n');
                let r = w.write_all(self.buf.as_bytes()).and_then(|_| w.flush());
                self.buf.pop();
                r.is_ok()
            }
            None => false,
        };
        if ok {
            Ok(())
        } else {
            self.stdin = None;
            Err(self.died("it stopped reading its stdin"))
        }
    }

    /// Read one answer line, waiting at most the timeout.
    fn receive(&mut self) -> Result<String, ExpertError> {
        let secs = self.cfg.timeout_secs;
        match self.lines.recv_timeout(Duration::from_secs_f64(secs)) {
            Ok(Ok(line)) => Ok(line),
            Ok(Err(e)) => Err(self.error(format!("cannot read its stdout: {e}"))),
            Err(RecvTimeoutError::Disconnected) => Err(self.died("it closed its stdout without answering")),
            Err(RecvTimeoutError::Timeout) => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let _ = self.stderr_done.recv_timeout(Duration::from_millis(200));
                Err(self.error(format!(
                    "no answer within {secs} s (the timeout; cmd[timeout=SECS]:… sets it), so it was killed{}",
                    self.stderr_tail()
                )))
            }
        }
    }

    /// The action in an answer line, checked against the action space.
    fn parse_answer(&self, line: &str) -> Result<Action, ExpertError> {
        let quoted: String = if line.chars().count() > 200 {
            line.chars().take(200).chain(Some('…')).collect()
        } else {
            line.into()
        };
        let bad = |why: String| self.error(format!("{why}; it answered: {quoted}"));
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| bad(format!("the answer is not JSON ({e})")))?;
        let a = v.get("action").ok_or_else(|| {
            bad("the answer has no \"action\" key (expected one line like {\"action\": 1})".into())
        })?;
        let space = &self.spec.action_space;
        let action = match space {
            Space::Discrete(d) => match a.as_u64() {
                Some(k) => Action::Discrete(k as usize),
                None => {
                    return Err(bad(format!(
                        "the action space is Discrete({}), so the action must be an integer 0..{}, not {a}",
                        d.n(),
                        d.n() - 1
                    )))
                }
            },
            Space::Box(b) => {
                let nums: Option<Vec<f32>> = match a {
                    serde_json::Value::Array(xs) => xs.iter().map(|x| x.as_f64().map(|x| x as f32)).collect(),
                    serde_json::Value::Number(x) if b.dim() == 1 => x.as_f64().map(|x| vec![x as f32]),
                    _ => None,
                };
                match nums {
                    Some(v) if v.len() == b.dim() => Action::continuous(&v),
                    _ => {
                        return Err(bad(format!(
                        "the action space is {space}, so the action must be an array of {} numbers, not {a}",
                        b.dim()
                    )))
                    }
                }
            }
        };
        if !space.contains(&action) {
            return Err(bad(format!("the action {a} is outside the action space {space}")));
        }
        Ok(action)
    }
}

impl Expert for CommandExpert {
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        let r = (|| {
            use std::fmt::Write as _;
            self.buf.clear();
            self.buf.push_str("{\"observation\":[");
            for (i, x) in obs.iter().enumerate() {
                let sep = if i > 0 { "," } else { "" };
                let _ =
                    if x.is_finite() { write!(self.buf, "{sep}{x}") } else { write!(self.buf, "{sep}null") };
            }
            self.buf.push_str("],\"state\":[");
            for (i, x) in sim.state().iter().enumerate() {
                let sep = if i > 0 { "," } else { "" };
                let _ =
                    if x.is_finite() { write!(self.buf, "{sep}{x}") } else { write!(self.buf, "{sep}null") };
            }
            self.buf.push_str("]}");
            self.send()?;
            let line = self.receive()?;
            self.parse_answer(line.trim())
        })();
        if let Err(e) = &r {
            self.failed = Some(e.clone());
        }
        r
    }

    fn name(&self) -> String {
        self.cfg.to_string()
    }
}

impl Drop for CommandExpert {
    fn drop(&mut self) {
        // Closing stdin lets a well-behaved program end; then make sure it does.
        self.stdin = None;
        if let Ok(None) = self.child.try_wait() {
            std::thread::sleep(Duration::from_millis(20));
            if let Ok(None) = self.child.try_wait() {
                let _ = self.child.kill();
            }
        }
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experts::{build_expert, ExpertSpec};

    fn cartpole() -> Box<dyn Simulator> {
        let mut env = crate::envs::make("CartPole-v1").unwrap();
        let mut obs = [0.0f32; 4];
        env.reset(Some(0), &mut obs).unwrap();
        env
    }

    fn expert(spec: &str, env: &dyn Simulator) -> Box<dyn Expert> {
        build_expert(&spec.parse::<ExpertSpec>().unwrap(), env).unwrap()
    }

    fn label(e: &mut dyn Expert, env: &dyn Simulator) -> Result<Action, ExpertError> {
        let obs = [0.5f32, 0.0, 0.0, 0.0];
        e.label(env, &obs, &mut crate::rng::split(0, "test"))
    }

    #[test]
    fn parses_and_prints_specs() {
        let s: ExpertSpec = r#"cmd:python3 "my expert.py" --x"#.parse().unwrap();
        let ExpertSpec::Command(c) = &s else { panic!("{s:?}") };
        assert_eq!(c.argv, ["python3", "my expert.py", "--x"]);
        assert_eq!(c.timeout_secs, DEFAULT_TIMEOUT_SECS);
        assert_eq!(s.to_string(), "cmd:python3 'my expert.py' --x");
        assert_eq!(s.to_string().parse::<ExpertSpec>().unwrap(), s);
        let s: ExpertSpec = "cmd[timeout=0.5,handshake]:cat".parse().unwrap();
        assert_eq!(
            s,
            ExpertSpec::Command(CommandConfig {
                argv: vec!["cat".into()],
                timeout_secs: 0.5,
                handshake: true
            })
        );
        assert_eq!(s.to_string(), "cmd[timeout=0.5,handshake]:cat");
        for bad in [
            "cmd:",
            "cmd:   ",
            "cmd[timeout=0]:cat",
            "cmd[timeout=x]:cat",
            "cmd[fast]:cat",
            "cmd[timeout=1:cat",
            "cmd:'x",
        ] {
            let e = bad.parse::<ExpertSpec>().unwrap_err().to_string();
            assert!(!e.contains("unknown expert"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_program_labels_with_the_observation_and_state() {
        let env = cartpole();
        // Pushes right when the first observation number is positive: reads the request line.
        let mut e = expert(
            r#"cmd:sh -c 'while read l; do case "$l" in *"observation\":[0.5"*"state\":["*) echo "{\"action\": 1}";; *) echo "{\"action\": 0}";; esac; done'"#,
            &*env,
        );
        assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(1));
        assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(1));
        assert_eq!(e.stats().unwrap().labels, 2);
    }

    #[test]
    fn the_handshake_comes_first() {
        let env = cartpole();
        let mut e = expert(
            r#"cmd[handshake]:sh -c 'read h; case "$h" in *handshake*CartPole-v1*) ;; *) exit 3;; esac; while read l; do echo "{\"action\": 0}"; done'"#,
            &*env,
        );
        assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(0));
    }

    #[test]
    fn a_dying_program_reports_its_status_and_stderr() {
        let env = cartpole();
        let mut e = expert(r#"cmd:sh -c 'read l; echo "model file missing" >&2; exit 7'"#, &*env);
        let m = label(&mut *e, &*env).unwrap_err().to_string();
        assert!(m.contains("exit") && m.contains('7') && m.contains("model file missing"), "{m}");
        // Later labels repeat the error instead of hanging.
        assert_eq!(label(&mut *e, &*env).unwrap_err().to_string(), m);
    }

    #[test]
    fn a_missing_program_is_a_clear_error() {
        let env = cartpole();
        let spec: ExpertSpec = "cmd:/no/such/program-xyz".parse().unwrap();
        let m = build_expert(&spec, &*env).err().unwrap().to_string();
        assert!(m.contains("cannot start") && m.contains("/no/such/program-xyz"), "{m}");
    }

    #[test]
    fn a_hanging_program_times_out() {
        let env = cartpole();
        let mut e = expert("cmd[timeout=0.3]:sleep 30", &*env);
        let t = std::time::Instant::now();
        let m = label(&mut *e, &*env).unwrap_err().to_string();
        assert!(m.contains("no answer within 0.3 s") && m.contains("killed"), "{m}");
        assert!(t.elapsed() < Duration::from_secs(20), "the timeout did not stop the wait");
    }

    #[test]
    fn garbage_and_out_of_space_answers_are_quoted() {
        let env = cartpole();
        for (answer, want) in [
            ("hello", "not JSON"),
            (r#"{\"act\": 1}"#, "no \"action\" key"),
            (r#"{\"action\": 2}"#, "outside the action space"),
            (r#"{\"action\": -1}"#, "must be an integer"),
            (r#"{\"action\": [1]}"#, "must be an integer"),
        ] {
            let mut e = expert(&format!(r#"cmd:sh -c 'while read l; do echo "{answer}"; done'"#), &*env);
            let m = label(&mut *e, &*env).unwrap_err().to_string();
            let shown = answer.replace('\\', "");
            assert!(m.contains(want) && m.contains(&shown), "{answer}: {m}");
        }
    }

    #[test]
    fn box_actions_are_arrays_checked_against_the_bounds() {
        let mut env = crate::envs::make("Pendulum-v1").unwrap();
        let mut obs = [0.0f32; 3];
        env.reset(Some(0), &mut obs).unwrap();
        let mut ok = expert(r#"cmd:sh -c 'while read l; do echo "{\"action\": [1.5]}"; done'"#, &*env);
        assert_eq!(
            ok.label(&*env, &obs, &mut crate::rng::split(0, "t")).unwrap(),
            Action::continuous(&[1.5])
        );
        let mut bare = expert(r#"cmd:sh -c 'while read l; do echo "{\"action\": -2}"; done'"#, &*env);
        assert_eq!(
            bare.label(&*env, &obs, &mut crate::rng::split(0, "t")).unwrap(),
            Action::continuous(&[-2.0])
        );
        let mut out = expert(r#"cmd:sh -c 'while read l; do echo "{\"action\": [2.5]}"; done'"#, &*env);
        let m = out.label(&*env, &obs, &mut crate::rng::split(0, "t")).unwrap_err().to_string();
        assert!(m.contains("outside the action space") && m.contains("2.5"), "{m}");
    }
}
