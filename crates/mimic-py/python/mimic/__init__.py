"""mimic from Python: Gymnasium environments at Rust speed, Minari-layout datasets, experts.

``mimic.make(id)`` returns a real :class:`gymnasium.Env` whose dynamics run in Rust and match
Gymnasium's own environments number for number (seeds included); ``mimic.make_vec(id, n)`` is a
:class:`gymnasium.vector.VectorEnv` that steps all copies in Rust with the GIL released. Every
mimic id is also registered with Gymnasium under the ``mimic/`` namespace, so
``gymnasium.make("mimic/CartPole-v1")`` works too.

Datasets are mimic's (and Minari's) Parquet layout: :func:`read_dataset`, :func:`write_dataset`,
and :func:`collect` records an expert (a mimic expert spec or any Python callable
``f(observation, state) -> action``). :func:`load_policy` loads a mimic run folder (``mimic bc``,
``mimic dagger``, ``mimic train dqn`` ...) as a policy with Stable-Baselines3's ``predict``.

Errors from the Rust library are raised as :class:`MimicError` with the library's message.
"""

from __future__ import annotations

from typing import Any, Optional, Tuple

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from ._core import MimicError, env_ids

__all__ = [
    "MimicError",
    "MimicEnv",
    "MimicVectorEnv",
    "Policy",
    "bc",
    "cli",
    "collect",
    "dagger",
    "env_ids",
    "load_policy",
    "make",
    "make_vec",
    "read_dataset",
    "train",
    "write_dataset",
]
__version__ = _core.__version__

NAMESPACE = "mimic"


def _space(d: dict) -> spaces.Space:
    if d["kind"] == "discrete":
        return spaces.Discrete(int(d["n"]))
    return spaces.Box(low=d["low"].reshape(d["shape"]), high=d["high"].reshape(d["shape"]), dtype=np.float32)


def _check_kwargs(id: str, kwargs: dict) -> Tuple[Optional[str], str]:
    """``render_mode`` and the env's own kwargs as the ``key=value,...`` string that mimic's
    ``--env-kwargs`` takes (the Rust env checks the keys and values and names the valid ones)."""
    render_mode = kwargs.pop("render_mode", None)
    if render_mode not in (None, "ansi"):
        raise MimicError(f"{id}: render_mode {render_mode!r} is not supported: mimic renders text frames (render_mode='ansi')")
    pairs = []
    for k, v in sorted(kwargs.items()):
        v = str(v).lower() if isinstance(v, bool) else str(v)
        if any(c in str(k) + v for c in ",="):
            raise MimicError(f"{id}: keyword argument {k}={v!r}: names and values may not contain ',' or '='")
        pairs.append(f"{k}={v}")
    return render_mode, ",".join(pairs)


class MimicEnv(gymnasium.Env):
    """A mimic environment as a :class:`gymnasium.Env` (made by :func:`make`).

    The time limit is the Rust env's own (as ``gymnasium.make`` adds it), so ``truncated`` comes
    from Rust. Observations are float32 arrays, or ints for ``Discrete`` observation spaces.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 30}

    def __init__(self, id: str, render_mode: Optional[str] = None, **kwargs: Any):
        kwargs = dict(kwargs, render_mode=render_mode)
        self.render_mode, self.env_kwargs = _check_kwargs(id, kwargs)
        self._env = _core.Env(id, self.env_kwargs)
        spec = self._env.spec()
        self.mimic_id = id
        self.observation_space = _space(spec["observation_space"])
        self.action_space = _space(spec["action_space"])
        self.max_episode_steps = spec["max_episode_steps"]
        self.reward_threshold = spec["reward_threshold"]
        self._discrete_obs = isinstance(self.observation_space, spaces.Discrete)
        self._discrete_act = isinstance(self.action_space, spaces.Discrete)
        self._seeded = False

    def _obs(self, o: np.ndarray):
        return int(o[0]) if self._discrete_obs else o

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        # Gymnasium's contract: reset(seed=s) reseeds, reset() continues the generator. The Rust env
        # holds the generator; super().reset seeds self.np_random for anyone who samples spaces.
        super().reset(seed=seed)
        if seed is not None and seed < 0:
            raise MimicError(f"seed must be non-negative, got {seed}")
        if seed is None and not self._seeded:
            # Gymnasium seeds an unseeded first reset from OS entropy (super().reset made
            # self.np_random so); the Rust env takes its seed from there. Pass seed= to reproduce.
            seed = int(self.np_random.integers(0, 2**63))
        self._seeded = True
        return self._obs(self._env.reset(seed)), {}

    def step(self, action):
        if self._discrete_act:
            action = int(action)
        obs, reward, terminated, truncated = self._env.step(action)
        return self._obs(obs), float(reward), bool(terminated), bool(truncated), {}

    def render(self):
        if self.render_mode == "ansi":
            return self._env.render()
        return None

    def state(self) -> np.ndarray:
        """The simulator's full (privileged) state, as an expert reads it."""
        return self._env.state()


