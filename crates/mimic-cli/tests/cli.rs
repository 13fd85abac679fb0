//! End-to-end tests of the `mimic` binary: what a user types, what they get back.

use std::path::Path;
use std::process::{Command, Output};

fn mimic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mimic")).args(args).output().expect("run mimic")
}

fn ok_json(args: &[&str]) -> serde_json::Value {
    let out = mimic(args);
    assert!(out.status.success(), "mimic {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("mimic {args:?} did not print one JSON object ({e}): {}", String::from_utf8_lossy(&out.stdout))
    })
}

fn err_text(args: &[&str]) -> String {
    let out = mimic(args);
    assert!(!out.status.success(), "mimic {args:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn envs_lists_every_registered_id_with_spaces_and_horizons() {
    let v = ok_json(&["envs", "--json"]);
    let envs = v["envs"].as_array().unwrap();
    let cp = envs.iter().find(|e| e["id"] == "CartPole-v1").expect("CartPole-v1 listed");
    assert_eq!(cp["max_episode_steps"], 500);
    assert_eq!(cp["action_space"], "Discrete(2)");
    assert!(envs.iter().any(|e| e["id"] == "FrozenLake-v1" && e["tabular"] == true));
}

#[test]
fn heuristic_cartpole_reaches_500_on_every_episode() {
    let v =
        ok_json(&["rollout", "--env", "CartPole-v1", "--policy", "heuristic", "--episodes", "20", "--json"]);
    assert_eq!(v["mean_return"], 500.0);
    assert_eq!(v["std_return"], 0.0);
    assert_eq!(v["episodes"], 20);
    assert_eq!(v["mean_length"], 500.0);
}

#[test]
fn solve_frozen_lake_gives_the_known_optimal_values() {
    // 0.5420 at γ = 0.99 and 14/17 undiscounted: the known optimum of FrozenLake 4x4 slippery.
    let v = ok_json(&["solve", "--env", "FrozenLake-v1", "--gamma", "0.99", "--json"]);
    assert!((v["v_start"].as_f64().unwrap() - 0.5420).abs() < 5e-5, "{v}");
    let v = ok_json(&["solve", "--env", "FrozenLake-v1", "--gamma", "1", "--method", "pi", "--json"]);
    assert!((v["v_start"].as_f64().unwrap() - 14.0 / 17.0).abs() < 1e-6, "{v}");
    assert_eq!(v["policy"].as_array().unwrap().len(), 16);
}

#[test]
fn bad_input_is_a_clear_error() {
    let e = err_text(&["rollout", "--env", "CartPole-v0"]);
    assert!(e.contains("unknown environment id 'CartPole-v0'") && e.contains("CartPole-v1"), "{e}");
    let e = err_text(&["solve", "--env", "CartPole-v1"]);
    assert!(e.contains("not a tabular environment"), "{e}");
    let e = err_text(&["inspect", "/nonexistent/file.parquet"]);
    assert!(e.contains("/nonexistent/file.parquet"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.parquet");
    std::fs::write(&junk, b"this is not parquet").unwrap();
    let e = err_text(&["inspect", junk.to_str().unwrap()]);
    assert!(e.contains("junk.parquet") && e.contains("not a Parquet file"), "{e}");
    let acts = dir.path().join("a.json");
    std::fs::write(&acts, b"[0, 1, 2]").unwrap();
    let e =
        err_text(&["rollout", "--env", "CartPole-v1", "--policy", &format!("actions:{}", acts.display())]);
    assert!(e.contains("action 2") && e.contains("a.json"), "{e}");
    let e = err_text(&["rollout", "--env", "FrozenLake-v1", "--policy", "heuristic"]);
    assert!(e.contains("no heuristic"), "{e}");
}

#[test]
fn existing_output_is_never_overwritten_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.parquet");
    let o = out.to_str().unwrap();
    let args = ["rollout", "--env", "MountainCar-v0", "--episodes", "2", "--out", o, "--json"];
    ok_json(&args);
    let before = std::fs::read(&out).unwrap();
    let e = err_text(&args);
    assert!(e.contains("already exists") && e.contains("--force"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), before);
    let mut forced = args.to_vec();
    forced.push("--force");
    ok_json(&forced);
    let v = ok_json(&["inspect", o, "--json"]);
    assert_eq!(v["episodes"], 2);
    assert_eq!(v["env_id"], "MountainCar-v0");
}

/// `mimic rollout --policy actions:a.json --seed S --out t.parquet` reproduces Gymnasium's
/// trajectory for the same seed and actions (fixtures made by scripts/gen_gym_fixtures.py from
/// Gymnasium 1.4.0 itself), read back from the Parquet file, for all five classic envs.
#[test]
fn actions_replay_reproduces_gymnasium_through_the_parquet_file() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mimic/tests/fixtures/gymnasium");
    let dir = tempfile::tempdir().unwrap();
    for id in ["CartPole-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Acrobot-v1", "Pendulum-v1"] {
        let fx: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(fixtures.join(format!("{id}.json"))).unwrap())
                .unwrap();
        let run = &fx["runs"][0];
        let seed = run["seed"].as_u64().unwrap().to_string();
        let acts = dir.path().join(format!("{id}.json"));
        std::fs::write(&acts, serde_json::to_vec(&run["actions"]).unwrap()).unwrap();
        let out = dir.path().join(format!("{id}.parquet"));
        let policy = format!("actions:{}", acts.display());
        ok_json(&[
            "rollout",
            "--env",
            id,
            "--policy",
            &policy,
            "--seed",
            &seed,
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);

        let ds = mimic::data::read_dataset(&out).unwrap();
        let resets = run["resets"].as_array().unwrap();
        assert_eq!(ds.trajectories().len(), resets.len(), "{id}: one trajectory per reset");
        let (mut step_obs, mut rewards, mut ends) = (Vec::new(), Vec::new(), Vec::new());
        for (traj, reset) in ds.trajectories().iter().zip(resets) {
            let first: Vec<f64> = traj.obs(0).iter().map(|&x| x as f64).collect();
            let want: Vec<f64> =
                reset["obs"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert_close(&first, &want, &format!("{id}: reset obs"));
            for t in 0..traj.len() {
                step_obs.push(traj.obs(t + 1).iter().map(|&x| x as f64).collect::<Vec<f64>>());
                rewards.push(traj.rewards()[t]);
                let last = t + 1 == traj.len();
                ends.push((last && traj.terminated(), last && traj.truncated()));
            }
        }
        let want_obs = run["obs"].as_array().unwrap();
        assert_eq!(step_obs.len(), want_obs.len(), "{id}: steps");
        for (k, (got, want)) in step_obs.iter().zip(want_obs).enumerate() {
            let want: Vec<f64> = want.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert_close(got, &want, &format!("{id}: obs at step {k}"));
            assert!(
                (rewards[k] - run["rewards"][k].as_f64().unwrap()).abs() < 1e-6,
                "{id}: reward at step {k}"
            );
            let flags = (run["terminated"][k].as_bool().unwrap(), run["truncated"][k].as_bool().unwrap());
            assert_eq!(ends[k], flags, "{id}: flags at step {k}");
        }
    }
}

fn assert_close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() <= 1e-6, "{what}: {got:?} vs {want:?}");
    }
}

