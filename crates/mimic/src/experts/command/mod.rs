//! `cmd:PROGRAM ARGS`: any program as the expert, spoken to in JSON lines.
//!
//! The program is started once (split like a shell splits a command line: spaces separate
//! words, `'…'` and `"…"` quote, `\` escapes; no shell is invoked, so no pipes, globs or `$VAR`)
//! and kept running. For every state to label mimic writes one JSON object on one line to the
//! program's stdin and reads one line back from its stdout:
//!
//! ```text
//! → {"id": 1, "observation": [0.0273, -0.0061, 0.0359, 0.0197], "state": [0.0273, -0.0061, 0.0359, 0.0197]}
//! ← {"id": 1, "action": 1}
//! ```
//!
//! `id` counts the requests from 1. An answer that carries an `id` must carry the request's: a
//! program that answers one line too many (or too few) is caught at the first answer out of step,
//! instead of silently shifting every later label by one state. An answer without `id` is accepted
//! under protocol 1 (the default, so programs written before ids still work); mimic then still
//! refuses a line that arrives before it asked anything (the common way to answer twice).
//! Protocol 2 (`cmd[protocol=2]:…`) requires the `id` in every answer and announces each episode:
//! `{"reset": {"episode": K}}` (K from 0) before its first state, a line the program does not
//! answer. docs/experts.md documents both versions.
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
//! - `timeout=SECS` (default [`DEFAULT_TIMEOUT_SECS`] = 10 s, at most [`MAX_TIMEOUT_SECS`] = a
//!   day): how long to wait for each answer (the first includes the program's start-up);
//! - `handshake`: before the first state, send one line describing the env,
//!   `{"handshake": {"protocol": 1, "env": "CartPole-v1", "observation_space": …, "action_space": …}}`
//!   (spaces as mimic serialises them, e.g. `{"type": "discrete", "n": 2}`); the program reads it
//!   and does not answer it. Without the option no handshake is sent;
//! - `protocol=1|2` (default 1): the version above.
//!
//! An answer line is at most [`MAX_LINE_BYTES`] (1 MiB): a program that writes more without a
//! newline is stopped there (memory stays bounded), and at most a few lines are buffered (the
//! program blocks on its stdout until mimic reads). The program runs in a process group of its
//! own, and every kill (timeout, failure, drop) kills the group: a `bash -c "python3 x.py"`
//! leaves no grandchild behind, and a Ctrl-C at the terminal reaches mimic, which stops
//! ([`Expert::watch`]), keeps what was gathered and then ends the program.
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

/// The longest `timeout=SECS` accepted: one day. An answer that takes longer is a hung program in
/// practice, and larger values overflow `Duration` (`1e20` s panicked in `from_secs_f64`).
pub const MAX_TIMEOUT_SECS: f64 = 86_400.0;

/// Bytes of the program's stderr kept for error messages (the tail).
const STDERR_TAIL: usize = 2000;

/// The longest answer line read: 1 MiB (a 100,000-number action fits ten times over). A longer
/// line is an error, and nothing past it is read.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// Answer lines buffered between the reader thread and the expert: a program that writes faster
/// than it is asked blocks on its stdout instead of filling memory.
const LINE_QUEUE: usize = 4;

/// How often a wait for an answer looks at the stop request ([`Expert::watch`]).
const STOP_POLL: Duration = Duration::from_millis(50);

