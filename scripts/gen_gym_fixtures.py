#!/usr/bin/env python3
"""Seed-parity fixtures for mimic's classic-control environments, made by Gymnasium itself.

Run from the repository root (needs gymnasium 1.4.0 and numpy 2.x; nothing else):

    python3 scripts/gen_gym_fixtures.py

It writes crates/mimic/tests/fixtures/gymnasium/<env id>.json, which the Rust test
crates/mimic/tests/gym_parity.rs replays through `mimic::envs::make(id)` (no Python needed there).

Each file holds one run per seed S, recorded with the semantics of mimic's CLI `actions:FILE`
replay: `env = gymnasium.make(id)` (so the TimeLimit wrapper is included), `env.reset(seed=S)`;
whenever a step ends the episode (terminated or truncated), reset with seed S+1, then S+2, ...

The actions are fixed in advance of the Rust replay and stored in the file. They come from a
fixed numpy generator (`np.random.default_rng(ACTION_SEED + S)`), mixed per episode with a simple
energy-pumping rule, so that episodes END inside the run (a terminal state, or the time limit):
random actions alone never reach MountainCar's goal or Acrobot's height. Continuous actions are
float32 (as mimic's `Action::Continuous`) and deliberately exceed the action bounds at times, to
exercise Gymnasium's clipping.

Per run: `seed`, `actions`, `resets` (for each reset: the step index at which it happened, i.e.
the number of steps taken before it, its seed and the first observation), and per step `obs`,
`rewards`, `terminated`, `truncated`. Observations are the float32 values Gymnasium returns,
written as float64 numbers (exact: every float32 is a float64).
"""

import json
import math
import os

import gymnasium as gym
import numpy as np

ACTION_SEED = 20_240_601
SEEDS = [0, 1, 42, 2024]
OUT_DIR = os.path.join("crates", "mimic", "tests", "fixtures", "gymnasium")


def f32_list(a):
    return [float(x) for x in np.asarray(a, dtype=np.float32).ravel()]


# --- action rules: (episode index, observation, generator) -> action ---------------------------

def cartpole_action(_ep, _obs, g):
    # Uniformly random: episodes end (terminate) after a few dozen steps.
    return int(g.integers(0, 2))


def mountain_car_action(ep, obs, g):
    # Even episodes: random (the time limit truncates them at 200 steps).
    # Odd episodes: push along the velocity, 10% random (they reach the goal: terminated).
    if ep % 2 == 0 or g.random() < 0.1:
        return int(g.integers(0, 3))
    return 2 if obs[1] >= 0.0 else 0


def mountain_car_continuous_action(_ep, obs, g):
    # Push along the velocity with a random magnitude in [0.3, 1.5) (beyond 1 is clipped by the
    # env), plus occasional uniformly random forces in [-1.5, 1.5): reaches the goal (terminated).
    if g.random() < 0.2:
        u = g.uniform(-1.5, 1.5)
    else:
        u = math.copysign(g.uniform(0.3, 1.5), obs[1] if obs[1] != 0.0 else 1.0)
    return [float(np.float32(u))]


def acrobot_action(ep, obs, g):
    # Even episodes: torque along the second joint's angular velocity (energy pumping), 10%
    # random (they reach the height: terminated). Odd episodes: random.
    if ep % 2 == 1 or g.random() < 0.1:
        return int(g.integers(0, 3))
    return 2 if obs[5] >= 0.0 else 0


def pendulum_action(_ep, _obs, g):
    # Uniform in [-2.5, 2.5): beyond ±2 is clipped by the env. Truncated at 200 steps.
    return [float(np.float32(g.uniform(-2.5, 2.5)))]


ENVS = [
    ("CartPole-v1", cartpole_action, 200),
    ("MountainCar-v0", mountain_car_action, 420),
    ("MountainCarContinuous-v0", mountain_car_continuous_action, 250),
    ("Acrobot-v1", acrobot_action, 200),
    ("Pendulum-v1", pendulum_action, 220),
]


def record(env_id, rule, n_steps, seed):
    env = gym.make(env_id)
    g = np.random.default_rng(ACTION_SEED + seed)
    continuous = isinstance(env.action_space, gym.spaces.Box)
    reset_seed = seed
    obs, _ = env.reset(seed=reset_seed)
    run = {"seed": seed, "actions": [], "resets": [], "obs": [], "rewards": [],
           "terminated": [], "truncated": []}
    run["resets"].append({"at_step": 0, "seed": reset_seed, "obs": f32_list(obs)})
    ep = 0
    for t in range(n_steps):
        a = rule(ep, obs, g)
        run["actions"].append(a)
        act = np.array(a, dtype=np.float32) if continuous else a
        obs, reward, terminated, truncated, _ = env.step(act)
        run["obs"].append(f32_list(obs))
        run["rewards"].append(float(reward))
        run["terminated"].append(bool(terminated))
        run["truncated"].append(bool(truncated))
        if terminated or truncated:
            ep += 1
            reset_seed += 1
            obs, _ = env.reset(seed=reset_seed)
            run["resets"].append({"at_step": t + 1, "seed": reset_seed, "obs": f32_list(obs)})
    env.close()
    return run


def main():
    os.makedirs(OUT_DIR, exist_ok=True)
    for env_id, rule, n_steps in ENVS:
        runs = [record(env_id, rule, n_steps, s) for s in SEEDS]
        doc = {
            "env_id": env_id,
            "gymnasium_version": gym.__version__,
            "numpy_version": np.__version__,
            "generator": "scripts/gen_gym_fixtures.py",
            "semantics": "reset(seed=S); after each terminated or truncated step reset(seed=S+1), S+2, ...",
            "runs": runs,
        }
        path = os.path.join(OUT_DIR, f"{env_id}.json")
        with open(path, "w") as f:
            json.dump(doc, f, separators=(",", ":"))
            f.write("\n")
        ends = [(sum(r["terminated"]), sum(tr and not te for te, tr in zip(r["terminated"], r["truncated"])))
                for r in runs]
        print(f"{path}: {os.path.getsize(path)} bytes; (terminated, truncated) per seed {ends}")


if __name__ == "__main__":
    main()
