"""mimic with the Python peers: Stable-Baselines3 on mimic vector envs, SB3 models as experts,
Minari's ``recover_environment()`` on datasets mimic wrote.

These need torch + stable-baselines3 (>= 2.4, the releases for Gymnasium 1.x) and minari; each
test skips with the reason when its package is missing (CI installs only the package's own
requirements: torch is several GB).
"""

import os

import gymnasium
import numpy as np
import pytest

import mimic


def _need(module):
    return pytest.importorskip(module, reason=f"{module} is not installed (pip install stable-baselines3 minari; see docs/python.md)")


def _balance(obs, state=None):
    # The scripted CartPole rule of test_data.py: balances for all 500 steps.
    return int(obs[2] + 0.5 * obs[3] > 0)


def _greedy_returns(predict, episodes, seed):
    env = mimic.make("CartPole-v1")
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(predict(obs))
            total += r
            done = term or trunc
        out.append(total)
    return out


def test_sb3_vec_env_follows_sb3_s_conventions():
    # Stepped with the balancing rule, every copy is truncated at step 500: SB3 must see
    # dones, TimeLimit.truncated and the final observation, which must be the one a single
    # Gymnasium env reaches from the same seed (and not the reset observation that obs holds).
    _need("stable_baselines3")
    import mimic.sb3

    n = 3
    venv = mimic.sb3.SB3VecEnv(mimic.make_vec("CartPole-v1", n))
    venv.seed(10)
    obs = venv.reset()
    assert obs.shape == (n, 4) and obs.dtype == np.float32
    singles = [gymnasium.make("CartPole-v1") for _ in range(n)]
    ref = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(obs, ref)
    for t in range(500):
        acts = np.array([_balance(o) for o in obs])
        venv.step_async(acts)
        obs, rewards, dones, infos = venv.step_wait()
        ref = [e.step(int(a)) for e, a in zip(singles, acts)]
        assert rewards.dtype == np.float32 and rewards.shape == (n,)
        if t < 499:
            assert not dones.any()
            np.testing.assert_array_equal(obs, np.stack([r[0] for r in ref]))
    assert dones.all()
    for i in range(n):
        assert infos[i]["TimeLimit.truncated"] is True
        np.testing.assert_array_equal(infos[i]["terminal_observation"], ref[i][0])
        assert np.abs(obs[i]).max() <= 0.05  # obs already holds the next episode's reset state
    assert venv.env_is_wrapped(gymnasium.Wrapper) == [False] * n
    assert venv.get_attr("render_mode") == [None] * n


@pytest.fixture(scope="module")
def ppo_model():
    _need("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    import mimic.sb3

    torch.set_num_threads(1)
    venv = mimic.sb3.SB3VecEnv(mimic.make_vec("CartPole-v1", 8))
    # SB3's PPO defaults, with rollouts of 128 steps x 8 copies; 16,384 env steps (16 updates).
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=16_384)
    return model


def test_sb3_ppo_learns_on_mimic_make_vec(ppo_model):
    # Seed 0, 16,384 steps: the greedy policy's mean over 10 report-style episodes. A random
    # policy averages about 22 on CartPole and the untrained PPO network about the same; 150
    # is far above both (measured for this seed: see docs/python.md), below the 500 cap that
    # longer training reaches.
    assert ppo_model.num_timesteps >= 16_384
    returns = _greedy_returns(lambda o: int(ppo_model.predict(o, deterministic=True)[0]), 10, 2_000_000)
    assert np.mean(returns) >= 150, returns


