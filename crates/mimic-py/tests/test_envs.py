"""mimic's Python envs against Gymnasium itself, in the same process."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mimic

CLASSIC = ["CartPole-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Acrobot-v1", "Pendulum-v1"]
TOYTEXT = ["FrozenLake-v1", "FrozenLake8x8-v1", "CliffWalking-v1"]


def _actions(space, n, seed):
    # A fixed action sequence, the same for both envs. Continuous actions are float32 and
    # sometimes outside the bounds (both envs clip them).
    rng = np.random.default_rng(seed)
    if isinstance(space, gymnasium.spaces.Discrete):
        return [int(a) for a in rng.integers(0, space.n, size=n)]
    low, high = space.low, space.high
    return [(rng.uniform(low * 1.5, high * 1.5)).astype(np.float32) for _ in range(n)]


@pytest.mark.parametrize("env_id", CLASSIC + TOYTEXT)
def test_same_numbers_as_gymnasium(env_id):
    # Same seeds and actions give the same observations, rewards and flags, bit for bit, through
    # episode ends (reset with the next seed), over 600 steps (past CartPole's 500-step limit).
    ours, theirs = mimic.make(env_id), gymnasium.make(env_id)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    for seed in (0, 7, 123456):
        o1, _ = ours.reset(seed=seed)
        o2, _ = theirs.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        episode = 0
        for a in _actions(theirs.action_space, 600, seed):
            r1 = ours.step(a)
            r2 = theirs.step(a)
            np.testing.assert_array_equal(r1[0], r2[0])
            assert r1[1] == pytest.approx(r2[1], abs=0, rel=1e-12), (env_id, seed)
            assert r1[2:4] == r2[2:4]
            if r1[2] or r1[3]:
                episode += 1
                o1, _ = ours.reset(seed=seed + 1000 * episode)
                o2, _ = theirs.reset(seed=seed + 1000 * episode)
                np.testing.assert_array_equal(o1, o2)


@pytest.mark.parametrize("env_id", CLASSIC + TOYTEXT)
def test_passes_gymnasiums_env_checker(env_id):
    check_env(mimic.make(env_id), skip_render_check=True)


def test_registered_with_gymnasium():
    env = gymnasium.make("mimic/CartPole-v1")
    obs, _ = env.reset(seed=3)
    ref, _ = gymnasium.make("CartPole-v1").reset(seed=3)
    np.testing.assert_array_equal(obs, ref)
    assert "mimic/Pendulum-v1" in gymnasium.registry


def test_render_ansi_and_state():
    env = mimic.make("FrozenLake-v1", render_mode="ansi")
    env.reset(seed=0)
    frame = env.render()
    assert frame.count("\n") == 4 and "H" in frame and "G" in frame
    cart = mimic.make("CartPole-v1")
    obs, _ = cart.reset(seed=1)
    np.testing.assert_allclose(cart.state(), obs, rtol=1e-6)


def test_errors_are_mimic_errors_with_the_librarys_message():
    with pytest.raises(mimic.MimicError, match="unknown environment id 'Nope-v0'.*CartPole-v1"):
        mimic.make("Nope-v0")
    with pytest.raises(mimic.MimicError, match="CartPole-v1 takes no kwargs.*Racing-v0"):
        mimic.make("CartPole-v1", gravity=3.0)
    with pytest.raises(mimic.MimicError, match="unknown kwarg 'wheels'.*beams"):
        mimic.make("Racing-v0", wheels=3)
    env = mimic.make("CartPole-v1")
    with pytest.raises(mimic.MimicError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(mimic.MimicError, match="not in the action space"):
        env.step(5)


def test_vector_env_matches_single_envs_with_next_step_autoreset():
    n = 4
    venv = mimic.make_vec("CartPole-v1", n)
    assert isinstance(venv, gymnasium.vector.VectorEnv)
    singles = [gymnasium.make("CartPole-v1") for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    ref = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(obs, ref)
    rng = np.random.default_rng(0)
    pending = [False] * n
    for _ in range(300):
        acts = rng.integers(0, 2, size=n)
        obs, rew, term, trunc, _ = venv.step(acts)
        for i, e in enumerate(singles):
            if pending[i]:
                # NEXT_STEP autoreset: the action is ignored, the copy resets (its generator
                # continues), reward 0, both flags false.
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(int(acts[i]))
            np.testing.assert_array_equal(obs[i], o)
            assert (rew[i], term[i], trunc[i]) == (r, te, tr)
            pending[i] = te or tr


def test_vector_env_continuous_and_shapes():
    venv = mimic.make_vec("Pendulum-v1", 3)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 3) and obs.dtype == np.float32
    obs, rew, term, trunc, _ = venv.step(np.zeros((3, 1), dtype=np.float32))
    assert rew.shape == (3,) and rew.dtype == np.float64
    with pytest.raises(mimic.MimicError, match="shape"):
        venv.step(np.zeros((2, 1), dtype=np.float32))


@pytest.mark.parametrize("env_id", ["CartPole-v1", "FrozenLake-v1"])
def test_same_step_autoreset_matches_gymnasium_sync_vector_env(env_id):
    # AutoresetMode.SAME_STEP (what SB3's VecEnv expects): the step that ends an episode returns
    # the reset observation, the final one in info["final_obs"], exactly as Gymnasium's
    # SyncVectorEnv in that mode, copy by copy, through many episode ends.
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    n = 4
    ours = mimic.make_vec(env_id, n, autoreset_mode="same_step")
    theirs = SyncVectorEnv([lambda: gymnasium.make(env_id) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    assert ours.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    o1, _ = ours.reset(seed=3)
    o2, _ = theirs.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(700):
        a = rng.integers(0, theirs.single_action_space.n, size=n)
        r1, r2 = ours.step(a), theirs.step(a)
        for k in range(4):
            np.testing.assert_array_equal(r1[k], r2[k])
        done = r2[2] | r2[3]
        if done.any():
            ended += int(done.sum())
            np.testing.assert_array_equal(r1[4]["_final_obs"], r2[4]["_final_obs"])
            for i in np.flatnonzero(done):
                np.testing.assert_array_equal(r1[4]["final_obs"][i], r2[4]["final_obs"][i])
        else:
            assert "final_obs" not in r1[4]
    assert ended > 20
    with pytest.raises(mimic.MimicError, match="autoreset_mode"):
        mimic.make_vec(env_id, 2, autoreset_mode=AutoresetMode.DISABLED)


def test_kwargs_reach_the_rust_env_as_env_kwargs_does():
    # Racing-v0 takes kwargs (`--env-kwargs beams=8,max_steps=20` on the command line): 8 lidar
    # beams instead of 32 shrink the observation by 24, and the time limit follows max_steps.
    default = mimic.make("Racing-v0")
    small = mimic.make("Racing-v0", beams=8, max_steps=20)
    assert small.env_kwargs == "beams=8,max_steps=20"
    assert default.observation_space.shape[0] - small.observation_space.shape[0] == 24
    assert small.max_episode_steps == 20
    venv = mimic.make_vec("Racing-v0", 2, beams=8)
    assert venv.single_observation_space.shape == (small.observation_space.shape[0],)
    with pytest.raises(mimic.MimicError, match="may not contain"):
        mimic.make("Racing-v0", track="a,b")
