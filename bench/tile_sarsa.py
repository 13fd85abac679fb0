#!/usr/bin/env python3
"""Tile-coded semi-gradient Sarsa on MountainCar-v0: NumPy vs mimic on the same machine.

The same algorithm on both sides (Sutton & Barto 2018, §10.1; mimic's
`ControlConfig::mountain_car_tiles` with `tiles:8x8x8`): 8 tilings of 8x8 tiles laid out as mimic's
TileCoding (tiles3-style asymmetric offsets, k+1 tiles per dimension per tiling), one weight
vector per action, α = 0.5/8, ε = 0 (ε-greedy still draws its uniform number), γ = 1,
500 episodes, the first reset with seed 0, MountainCar-v0's 200-step time limit, bootstrapping on
truncation. Python side: NumPy for features and weights, the environment either Gymnasium's
`gymnasium.make("MountainCar-v0")` (what users call) or the same dynamics written inline in
Python (--inline-env, no Gymnasium overhead). mimic side: the `tile_sarsa` example in release
mode (or --mimic-bin PATH), which times its training loop alone, as this script times its own.
Prints steps/s of each and the ratio, and the episode lengths of the last 100 episodes (the two
runs take the same decisions up to floating-point summation order, so they usually agree).

Usage: python3 bench/tile_sarsa.py [--episodes 500] [--seed 0] [--inline-env] [--mimic-bin PATH]
Needs: numpy, gymnasium (unless --inline-env).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TILINGS, TILES, N_ACTIONS = 8, (8, 8), 3
ALPHA, EPSILON, GAMMA = 0.5 / 8, 0.0, 1.0
LOW = np.array([-1.2, -0.07])
HIGH = np.array([0.6, 0.07])


class TileCoder:
    """mimic's TileCoding: q_i = floor(s_i k_i T), coord_{t,i} = floor((q_i + (t(2i+1) mod T)) / T),
    index = t * prod(k_i + 1) + sum_i coord_{t,i} * stride_i (dimension 0 most significant)."""

    def __init__(self, tilings, tiles, low, high):
        self.t = tilings
        self.k = np.array(tiles, dtype=np.int64)
        self.low, self.width = low, high - low
        d = len(tiles)
        self.offsets = np.array([[(t * (2 * i + 1)) % tilings for i in range(d)] for t in range(tilings)])
        per = self.k + 1
        self.strides = np.array([int(np.prod(per[i + 1:])) for i in range(d)], dtype=np.int64)
        self.per_tiling = int(np.prod(per))
        self.base = np.arange(tilings, dtype=np.int64) * self.per_tiling
        self.dim = tilings * self.per_tiling

    def active(self, obs):
        s = np.clip((obs.astype(np.float64) - self.low) / self.width, 0.0, 1.0)
        q = np.floor(s * self.k * self.t).astype(np.int64)
        coords = (q[None, :] + self.offsets) // self.t
        return self.base + coords @ self.strides


class InlineMountainCar:
    """Gymnasium's MountainCar-v0 dynamics (float64 state, float32 observations), 200-step limit."""

    def __init__(self):
        self.rng, self.t, self.state = None, 0, None

    def reset(self, seed=None):
        if seed is not None:
            self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
        self.state = [float(self.rng.uniform(low=-0.6, high=-0.4)), 0.0]
        self.t = 0
        return np.array(self.state, dtype=np.float32), {}

    def step(self, action):
        position, velocity = self.state
        velocity += (action - 1) * 0.001 + math.cos(3 * position) * (-0.0025)
        velocity = min(max(velocity, -0.07), 0.07)
        position += velocity
        position = min(max(position, -1.2), 0.6)
        if position == -1.2 and velocity < 0:
            velocity = 0.0
        terminated = bool(position >= 0.5 and velocity >= 0)
        self.state = [position, velocity]
        self.t += 1
        return np.array(self.state, dtype=np.float32), -1.0, terminated, self.t >= 200, {}


def numpy_sarsa(env, episodes, seed):
    tc = TileCoder(TILINGS, TILES, LOW, HIGH)
    w = np.zeros((N_ACTIONS, tc.dim))
    rng = np.random.default_rng(seed + 1)

    def act(idx):
        # ε-greedy, argmax with the lowest index among ties (np.argmax), as mimic
        if rng.random() < EPSILON:
            return int(rng.integers(N_ACTIONS))
        return int(np.argmax(w[:, idx].sum(axis=1)))

    steps, lengths = 0, []
    t0 = time.perf_counter()
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        idx = tc.active(obs)
        a = act(idx)
        length = 0
        while True:
            obs2, r, term, trunc, _ = env.step(a)
            steps += 1
            length += 1
            if term:
                # Q(S,A) += α [R − Q(S,A)]
                w[a, idx] += ALPHA * (r - w[a, idx].sum())
            else:
                idx2 = tc.active(obs2)
                a2 = act(idx2)
                # Q(S,A) += α [R + γ Q(S',A') − Q(S,A)]
                target = r + GAMMA * w[a2, idx2].sum()
                w[a, idx] += ALPHA * (target - w[a, idx].sum())
            if term or trunc:
                lengths.append(length)
                break
            idx, a = idx2, a2
    return steps, time.perf_counter() - t0, lengths


def mimic_run(episodes, seed, binary):
    cmd = [binary] if binary else ["cargo", "run", "--quiet", "--release", "-p", "mimic", "--example", "tile_sarsa", "--"]
    out = subprocess.run(cmd + [str(episodes), str(seed)], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--inline-env", action="store_true")
    ap.add_argument("--mimic-bin", default=None)
    args = ap.parse_args()
    if args.inline_env:
        env, env_name = InlineMountainCar(), "inline Python MountainCar"
    else:
        import gymnasium as gym

        env, env_name = gym.make("MountainCar-v0"), f"gymnasium {gym.__version__} MountainCar-v0"
    steps, secs, lengths = numpy_sarsa(env, args.episodes, args.seed)
    m = mimic_run(args.episodes, args.seed, args.mimic_bin)
    py = steps / secs
    print(f"numpy {np.__version__}, python {sys.version.split()[0]}, env: {env_name}")
    print(f"tile-coded Sarsa (tiles:8x8x8, α=0.5/8, ε=0, γ=1), {args.episodes} episodes, seed {args.seed}")
    print(f"{'impl':<8} {'steps':>8} {'seconds':>9} {'steps/s':>12} {'last-100 length':>16}")
    print(f"{'numpy':<8} {steps:>8} {secs:>9.3f} {py:>12,.0f} {np.mean(lengths[-100:]):>16.2f}")
    print(f"{'mimic':<8} {m['steps']:>8} {m['seconds']:>9.3f} {m['steps_per_second']:>12,.0f} {m['mean_length_last_100']:>16.2f}")
    print(f"ratio mimic/numpy: {m['steps_per_second'] / py:,.0f}x (target >= 50x)")
    print(json.dumps({"numpy_steps": steps, "numpy_steps_per_second": py, "mimic": m,
                      "ratio": m["steps_per_second"] / py, "env": env_name}))


if __name__ == "__main__":
    main()
