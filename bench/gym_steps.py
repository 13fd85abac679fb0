#!/usr/bin/env python3
"""Gymnasium vs mimic: single-env steps/s on the same machine, printed side by side with the ratio.

Protocol (as in shared/reference/PEERS.md): actions drawn in advance, `env.step` in a loop, reset
on termination or truncation; Gymnasium through `gymnasium.make(id)` (with its wrappers, which is
what users call) and `env.unwrapped`. mimic through `mimic::envs::make(id)` (with its TimeLimit), via
the `env_steps` example built in release mode.

Usage: python3 bench/gym_steps.py [--steps 200000] [--envs CartPole-v1,Pendulum-v1]
Needs: pip install "gymnasium[classic-control]" numpy
"""
import argparse
import json
import os
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ALL = ["CartPole-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Acrobot-v1", "Pendulum-v1"]


def gym_steps_per_s(env_id, steps, unwrapped):
    env = gym.make(env_id)
    rng = np.random.default_rng(0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    e = env.unwrapped if unwrapped else env
    best = float("inf")
    for _ in range(3):
        env.reset(seed=0)
        t0 = time.perf_counter()
        t = 0
        for a in actions:
            _, _, term, trunc, _ = e.step(a)
            t += 1
            # env.unwrapped has no TimeLimit: apply the same limit by hand so episodes match.
            if term or trunc or (unwrapped and t >= env.spec.max_episode_steps):
                env.reset()
                t = 0
        best = min(best, time.perf_counter() - t0)
    del rng
    return steps / best


def mimic_steps_per_s(env_id, steps):
    out = subprocess.run(
        ["cargo", "run", "--quiet", "--release", "-p", "mimic", "--example", "env_steps", "--", env_id, str(steps)],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["steps_per_s"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--envs", default=",".join(ALL))
    args = ap.parse_args()
    print(f"gymnasium {gym.__version__}, numpy {np.__version__}, python {sys.version.split()[0]}")
    print(f"{'env':<26} {'gym make':>12} {'gym unwrapped':>14} {'mimic':>14} {'ratio':>8}")
    for env_id in args.envs.split(","):
        g = gym_steps_per_s(env_id, args.steps, unwrapped=False)
        gu = gym_steps_per_s(env_id, args.steps, unwrapped=True)
        m = mimic_steps_per_s(env_id, max(args.steps, 1_000_000))
        print(f"{env_id:<26} {g:>12,.0f} {gu:>14,.0f} {m:>14,.0f} {m / g:>7,.0f}x")


if __name__ == "__main__":
    main()
