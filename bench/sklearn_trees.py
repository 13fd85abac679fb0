#!/usr/bin/env python3
"""scikit-learn's ExtraTreesRegressor against mimic's extra-trees on the same FQI data (issue 15).

What it does, one after the other in one script:
  1. ``trees_bench --write DIR`` (mimic's example) draws a car-on-the-hill batch as Ernst et al.
     (2005) do (uniform states and actions, 50,000 one-step transitions by default) and writes
     the inputs ``x.npy`` (rows x 3: position, speed, action index), the Bellman targets ``y.npy``
     of FQI iteration 10 (computed once by mimic, so both tools fit the same numbers), and
     ``next.npy`` (each next state once per action, 2 actions);
  2. for threads in (1, 2): mimic's fit and max_a Q prediction (``trees_bench --time DIR`` with
     ``RAYON_NUM_THREADS``), then scikit-learn's with ``n_jobs`` = threads;
  3. prints wall seconds (median of ``--repeats``), CPU seconds (mean, all threads: on a shared
     machine the load stretches wall time but hardly CPU time; with 2 threads the wall ratio is
     the one that counts, the CPU ratio says how much work each did), node counts, mean max_a Q
     and the ratios.

Settings, matched to mimic's ``ForestConfig::extra_trees`` (Ernst et al. 2005's FQI defaults):
  M = 50 trees (``n_estimators``), K = all 3 inputs (``max_features=None``), n_min = 2
  (``min_samples_split=2``, fully grown, ``min_samples_leaf=1``), no bootstrap, squared-error
  (variance-reduction) splits with thresholds uniform in the node's range. Inputs are float32 for
  both (scikit-learn's trees work in float32 internally).

Prediction is one FQI iteration's ``max_a Q(s', a)`` over the whole batch: ``predict`` on the
2 x rows stacked rows, then the max over the action axis.

Where ``bench/rust-peers`` is built, it also times the Rust crates issue 15 names on the same files
(one thread): smartcore 0.7's ``ExtraTreesRegressor`` and kiddo 5's k-d tree (5 nearest
neighbours of every next state, one tree per action), beside mimic's own k-d tree.

Run (the mimic example must be built first):
    cargo build --release --workspace --examples
    cargo build --release --manifest-path bench/rust-peers/Cargo.toml      # optional: smartcore, kiddo
    python3 -m venv ~/.cache/skvenv && ~/.cache/skvenv/bin/pip install scikit-learn numpy
    ~/.cache/skvenv/bin/python bench/sklearn_trees.py [--rows 50000] [--repeats 3] [--threads 1,2]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def exe_path():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(root, "target"))
    exe = os.environ.get("MIMIC_TREES_EXE", os.path.join(target, "release", "examples", "trees_bench"))
    if not os.path.exists(exe):
        sys.exit(f"{exe} not found: run `cargo build --release --workspace --examples` first")
    return exe


def run_mimic(exe, data, threads, repeats, trees):
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run([exe, "--time", data, "--repeats", str(repeats), "--trees", str(trees)],
                         check=True, capture_output=True, text=True, env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def peers_path():
    """bench/rust-peers (smartcore + kiddo), built with its own manifest; None if not built."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    target = os.environ.get("MIMIC_PEERS_TARGET", os.path.join(root, "bench", "rust-peers", "target"))
    exe = os.path.join(target, "release", "rust-peers")
    return exe if os.path.exists(exe) else None


