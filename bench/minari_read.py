#!/usr/bin/env python3
"""Reading a Minari dataset: Minari's own `load_dataset` + `iterate_episodes` against mimic's
readers, on the same files, in each of Minari's three formats (issue 25's benchmark).

Protocol: Minari's `DataCollector` writes one CartPole-v1 dataset per format (`data_format`
"hdf5", "arrow", "parquet"), `--steps` steps driven by a balancing controller (episodes of up to
500 steps, as an expert's data is). Then, best of `--repeats` runs each, on the same files:
- Minari: `minari.load_dataset(id)` and every episode of `iterate_episodes()` with its five arrays
  touched (`.sum()` of each), which is what a training loop reads;
- `mimic.read_dataset(path)` (the Python package: the Rust reader for "parquet" and "arrow",
  h5py for "hdf5"), every episode's arrays touched the same way;
- `mimic inspect PATH --json` (the Rust binary alone, process start included): "parquet" and
  "arrow" only, as the binary reads no hdf5.
The ratio is Minari's time over mimic's (> 1: mimic is faster).

Usage: python3 bench/minari_read.py [--steps 1000000] [--repeats 3] [--formats hdf5,arrow,parquet]
Needs: pip install "minari[arrow,hdf5,create]==0.5.4" ./crates/mimic-py; MIMIC_BIN (default:
target/release/mimic) for the binary's column.
"""
import argparse
import os
import platform
import subprocess
import tempfile
import time
import warnings

import gymnasium
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def balance(obs):
    # Push the cart towards where the pole leans (with its angular velocity): episodes of 500 steps.
    return int(obs[2] + 0.5 * obs[3] > 0)


def collect(minari, fmt, steps):
    from minari import DataCollector

    env = DataCollector(gymnasium.make("CartPole-v1"), data_format=fmt)
    done_steps, k = 0, 0
    while done_steps < steps:
        obs, _ = env.reset(seed=k)
        k += 1
        done = False
        while not done and done_steps < steps:
            obs, _, term, trunc, _ = env.step(balance(obs))
            done = term or trunc
            done_steps += 1
    dataset_id = f"cartpole/bench-{fmt}-v0"
    env.create_dataset(dataset_id=dataset_id, algorithm_name="balance")
    env.close()
    return dataset_id


def best(f, repeats):
    out, t = None, float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        t = min(t, time.perf_counter() - t0)
    return t, out


def minari_read(minari, dataset_id):
    ds = minari.load_dataset(dataset_id)
    n, s = 0, 0.0
    for ep in ds.iterate_episodes():
        for a in (ep.observations, ep.actions, ep.rewards, ep.terminations, ep.truncations):
            s += float(np.sum(a))
        n += len(ep.rewards)
    return n


def mimic_read(mimic, path):
    data = mimic.read_dataset(path)
    n, s = 0, 0.0
    for ep in data["episodes"]:
        for k in ("observations", "actions", "rewards", "terminations", "truncations"):
            s += float(np.sum(ep[k]))
        n += len(ep["rewards"])
    return n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--formats", default="hdf5,arrow,parquet")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")  # Minari's "eval_env is None" and similar, once per dataset
    import minari
    import mimic

    mimic_bin = os.environ.get("MIMIC_BIN", os.path.join(ROOT, "target", "release", "mimic"))
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    print(f"CPU: {cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, minari {minari.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MINARI_DATASETS_PATH"] = tmp
        print(f"{'format':8} {'steps':>9} {'minari s':>9} {'mimic.read_dataset s':>21} {'ratio':>6} {'mimic inspect s':>16} {'ratio':>6}")
        for fmt in args.formats.split(","):
            t0 = time.perf_counter()
            dataset_id = collect(minari, fmt, args.steps)
            collect_s = time.perf_counter() - t0
            path = os.path.join(tmp, *dataset_id.split("/"))
            t_minari, n_minari = best(lambda: minari_read(minari, dataset_id), args.repeats)
            t_mimic, n_mimic = best(lambda: mimic_read(mimic, path), args.repeats)
            assert n_minari == n_mimic, (n_minari, n_mimic)
            t_bin = float("nan")
            if fmt != "hdf5" and os.path.exists(mimic_bin):
                run = lambda: subprocess.run([mimic_bin, "inspect", path, "--json"], check=True, capture_output=True)
                t_bin, _ = best(run, args.repeats)
            rb = t_minari / t_bin if t_bin == t_bin else float("nan")
            print(f"{fmt:8} {n_minari:9d} {t_minari:9.3f} {t_mimic:21.3f} {t_minari / t_mimic:6.1f} {t_bin:16.3f} {rb:6.1f}"
                  f"   (collected in {collect_s:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