#[test]
fn dqn_trains_saves_and_evaluates_a_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dqn");
    let o = out.to_str().unwrap();
    let v = ok_json(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--preset",
        "zoo",
        "--seed",
        "0",
        "--steps",
        "1500",
        "--checkpoint-every",
        "500",
        "--eval-episodes",
        "2",
        "--set",
        "eval_freq=500",
        "--set",
        "n_eval_episodes=2",
        "--out",
        o,
        "--json",
    ]);
    assert_eq!(v["timesteps"], 1536, "{v}"); // the last rollout of train_freq = 256 steps completes, as in SB3
    for f in [
        "run.toml",
        "config.toml",
        "metrics.csv",
        "eval.csv",
        "checkpoint.safetensors",
        "model.safetensors",
        "best.safetensors",
        "curve.png",
        "curve.svg",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // Periodic evaluations at 500, 1000 and 1500 steps; the best one's step is one of them.
    let step = v["best"]["timestep"].as_u64().unwrap();
    assert!([500, 1000, 1500].contains(&step), "{v}");
    // A 1,500-step run is a plumbing test: its greedy return is no learning claim (that is
    // `dqn_zoo_preset_balances_cartpole` in crates/mimic/tests/learning.rs, ≥ 475), and CartPole
    // cannot end before step 8, so the old "≥ 8" could not fail. What can: `eval` is a pure
    // function of the saved model and the seeds, so two evaluations agree exactly.
    let e = ok_json(&["eval", "--run", o, "--episodes", "2", "--json"]);
    let again = ok_json(&["eval", "--run", o, "--episodes", "2", "--json"]);
    assert!(e["mean_return"].as_f64().is_some_and(f64::is_finite), "{e}");
    assert_eq!(e["mean_return"], again["mean_return"], "{e} vs {again}");
    let b = ok_json(&["eval", "--run", o, "--model", "best", "--episodes", "2", "--json"]);
    assert_eq!(
        b["mean_return"], v["best"]["mean_return"],
        "the final report evaluates best.safetensors on the eval seeds"
    );
    // Resuming a finished run changes nothing and reports the same greedy return.
    let r = ok_json(&["train", "--resume", o, "--json"]);
    assert_eq!(r["timesteps"], 1536);
    let err =
        err_text(&["train", "dqn", "--env", "Pendulum-v1", "--out", dir.path().join("p").to_str().unwrap()]);
    assert!(err.contains("Discrete action space"), "{err}");
    let err = err_text(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--set",
        "lr=3",
        "--out",
        dir.path().join("q").to_str().unwrap(),
    ]);
    assert!(err.contains("unknown config key 'lr'") && err.contains("learning_rate"), "{err}");
}