def test_sb3_dqn_trains_on_mimic_make_vec():
    # A few thousand DQN steps on 4 copies. DQN does not learn CartPole that fast, so this checks
    # the adapter's semantics inside SB3's replay buffer: every transition stored as terminal
    # (done and not a time-out) must end in a state where CartPole terminates (|x| > 2.4 or
    # |theta| > 12 degrees), i.e. the final observation, not the reset observation.
    _need("stable_baselines3")
    import torch
    from stable_baselines3 import DQN

    import mimic.sb3

    torch.set_num_threads(1)
    venv = mimic.sb3.SB3VecEnv(mimic.make_vec("CartPole-v1", 4))
    model = DQN("MlpPolicy", venv, learning_starts=500, train_freq=4, gradient_steps=1, buffer_size=10_000,
                seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=4_000)
    assert model.num_timesteps >= 4_000 and model._n_updates > 0
    buf = model.replay_buffer
    size = buf.buffer_size if buf.full else buf.pos
    dones = buf.dones[:size].reshape(-1).astype(bool)
    nxt = buf.next_observations[:size].reshape(-1, 4)
    obs = buf.observations[:size].reshape(-1, 4)
    assert dones.sum() > 50  # random-ish play ends an episode every ~20 steps
    terminal = nxt[dones]
    assert ((np.abs(terminal[:, 0]) > 2.4) | (np.abs(terminal[:, 2]) > 12 * 2 * np.pi / 360)).all()
    # And a non-terminal transition's next state is close to its state (one 0.02 s step), which
    # a reset observation in its place would break.
    step = np.abs(nxt[~dones] - obs[~dones])[:, [0, 2]].max()
    assert step < 0.1, step


def test_an_sb3_model_is_an_expert_for_collect_and_dagger(ppo_model, tmp_path):
    import mimic.sb3

    expert = mimic.sb3.expert(ppo_model)
    data = mimic.collect("CartPole-v1", expert, episodes=3, seed=40, out=str(tmp_path / "sb3.parquet"))
    for ep in data["episodes"]:
        want = [int(ppo_model.predict(o, deterministic=True)[0]) for o in ep["observations"][:-1]]
        np.testing.assert_array_equal(ep["actions"], want)
    expert_mean = np.mean([len(ep["rewards"]) for ep in data["episodes"]])
    r = mimic.dagger("CartPole-v1", expert, rounds=3, seed=0, report_episodes=10)
    assert len(r["rounds"]) == 3
    # The learner imitates the PPO expert: its best round reaches at least half the expert's
    # return (the expert's own episodes above; random play averages about 22).
    best = np.mean(r["report"]["best"])
    assert best >= 0.5 * expert_mean and best > 100, (best, expert_mean)


def _replays_in(env, ep):
    obs, _ = env.reset(seed=int(ep["seed"]))
    np.testing.assert_array_equal(obs, ep["observations"][0])
    for t, a in enumerate(ep["actions"]):
        obs, r, term, trunc, _ = env.step(a)
        np.testing.assert_array_equal(obs, ep["observations"][t + 1])
        assert r == ep["rewards"][t]
        assert (term, trunc) == (bool(ep["terminations"][t]), bool(ep["truncations"][t]))


def test_minari_recovers_gymnasium_s_env_from_a_mimic_dataset(tmp_path):
    # minari 0.5.4 read mimic's folders but recover_environment() failed ("CartPole-v1 registered
    # but entry_point is not specified"): the metadata now carries Gymnasium's spec, and the
    # recovered env is Gymnasium's own CartPole, which replays the recorded episodes bit for bit.
    minari = _need("minari")
    out = tmp_path / "cartpole-demo"
    mimic.collect("CartPole-v1", _balance, episodes=2, seed=7, out=str(out))
    ds = minari.MinariDataset(str(out / "data"))
    assert ds.total_episodes == 2
    env = ds.recover_environment()
    assert env.spec.entry_point == gymnasium.spec("CartPole-v1").entry_point
    assert env.spec.max_episode_steps == 500
    assert not isinstance(env.unwrapped, mimic.MimicEnv)
    data = mimic.read_dataset(str(out))
    for ep in data["episodes"]:
        _replays_in(env, ep)
    for ep in ds.iterate_episodes():
        assert len(ep.actions) in (len(e["actions"]) for e in data["episodes"])


