//! End-to-end tests of `mimic train sarsa|q-learning|expected-sarsa`, `mimic predict` and
//! `mimic eval` on value-based runs.

use std::path::Path;
use crate::common;
use common::{mimic, ok_json};

fn err_text(args: &[&str]) -> String {
    let out = mimic(args);
    assert!(!out.status.success(), "mimic {args:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn path_of(v: &serde_json::Value) -> Vec<u64> {
    v["path"].as_array().expect("a path for a tabular env").iter().map(|x| x.as_u64().unwrap()).collect()
}

#[test]
fn cliff_walking_sarsa_takes_the_safe_path_and_q_learning_the_cliff_edge() {
    // Sutton & Barto (2018) Example 6.6 / Figure 6.4 through the CLI: α = 0.5, ε = 0.1, γ = 1
    // (the cliff-walking preset), 500 episodes, seed 0. Q-learning's greedy path runs along the
    // cliff (row 2, states 24..=35: optimal, −13); Sarsa's keeps away from it (through rows 0-1,
    // longer, better online return). Measured with seed 0: Sarsa −17 through row 0, Q-learning −13;
    // last-100 online returns about −25 (Sarsa) and −40 (Q-learning).
    let dir = tempfile::tempdir().unwrap();
    let mut out = Vec::new();
    for algo in ["sarsa", "q-learning"] {
        let run = dir.path().join(algo);
        let args = ["train", algo, "--env", "CliffWalking-v0", "--approx", "tabular", "--episodes", "500"];
        let mut args = args.to_vec();
        args.extend(["--seed", "0", "--out", s(&run), "--json"]);
        out.push(ok_json(&args));
        for f in ["run.toml", "config.toml", "metrics.csv", "weights.safetensors", "curve.png", "curve.svg"] {
            assert!(run.join(f).is_file(), "{algo}: {f} missing");
        }
    }
    let (sarsa, q) = (&out[0], &out[1]);
    let (ps, pq) = (path_of(sarsa), path_of(q));
    // Both start at S (36) and end in the goal (47).
    for p in [&ps, &pq] {
        assert_eq!((p[0], *p.last().unwrap()), (36, 47), "{p:?}");
    }
    let row = |st: u64| st / 12;
    assert!(pq[1..pq.len() - 1].iter().all(|&st| row(st) == 2), "Q-learning path {pq:?}");
    assert_eq!(q["final_greedy_return"], -13.0);
    // Sarsa's path leaves row 2 at once (24, above S) and comes back only above the goal (35).
    assert!(
        ps.iter().all(|st| !(25..=34).contains(st)),
        "Sarsa path runs along the cliff: {ps:?}\n{}",
        sarsa["path_map"]
    );
    let gs = sarsa["final_greedy_return"].as_f64().unwrap();
    assert!((-19.0..-13.0).contains(&gs), "Sarsa greedy return {gs}");
    // Sarsa's online returns are better (S&B Figure 6.4).
    let (os, oq) =
        (sarsa["mean_return_last_100"].as_f64().unwrap(), q["mean_return_last_100"].as_f64().unwrap());
    assert!(os > oq, "online returns: Sarsa {os}, Q-learning {oq}");
    // The maps are drawn: the Q-learning path fills row 2 with arrows.
    let map = q["path_map"].as_str().unwrap();
    assert_eq!(map.lines().nth(2).unwrap(), "→→→→→→→→→→→↓", "{map}");
    assert_eq!(map.lines().nth(3).unwrap(), "↑CCCCCCCCCCG", "{map}");

    // eval loads the weights and replays the same greedy policy.
    let e = ok_json(&["eval", "--run", s(&dir.path().join("q-learning")), "--episodes", "5", "--json"]);
    assert_eq!(e["mean_return"], -13.0);
    assert_eq!(e["terminated"], 5);
    let e =
        ok_json(&["eval", "--run", s(&dir.path().join("sarsa")), "--episodes", "3", "--seed", "7", "--json"]);
    assert_eq!(e["mean_return"].as_f64().unwrap(), gs);
    assert_eq!(e["algo"], "sarsa");
}

#[test]
fn run_folder_contents_and_same_seed_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let base = ["train", "expected-sarsa", "--env", "FrozenLake-v1", "--episodes", "50", "--seed", "3"];
    for run in [&a, &b] {
        let mut args = base.to_vec();
        args.extend([
            "--set",
            "gamma=0.95",
            "--set",
            "epsilon=linear:1.0:0.1:500",
            "--out",
            s(run),
            "--json",
        ]);
        let v = ok_json(&args);
        assert_eq!(v["episodes"], 50);
        assert_eq!(v["seed"], 3);
    }
    let metrics = std::fs::read_to_string(a.join("metrics.csv")).unwrap();
    assert_eq!(metrics, std::fs::read_to_string(b.join("metrics.csv")).unwrap(), "same seed, same run");
    assert_eq!(
        std::fs::read(a.join("weights.safetensors")).unwrap(),
        std::fs::read(b.join("weights.safetensors")).unwrap()
    );
    let lines: Vec<&str> = metrics.lines().collect();
    assert_eq!(lines[0], "episode,return,length,terminated,epsilon,alpha");
    assert_eq!(lines.len(), 51);
    assert!(lines[1].starts_with("0,"), "{}", lines[1]);
    // config.toml is the resolved ControlConfig: the flags and --set values are in it.
    let cfg: toml::Table = toml::from_str(&std::fs::read_to_string(a.join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg["episodes"].as_integer(), Some(50));
    assert_eq!(cfg["gamma"].as_float(), Some(0.95));
    assert_eq!(cfg["epsilon"]["kind"].as_str(), Some("linear"));
    let info: toml::Table = toml::from_str(&std::fs::read_to_string(a.join("run.toml")).unwrap()).unwrap();
    assert_eq!(info["algo"].as_str(), Some("expected-sarsa"));
    assert_eq!(info["env"].as_str(), Some("FrozenLake-v1"));
    // config.toml as --config reproduces the run.
    let c = dir.path().join("c");
    ok_json(&[
        "train",
        "expected-sarsa",
        "--env",
        "FrozenLake-v1",
        "--config",
        s(&a.join("config.toml")),
        "--out",
        s(&c),
        "--json",
    ]);
    assert_eq!(std::fs::read_to_string(c.join("metrics.csv")).unwrap(), metrics);
    // A non-empty run folder is not replaced without --force.
    let mut again = base.to_vec();
    again.extend(["--out", s(&a)]);
    let e = err_text(&again);
    assert!(e.contains("already exists") && e.contains("--force"), "{e}");
    again.push("--force");
    assert!(mimic(&again).status.success());
}

#[test]
fn tile_coded_sarsa_on_mountain_car_trains_saves_and_evaluates() {
    // A short run: the weights (T · (k+1)^2 · 3 = 8 · 81 · 3 numbers) go through the
    // safetensors file and back; the greedy policy of episode 0 replays as in training.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("mc");
    let v = ok_json(&[
        "train",
        "sarsa",
        "--env",
        "MountainCar-v0",
        "--approx",
        "tiles:8x8x8",
        "--episodes",
        "20",
        "--out",
        s(&run),
        "--json",
    ]);
    assert_eq!(v["q"], "linear(tiles:8x8x8, 3 actions)");
    assert!(v["path"].is_null() && v["policy_map"].is_null());
    assert_eq!(v["steps"].as_u64().unwrap(), 20 * 200, "the first 20 episodes all time out");
    let cfg: toml::Table =
        toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg["alpha"]["value"].as_float(), Some(0.5 / 8.0), "the mountain-car-tiles preset");
    // The final greedy episode is the run's first report episode, what eval runs by default.
    let e = ok_json(&["eval", "--run", s(&run), "--episodes", "1", "--json"]);
    assert_eq!(e["mean_return"], v["final_greedy_return"]);
    assert_eq!(e["approx"], "tiles:8x8x8");
    // Fourier features on CartPole need bounds for the unbounded velocities.
    let e = err_text(&[
        "train",
        "q-learning",
        "--env",
        "CartPole-v1",
        "--approx",
        "fourier:3",
        "--out",
        s(&dir.path().join("cp")),
    ]);
    assert!(e.contains("bound") && e.contains("--bounds"), "{e}");
    let v = ok_json(&[
        "train",
        "q-learning",
        "--env",
        "CartPole-v1",
        "--approx",
        "fourier:2",
        "--bounds",
        "_,-3:3,_,-3.5:3.5",
        "--episodes",
        "5",
        "--set",
        "alpha=const:0.001",
        "--out",
        s(&dir.path().join("cp")),
        "--json",
    ]);
    assert_eq!(v["episodes"], 5);
    let e = ok_json(&["eval", "--run", s(&dir.path().join("cp")), "--episodes", "2", "--json"]);
    assert_eq!(e["episodes"], 2);
}