#[test]
fn bc_and_dagger_runs_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos.parquet");
    let d = demos.to_str().unwrap();
    let c = ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--episodes",
        "2",
        "--out",
        d,
        "--json",
    ]);
    assert_eq!(c["mean_return"], 500.0);
    let bc = dir.path().join("bc");
    let v = ok_json(&[
        "bc",
        "--env",
        "CartPole-v1",
        "--demos",
        d,
        "--preset",
        "linear",
        "--eval-episodes",
        "3",
        "--out",
        bc.to_str().unwrap(),
        "--json",
    ]);
    assert!(v["mean_return"].as_f64().unwrap() > 400.0, "{v}");
    let e = ok_json(&["eval", "--run", bc.to_str().unwrap(), "--episodes", "2", "--demos", d, "--json"]);
    assert!(
        e["mean_log_likelihood"].as_f64().unwrap() < 0.0 && e["disagreement"].as_f64().unwrap() < 0.1,
        "{e}"
    );
    let dg = dir.path().join("dagger");
    let g = dg.to_str().unwrap();
    let v = ok_json(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--rounds",
        "2",
        "--max-labels",
        "1200",
        "--out",
        g,
        "--json",
    ]);
    assert_eq!(v["rounds"], 2, "{v}");
    // The per-round return is measured on selection episodes, and its column says so.
    let metrics = std::fs::read_to_string(dg.join("metrics.csv")).unwrap();
    let header = metrics.lines().next().unwrap();
    assert!(header.split(',').any(|c| c == "select_return"), "{header}");
    assert!(!header.split(',').any(|c| c == "eval_return"), "{header}");
    // Demonstrations for another env are a clear error.
    let err = err_text(&[
        "bc",
        "--env",
        "MountainCar-v0",
        "--demos",
        d,
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(err.contains("demos.parquet"), "{err}");
    let err = err_text(&[
        "dagger",
        "--env",
        "Pendulum-v1",
        "--expert",
        "search",
        "--out",
        dir.path().join("y").to_str().unwrap(),
    ]);
    assert!(err.to_lowercase().contains("search"), "{err}");
}

/// The lecture's claims from the command line, at default settings (each runs in well under a
/// second): BC's gap exponent near 2 and DAgger's near 1 on Tightrope-v0, FTRL/OGD under their
/// regret bounds, and the output files.
#[test]
fn experiments_write_their_results_and_show_the_claims() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ce");
    let v = ok_json(&["experiment", "compounding-error", "--out", out.to_str().unwrap(), "--json"]);
    // Measured 1.923 and 1.000 (docs/experiments.md §2); a learner with linear growth has 1 and
    // one with quadratic growth 2, so BC > 1.85 and DAgger within 0.05 of 1 separate them.
    assert!(v["bc_exponent"].as_f64().unwrap() > 1.85, "{v}");
    assert!((v["dagger_exponent"].as_f64().unwrap() - 1.0).abs() < 0.05, "{v}");
    assert_eq!(v["identical_across_seeds"], true, "{v}");
    for f in ["results.md", "results.csv"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("mimic experiment compounding-error"), "results.md names its command");
    let v =
        ok_json(&["experiment", "ftrl-regret", "--out", dir.path().join("fr").to_str().unwrap(), "--json"]);
    assert_eq!(v["all_below_bound"], true, "{v}");
    // An existing non-empty folder is refused without --force.
    let e = err_text(&["experiment", "compounding-error", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--force"), "{e}");
}

/// `--expert policy:RUN` with value-based runs: a short DQN run's greedy Q-network labels the
/// demonstrations and DAgger's queries; an FQI run's does the same.
#[test]
fn a_dqn_run_is_an_expert_for_collect_and_dagger() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("dqn");
    let r = run.to_str().unwrap();
    ok_json(&[
        "train",
        "dqn",
        "--env",
        "CartPole-v1",
        "--seed",
        "1",
        "--steps",
        "300",
        "--eval-episodes",
        "1",
        "--out",
        r,
        "--json",
    ]);
    let expert = format!("policy:{r}");
    let demos = dir.path().join("demos.parquet");
    let c = ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        &expert,
        "--episodes",
        "1",
        "--seed",
        "5",
        "--out",
        demos.to_str().unwrap(),
        "--json",
    ]);
    assert!(c["expert"].as_str().unwrap().contains("model.safetensors"), "{c}");
    // The expert acts greedily in Q: one episode from the same reset seed returns what `mimic eval`
    // (greedy evaluation of the run) reports.
    let e = ok_json(&["eval", "--run", r, "--episodes", "1", "--seed", "5", "--json"]);
    assert_eq!(c["mean_return"], e["mean_return"], "collect {c} vs eval {e}");
    let dg = dir.path().join("dagger");
    let v = ok_json(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        &expert,
        "--rounds",
        "2",
        "--max-labels",
        "1200",
        "--out",
        dg.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(v["rounds"], 2, "{v}");
    assert!(v["expert"].as_str().unwrap().contains("dqn"), "{v}");
    // An FQI run (its Q-network file is the same kind) works the same way.
    let fqi = dir.path().join("fqi");
    let f = fqi.to_str().unwrap();
    ok_json(&[
        "train",
        "fqi",
        "--env",
        "CartPole-v1",
        "--steps",
        "300",
        "--set",
        "iterations=3",
        "--eval-episodes",
        "1",
        "--out",
        f,
        "--json",
    ]);
    let c = ok_json(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        &format!("policy:{f}"),
        "--episodes",
        "1",
        "--seed",
        "5",
        "--out",
        dir.path().join("fqi.parquet").to_str().unwrap(),
        "--json",
    ]);
    let e = ok_json(&["eval", "--run", f, "--episodes", "1", "--seed", "5", "--json"]);
    assert!(c["expert"].as_str().unwrap().contains("fqi"), "{c}");
    assert_eq!(c["mean_return"], e["mean_return"], "collect {c} vs eval {e}");
    // The run is for CartPole-v1: another env is a clear error naming both.
    let err = err_text(&[
        "collect",
        "--env",
        "Acrobot-v1",
        "--expert",
        &expert,
        "--out",
        dir.path().join("x.parquet").to_str().unwrap(),
    ]);
    assert!(err.contains("CartPole-v1") && err.contains("Acrobot-v1"), "{err}");
    // A folder without a policy or Q-network names the files looked for.
    let err = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        &format!("policy:{}", dir.path().display()),
        "--out",
        dir.path().join("y.parquet").to_str().unwrap(),
    ]);
    assert!(err.contains("policy.json") && err.contains("model.safetensors"), "{err}");
}

