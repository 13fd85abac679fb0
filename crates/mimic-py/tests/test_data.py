"""Datasets, experts and saved policies from Python."""

import os
import subprocess

import numpy as np
import pytest

import mimic


def test_collect_with_a_python_expert_and_read_back(tmp_path):
    # A callable expert sees the observation and the simulator's full state. The scripted
    # CartPole rule (push towards the pole's lean) balances for the whole 500 steps.
    seen_state = []

    def lean(obs, state):
        seen_state.append(len(state))
        return int(obs[2] + 0.5 * obs[3] > 0)

    out = tmp_path / "demos.parquet"
    data = mimic.collect("CartPole-v1", lean, episodes=2, seed=5, out=str(out))
    assert set(seen_state) == {4}
    eps = data["episodes"]
    assert [len(e["rewards"]) for e in eps] == [500, 500]
    back = mimic.read_dataset(str(out))
    assert back["metadata"]["env_id"] == "CartPole-v1"
    for a, b in zip(eps, back["episodes"]):
        for k in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(a[k], b[k])
        assert b["observations"].shape == (501, 4)
        assert b["truncations"][-1] and not b["terminations"][-1]
        assert a["seed"] == b["seed"]
    assert [e["seed"] for e in back["episodes"]] == [5, 6]


def test_expert_errors_name_the_expert():
    with pytest.raises(mimic.MimicError, match="python:bad"):
        def bad(obs, state):
            return 7
        mimic.collect("CartPole-v1", bad, episodes=1)
    with pytest.raises(mimic.MimicError, match="unknown expert"):
        mimic.collect("CartPole-v1", "nonsense", episodes=1)


def test_write_dataset_roundtrip_and_refuses_overwrite(tmp_path):
    env = mimic.make("Pendulum-v1")
    obs, _ = env.reset(seed=1)
    rows, acts, rews = [obs], [], []
    for t in range(20):
        a = np.array([np.sin(t)], dtype=np.float32)
        obs, r, te, tr, _ = env.step(a)
        rows.append(obs)
        acts.append(a)
        rews.append(r)
    ep = {
        "observations": np.stack(rows),
        "actions": np.stack(acts),
        "rewards": np.array(rews),
        "terminations": np.zeros(20, bool),
        "truncations": np.eye(1, 20, 19, dtype=bool)[0],
        "seed": 1,
    }
    path = tmp_path / "pend"
    assert mimic.write_dataset(str(path), "Pendulum-v1", [ep], dataset_id="pendulum/sine-v0") == 1
    assert os.path.exists(path / "data" / "metadata.json")
    back = mimic.read_dataset(str(path))["episodes"][0]
    np.testing.assert_array_equal(back["actions"], ep["actions"])
    np.testing.assert_array_equal(back["observations"], ep["observations"])
    with pytest.raises(mimic.MimicError, match="exists"):
        mimic.write_dataset(str(path), "Pendulum-v1", [ep])
    bad = dict(ep, rewards=np.array(rews[:-1]))
    with pytest.raises(mimic.MimicError, match="episode 0"):
        mimic.write_dataset(str(tmp_path / "bad.parquet"), "Pendulum-v1", [bad])


def _mimic_bin():
    return os.environ.get("MIMIC_BIN")


@pytest.mark.skipif(not _mimic_bin(), reason="set MIMIC_BIN to the mimic binary to test run folders")
def test_load_policy_of_a_bc_run(tmp_path):
    # A BC run trained by the CLI on the heuristic expert's demonstrations, loaded from Python:
    # SB3-style predict, and a greedy episode that balances (random actions average about 22).
    demos = tmp_path / "demos.parquet"
    run = tmp_path / "bc"
    subprocess.run([_mimic_bin(), "collect", "--env", "CartPole-v1", "--expert", "heuristic", "--episodes", "5", "--out", str(demos)], check=True, capture_output=True)
    subprocess.run([_mimic_bin(), "bc", "--env", "CartPole-v1", "--demos", str(demos), "--out", str(run)], check=True, capture_output=True)
    policy = mimic.load_policy(str(run))
    env = mimic.make("CartPole-v1")
    obs, _ = env.reset(seed=2_000_000_000_000_000_000)
    total = 0.0
    while True:
        a, state = policy.predict(obs)
        assert state is None
        obs, r, te, tr, _ = env.step(a)
        total += r
        if te or tr:
            break
    assert total >= 475
    batch, _ = policy.predict(np.zeros((3, 4), np.float32))
    assert batch.shape == (3,)


def test_dagger_from_python_with_a_callable_expert(tmp_path):
    # DAgger with a Python expert (the CartPole lean rule) through mimic's trainer, seed 0: the
    # best round, scored on report episodes it was not chosen on, balances the pole (≥ 475;
    # random actions average about 22). The callable is queried on the learner's own states.
    calls = []

    def lean(obs, state):
        calls.append(1)
        return int(obs[2] + 0.5 * obs[3] > 0)

    r = mimic.dagger("CartPole-v1", lean, rounds=4, seed=0, report_episodes=10, out=str(tmp_path / "run"))
    assert len(r["rounds"]) == 4
    assert len(calls) == r["rounds"][-1]["labels_used"]
    best = np.mean(r["report"]["best"])
    assert best >= 475, r["report"]
    assert r["report"]["first_seed"] == 2_000_000_000_000_000_000
    env = mimic.make("CartPole-v1")
    obs, _ = env.reset(seed=2_000_000_000_000_000_000)
    a, _ = r["policy"].predict(obs)
    assert a in (0, 1)
    assert (tmp_path / "run" / "state.json").exists()


@pytest.mark.skipif(not _mimic_bin(), reason="set MIMIC_BIN to the mimic binary to run BC/DQN from Python")
def test_bc_and_dqn_runs_from_python(tmp_path):
    # mimic.bc and mimic.train run the CLI's own trainers (same presets, --set overrides, run
    # folders) and load the run back. BC on 5 heuristic episodes balances CartPole (random ≈ 22);
    # DQN is checked for what a short run can show: it honours --set and the folder reloads.
    demos = tmp_path / "demos.parquet"
    mimic.collect("CartPole-v1", "heuristic", episodes=5, seed=0, out=str(demos))
    result, policy = mimic.bc("CartPole-v1", str(demos), str(tmp_path / "bc"), set={"epochs": 20})
    assert result["labels"] == 2500 and result["epochs"] <= 20 and result["mean_return"] >= 475
    assert "epochs = 20" in (tmp_path / "bc" / "config.toml").read_text()
    env = mimic.make("CartPole-v1")
    obs, _ = env.reset(seed=2_000_000_000_000_000_001)
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(policy.predict(obs)[0])
        total, done = total + r, term or trunc
    assert total >= 475
    result, q = mimic.train("dqn", "CartPole-v1", str(tmp_path / "dqn"), preset="zoo", steps=2000,
                            set={"learning_starts": 500, "eval_freq": 0})
    assert result["algo"] == "DQN" and result["requested_timesteps"] == 2000 and result["timesteps"] >= 2000
    assert "learning_starts = 500" in (tmp_path / "dqn" / "config.toml").read_text()
    a, _ = q.predict(obs)
    assert a in (0, 1)
    with pytest.raises(mimic.MimicError, match="nonsense"):
        mimic.train("dqn", "CartPole-v1", str(tmp_path / "dqn2"), set={"nonsense": 1})
