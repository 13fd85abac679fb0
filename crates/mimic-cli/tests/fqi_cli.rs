//! End-to-end test of `mimic train fqi --approx extra-trees|forest|knn:K|kernel|mlp --dataset FILE`
//! on CarOnHill-v0: train from a Parquet file of random transitions, evaluate greedily, reload the
//! saved Q-function with `mimic eval` and `policy:RUN`.

use crate::common;
use common::{mimic, ok_json};

#[test]
fn every_fqi_regressor_trains_from_a_dataset_file_and_reloads() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("coh.parquet");
    let d = data.to_str().unwrap();
    // 150 episodes of the random policy from random initial states (seed 0): about 2,400
    // transitions, and a mean return of about −0.6 (most random episodes fall off the left).
    let r = ok_json(&[
        "rollout",
        "--env",
        "CarOnHill-v0",
        "--policy",
        "random",
        "--episodes",
        "150",
        "--out",
        d,
        "--json",
    ]);
    let random = r["mean_return"].as_f64().unwrap();
    assert!(random < -0.3, "random policy {random}");
    for approx in ["extra-trees", "forest", "knn:5", "kernel:0.1", "mlp"] {
        let out = dir.path().join(approx.replace(':', "-"));
        let o = out.to_str().unwrap();
        let mut args = vec!["train", "fqi", "--env", "CarOnHill-v0", "--dataset", d, "--approx", approx];
        // 20 iterations at the paper's γ; 10 trees keep the test in seconds.
        args.extend(["--set", "iterations=20", "--set", "gamma=0.95", "--set", "extra_trees.n_trees=10"]);
        args.extend(["--set", "forest.n_trees=10", "--eval-episodes", "50", "--out", o, "--json"]);
        let t = ok_json(&args);
        let learned = t["mean_return"].as_f64().unwrap();
        // Seed 0: every regressor's greedy policy reaches the top from most random starts
        // (measured 0.68–0.76 with 6,440 transitions); 0.2 is far above the random policy's −0.6.
        assert!(learned > 0.2, "{approx}: greedy return {learned} (random {random})");
        let file = if approx == "mlp" { "model.safetensors" } else { "fitted_q.safetensors" };
        assert!(out.join(file).is_file(), "{approx}: no {file}");
        // Reloaded by `mimic eval` (one loader for every run kind) and as `policy:RUN`.
        let e = ok_json(&["eval", "--run", o, "--episodes", "20", "--json"]);
        assert!(e["mean_return"].as_f64().unwrap() > 0.0, "{approx}: eval {e}");
        let p = format!("policy:{o}");
        let r = ok_json(&[
            "rollout",
            "--env",
            "CarOnHill-v0",
            "--policy",
            &p,
            "--episodes",
            "20",
            "--seed",
            "7",
            "--json",
        ]);
        assert!(r["mean_return"].as_f64().unwrap() > 0.0, "{approx}: rollout {r}");
    }
    // A bad --approx is a clear error before anything is written.
    let bad = dir.path().join("bad");
    let out = mimic(&[
        "train",
        "fqi",
        "--env",
        "CarOnHill-v0",
        "--dataset",
        d,
        "--approx",
        "knn:0",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("K must be an integer in 1..=64"));
    assert!(!bad.exists());
}