/// `dagger-regret` on a continuous-observation env runs through the main DAgger trainer
/// (CartPole-v1, heuristic expert; 2 seeds of 4 rounds: well under a second): the files, the
/// --json keys, and DAgger's average regret below BC's at the last round (measured at these
/// settings: DAgger 0.46 nats, BC 1.45). The tabular path still answers for Tightrope-v0.
#[test]
fn dagger_regret_runs_through_the_main_trainer_on_cartpole() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dr");
    let o = out.to_str().unwrap();
    let v = ok_json(&[
        "experiment",
        "dagger-regret",
        "--env",
        "CartPole-v1",
        "--seeds",
        "2",
        "--rounds",
        "4",
        "--out",
        o,
        "--json",
    ]);
    assert_eq!(v["learner"], "dagger-trainer", "{v}");
    assert_eq!(
        (v["env"].as_str(), v["expert"].as_str(), v["rounds"].as_u64(), v["seeds"].as_u64()),
        (Some("CartPole-v1"), Some("heuristic"), Some(4), Some(2)),
        "{v}"
    );
    for key in [
        "dagger_avg_regret_01_final",
        "bc_avg_regret_01_final",
        "dagger_hindsight_loss_final",
        "dagger_mean_online_loss_final",
    ] {
        assert!(v[key].as_f64().is_some_and(f64::is_finite), "{key} missing: {v}");
    }
    let (d, b) = (v["dagger_avg_regret_final"].as_f64().unwrap(), v["bc_avg_regret_final"].as_f64().unwrap());
    assert!(d < b, "DAgger {d} BC {b}");
    assert!(
        v["dagger_hindsight_loss_final"].as_f64().unwrap()
            <= v["dagger_mean_online_loss_final"].as_f64().unwrap() + 0.02,
        "{v}"
    );
    let per_seed = v["dagger_avg_regret"].as_array().unwrap();
    assert!(per_seed.len() == 2 && per_seed.iter().all(|s| s.as_array().unwrap().len() == 4), "{v}");
    for f in [
        "results.md",
        "results.csv",
        "avg_regret.png",
        "avg_regret.svg",
        "avg_regret_01.png",
        "avg_regret_01.svg",
        "online_loss.png",
        "online_loss.svg",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("mimic experiment dagger-regret --env CartPole-v1"), "results.md names its command");
    assert!(md.contains("DaggerTrainer") && md.contains("| 4 |"), "{md}");
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "header and one row per round: {csv}");
    assert!(csv.lines().next().unwrap().contains("dagger_hindsight_loss_mean"), "{csv}");
    // Tightrope-v0 keeps the exact tabular learner.
    let v = ok_json(&[
        "experiment",
        "dagger-regret",
        "--seeds",
        "1",
        "--rounds",
        "3",
        "--out",
        dir.path().join("t").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!((v["learner"].as_str(), v["rounds"].as_u64()), (Some("tabular"), Some(3)), "{v}");
    let e = err_text(&[
        "experiment",
        "ftrl-regret",
        "--rounds",
        "3",
        "--out",
        dir.path().join("f").to_str().unwrap(),
    ]);
    assert!(e.contains("only for dagger-regret"), "{e}");
}

/// `--weaving` (part 4 of failure-modes, the heads on the race track with cones), `--hidden`,
/// `--conv` and `--labels-per-round` (racing) are refused for the other experiments, before any folder is made.
#[test]
fn weaving_and_hidden_belong_to_their_experiments() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w");
    let e = err_text(&["experiment", "ftrl-regret", "--weaving", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--weaving is only for failure-modes"), "{e}");
    assert!(!out.exists());
    // --hidden (the racing learner's layers) likewise, and widths of 0 are refused.
    let e = err_text(&["experiment", "ftrl-regret", "--hidden", "64,64", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--hidden is only for racing"), "{e}");
    let e = err_text(&["experiment", "racing", "--hidden", "64,0", "--out", out.to_str().unwrap()]);
    assert!(e.contains("at least 1"), "{e}");
    // --labels-per-round (racing's label budget) likewise.
    let e =
        err_text(&["experiment", "car-on-hill", "--labels-per-round", "500", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--labels-per-round is only for racing"), "{e}");
    let e = err_text(&["experiment", "racing", "--labels-per-round", "0", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--labels-per-round must be at least 1"), "{e}");
    // --conv (the camera CNN's layers): only with obs=camera, and in the documented form.
    let e = err_text(&["experiment", "racing", "--conv", "8x4s4", "--out", out.to_str().unwrap()]);
    assert!(e.contains("give --env-kwargs with obs=camera"), "{e}");
    let e = err_text(&[
        "experiment",
        "racing",
        "--env-kwargs",
        "obs=camera",
        "--conv",
        "8x4s4,16x0s2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("--conv layer \"16x0s2\""), "{e}");
    let e = err_text(&["experiment", "ftrl-regret", "--conv", "8x4s4", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--conv is only for racing"), "{e}");
    assert!(!out.exists());
}

/// Issue 28 item 13: messages that were wrong or missing.
#[test]
fn refusals_say_what_is_wrong_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    // Every experiment is listed in the help (3 of 7 were).
    for args in [vec!["--help"], vec!["experiment", "--help"]] {
        let out = mimic(&args);
        let text = String::from_utf8_lossy(&out.stdout);
        for name in [
            "distribution-shift",
            "compounding-error",
            "ftrl-regret",
            "dagger-regret",
            "car-on-hill",
            "failure-modes",
            "racing",
        ] {
            assert!(text.contains(name), "mimic {args:?} does not list {name}:\n{text}");
        }
    }
    // `collect --episodes 0` is refused (it wrote an empty dataset and printed NaN).
    let out = dir.path().join("none.parquet");
    let e = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--episodes",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("--episodes 0"), "{e}");
    assert!(!out.exists(), "a refused collect wrote {}", out.display());
    // Human flags with another expert are refused, not ignored; modes are spelled as typed.
    let e = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--pace",
        "fps",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("--pace fps") && e.contains("--expert human"), "{e}");
    let run = dir.path().join("run");
    let e = err_text(&[
        "dagger",
        "--env",
        "CartPole-v1",
        "--expert",
        "heuristic",
        "--human-mode",
        "takeover",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(e.contains("--human-mode takeover") && !e.contains("Takeover"), "{e}");
    assert!(!run.exists(), "a refused dagger left {}", run.display());
    let e = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "human",
        "--human-mode",
        "takeover",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("--human-mode takeover") && e.contains("drive"), "{e}");
    // A kernel bandwidth below f32's range is named as such, not "not positive".
    let e = err_text(&[
        "train",
        "fqi",
        "--env",
        "CartPole-v1",
        "--approx",
        "kernel:1e-300",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(e.contains("outside the range of f32"), "{e}");
    assert!(!run.exists());
    // A cmd: timeout above a day is refused with the limit (1e20 panicked).
    let e = err_text(&[
        "collect",
        "--env",
        "CartPole-v1",
        "--expert",
        "cmd[timeout=1e20]:cat",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("more than a day"), "{e}");
    // A racing learner too large for the stack, or `scale=` on a built-in track, is refused
    // before the run folder exists (issue 28 item 13, issue 26).
    let e = err_text(&["experiment", "racing", "--hidden", "100000000", "--out", run.to_str().unwrap()]);
    assert!(e.contains("at most 50,000,000 parameters"), "{e}");
    assert!(!run.exists(), "a refused racing experiment left {}", run.display());
    let e = err_text(&["experiment", "racing", "--env-kwargs", "scale=1e300", "--out", run.to_str().unwrap()]);
    assert!(e.contains("scale applies to a .csv track"), "{e}");
    assert!(!run.exists());
}

/// `--expert human` with stdout redirected: inside tmux (or any terminal) the message names the
/// redirection, not "run it in tmux" (issue 28 item 13); with no terminal at all it says to run
/// it in one. The test's own pipes are the redirection. An overflowing `--seed` is named.
#[test]
fn human_expert_messages_fit_where_the_user_is() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.parquet");
    let args = ["collect", "--env", "CartPole-v1", "--expert", "human", "--episodes", "1", "--out"];
    let run = |envs: &[(&str, &str)], clear: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_mimic"));
        c.args(args).arg(&out);
        for k in clear {
            c.env_remove(k);
        }
        for (k, v) in envs {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let inside = run(&[("TMUX", "/tmp/tmux-0/default,1,0"), ("TERM", "screen")], &[]);
    assert!(inside.contains("redirected") && !inside.contains("in tmux"), "{inside}");
    let nowhere = run(&[("TERM", "dumb")], &["TMUX"]);
    assert!(nowhere.contains("needs a terminal") && nowhere.contains("tmux"), "{nowhere}");
    assert!(!out.exists());
    let e = err_text(&["rollout", "--env", "CartPole-v1", "--seed", "99999999999999999999999"]);
    assert!(e.contains("--seed") && e.contains("too large"), "{e}");
    let e = err_text(&["dagger", "--env", "CartPole-v1", "--expert", "heuristic", "--seed", "18446744073709551615",
        "--out", dir.path().join("r").to_str().unwrap()]);
    assert!(e.contains("run seed 18446744073709551615 is too large") && e.contains("10^12"), "{e}");
}