#[test]
fn bad_input_is_a_clear_error_and_creates_no_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = s(&out);
    let train = |algo: &str, env: &str, approx: &str| {
        err_text(&["train", algo, "--env", env, "--approx", approx, "--episodes", "3", "--out", o])
    };
    // An approximator that cannot apply: why, and what would work.
    let e = train("sarsa", "CliffWalking-v0", "tiles:8x8x8");
    assert!(
        e.contains("cannot be used with observation space Discrete(48)") && e.contains("use tabular"),
        "{e}"
    );
    let e = train("sarsa", "MountainCar-v0", "tabular");
    assert!(e.contains("tabular needs a Discrete observation space") && e.contains("tiles:"), "{e}");
    let e = train("q-learning", "MountainCar-v0", "tiles:8x8x8x8");
    assert!(e.contains("3 tile counts") && e.contains("2-dimensional"), "{e}");
    let e = train("q-learning", "MountainCarContinuous-v0", "tiles:8x8x8");
    assert!(e.contains("Discrete action space") && e.contains("MountainCar-v0"), "{e}");
    // Malformed specs name the expected form.
    let e = train("sarsa", "MountainCar-v0", "fourier:x");
    assert!(e.contains("bad approximator spec 'fourier:x'") && e.contains("fourier:ORDER"), "{e}");
    let e = train("sarsa", "MountainCar-v0", "tiles:8");
    assert!(e.contains("tiles:TILINGSxK1x...xKd"), "{e}");
    let e = train("sarsa", "MountainCar-v0", "linear");
    assert!(e.contains("unknown approximator 'linear'") && e.contains("tabular, tiles:"), "{e}");
    let e = err_text(&[
        "train",
        "sarsa",
        "--env",
        "MountainCar-v0",
        "--approx",
        "rbf:4",
        "--bounds",
        "0:1,x",
        "--out",
        o,
    ]);
    assert!(e.contains("'x'") && e.contains("LOW:HIGH"), "{e}");
    // Config keys.
    let e = err_text(&["train", "sarsa", "--env", "CliffWalking-v0", "--set", "epsilom=0.2", "--out", o]);
    assert!(e.contains("'epsilom'") && e.contains("episodes, gamma, alpha, epsilon, clock, seed"), "{e}");
    let e = err_text(&[
        "train",
        "sarsa",
        "--env",
        "CliffWalking-v0",
        "--set",
        "gamma=2",
        "--episodes",
        "1",
        "--out",
        o,
    ]);
    assert!(e.contains("gamma = 2"), "{e}");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "alpha = 0.1\nlearning_rate = 3\n").unwrap();
    let e = err_text(&["train", "sarsa", "--env", "CliffWalking-v0", "--config", s(&bad), "--out", o]);
    assert!(e.contains("'learning_rate'") && e.contains("bad.toml"), "{e}");
    let e = err_text(&["train", "sarsa", "--env", "CliffWalking-v0", "--preset", "fast", "--out", o]);
    assert!(e.contains("unknown preset 'fast'") && e.contains("cliff-walking"), "{e}");
    assert!(!out.exists(), "bad input must not create the run folder");
    // predict: the same messages.
    let e = err_text(&["predict", "td", "--env", "FrozenLake-v1", "--approx", "poly:2"]);
    assert!(e.contains("use tabular for Discrete spaces"), "{e}");
    let e = err_text(&[
        "predict",
        "mc",
        "--env",
        "MountainCar-v0",
        "--policy",
        "heuristic",
        "--approx",
        "tiles:4x4x4",
    ]);
    assert!(e.contains("give an alpha schedule"), "{e}");
    let e = err_text(&[
        "predict",
        "td",
        "--env",
        "MountainCar-v0",
        "--policy",
        "optimal",
        "--approx",
        "tiles:4x4x4",
    ]);
    assert!(e.contains("needs a tabular environment"), "{e}");
    // eval: a run kind it does not know, a run without its weights, and a folder that is not a run.
    let run = dir.path().join("dqn");
    std::fs::create_dir(&run).unwrap();
    std::fs::write(
        run.join("run.toml"),
        "algo = \"dqn\"\nenv = \"CartPole-v1\"\nseed = 0\nmimic_version = \"0.1.0\"\ncommand = \"x\"\n",
    )
    .unwrap();
    let e = err_text(&["eval", "--run", s(&run)]);
    assert!(e.contains("model.safetensors"), "{e}");
    std::fs::write(
        run.join("run.toml"),
        "algo = \"ppo\"\nenv = \"CartPole-v1\"\nseed = 0\nmimic_version = \"0.1.0\"\ncommand = \"x\"\n",
    )
    .unwrap();
    let e = err_text(&["eval", "--run", s(&run)]);
    assert!(e.contains("'ppo'") && e.contains("sarsa, q-learning, expected-sarsa"), "{e}");
    let e = err_text(&["eval", "--run", s(&dir.path().join("nothing"))]);
    assert!(e.contains("does not exist"), "{e}");
}

