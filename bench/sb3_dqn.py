#!/usr/bin/env python3
"""SB3's DQN against mimic's, same machine, same preset, one after the other.

Runs stable-baselines3's DQN and mimic's DQN (the `dqn_results` example, release build) with the
same hyperparameters on the same env and seeds, and prints for each: wall time of training, env
steps/s, gradient steps, mean greedy evaluation return of the final network over 20 episodes (the
same episodes for both: Gymnasium and mimic envs reset identically for a seed), and the ratio of
wall times, per seed and in total.

Presets: `zoo` (rl-baselines3-zoo hyperparams/dqn.yml, net [256, 256]) for CartPole-v1,
MountainCar-v0 and Acrobot-v1; `cleanrl` (CleanRL dqn.py's defaults on CartPole-v1: net [120, 84],
500k steps; SB3 has no MSE option, so SB3 uses its Huber loss where CleanRL and mimic use MSE: the
same arithmetic). Neither side evaluates during training (mimic runs with eval_freq=0), so both
time the same work.

Setup (the peers venv of /work/shared/reference/PEERS.md; torch from PyPI pulls its CUDA
libraries, about 6 GB in all; imitation pins gymnasium 0.29.1 there):
    python3.11 -m venv ~/.cache/sb3venv
    ~/.cache/sb3venv/bin/pip install torch stable-baselines3==2.2.1 imitation==1.0.1 \
        "gymnasium[classic-control]" scikit-learn minari
    cargo build --release --workspace --examples
    (or point MIMIC_DQN_EXE at another build of the dqn_results example)
Run:
    ~/.cache/sb3venv/bin/python bench/sb3_dqn.py [--env CartPole-v1] [--preset zoo|cleanrl] [--seeds 0,1,2] [--threads 1]
"""
import argparse
import json
import os
import resource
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

# CleanRL dqn.py defaults (FIELD.md 2.3), in SB3's names.
CLEANRL = dict(n_timesteps=500_000, learning_rate=2.5e-4, batch_size=128, buffer_size=10_000,
               learning_starts=10_000, gamma=0.99, tau=1.0, target_update_interval=500, train_freq=10,
               gradient_steps=1, exploration_initial_eps=1.0, exploration_final_eps=0.05,
               exploration_fraction=0.5)


def hyperparams(preset, env_id):
    if preset == "zoo":
        return dict(ZOO[env_id]), [256, 256]
    return dict(CLEANRL), [120, 84]


def run_sb3(env_id, seed, threads, preset):
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DQN

    torch.set_num_threads(threads)
    hp, arch = hyperparams(preset, env_id)
    steps = hp.pop("n_timesteps")
    env = gym.make(env_id)
    model = DQN("MlpPolicy", env, policy_kwargs=dict(net_arch=arch), seed=seed, verbose=0, device="cpu", **hp)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    eval_env = gym.make(env_id)
    returns = []
    obs, _ = eval_env.reset(seed=1_000_000 + seed)
    for _ in range(20):
        done, ret = False, 0.0
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = eval_env.step(int(a))
            ret += r
            done = term or trunc
        returns.append(ret)
        obs, _ = eval_env.reset()
    return dict(env=env_id, seed=seed, wall_s=wall, cpu_s=cpu, timesteps=model.num_timesteps,
                steps_per_s=model.num_timesteps / wall, updates=model._n_updates,
                mean_return=float(np.mean(returns)), std_return=float(np.std(returns)))


def run_mimic(env_id, seed, threads, preset):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(root, "target"))
    exe = os.environ.get("MIMIC_DQN_EXE", os.path.join(target, "release", "examples", "dqn_results"))
    if not os.path.exists(exe):
        sys.exit(f"{exe} not found: run `cargo build --release -p mimic --example dqn_results` first")
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([exe, "--env", env_id, "--seeds", str(seed), "--preset", preset, "--json",
                          "eval_freq=0"], check=True, capture_output=True, text=True, env=env).stdout
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = json.loads(out.strip().splitlines()[-1])
    # CPU seconds of the whole process (training, start-up and its final evaluation): on a shared
    # machine CPU time is what the load does not stretch; wall_s is the trainer's own wall time.
    r["cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return r


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="CartPole-v1", choices=sorted(ZOO))
    p.add_argument("--preset", default="zoo", choices=["zoo", "cleanrl"])
    p.add_argument("--seeds", default="0")
    p.add_argument("--threads", type=int, default=1, help="torch and rayon threads (default 1)")
    p.add_argument("--skip-sb3", action="store_true")
    a = p.parse_args()
    print(f"preset {a.preset}, {a.threads} thread(s); load average {os.getloadavg()[0]:.1f} at start "
          "(the ratio is fair only if the load stays level: mimic and SB3 run one after the other)")
    print(f"{'who':<6} {'env':<15} {'seed':>4} {'wall s':>8} {'CPU s':>8} {'steps/s':>9} {'updates':>8} {'eval return':>14}")
    totals = {"mimic": [0.0, 0.0], "sb3": [0.0, 0.0]}
    for seed in [int(s) for s in a.seeds.split(",")]:
        m = run_mimic(a.env, seed, a.threads, a.preset)
        rows = [("mimic", m)]
        if not a.skip_sb3:
            rows.append(("sb3", run_sb3(a.env, seed, a.threads, a.preset)))
        for who, r in rows:
            totals[who][0] += r["wall_s"]
            totals[who][1] += r["cpu_s"]
        for who, r in rows:
            print(f"{who:<6} {r['env']:<15} {r['seed']:>4} {r['wall_s']:>8.1f} {r['cpu_s']:>8.1f} {r['steps_per_s']:>9.0f} "
                  f"{r['updates']:>8} {r['mean_return']:>8.1f} ± {r['std_return']:<5.1f}")
        if not a.skip_sb3:
            s3 = rows[1][1]
            print(f"       ratio sb3 / mimic: wall {s3['wall_s'] / m['wall_s']:.2f}, CPU {s3['cpu_s'] / m['cpu_s']:.2f} "
                  f"(load average {os.getloadavg()[0]:.1f})", flush=True)
    if not a.skip_sb3:
        (sw, sc), (mw, mc) = totals["sb3"], totals["mimic"]
        print(f"total: sb3 {sw:.1f} s wall / {sc:.1f} s CPU, mimic {mw:.1f} s wall / {mc:.1f} s CPU; "
              f"ratio wall {sw / mw:.2f}, CPU {sc / mc:.2f}")
    print(f"load average {os.getloadavg()[0]:.1f} at end; CPU time is the fair measure when the load moves "
          "(the mimic column includes its process start-up and final 20-episode evaluation)")


if __name__ == "__main__":
    main()
