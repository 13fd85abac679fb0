"""Stable-Baselines3 on mimic envs, and SB3 models as mimic experts.

SB3 steps vector environments through its own :class:`~stable_baselines3.common.vec_env.VecEnv`
interface, not Gymnasium's ``VectorEnv``; :class:`SB3VecEnv` is that adapter for
:func:`mimic.make_vec` (all copies still step in Rust with the GIL released)::

    import mimic, mimic.sb3
    from stable_baselines3 import PPO
    venv = mimic.sb3.SB3VecEnv(mimic.make_vec("CartPole-v1", 8))
    model = PPO("MlpPolicy", venv, seed=0).learn(20_000)

SB3's conventions, which the adapter follows: an ended copy is reset within the step that ends
it (Gymnasium's ``SAME_STEP`` autoreset: the adapter switches the vector env to it), the final
observation is in ``infos[i]["terminal_observation"]``, ``dones = terminated | truncated`` and
``infos[i]["TimeLimit.truncated"]`` says the episode was cut by the time limit rather than ended
(SB3 bootstraps from those), rewards are float32, and ``seed(s)`` before ``reset()`` seeds copy i
with ``s + i`` (SB3's ``VecEnv.seed`` rule, also mimic's).

:func:`expert` turns a trained SB3 model into an expert for :func:`mimic.collect` and
:func:`mimic.dagger`.

This module imports ``stable_baselines3`` (and so torch); the rest of mimic does not need them.
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from . import MimicError, MimicVectorEnv, make_vec

__all__ = ["SB3VecEnv", "expert", "make_sb3_vec"]


class SB3VecEnv(VecEnv):
    """A :class:`mimic.MimicVectorEnv` behind Stable-Baselines3's ``VecEnv`` interface.

    ``venv`` must not have been stepped yet: the adapter switches it to same-step autoreset.
    """

    def __init__(self, venv: MimicVectorEnv):
        if not isinstance(venv, MimicVectorEnv):
            raise MimicError(f"SB3VecEnv wraps a mimic.make_vec(...) env, got {type(venv).__name__}")
        if not venv._same_step:
            # Same copies, same seeds: rebuild the Rust side in SAME_STEP mode (cheap, nothing stepped).
            venv = MimicVectorEnv(venv.mimic_id, venv.num_envs, copy=True, render_mode=venv.render_mode,
                                  autoreset_mode=AutoresetMode.SAME_STEP)
        self.venv = venv
        self._actions: Optional[np.ndarray] = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        if hasattr(self, "_reset_options"):
            self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise MimicError("step_wait() without step_async()")
        obs, rewards, term, trunc, info = self.venv.step(self._actions)
        self._actions = None
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = info["final_obs"]
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = final[i]
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def render(self, mode: Optional[str] = None):
        return self.venv.render()

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        # The copies share their settings; attributes are the vector env's single-copy ones.
        single = {"render_mode": self.venv.render_mode, "observation_space": self.observation_space,
                  "action_space": self.action_space, "spec": None}
        if attr_name in single:
            value = single[attr_name]
        elif hasattr(self.venv, attr_name):
            value = getattr(self.venv, attr_name)
        else:
            raise AttributeError(f"mimic vector env has no attribute {attr_name!r}")
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise MimicError(f"mimic vector envs do not support set_attr({attr_name!r}): their copies run in Rust")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise MimicError(f"mimic vector envs do not support env_method({method_name!r}): their copies run in Rust")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        # No Gymnasium wrappers run around mimic's copies (the time limit is the Rust env's own).
        return [False for _ in self._indices(indices)]


def make_sb3_vec(env_id: str, num_envs: int) -> SB3VecEnv:
    """``SB3VecEnv(mimic.make_vec(env_id, num_envs))``."""
    return SB3VecEnv(make_vec(env_id, num_envs, autoreset_mode=AutoresetMode.SAME_STEP))


def expert(model, deterministic: bool = True) -> Callable[[np.ndarray, np.ndarray], Any]:
    """An SB3 model (``model.predict``) as an expert callable ``f(observation, state)``.

    The model sees the learner's observation (the privileged state is ignored). Discrete actions
    come back as ints, Box actions as float32 arrays.
    """

    def act(observation, state):
        a, _ = model.predict(np.asarray(observation, dtype=np.float32), deterministic=deterministic)
        a = np.asarray(a)
        if np.issubdtype(a.dtype, np.integer):
            return int(a.reshape(-1)[0])
        return a.astype(np.float32).reshape(-1)

    act.__name__ = f"sb3:{type(model).__name__}"
    return act
