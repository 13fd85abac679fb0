//! Racing-v0 from the command line (issue 12): `--env-kwargs` on collect, bc, dagger, eval,
//! rollout and demo, recorded in `run.toml` so that `mimic eval RUN` rebuilds the same env.
//! Episodes are kept to 20 steps (`max_steps=20`): the mppi-race expert costs ~30 ms a label.

use crate::common;
use common::{mimic, ok_json};

fn err_text(args: &[&str]) -> String {
    let out = mimic(args);
    assert!(!out.status.success(), "mimic {args:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Bad kwargs are refused naming the key (unknown key, a pair without `=`, kwargs for an env
/// that takes none), on every command that takes the flag, before anything is written.
#[test]
fn bad_env_kwargs_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = out.to_str().unwrap();
    let demos = dir.path().join("d.parquet");
    let d = demos.to_str().unwrap();
    for kw in ["bogus=1", "track"] {
        let cmds: [Vec<&str>; 5] = [
            vec!["collect", "--env", "Racing-v0", "--expert", "mppi-race", "--episodes", "1", "--out", d],
            vec!["bc", "--env", "Racing-v0", "--demos", d, "--out", o],
            vec!["dagger", "--env", "Racing-v0", "--expert", "mppi-race", "--out", o],
            vec!["rollout", "--env", "Racing-v0", "--episodes", "1"],
            vec!["demo", "--out", o],
        ];
        for mut c in cmds {
            c.extend(["--env-kwargs", kw]);
            let e = err_text(&c);
            let want = if kw == "track" { "key=value" } else { "unknown kwarg 'bogus'" };
            assert!(e.contains(want) && e.contains("--env-kwargs"), "mimic {c:?}: {e}");
            assert!(!out.exists() && !demos.exists(), "mimic {c:?} wrote something");
        }
    }
    let e = err_text(&["rollout", "--env", "CartPole-v1", "--env-kwargs", "x=1"]);
    assert!(e.contains("takes no kwargs"), "{e}");
    let e = err_text(&["rollout", "--env", "Racing-v0", "--env-kwargs", "beams=lots", "--episodes", "1"]);
    assert!(e.contains("beams"), "{e}");
}

/// The kwargs travel: demonstrations collected with 8 beams train a BC run with them, `run.toml`
/// records them, and `mimic eval --run` (no flag) rebuilds the 8-beam env; before the flag was
/// recorded it built the default 32-beam env and refused the policy's observation size.
#[test]
fn env_kwargs_are_recorded_and_rebuilt_by_eval() {
    let dir = tempfile::tempdir().unwrap();
    let kw = "beams=8,max_steps=20";
    let demos = dir.path().join("d.parquet");
    let d = demos.to_str().unwrap();
    ok_json(&[
        "collect",
        "--env",
        "Racing-v0",
        "--env-kwargs",
        kw,
        "--expert",
        "mppi-race",
        "--episodes",
        "1",
        "--out",
        d,
        "--json",
    ]);
    // The dataset records them too (its env spec's kwargs, Minari's layout).
    let v = ok_json(&["inspect", d, "--json"]);
    assert_eq!(v["env_kwargs"].as_str(), Some("beams=8,max_steps=20"), "{v}");
    let run = dir.path().join("bc");
    let r = run.to_str().unwrap();
    ok_json(&[
        "bc",
        "--env",
        "Racing-v0",
        "--env-kwargs",
        kw,
        "--demos",
        d,
        "--set",
        "epochs=2",
        "--eval-episodes",
        "1",
        "--out",
        r,
        "--json",
    ]);
    let toml = std::fs::read_to_string(run.join("run.toml")).unwrap();
    assert!(toml.contains("env_kwargs = \"beams=8,max_steps=20\""), "{toml}");
    // Without the flag the demonstrations' 8-beam observations do not fit the default env.
    let e = err_text(&[
        "bc",
        "--env",
        "Racing-v0",
        "--demos",
        d,
        "--out",
        dir.path().join("y").to_str().unwrap(),
    ]);
    assert!(e.contains("demonstrations"), "{e}");
    let v = ok_json(&["eval", "--run", r, "--episodes", "1", "--json"]);
    assert_eq!(v["episodes"].as_u64(), Some(1), "{v}");
    // The run's policy drives in `mimic rollout` with the same kwargs.
    let pol = format!("policy:{r}");
    let v = ok_json(&[
        "rollout",
        "--env",
        "Racing-v0",
        "--env-kwargs",
        kw,
        "--policy",
        &pol,
        "--episodes",
        "1",
        "--json",
    ]);
    assert!(v["mean_length"].as_f64().unwrap() <= 20.0, "{v}");
    // DAgger records them too.
    let dg = dir.path().join("dg");
    ok_json(&[
        "dagger",
        "--env",
        "Racing-v0",
        "--env-kwargs",
        kw,
        "--expert",
        "mppi-race",
        "--rounds",
        "1",
        "--max-labels",
        "20",
        "--set",
        "bc.epochs=2",
        "--set",
        "eval_episodes=1",
        "--out",
        dg.to_str().unwrap(),
        "--json",
    ]);
    let toml = std::fs::read_to_string(dg.join("run.toml")).unwrap();
    assert!(toml.contains("env_kwargs = \"beams=8,max_steps=20\""), "{toml}");
}

/// The camera learner from the command line: a DaggerConfig TOML whose `bc.policy` is a CNN
/// (image `[1, 16, 16]` of `camera=16`, two conv layers, a dense layer) trains on Racing-v0's
/// camera observations, saves, and `mimic eval` rebuilds and drives it. A CNN whose image does
/// not fit the observation is refused with the image named.
#[test]
fn dagger_trains_a_camera_cnn_from_a_config_file() {
    let dir = tempfile::tempdir().unwrap();
    let kw = "obs=camera,camera=16,max_steps=20";
    let cfg = dir.path().join("cnn.toml");
    let write = |image: &str| {
        std::fs::write(
            &cfg,
            format!(
                "rounds = 1\nmin_steps = 20\neval_episodes = 1\n[bc]\nepochs = 2\n[bc.policy]\ntype = \"cnn\"\n\
                 image = {image}\nhidden = [8]\nconv = [{{ channels = 4, kernel = 3, stride = 2 }}, \
                 {{ channels = 4, kernel = 3, stride = 1, pool = 2 }}]\n"
            ),
        )
        .unwrap()
    };
    write("[1, 16, 16]");
    let run = dir.path().join("dg");
    let r = run.to_str().unwrap();
    let args = |c: &str, out: &str| -> Vec<String> {
        [
            "dagger",
            "--env",
            "Racing-v0",
            "--env-kwargs",
            kw,
            "--expert",
            "mppi-race",
            "--config",
            c,
            "--out",
            out,
            "--json",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let a = args(cfg.to_str().unwrap(), r);
    ok_json(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let policy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("policy.json")).unwrap()).unwrap();
    assert_eq!(policy["class"]["type"].as_str(), Some("cnn"), "{}", policy["class"]);
    let v = ok_json(&["eval", "--run", r, "--episodes", "1", "--json"]);
    assert_eq!(v["episodes"].as_u64(), Some(1), "{v}");
    write("[1, 32, 32]");
    let bad = dir.path().join("bad");
    let a = args(cfg.to_str().unwrap(), bad.to_str().unwrap());
    let e = err_text(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(e.contains("[1, 32, 32]") && e.contains("1024"), "{e}");
}