/// How to run a `cmd:` expert: the parsed form of `cmd[OPTIONS]:PROGRAM ARGS`.
#[derive(Clone, Debug, PartialEq)]
pub struct CommandConfig {
    /// The program and its arguments, split like a shell would (see [`split_command`]).
    pub argv: Vec<String>,
    /// Seconds to wait for each answer. Default [`DEFAULT_TIMEOUT_SECS`].
    pub timeout_secs: f64,
    /// Send a first line describing the env. Default false.
    pub handshake: bool,
    /// The protocol version (module docs): 1 (default) or 2. Default 1.
    pub protocol: u8,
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
        let mut cfg = CommandConfig {
            argv: Vec::new(),
            timeout_secs: DEFAULT_TIMEOUT_SECS,
            handshake: false,
            protocol: 1,
        };
        for o in opts.split(',').map(str::trim).filter(|o| !o.is_empty()) {
            match o.split_once('=') {
                Some(("timeout", v)) => match v.trim().parse::<f64>() {
                    Ok(t) if t > 0.0 && t <= MAX_TIMEOUT_SECS => cfg.timeout_secs = t,
                    Ok(t) if t > MAX_TIMEOUT_SECS => {
                        return Err(bad(format!(
                            "timeout={v} is more than a day ({MAX_TIMEOUT_SECS} s, the most accepted)"
                        )))
                    }
                    _ => return Err(bad(format!("timeout is a positive number of seconds, not '{v}'"))),
                },
                Some(("protocol", v)) => match v.trim() {
                    "1" => cfg.protocol = 1,
                    "2" => cfg.protocol = 2,
                    _ => return Err(bad(format!("protocol is 1 or 2 (docs/experts.md), not '{v}'"))),
                },
                None if o == "handshake" => cfg.handshake = true,
                _ => {
                    return Err(bad(format!(
                        "unknown option '{o}': the options are timeout=SECS, handshake and protocol=1|2"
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
        if self.protocol != 1 {
            opts.push(format!("protocol={}", self.protocol));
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

/// One item from the reader thread: a line (without its newline) or why reading stopped.
#[derive(Debug, PartialEq)]
pub(crate) enum LineEvent {
    /// A complete line, newline removed (and a `\r` before it).
    Line(String),
    /// A line longer than the limit: nothing after it is read.
    TooLong,
    /// A line that is not UTF-8: nothing after it is read.
    NotUtf8,
    /// Reading the pipe failed.
    Failed(String),
}

/// Read `r` as lines of at most `max` bytes, passing each to `emit` until it returns false, the
/// stream ends, or a line is too long or not UTF-8. Memory is bounded by `max` plus the reader's
/// buffer, whatever the bytes (tested with arbitrary input). A last line without a newline at the
/// end of the stream is passed on too.
pub(crate) fn read_lines(r: impl Read, max: usize, mut emit: impl FnMut(LineEvent) -> bool) {
    let mut r = BufReader::with_capacity(8192, r);
    let mut line: Vec<u8> = Vec::new();
    let finish = |line: &mut Vec<u8>, emit: &mut dyn FnMut(LineEvent) -> bool| -> bool {
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        let ev = match String::from_utf8(std::mem::take(line)) {
            Ok(s) => LineEvent::Line(s),
            Err(_) => {
                emit(LineEvent::NotUtf8);
                return false;
            }
        };
        emit(ev)
    };
    loop {
        let buf = match r.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => {
                emit(LineEvent::Failed(e.to_string()));
                return;
            }
        };
        if buf.is_empty() {
            if !line.is_empty() {
                finish(&mut line, &mut emit);
            }
            return;
        }
        let (take, done) = match buf.iter().position(|&b| b == b'\n') {
            Some(k) => (k, true),
            None => (buf.len(), false),
        };
        if line.len() + take > max {
            emit(LineEvent::TooLong);
            return;
        }
        line.extend_from_slice(&buf[..take]);
        r.consume(take + usize::from(done));
        if done && !finish(&mut line, &mut emit) {
            return;
        }
    }
}

/// A running program that labels states (see the module docs).
pub struct CommandExpert {
    cfg: CommandConfig,
    spec: EnvSpec,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<LineEvent>,
    stderr: Arc<Mutex<Vec<u8>>>,
    stderr_done: Receiver<()>,
    /// The request line, reused.
    buf: String,
    /// Set once the program failed: later labels repeat the error without talking to it.
    failed: Option<ExpertError>,
    /// The id of the last request (ids count from 1).
    request: u64,
    /// Episodes announced so far (protocol 2).
    episodes: u64,
    /// The stop request this expert honours while it waits ([`Expert::watch`]).
    stop: Option<super::Stop>,
}

impl CommandExpert {
    /// Start the program for an env of `spec` (and send the handshake if asked for).
    pub fn start(cfg: CommandConfig, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let name = cfg.to_string();
        let mut command = Command::new(&cfg.argv[0]);
        command.args(&cfg.argv[1..]).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
        // A process group of its own: a kill reaches its children too, and a Ctrl-C at the
        // terminal goes to mimic, which saves what it has before ending the program.
        #[cfg(unix)]
        {
            use std::os::unix::process::CommandExt as _;
            command.process_group(0);
        }
        let mut child = command.spawn().map_err(|e| ExpertError::Command {
            command: name.clone(),
            why: format!("cannot start '{}': {e}", cfg.argv[0]),
        })?;
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::sync_channel(LINE_QUEUE);
        std::thread::spawn(move || read_lines(stdout, MAX_LINE_BYTES, |ev| tx.send(ev).is_ok()));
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
            request: 0,
            episodes: 0,
            stop: None,
        };
        if e.cfg.handshake {
            let hello = serde_json::json!({ "handshake": {
                "protocol": e.cfg.protocol,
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

    /// Kill the program and everything in its process group, and reap it.
    fn kill(&mut self) {
        #[cfg(unix)]
        if let Ok(pid) = i32::try_from(self.child.id()) {
            // SAFETY: kill(2) takes any integers and touches no memory of ours; `-pid` names the
            // process group the program leads (`process_group(0)` at spawn), so nothing outside
            // it is signalled. A group that is already gone gives ESRCH, which is fine.
            unsafe {
                libc::kill(-pid, libc::SIGKILL);
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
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
        let exit = match status {
            Some(s) => format!("it exited with {s}"),
            None => {
                // Still running with its pipes closed: mimic ends it (its status is then mimic's
                // own SIGKILL, which says nothing about the program).
                self.kill();
                "it was still running, so mimic killed it".to_string()
            }
        };
        let _ = self.stderr_done.recv_timeout(Duration::from_millis(500));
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

    /// What a line event that is not a line means, as an error.
    fn unreadable(&mut self, ev: LineEvent) -> ExpertError {
        match ev {
            LineEvent::Line(_) => unreachable!("a line is readable"),
            LineEvent::TooLong => {
                self.kill();
                self.error(format!(
                    "it wrote a line longer than {MAX_LINE_BYTES} bytes without a newline (an answer is one \
                     JSON line), so it was stopped"
                ))
            }
            LineEvent::NotUtf8 => {
                self.kill();
                self.error("it wrote a line that is not UTF-8 text, so it was stopped".into())
            }
            LineEvent::Failed(e) => self.error(format!("cannot read its stdout: {e}")),
        }
    }

    /// Read one answer line, waiting at most the timeout (in slices, so that a stop request is
    /// seen within [`STOP_POLL`]).
    fn receive(&mut self) -> Result<String, ExpertError> {
        let secs = self.cfg.timeout_secs;
        let deadline = std::time::Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(why) = self.stop.as_ref().and_then(|s| s.requested()) {
                return Err(ExpertError::Stopped { expert: self.cfg.to_string(), why });
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.lines.recv_timeout(left.min(STOP_POLL)) {
                Ok(LineEvent::Line(line)) => return Ok(line),
                Ok(ev) => return Err(self.unreadable(ev)),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(self.died("it closed its stdout without answering"))
                }
                Err(RecvTimeoutError::Timeout) if left > STOP_POLL => {}
                Err(RecvTimeoutError::Timeout) => {
                    self.kill();
                    let _ = self.stderr_done.recv_timeout(Duration::from_millis(200));
                    return Err(self.error(format!(
                        "no answer within {secs} s (the timeout; cmd[timeout=SECS]:… sets it), so mimic \
                         killed it{}",
                        self.stderr_tail()
                    )));
                }
            }
        }
    }

    /// Before a request: a line that is already there answers nothing mimic asked (a program that
    /// answered one request twice); taking it as the next answer would shift every later label.
    fn check_no_stray_line(&mut self) -> Result<(), ExpertError> {
        match self.lines.try_recv() {
            Ok(LineEvent::Line(line)) => {
                let quoted: String = line.chars().take(200).collect();
                Err(self.error(format!(
                    "it wrote a line that answers no request (after its answer to request {}): {quoted}; one \
                     line too many would shift every later answer by one state, so mimic stopped (answers \
                     may carry the request's \"id\", docs/experts.md)",
                    self.request
                )))
            }
            Ok(ev) => Err(self.unreadable(ev)),
            Err(mpsc::TryRecvError::Empty) => Ok(()),
            // Gone: the send or the read that follows reports how it ended.
            Err(mpsc::TryRecvError::Disconnected) => Ok(()),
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
        match v.get("id").filter(|id| !id.is_null()) {
            Some(id) if id.as_u64() == Some(self.request) => {}
            Some(id) => {
                return Err(bad(format!(
                    "the answer's id is {id} but mimic's request was {}: its answers are out of step with \
                     the requests (a line too many or too few)",
                    self.request
                )))
            }
            None if self.cfg.protocol >= 2 => {
                return Err(bad(format!(
                    "protocol 2 answers carry the request's id (expected {{\"id\": {}, \"action\": …}})",
                    self.request
                )))
            }
            None => {}
        }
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
            if let Some(why) = self.stop.as_ref().and_then(|s| s.requested()) {
                return Err(ExpertError::Stopped { expert: self.cfg.to_string(), why });
            }
            self.check_no_stray_line()?;
            self.request += 1;
            self.buf.clear();
            let _ = write!(self.buf, "{{\"id\":{},\"observation\":[", self.request);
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

    fn reset(&mut self) {
        // Protocol 2 announces each episode; protocol 1 programs never see the line.
        if self.cfg.protocol < 2 || self.failed.is_some() {
            return;
        }
        let r = self.check_no_stray_line().and_then(|_| {
            self.buf = format!("{{\"reset\":{{\"episode\":{}}}}}", self.episodes);
            self.send()
        });
        self.episodes += 1;
        if let Err(e) = r {
            // The next label reports it (reset cannot).
            self.failed = Some(e);
        }
    }

    fn name(&self) -> String {
        self.cfg.to_string()
    }

    fn watch(&mut self, stop: &super::Stop) {
        self.stop = Some(stop.clone());
    }
}

impl Drop for CommandExpert {
    fn drop(&mut self) {
        // Closing stdin lets a well-behaved program end; then make sure it, and anything it
        // started, does.
        self.stdin = None;
        if let Ok(None) = self.child.try_wait() {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.kill();
    }
}

#[cfg(test)]
mod tests;
