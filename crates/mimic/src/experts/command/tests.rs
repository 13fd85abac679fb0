//! Tests of the parent module.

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
            handshake: true,
            protocol: 1,
        })
    );
    assert_eq!(s.to_string(), "cmd[timeout=0.5,handshake]:cat");
    let s: ExpertSpec = "cmd[protocol=2]:cat".parse().unwrap();
    assert_eq!(s.to_string(), "cmd[protocol=2]:cat");
    assert_eq!(s.to_string().parse::<ExpertSpec>().unwrap(), s);
    for bad in [
        "cmd:",
        "cmd:   ",
        "cmd[timeout=0]:cat",
        "cmd[timeout=x]:cat",
        "cmd[timeout=1e20]:cat",
        "cmd[timeout=86400.5]:cat",
        "cmd[timeout=inf]:cat",
        "cmd[timeout=NaN]:cat",
        "cmd[fast]:cat",
        "cmd[protocol=3]:cat",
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

/// Issue 28 item 1: a program that answers one request twice is stopped at the next label
/// (the stray line is already there), instead of every later label being shifted by one
/// state; the error says what happened.
#[test]
fn one_line_too_many_is_caught() {
    let env = cartpole();
    let mut e = expert(
        r#"cmd:sh -c 'while read l; do echo "{\"action\": 0}"; echo "{\"action\": 1}"; done'"#,
        &*env,
    );
    assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(0));
    // The second line is written right after the first; give the pipe a moment (the id check
    // below catches a stray line however late it comes).
    std::thread::sleep(Duration::from_millis(300));
    let m = label(&mut *e, &*env).unwrap_err().to_string();
    assert!(m.contains("answers no request") && m.contains("shift"), "{m}");
}

/// Request ids: a program that echoes them is checked against them, so an answer out of step
/// is an error whenever it arrives; answers without an id stay fine under protocol 1.
#[test]
fn answers_out_of_step_with_the_request_ids_are_refused() {
    let env = cartpole();
    // Echoes the request's id: accepted.
    let echo = r#"cmd:sh -c 'while read l; do id=${l#*\"id\":}; id=${id%%,*}; echo "{\"id\": $id, \"action\": 1}"; done'"#;
    let mut e = expert(echo, &*env);
    for _ in 0..3 {
        assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(1));
    }
    // One behind (answers id − 1 from the second request on): refused at once.
    let behind = r#"cmd:sh -c 'n=0; while read l; do n=$((n+1)); k=$((n>1 ? n-1 : 1)); echo "{\"id\": $k, \"action\": 1}"; done'"#;
    let mut e = expert(behind, &*env);
    assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(1));
    let m = label(&mut *e, &*env).unwrap_err().to_string();
    assert!(m.contains("id is 1") && m.contains("request was 2"), "{m}");
}

/// Protocol 2: each episode is announced before its first state (and not answered), and an
/// answer without the request's id is refused.
#[test]
fn protocol_2_announces_episodes_and_requires_ids() {
    let env = cartpole();
    // Answers 1 after a reset line, 0 otherwise; echoes ids.
    let prog = r#"cmd[protocol=2,handshake]:sh -c 'read h; case "$h" in *"\"protocol\":2"*) ;; *) exit 4;; esac; r=0; while read l; do case "$l" in *reset*) r=1;; *) id=${l#*\"id\":}; id=${id%%,*}; echo "{\"id\": $id, \"action\": $r}"; r=0;; esac; done'"#;
    let mut e = expert(prog, &*env);
    e.reset();
    assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(1));
    assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(0));
    e.reset();
    assert_eq!(label(&mut *e, &*env).unwrap(), Action::Discrete(1));
    let mut old =
        expert(r#"cmd[protocol=2]:sh -c 'while read l; do echo "{\"action\": 0}"; done'"#, &*env);
    old.reset();
    let m = label(&mut *old, &*env).unwrap_err().to_string();
    assert!(m.contains("protocol 2") && m.contains("id"), "{m}");
}