def test_minari_recovers_a_mimic_only_env_through_the_package(tmp_path):
    # mimic's own envs (no Gymnasium counterpart) resolve to mimic:MimicEnv.
    minari = _need("minari")
    out = tmp_path / "gridworld-demo"
    mimic.collect("GridWorld-v0", "optimal", episodes=2, seed=3, out=str(out))
    env = minari.MinariDataset(str(out / "data")).recover_environment()
    assert isinstance(env.unwrapped, mimic.MimicEnv) and env.unwrapped.mimic_id == "GridWorld-v0"
    for ep in mimic.read_dataset(str(out))["episodes"]:
        _replays_in(env, ep)


def test_minari_recovers_a_mimic_env_with_its_kwargs(tmp_path):
    # A dataset of an env made with kwargs records them in its env spec; recover_environment()
    # makes the same env (8 lidar beams, a 20-step limit), not the default one.
    minari = _need("minari")
    out = tmp_path / "racing-demo"
    steer_ahead = lambda obs, state=None: [0.0, 0.3]
    mimic.collect("Racing-v0", steer_ahead, episodes=1, seed=0, out=str(out),
                  env_kwargs={"beams": 8, "max_steps": 20})
    assert mimic.read_dataset(str(out))["metadata"]["env_kwargs"] == "beams=8,max_steps=20"
    env = minari.MinariDataset(str(out / "data")).recover_environment()
    assert isinstance(env.unwrapped, mimic.MimicEnv) and env.unwrapped.env_kwargs == "beams=8,max_steps=20"
    assert env.observation_space.shape == mimic.make("Racing-v0", beams=8).observation_space.shape
    assert env.spec.max_episode_steps == 20


@pytest.mark.parametrize("data_format", ["hdf5", "arrow", "parquet"])
def test_datasets_minari_s_data_collector_writes_in_each_format_train_mimic_bc(tmp_path, monkeypatch, data_format):
    # Minari 0.5.4's DataCollector writes "hdf5" by default (its published datasets' format) or
    # "arrow"/"parquet"; mimic used to refuse the first two. mimic.read_dataset reads each (hdf5
    # through h5py), the episodes are Minari's own, and `mimic bc --demos` trains on them (after
    # `python -m mimic.minari_convert` for hdf5, which the Rust binary does not read).
    minari = _need("minari")
    if data_format == "hdf5":
        _need("h5py")
    import subprocess
    import sys
    from minari import DataCollector

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    env = DataCollector(gymnasium.make("CartPole-v1"), data_format=data_format)
    for k in range(3):
        obs, _ = env.reset(seed=20 + k)
        done = False
        while not done:
            obs, _, term, trunc, _ = env.step(_balance(obs))
            done = term or trunc
    ds = env.create_dataset(dataset_id=f"cartpole/mimic-{data_format}-v0", algorithm_name="balance")
    root = tmp_path / "minari" / "cartpole" / f"mimic-{data_format}-v0"
    meta = __import__("json").loads((root / "data" / "metadata.json").read_text())
    assert meta["data_format"] == data_format

    data = mimic.read_dataset(str(root))
    assert data["metadata"]["env_id"] == "CartPole-v1"
    theirs = list(ds.iterate_episodes())
    assert len(data["episodes"]) == len(theirs) == 3
    for mine, ref in zip(data["episodes"], theirs):
        np.testing.assert_array_equal(mine["observations"], ref.observations)
        np.testing.assert_array_equal(mine["actions"], ref.actions)
        np.testing.assert_array_equal(mine["rewards"], ref.rewards)
        np.testing.assert_array_equal(mine["terminations"], ref.terminations)
        np.testing.assert_array_equal(mine["truncations"], ref.truncations)

    demos = root
    if data_format == "hdf5":
        demos = tmp_path / "demos.parquet"
        r = subprocess.run([sys.executable, "-m", "mimic.minari_convert", str(root), str(demos)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert mimic.read_dataset(str(demos))["episodes"][0]["rewards"].sum() == theirs[0].rewards.sum()
    mimic_bin = os.environ.get("MIMIC_BIN", "mimic")
    r = subprocess.run([mimic_bin, "bc", "--env", "CartPole-v1", "--demos", str(demos), "--out",
                        str(tmp_path / "bc"), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "bc" / "policy.safetensors").is_file()