#[test]
fn predict_matches_policy_evaluation_on_tabular_envs() {
    // Known answer: first-visit MC of the deterministic optimal policy on CliffWalking (γ = 1)
    // sees the exact returns, so V = V^π = −13, −12, ..., −1 along the path, error 0.
    let v = ok_json(&[
        "predict",
        "mc",
        "--env",
        "CliffWalking-v0",
        "--policy",
        "optimal",
        "--episodes",
        "3",
        "--json",
    ]);
    assert_eq!(v["max_abs_error"], 0.0);
    assert_eq!(v["states_compared"], 13);
    assert_eq!((v["v_start"].as_f64(), v["v_pi_start"].as_f64()), (Some(-13.0), Some(-13.0)));
    // Learning test, seed 0: the uniform random policy on slippery FrozenLake at γ = 0.9, 20000
    // episodes. Measured max errors 0.0064 (TD with α decaying), 0.0310 (LSTD), 0.0357 (MC sample
    // averages), docs/value-based.md; V^π is at most about 0.39, and an untrained v̂ = 0 is off by
    // about that much.
    for (method, sets) in [
        ("td", vec!["alpha=linear:0.05:0.0005:16000", "clock=episodes"]),
        ("lstd", vec!["ridge=1e-3"]),
        ("mc", vec![]),
    ] {
        let mut args =
            vec!["predict", method, "--env", "FrozenLake-v1", "--episodes", "20000", "--set", "gamma=0.9"];
        for s in &sets {
            args.extend(["--set", s]);
        }
        args.push("--json");
        let v = ok_json(&args);
        let err = v["max_abs_error"].as_f64().unwrap();
        assert!(err < 0.04, "{method}: max |V − V^π| = {err}");
        assert_eq!(v["states_compared"], 11, "{method}");
        assert_eq!(v["v"].as_array().unwrap().len(), 16);
    }
    // Box envs have no exact answer: v̂ of the first observation is reported.
    let v = ok_json(&[
        "predict",
        "lstd",
        "--env",
        "MountainCar-v0",
        "--policy",
        "heuristic",
        "--approx",
        "tiles:4x4x4",
        "--episodes",
        "20",
        "--set",
        "ridge=1",
        "--json",
    ]);
    assert!(v["max_abs_error"].is_null());
    let (vs, ret) = (v["v_start"].as_f64().unwrap(), v["mean_return"].as_f64().unwrap());
    assert!(vs < -50.0 && ret < -50.0, "v̂ {vs}, mean return {ret}");
}

#[test]
fn predict_lstd_with_the_defaults_works_on_every_tabular_env() {
    // Issue 10 §2.10: with ridge 0 by default these three failed ("the LSTD matrix A is
    // singular": terminal and unvisited states have zero rows). The default ridge 1e-3 solves
    // them; `--set ridge=0` still gives the clear error.
    for env in ["FrozenLake-v1", "CliffWalking-v0", "GridWorld-v0"] {
        let v = ok_json(&["predict", "lstd", "--env", env, "--json"]);
        assert!(v["max_abs_error"].as_f64().is_some_and(f64::is_finite), "{env}: {v}");
        let e = err_text(&["predict", "lstd", "--env", env, "--set", "ridge=0"]);
        assert!(e.contains("singular"), "{env}: {e}");
    }
}
