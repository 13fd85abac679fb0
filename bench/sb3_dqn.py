#!/usr/bin/env python3
"""SB3's DQN against mimic's, same machine, same rl-baselines3-zoo preset.

Runs stable-baselines3's DQN with the zoo hyperparameters (hyperparams/dqn.yml) and mimic's DQN
(the `dqn_results` example, release build) on the same env and seeds, and prints for each: wall
time, env steps/s, gradient steps, mean greedy evaluation return over 20 episodes, and the ratio
of wall times.

Setup (CPU torch wheels are large, ~200 MB; a virtual env keeps gymnasium for the rest intact):
    python3 -m venv --system-site-packages ~/.cache/sb3venv
    ~/.cache/sb3venv/bin/pip install torch --index-url https://download.pytorch.org/whl/cpu
    ~/.cache/sb3venv/bin/pip install stable-baselines3
    cargo build --release -p mimic --example dqn_results
    (or point MIMIC_DQN_EXE at another build of that example)
Run:
    ~/.cache/sb3venv/bin/python bench/sb3_dqn.py [--env CartPole-v1] [--seeds 0,1,2] [--threads 1]
"""
import argparse
import json
import os
import subprocess
import sys
import time

ZOO = {
    "CartPole-v1": dict(n_timesteps=50_000, learning_rate=2.3e-3, batch_size=64, buffer_size=100_000,
                        learning_starts=1000, gamma=0.99, target_update_interval=10, train_freq=256,
                        gradient_steps=128, exploration_fraction=0.16, exploration_final_eps=0.04),
    "MountainCar-v0": dict(n_timesteps=120_000, learning_rate=4e-3, batch_size=128, buffer_size=10_000,
                           learning_starts=1000, gamma=0.98, target_update_interval=600, train_freq=16,
                           gradient_steps=8, exploration_fraction=0.2, exploration_final_eps=0.07),
    "Acrobot-v1": dict(n_timesteps=100_000, learning_rate=6.3e-4, batch_size=128, buffer_size=50_000,
                       learning_starts=0, gamma=0.99, target_update_interval=250, train_freq=4,
                       gradient_steps=-1, exploration_fraction=0.12, exploration_final_eps=0.1),
}


def run_sb3(env_id, seed, threads):
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DQN

    torch.set_num_threads(threads)
    hp = dict(ZOO[env_id])
    steps = hp.pop("n_timesteps")
    env = gym.make(env_id)
    model = DQN("MlpPolicy", env, policy_kwargs=dict(net_arch=[256, 256]), seed=seed, verbose=0, device="cpu", **hp)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    eval_env = gym.make(env_id)
    returns = []
    obs, _ = eval_env.reset(seed=10_000 + seed)
    for _ in range(20):
        done, ret = False, 0.0
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = eval_env.step(int(a))
            ret += r
            done = term or trunc
        returns.append(ret)
        obs, _ = eval_env.reset()
    return dict(env=env_id, seed=seed, wall_s=wall, timesteps=model.num_timesteps,
                steps_per_s=model.num_timesteps / wall, updates=model._n_updates,
                mean_return=float(np.mean(returns)), std_return=float(np.std(returns)))


def run_mimic(env_id, seed, threads):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(root, "target"))
    exe = os.environ.get("MIMIC_DQN_EXE", os.path.join(target, "release", "examples", "dqn_results"))
    if not os.path.exists(exe):
        sys.exit(f"{exe} not found: run `cargo build --release -p mimic --example dqn_results` first")
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run([exe, "--env", env_id, "--seeds", str(seed), "--json"], check=True,
                         capture_output=True, text=True, env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="CartPole-v1", choices=sorted(ZOO))
    p.add_argument("--seeds", default="0")
    p.add_argument("--threads", type=int, default=1, help="torch and rayon threads (default 1)")
    p.add_argument("--skip-sb3", action="store_true")
    a = p.parse_args()
    print(f"{'who':<6} {'env':<15} {'seed':>4} {'wall s':>8} {'steps/s':>9} {'updates':>8} {'eval return':>14}")
    for seed in [int(s) for s in a.seeds.split(",")]:
        m = run_mimic(a.env, seed, a.threads)
        rows = [("mimic", m)]
        if not a.skip_sb3:
            rows.append(("sb3", run_sb3(a.env, seed, a.threads)))
        for who, r in rows:
            print(f"{who:<6} {r['env']:<15} {r['seed']:>4} {r['wall_s']:>8.1f} {r['steps_per_s']:>9.0f} "
                  f"{r['updates']:>8} {r['mean_return']:>8.1f} ± {r['std_return']:<5.1f}")
        if not a.skip_sb3:
            print(f"       wall-time ratio sb3 / mimic = {rows[1][1]['wall_s'] / m['wall_s']:.2f}")


if __name__ == "__main__":
    main()