/// Issue 28 item 7: output without a newline is cut at the line limit (it grew memory without
/// bound: 1.78 GB in 10 s); the program is stopped.
#[test]
fn a_line_without_end_is_cut_at_the_limit() {
    let env = cartpole();
    let mut e =
        expert(r#"cmd:sh -c 'read l; while :; do printf aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa; done'"#, &*env);
    let t = std::time::Instant::now();
    let m = label(&mut *e, &*env).unwrap_err().to_string();
    assert!(m.contains("longer than") && m.contains("stopped"), "{m}");
    assert!(t.elapsed() < Duration::from_secs(8), "{:?}", t.elapsed());
}

/// Issue 28 item 6: a timeout kills the program's whole process group, so a grandchild
/// (`sh -c "sleep 30 & …"`) does not outlive it.
#[test]
fn a_timeout_kills_the_grandchildren_too() {
    let env = cartpole();
    let dir = tempfile::tempdir().unwrap();
    let pidfile = dir.path().join("pid");
    let spec = format!(r#"cmd[timeout=0.5]:sh -c 'sleep 30 & echo $! > {}; wait'"#, pidfile.display());
    let mut e = expert(&spec, &*env);
    let m = label(&mut *e, &*env).unwrap_err().to_string();
    assert!(m.contains("no answer within 0.5 s"), "{m}");
    let pid: i32 = std::fs::read_to_string(&pidfile).unwrap().trim().parse().unwrap();
    // Reaped by init once killed; give it a moment.
    let mut alive = true;
    for _ in 0..50 {
        // SAFETY: signal 0 only asks whether the process exists; no memory is involved.
        alive = unsafe { libc::kill(pid, 0) } == 0
            && !std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| s.contains(") Z "));
        if !alive {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive, "the grandchild {pid} outlived the timeout kill");
}

/// A stop request (the binary's signal handlers) ends a wait for a slow program within a
/// moment, as an `ExpertError::Stopped` naming the signal.
#[test]
fn a_stop_request_ends_the_wait() {
    let env = cartpole();
    let stop = crate::experts::Stop::new();
    let mut e =
        crate::experts::Interruptible::new(expert("cmd[timeout=60]:sleep 30", &*env), stop.clone());
    let s2 = stop.clone();
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(200));
        s2.request(15);
    });
    let t = std::time::Instant::now();
    let err = label(&mut e, &*env).unwrap_err();
    assert!(matches!(err, ExpertError::Stopped { .. }), "{err}");
    assert!(err.to_string().contains("SIGTERM"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
}

proptest::proptest! {
    /// Issue 28: arbitrary bytes on the program's stdout never panic the reader, every line it
    /// passes on is within the limit, and it reads nothing past an over-long line; the
    /// answer parser never panics on any line either.
    #[test]
    fn the_reader_is_bounded_on_arbitrary_bytes(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..4096), max in 1usize..300) {
        let mut events = Vec::new();
        read_lines(&bytes[..], max, |ev| { events.push(ev); true });
        let mut consumed = 0usize;
        for ev in &events {
            match ev {
                LineEvent::Line(l) => {
                    proptest::prop_assert!(l.len() <= max);
                    consumed += l.len() + 1;
                }
                LineEvent::TooLong | LineEvent::NotUtf8 => {
                    proptest::prop_assert!(std::ptr::eq(ev, events.last().unwrap()), "nothing after a stop");
                }
                LineEvent::Failed(_) => proptest::prop_assert!(false, "reading a slice cannot fail"),
            }
        }
        proptest::prop_assert!(consumed <= bytes.len() + 1);
        thread_local! {
            static CAT: CommandExpert = CommandExpert::start(
                CommandConfig::parse("cmd:cat", ":cat").unwrap(),
                crate::envs::make("CartPole-v1").unwrap().spec(),
            ).unwrap();
        }
        CAT.with(|e| {
            for ev in events {
                if let LineEvent::Line(l) = ev {
                    let _ = e.parse_answer(l.trim());
                }
            }
        });
    }
}

/// The reader's lines: `\n` and `\r\n` endings, a last line without one, an empty line.
#[test]
fn the_reader_splits_lines() {
    let mut got = Vec::new();
    read_lines(&b"{\"action\": 1}\r\n\nlast"[..], 100, |ev| {
        got.push(ev);
        true
    });
    assert_eq!(
        got,
        [
            LineEvent::Line("{\"action\": 1}".into()),
            LineEvent::Line(String::new()),
            LineEvent::Line("last".into())
        ]
    );
    let mut got = Vec::new();
    read_lines(&b"abcdef\nxyz"[..], 4, |ev| {
        got.push(ev);
        true
    });
    assert_eq!(got, [LineEvent::TooLong]);
}
