#!/usr/bin/env python3
"""End-to-end parity: `mimic rollout --policy actions:a.json --seed S --out t.parquet` against
Gymnasium itself, read back with pyarrow, for all five classic-control environments.

For each env: draw random actions with NumPy, write them to a.json, run the mimic binary, read
t.parquet with pyarrow, replay the same actions in `gymnasium.make(id)` with the same reset-seed
sequence (S, then S+1, S+2, ... after each episode end) and compare observations (1e-6 absolute),
rewards and flags. Exits non-zero on any mismatch.

Usage (from the repository root): python3 scripts/check_rollout_parity.py [--seed 42] [--steps 600]
Needs: pip install "gymnasium[classic-control]" numpy pyarrow; builds mimic with cargo.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import gymnasium as gym
import numpy as np
import pyarrow.parquet as pq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENVS = ["CartPole-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Acrobot-v1", "Pendulum-v1"]


def gym_replay(env_id, actions, seed):
    env = gym.make(env_id)
    episodes, cur = [], None
    next_seed = seed
    for a in actions:
        if cur is None:
            obs, _ = env.reset(seed=next_seed)
            next_seed += 1
            cur = {"obs": [obs], "rewards": [], "term": False, "trunc": False}
        act = np.array(a, dtype=np.float32) if isinstance(a, list) else a
        obs, r, term, trunc, _ = env.step(act)
        cur["obs"].append(obs)
        cur["rewards"].append(r)
        if term or trunc:
            cur["term"], cur["trunc"] = term, trunc
            episodes.append(cur)
            cur = None
    if cur is not None:
        episodes.append(cur)
    return episodes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--steps", type=int, default=600)
    args = ap.parse_args()
    subprocess.run(["cargo", "build", "--quiet", "--release", "-p", "mimic-cli"], cwd=ROOT, check=True)
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    mimic = os.path.join(target, "release", "mimic")
    rng = np.random.default_rng(args.seed)
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        for env_id in ENVS:
            space = gym.make(env_id).action_space
            if hasattr(space, "n"):
                actions = [int(x) for x in rng.integers(0, space.n, size=args.steps)]
            else:
                actions = [[float(x)] for x in rng.uniform(space.low[0], space.high[0], size=args.steps)]
            a_json = os.path.join(tmp, "a.json")
            out = os.path.join(tmp, f"{env_id}.parquet")
            with open(a_json, "w") as f:
                json.dump(actions, f)
            subprocess.run([mimic, "rollout", "--env", env_id, "--policy", f"actions:{a_json}",
                            "--seed", str(args.seed), "--out", out, "--json"], check=True, capture_output=True)
            table = pq.read_table(out).to_pydict()
            want = gym_replay(env_id, actions, args.seed)
            ids = table["episode_id"]
            worst = 0.0
            ok = len(set(ids)) == len(want)
            for k, ep in enumerate(want):
                rows = [i for i, e in enumerate(ids) if e == k]
                got_obs = np.array([table["observations"][i] for i in rows], dtype=np.float64)
                ok &= got_obs.shape[0] == len(ep["obs"])
                if not ok:
                    break
                worst = max(worst, float(np.abs(got_obs - np.array(ep["obs"], dtype=np.float64)).max()))
                got_r = np.array([table["rewards"][i] for i in rows[:-1]])
                ok &= bool(np.allclose(got_r, ep["rewards"], atol=1e-6, rtol=0))
                ok &= bool(table["terminations"][rows[-2]] == ep["term"]) if len(rows) > 1 else True
                ok &= bool(table["truncations"][rows[-2]] == ep["trunc"]) if len(rows) > 1 else True
            ok &= worst <= 1e-6
            failures += not ok
            print(f"{env_id:<26} episodes {len(want):>3}  max |obs diff| {worst:.2e}  {'OK' if ok else 'MISMATCH'}")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
