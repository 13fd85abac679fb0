"""BC and DAgger on CartPole-v1: the Python `imitation` library against mimic, same machine.

What it does
    Runs, one after the other on the same machine:
      1. imitation: collect 20 expert episodes with `rollout.rollout`, train `bc.BC` on them,
         then train a fresh BC learner with `SimpleDAggerTrainer`;
      2. mimic (CLI binary): `mimic collect`, `mimic bc`, `mimic dagger`;
    times each phase with time.perf_counter, evaluates every learned policy over 20 episodes
    (SB3 `evaluate_policy` for imitation, `mimic eval --episodes 20 --json` for mimic; evaluation
    is not part of the timed phase except where noted), and prints a table
    tool | phase | wall s | mean return | ratio (imitation time / mimic time).

How to run
    ~/.cache/sb3venv/bin/pip install imitation      # may pin gymnasium 0.29.1 in that venv
    ~/.cache/sb3venv/bin/python bench/imitation_bc_dagger.py [--mimic PATH] [--seed 0] [--threads N]
    --mimic defaults to $CARGO_TARGET_DIR (or /root/.cache/mimic-ci/target)/release/mimic, falling
    back to .../debug/mimic (debug timings are NOT representative; the script says which it used).

Matched settings (see /work/shared/reference/PEERS.md)
    expert    scripted CartPole controller, mimic's `heuristic`: push right (action 1) when
              x + 1.5*x_dot + 18*theta + 3*theta_dot > 0 (wrapped here as an SB3 BasePolicy)
    demos     20 expert episodes (~10,000 transitions)
    BC        MLP (32, 32) (imitation's FeedForward32 default / mimic's default `mlp32`),
              Adam lr 1e-3, batch 32, 10 epochs, no validation split / early stopping (mimic:
              validation_fraction=0, patience large)
    DAgger    10,000 env steps total, >= 2,000 steps (and >= 3 episodes) per round -> 5 rounds,
              4 BC epochs per round, warm start, beta linear over 15 rounds (imitation's
              default), stochastic learner in rollouts (imitation's behaviour). mimic's DAgger
              additionally evaluates 10 episodes after every round (its default), inside its
              timed phase; imitation's does not.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch as th

from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.policies import BasePolicy

from imitation.algorithms import bc
from imitation.algorithms.dagger import SimpleDAggerTrainer
from imitation.data import rollout
from imitation.data.wrappers import RolloutInfoWrapper
from imitation.util.util import make_vec_env

ENV_ID = "CartPole-v1"
EXPERT_EPISODES = 20
BC_EPOCHS = 10
BATCH = 32
DAGGER_TOTAL_STEPS = 10_000
DAGGER_MIN_STEPS = 2_000
DAGGER_ROUNDS = 5
DAGGER_BC_EPOCHS = 4
EVAL_EPISODES = 20


class HeuristicCartPole(BasePolicy):
    """mimic's `heuristic` CartPole expert as an SB3 policy (predict(obs, state, episode_start,
    deterministic) comes from BasePolicy)."""

    def __init__(self, observation_space, action_space):
        super().__init__(observation_space, action_space)

    def _predict(self, observation, deterministic=False):
        o = observation.float()
        s = o[:, 0] + 1.5 * o[:, 1] + 18.0 * o[:, 2] + 3.0 * o[:, 3]
        return (s > 0).long()

    def forward(self, observation, deterministic=False):
        return self._predict(observation, deterministic)


def make_env(seed):
    rng = np.random.default_rng(seed)
    venv = make_vec_env(
        ENV_ID, rng=rng, n_envs=1, post_wrappers=[lambda env, _: RolloutInfoWrapper(env)]
    )
    return venv, rng


def run_imitation(seed):
    th.manual_seed(seed)
    venv, rng = make_env(seed)
    expert = HeuristicCartPole(venv.observation_space, venv.action_space)
    out = {}

    t, c = time.perf_counter(), time.process_time()
    trajs = rollout.rollout(
        expert, venv, rollout.make_sample_until(min_timesteps=None, min_episodes=EXPERT_EPISODES), rng=rng
    )
    out["collect"], out["collect_cpu"] = time.perf_counter() - t, time.process_time() - c
    transitions = rollout.flatten_trajectories(trajs)
    expert_ret = float(np.mean([np.sum(tr.rews) for tr in trajs]))
    out["collect_return"] = expert_ret
    out["n_transitions"] = len(transitions)

    trainer = bc.BC(
        observation_space=venv.observation_space,
        action_space=venv.action_space,
        demonstrations=transitions,
        rng=rng,
        batch_size=BATCH,
    )
    t, c = time.perf_counter(), time.process_time()
    trainer.train(n_epochs=BC_EPOCHS, progress_bar=False, log_interval=10**9)
    out["bc"], out["bc_cpu"] = time.perf_counter() - t, time.process_time() - c
    out["bc_return"], _ = evaluate_policy(trainer.policy, venv, n_eval_episodes=EVAL_EPISODES)

    dagger_bc = bc.BC(
        observation_space=venv.observation_space,
        action_space=venv.action_space,
        rng=rng,
        batch_size=BATCH,
    )
    with tempfile.TemporaryDirectory(prefix="imitation_dagger_") as tmp:
        dagger = SimpleDAggerTrainer(
            venv=venv, scratch_dir=tmp, expert_policy=expert, bc_trainer=dagger_bc, rng=rng
        )
        t, c = time.perf_counter(), time.process_time()
        dagger.train(
            total_timesteps=DAGGER_TOTAL_STEPS,
            rollout_round_min_timesteps=DAGGER_MIN_STEPS,
            bc_train_kwargs={"n_epochs": DAGGER_BC_EPOCHS, "progress_bar": False, "log_interval": 10**9},
        )
        out["dagger"], out["dagger_cpu"] = time.perf_counter() - t, time.process_time() - c
        out["dagger_rounds"] = dagger.round_num
        out["dagger_return"], _ = evaluate_policy(dagger.policy, venv, n_eval_episodes=EVAL_EPISODES)
    return out


def default_mimic():
    target = os.environ.get("CARGO_TARGET_DIR", "/root/.cache/mimic-ci/target")
    rel = os.path.join(target, "release", "mimic")
    return rel if os.path.exists(rel) else os.path.join(target, "debug", "mimic")


def mimic_cmd(binary, args):
    # Wall and CPU seconds (user + system, from the child's rusage) of the whole CLI process.
    t, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([binary] + args, capture_output=True, text=True)
    dt, r1 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN)
    mimic_cmd.cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if p.returncode != 0:
        sys.exit(f"mimic {' '.join(args)} failed ({p.returncode}):\n{p.stderr}\n{p.stdout}")
    try:
        j = json.loads(p.stdout.strip().splitlines()[-1])
    except Exception:
        j = {}
    return dt, j


def mimic_eval(binary, run_dir, seed):
    _, j = mimic_cmd(binary, ["eval", "--run", run_dir, "--episodes", str(EVAL_EPISODES), "--json"])
    return j.get("mean_return", float("nan"))


def run_mimic(binary, seed):
    out = {}
    d = tempfile.mkdtemp(prefix="mimic_bench_")
    demos = os.path.join(d, "demos.parquet")
    out["collect"], j = mimic_cmd(binary, [
        "collect", "--env", ENV_ID, "--expert", "heuristic", "--episodes", str(EXPERT_EPISODES),
        "--seed", str(seed), "--out", demos, "--json"])
    out["collect_cpu"] = mimic_cmd.cpu
    out["collect_return"] = j.get("mean_return", float("nan"))
    bc_dir = os.path.join(d, "bc")
    # --eval-episodes 0: no evaluation inside the timed phase (mimic eval below).
    out["bc"], j = mimic_cmd(binary, [
        "bc", "--env", ENV_ID, "--demos", demos, "--preset", "default",
        "--set", f"epochs={BC_EPOCHS}", "--set", f"batch_size={BATCH}",
        "--set", "validation_fraction=0.0", "--set", "patience=1000",
        "--seed", str(seed), "--eval-episodes", "0", "--out", bc_dir, "--json"])
    out["bc_cpu"] = mimic_cmd.cpu
    out["bc_return"] = mimic_eval(binary, bc_dir, seed)
    dg_dir = os.path.join(d, "dagger")
    out["dagger"], j = mimic_cmd(binary, [
        "dagger", "--env", ENV_ID, "--expert", "heuristic", "--preset", "default",
        "--rounds", str(DAGGER_ROUNDS), "--beta", "linear:15",
        "--set", f"min_steps={DAGGER_MIN_STEPS}", "--set", "min_episodes=3",
        "--set", "stochastic_learner=true",
        "--set", f"bc.epochs={DAGGER_BC_EPOCHS}", "--set", f"bc.batch_size={BATCH}",
        "--set", "bc.validation_fraction=0.0", "--set", "bc.patience=1000",
        "--seed", str(seed), "--out", dg_dir, "--json"])
    out["dagger_cpu"] = mimic_cmd.cpu
    out["dagger_json_return"] = j.get("mean_return")
    out["dagger_return"] = mimic_eval(binary, dg_dir, seed)
    out["dir"] = d
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mimic", default=default_mimic())
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0,
                    help="torch threads (default 0: torch's own default); on a busy machine 1 avoids "
                         "OpenMP threads spinning against other processes")
    args = ap.parse_args()
    if args.threads > 0:
        th.set_num_threads(args.threads)
    kind = "DEBUG (timings not representative)" if "/debug/" in args.mimic else "release"

    import imitation, gymnasium
    print(f"imitation {imitation.__version__}, gymnasium {gymnasium.__version__}, torch {th.__version__}, "
          f"torch threads {th.get_num_threads()}")
    print(f"mimic binary: {args.mimic} [{kind}]")

    load0 = os.getloadavg()[0]
    im = run_imitation(args.seed)
    mm = run_mimic(args.mimic, args.seed)
    print(f"load average {load0:.1f} at start, {os.getloadavg()[0]:.1f} at end "
          "(imitation then mimic, one after the other)")
    print(f"imitation: {im['n_transitions']} transitions, {im['dagger_rounds']} DAgger rounds; "
          f"mimic runs in {mm['dir']}")

    rows = [("collect", "collect_return"), ("bc", "bc_return"), ("dagger", "dagger_return")]
    print()
    print(f"{'tool':<10} {'phase':<8} {'wall s':>9} {'CPU s':>9} {'mean return':>12} {'wall ratio':>11} {'CPU ratio':>10}")
    for phase, rk in rows:
        ratio = im[phase] / mm[phase] if mm[phase] > 0 else float("nan")
        cratio = im[phase + "_cpu"] / mm[phase + "_cpu"] if mm[phase + "_cpu"] > 0 else float("nan")
        print(f"{'imitation':<10} {phase:<8} {im[phase]:>9.3f} {im[phase + '_cpu']:>9.3f} {im[rk]:>12.1f} "
              f"{ratio:>10.1f}x {cratio:>9.1f}x")
        print(f"{'mimic':<10} {phase:<8} {mm[phase]:>9.3f} {mm[phase + '_cpu']:>9.3f} {mm[rk]:>12.1f}")
    print("\nratio = imitation wall time / mimic wall time (mimic times are whole CLI processes, "
          "including start-up and Parquet I/O; mimic dagger includes its per-round 10-episode evals)")


if __name__ == "__main__":
    main()