class MimicVectorEnv(VectorEnv):
    """``num_envs`` copies of a mimic env stepped together in Rust (made by :func:`make_vec`).

    Autoreset is Gymnasium's default ``AutoresetMode.NEXT_STEP``: the step after an episode ends
    resets that copy, ignores its action and returns reward 0. With
    ``autoreset_mode=AutoresetMode.SAME_STEP`` (or ``"same_step"``) the step that ends an episode
    resets the copy at once and returns the reset observation, the final one in
    ``info["final_obs"]`` (an object array, ``None`` for copies that did not end; mask
    ``info["_final_obs"]``), as Gymnasium's ``SyncVectorEnv`` does in that mode; this is the
    convention of Stable-Baselines3's ``VecEnv`` (:mod:`mimic.sb3`). ``reset(seed=s)`` seeds copy
    i with ``s + i``. Returned arrays are copies unless ``copy=False``, in which case they are the
    env's buffers, overwritten by the next step.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["ansi"]}

    def __init__(self, id: str, num_envs: int, copy: bool = True, parallel: bool = False, render_mode=None,
                 autoreset_mode=AutoresetMode.NEXT_STEP, **kwargs):
        kwargs = dict(kwargs, render_mode=render_mode)
        self.render_mode, self.env_kwargs = _check_kwargs(id, kwargs)
        mode = autoreset_mode
        if isinstance(mode, str):  # "same_step" / "next_step" (the enum's names) or its values
            mode = AutoresetMode[mode.upper()] if mode.upper() in AutoresetMode.__members__ else AutoresetMode(mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise MimicError(f"{id}: autoreset_mode {autoreset_mode!r} is not supported: mimic vector envs "
                             "autoreset NEXT_STEP (Gymnasium's default) or SAME_STEP")
        self.autoreset_mode = mode
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self._same_step = mode == AutoresetMode.SAME_STEP
        self._venv = _core.VecEnv(id, int(num_envs), parallel, self._same_step, self.env_kwargs)
        spec = self._venv.spec()
        self.num_envs = int(num_envs)
        self.single_observation_space = _space(spec["observation_space"])
        self.single_action_space = _space(spec["action_space"])
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._copy = copy
        self._obs, self._rew, self._term, self._trunc, self._autoreset = self._venv.buffers()
        self._final = self._venv.final_obs()
        self._discrete_obs = isinstance(self.single_observation_space, spaces.Discrete)
        self.mimic_id = id
        self._seeded = False

    def _out_obs(self):
        o = self._obs[:, 0].astype(np.int64) if self._discrete_obs else self._obs
        return o.copy() if self._copy and not self._discrete_obs else o

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        if isinstance(seed, (list, tuple)):
            raise MimicError("mimic vector envs take one integer seed (copy i gets seed + i)")
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, 2**62))  # as MimicEnv.reset: Gymnasium's entropy
        self._seeded = True
        self._venv.reset(seed)
        return self._out_obs(), {}

    def step(self, actions):
        self._venv.step(np.asarray(actions))
        info = self._final_info() if self._same_step else {}
        if self._copy:
            return self._out_obs(), self._rew.copy(), self._term.copy(), self._trunc.copy(), info
        return self._out_obs(), self._rew, self._term, self._trunc, info

    def _final_info(self) -> dict:
        ended = self._term | self._trunc
        if not ended.any():
            return {}
        fin = self._final
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended):
            final_obs[i] = int(fin[i, 0]) if self._discrete_obs else fin[i].copy()
        return {"final_obs": final_obs, "_final_obs": ended.copy(), "final_info": {}, "_final_info": ended.copy()}

    def render(self):
        if self.render_mode == "ansi":
            return tuple(self._venv.render(i) for i in range(self.num_envs))
        return None


def make(id: str, **kwargs: Any) -> MimicEnv:
    """Make mimic environment ``id`` (``mimic.env_ids()`` lists them) as a :class:`gymnasium.Env`.

    Gymnasium's wrappers are not added (the time limit is the Rust env's own);
    ``gymnasium.make("mimic/" + id)`` gives the same env behind Gymnasium's usual wrappers.
    """
    if id.startswith(NAMESPACE + "/"):
        id = id[len(NAMESPACE) + 1 :]
    return MimicEnv(id, **kwargs)


def make_vec(id: str, num_envs: int, **kwargs: Any) -> MimicVectorEnv:
    """``num_envs`` copies of mimic env ``id`` as a :class:`gymnasium.vector.VectorEnv`."""
    if id.startswith(NAMESPACE + "/"):
        id = id[len(NAMESPACE) + 1 :]
    return MimicVectorEnv(id, num_envs, **kwargs)


def _register() -> None:
    for env_id in env_ids():
        name = f"{NAMESPACE}/{env_id}"
        if name in gymnasium.registry:
            continue
        gymnasium.register(
            id=name,
            entry_point="mimic:MimicEnv",
            kwargs={"id": env_id},
            vector_entry_point="mimic:MimicVectorEnv",
            # The Rust env carries its own time limit; Gymnasium must not add a second one.
            max_episode_steps=None,
        )


_register()


def read_dataset(path: str) -> dict:
    """Read a Minari dataset: one ``.parquet`` file or a dataset folder in any of Minari's formats
    (``"parquet"`` and ``"arrow"`` by mimic's reader, ``"hdf5"`` through h5py:
    :mod:`mimic.minari_convert`).

    Returns ``{"metadata": {...}, "episodes": [{"observations": (T+1, d) float32,
    "actions": (T,) int64 or (T, k) float32, "rewards": (T,) float64, "terminations": (T,) bool,
    "truncations": (T,) bool, "seed": int or None}, ...]}``.
    """
    from . import minari_convert

    return minari_convert.read(path)


def write_dataset(path: str, env_id: str, episodes, dataset_id: str = "mimic/python-v0", algorithm_name: Optional[str] = None, overwrite: bool = False, env_kwargs: Optional[dict] = None) -> int:
    """Write episodes (dicts as :func:`read_dataset` returns them) for env ``env_id``.

    ``path`` ending in ``.parquet`` is one file, else a Minari dataset folder. An existing output
    is an error unless ``overwrite``. ``env_kwargs`` (as :func:`make` takes them) are recorded in
    the dataset's env spec. Returns the number of episodes written.
    """
    _, kw = _check_kwargs(env_id, dict(env_kwargs or {}))
    return _core.write_dataset(str(path), env_id, episodes, dataset_id, algorithm_name, overwrite, kw)


def collect(env_id: str, expert, episodes: int, seed: int = 0, out: Optional[str] = None, overwrite: bool = False,
            env_kwargs: Optional[dict] = None) -> dict:
    """Record ``episodes`` episodes of ``expert`` acting alone on ``env_id``.

    ``expert`` is a mimic expert spec (``"heuristic"``, ``"optimal"``, ``"search:8"``,
    ``"mpc:cem"``, ``"policy:RUN"``) or a callable ``f(observation, state) -> action`` that sees
    the learner's observation and the simulator's full state. Episode k is reset with seed
    ``seed + k``. The env is made with ``env_kwargs`` (as :func:`make` takes them; recorded in
    the dataset's env spec). Written to ``out`` if given; returned as :func:`read_dataset`
    returns it.
    """
    _, kw = _check_kwargs(env_id, dict(env_kwargs or {}))
    return _core.collect(env_id, expert, int(episodes), int(seed), None if out is None else str(out), overwrite, kw)


def dagger(env_id: str, expert, rounds: Optional[int] = None, seed: int = 0, report_episodes: int = 20, out: Optional[str] = None) -> dict:
    """DAgger (Ross, Gordon & Bagnell 2011) with ``expert`` on ``env_id``, as ``mimic dagger`` runs it.

    ``expert`` is a mimic expert spec or a callable ``f(observation, state) -> action``. The
    env's preset (CartPole, tabular, continuous actions) with ``rounds`` if given; episode seeds
    from the run seed (training, selection of the best round and the report use disjoint
    episodes). Returns ``{"rounds": [...], "best_round": i, "report": {"last": [...], "best":
    [...], "first_seed": s}, "policy": Policy}`` where the policy is the best round's.
    """
    r = _core.dagger(env_id, expert, rounds, int(seed), int(report_episodes), None if out is None else str(out))
    r["policy"] = Policy._wrap(r["policy"], env_id)
    return r


class Policy:
    """A mimic run folder's policy with Stable-Baselines3's ``predict``."""

    def __init__(self, run: str, env_id: str):
        self._init(_core.Policy(str(run), env_id), env_id)

    @classmethod
    def _wrap(cls, core_policy, env_id: str) -> "Policy":
        p = cls.__new__(cls)
        p._init(core_policy, env_id)
        return p

    def _init(self, core_policy, env_id: str) -> None:
        self._p = core_policy
        self.env_id = env_id
        space = _core.Env(env_id).spec()["observation_space"]
        self._obs_dim = int(np.prod(space["shape"])) if space["kind"] == "box" else 1

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """``(actions, None)`` for one observation or a batch (first axis), as SB3 returns them."""
        obs = np.asarray(observation, dtype=np.float32)
        d = self._obs_dim
        if obs.size == d:
            return self._p.act(obs.reshape(-1).tolist()), None
        rows = obs.reshape(-1, d)
        acts = [self._p.act(r.tolist()) for r in rows]
        return np.asarray(acts), None


def load_policy(run: str, env_id: Optional[str] = None) -> Policy:
    """Load run folder ``run`` as a :class:`Policy`; ``env_id`` defaults to the run's env."""
    if env_id is None:
        env_id = _run_env(run)
    return Policy(run, env_id)


def _run_env(run: str) -> str:
    import os

    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib  # type: ignore
    path = os.path.join(str(run), "run.toml")
    try:
        with open(path, "rb") as f:
            info = tomllib.load(f)
    except FileNotFoundError:
        raise MimicError(f"{path}: not found: is {run} a mimic run folder? (or pass env_id)") from None
    env = info.get("env")
    if not isinstance(env, str):
        raise MimicError(f"{path}: has no 'env' entry; pass env_id")
    return env


# Runs through the CLI: the same configs, presets, `--set` overrides and run folders as the
# `mimic` binary, because it is the binary that runs them.


def _binary(binary: Optional[str]) -> str:
    import os
    import shutil

    exe = binary or os.environ.get("MIMIC_BIN") or shutil.which("mimic")
    if not exe:
        raise MimicError("the mimic binary was not found: set MIMIC_BIN, put `mimic` on PATH "
                         "(cargo install --path crates/mimic-cli) or pass binary=")
    return exe


def cli(*args: str, binary: Optional[str] = None) -> dict:
    """Run ``mimic ARGS... --json`` and return its JSON result.

    The binary is ``binary``, else ``$MIMIC_BIN``, else ``mimic`` on ``PATH``. A failing command
    raises :class:`MimicError` with the binary's message.
    """
    import json
    import subprocess

    cmd = [_binary(binary), *[str(a) for a in args]]
    if "--json" not in cmd:
        cmd.append("--json")
    p = subprocess.run(cmd, capture_output=True, text=True, env=_quiet_env())
    if p.returncode != 0:
        raise MimicError(f"`{' '.join(cmd)}` failed: {p.stderr.strip() or p.stdout.strip()}")
    lines = [line for line in p.stdout.splitlines() if line.strip().startswith("{")]
    if not lines:
        raise MimicError(f"`{' '.join(cmd)}` printed no JSON result: {p.stdout.strip()[-500:]}")
    return json.loads(lines[-1])


def _quiet_env() -> dict:
    import os

    return dict(os.environ, MIMIC_NO_PROGRESS="1")


def _options(config: Optional[str], preset: Optional[str], set: Optional[dict], force: bool) -> list:
    args = []
    if config is not None:
        args += ["--config", str(config)]
    if preset is not None:
        args += ["--preset", preset]
    for k, v in (set or {}).items():
        args += ["--set", f"{k}={v}"]
    if force:
        args.append("--force")
    return args


def bc(env_id: str, demos: str, out: str, seed: int = 0, config: Optional[str] = None, preset: Optional[str] = None,
       set: Optional[dict] = None, force: bool = False, binary: Optional[str] = None) -> tuple:
    """Behavioural cloning as ``mimic bc`` runs it: ``(result, policy)``.

    ``demos`` is a Minari-layout Parquet dataset (:func:`collect`, :func:`write_dataset`);
    ``config`` a TOML file, ``preset`` a named preset, ``set`` ``{key: value}`` overrides (the
    CLI's ``--set``); the run folder ``out`` is loaded back as a :class:`Policy`.
    """
    r = cli("bc", "--env", env_id, "--demos", str(demos), "--out", str(out), "--seed", str(seed),
            *_options(config, preset, set, force), binary=binary)
    return r, load_policy(str(out), env_id)


def train(algo: str, env_id: str, out: str, seed: int = 0, steps: Optional[int] = None, config: Optional[str] = None,
          preset: Optional[str] = None, set: Optional[dict] = None, force: bool = False,
          binary: Optional[str] = None) -> tuple:
    """``mimic train ALGO`` (``dqn``, ``sarsa``, ``q-learning``, ``fqi``, ...): ``(result, policy)``.

    ``steps`` is the CLI's ``--steps`` where the algorithm takes it; the other options as in
    :func:`bc`. The run folder ``out`` is loaded back as a :class:`Policy` (the final network for
    DQN; ``mimic.load_policy`` loads it again later).
    """
    args = ["train", algo, "--env", env_id, "--out", str(out), "--seed", str(seed)]
    if steps is not None:
        args += ["--steps", str(steps)]
    r = cli(*args, *_options(config, preset, set, force), binary=binary)
    return r, load_policy(str(out), env_id)