def run_peers(exe, data, repeats, trees):
    out = subprocess.run([exe, data, "--repeats", str(repeats), "--trees", str(trees)],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def run_sklearn(data, threads, repeats, trees, seed):
    from sklearn.ensemble import ExtraTreesRegressor

    x = np.load(os.path.join(data, "x.npy"))
    y = np.load(os.path.join(data, "y.npy"))
    nxt = np.load(os.path.join(data, "next.npy"))
    fits, preds = [], []
    model = None
    c0 = time.process_time()
    for r in range(repeats):
        m = ExtraTreesRegressor(n_estimators=trees, max_features=None, min_samples_split=2,
                                min_samples_leaf=1, bootstrap=False, n_jobs=threads, random_state=seed + r)
        t0 = time.perf_counter()
        m.fit(x, y)
        fits.append(time.perf_counter() - t0)
        model = m
    fit_cpu = (time.process_time() - c0) / repeats
    c1 = time.process_time()
    for _ in range(5 * repeats):  # as trees_bench: 5x the repeats for the short prediction
        t0 = time.perf_counter()
        q = model.predict(nxt).reshape(-1, 2).max(axis=1)
        preds.append(time.perf_counter() - t0)
    predict_cpu = (time.process_time() - c1) / (5 * repeats)
    nodes = sum(e.tree_.node_count for e in model.estimators_)
    return dict(fit_s=statistics.median(fits), predict_s=statistics.median(preds), fit_cpu_s=fit_cpu,
                predict_cpu_s=predict_cpu, nodes=nodes, mean_max_q=float(q.mean()), threads=threads)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rows", type=int, default=50_000)
    p.add_argument("--iterations", type=int, default=10, help="FQI iteration whose targets are fitted")
    p.add_argument("--trees", type=int, default=50)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", default="1,2")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data", help="reuse this data folder (default: a fresh temporary one)")
    a = p.parse_args()

    import sklearn

    exe = exe_path()
    tmp = None
    data = a.data
    if data is None:
        tmp = tempfile.TemporaryDirectory(prefix="mimic-trees-")
        data = tmp.name
    if not os.path.exists(os.path.join(data, "x.npy")):
        subprocess.run([exe, "--write", data, "--rows", str(a.rows), "--iterations", str(a.iterations),
                        "--seed", str(a.seed)], check=True, env=dict(os.environ, RAYON_NUM_THREADS="2"))
    print(f"scikit-learn {sklearn.__version__}, numpy {np.__version__}; {a.rows} rows x 3 inputs, "
          f"{a.trees} trees, median of {a.repeats}; load {os.getloadavg()[0]:.1f} at start")
    print(f"{'who':<8} {'threads':>7} {'fit s':>8} {'fit CPU s':>10} {'max_a Q s':>10} {'max_a Q CPU s':>14} "
          f"{'nodes':>10} {'mean max_a Q':>13}")
    results = []
    for threads in [int(t) for t in a.threads.split(",")]:
        m = run_mimic(exe, data, threads, a.repeats, a.trees)
        s = run_sklearn(data, threads, a.repeats, a.trees, a.seed)
        for who, r in (("mimic", m), ("sklearn", s)):
            print(f"{who:<8} {threads:>7} {r['fit_s']:>8.3f} {r['fit_cpu_s']:>10.3f} {r['predict_s']:>10.4f} "
                  f"{r['predict_cpu_s']:>14.4f} {r['nodes']:>10} {r['mean_max_q']:>13.4f}")
        fr, pr = s["fit_s"] / m["fit_s"], s["predict_s"] / m["predict_s"]
        fc = s["fit_cpu_s"] / m["fit_cpu_s"] if m["fit_cpu_s"] > 0 else float("nan")
        pc = s["predict_cpu_s"] / m["predict_cpu_s"] if m["predict_cpu_s"] > 0 else float("nan")
        print(f"         ratio sklearn / mimic: fit {fr:.2f}x wall, {fc:.2f}x CPU (goal >= 3x); "
              f"max_a Q {pr:.2f}x wall, {pc:.2f}x CPU (goal >= 10x)  [load {os.getloadavg()[0]:.1f}]", flush=True)
        results.append(dict(threads=threads, mimic=m, sklearn=s, fit_ratio=fr, predict_ratio=pr,
                            fit_cpu_ratio=fc, predict_cpu_ratio=pc))
    # The Rust crates issue 15 names, one thread, against mimic's one-thread numbers above.
    peers = peers_path()
    if peers is None:
        print("bench/rust-peers not built (cargo build --release --manifest-path bench/rust-peers/Cargo.toml): "
              "smartcore and kiddo skipped")
    else:
        r = run_peers(peers, data, a.repeats, a.trees)
        m1 = next((x["mimic"] for x in results if x["threads"] == 1), None) or run_mimic(exe, data, 1, a.repeats, a.trees)
        print(f"{'smartcore':<8} {1:>7} {r['smartcore_fit_s']:>8.3f} {r['smartcore_fit_cpu_s']:>10.3f} "
              f"{r['smartcore_predict_s']:>10.4f} {r['smartcore_predict_cpu_s']:>14.4f} {'':>10} "
              f"{r['smartcore_mean_max_q']:>13.4f}")
        ratio = lambda a_, b_: a_ / b_ if b_ > 0 else float("nan")
        print(f"         ratio smartcore / mimic (1 thread, CPU): fit {ratio(r['smartcore_fit_cpu_s'], m1['fit_cpu_s']):.2f}x, "
              f"max_a Q {ratio(r['smartcore_predict_cpu_s'], m1['predict_cpu_s']):.2f}x")
        print(f"k-d tree, per action over (p, s), 5 nearest of each next state (1 thread, CPU s): "
              f"kiddo build {r['kiddo_build_cpu_s']:.3f} query {r['kiddo_query_cpu_s']:.3f}; "
              f"mimic build {m1['kd_build_cpu_s']:.3f} query {m1['kd_query_cpu_s']:.3f} "
              f"(wall: kiddo {r['kiddo_build_s']:.3f} + {r['kiddo_query_s']:.3f}, mimic {m1['kd_build_s']:.3f} + {m1['kd_query_s']:.3f})")
        results.append(dict(peers=r))
    print(f"load {os.getloadavg()[0]:.1f} at end")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
