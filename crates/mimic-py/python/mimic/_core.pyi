"""Type stubs of mimic's Rust extension module (see mimic/__init__.py for the Gymnasium classes)."""

from os import PathLike
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

class MimicError(Exception):
    """An error reported by the mimic library, with its message."""

def env_ids() -> list[str]:
    """The ids of every built-in environment."""

class Env:
    """One mimic environment with its time limit."""
    def __init__(self, id: str, kwargs: str = "") -> None: ...
    def spec(self) -> dict[str, Any]:
        """id, max_episode_steps, reward_threshold, observation_space, action_space (dicts)."""
    def reset(self, seed: Optional[int] = None) -> npt.NDArray[np.float32]: ...
    def step(self, action: Union[int, Sequence[float], npt.NDArray[Any]]) -> tuple[npt.NDArray[np.float32], float, bool, bool]: ...
    def render(self) -> str: ...
    def state(self) -> npt.NDArray[np.float64]: ...

class VecEnv:
    """N copies stepped in Rust with the GIL released; next-step autoreset, or same-step."""
    def __init__(self, id: str, num_envs: int, parallel: bool = False, same_step: bool = False, kwargs: str = "") -> None: ...
    def spec(self) -> dict[str, Any]: ...
    def buffers(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """(obs, rewards, terminated, truncated, autoreset): overwritten in place by reset and step."""
    def reset(self, seed: Optional[int] = None) -> None: ...
    def step(self, actions: npt.ArrayLike) -> None: ...
    def final_obs(self) -> npt.NDArray[np.float32]:
        """With same_step: row i is copy i's final observation if it ended at the last step."""
    def render(self, i: int) -> str: ...

class Policy:
    """A mimic run folder acting greedily."""
    def __init__(self, run: Union[str, PathLike[str]], env_id: str) -> None: ...
    def act(self, obs: Sequence[float]) -> Union[int, npt.NDArray[np.float32]]: ...

def read_dataset(path: Union[str, PathLike[str]]) -> dict[str, Any]: ...
def write_dataset(
    path: Union[str, PathLike[str]],
    env_id: str,
    episodes: Sequence[dict[str, Any]],
    dataset_id: str = "mimic/python-v0",
    algorithm_name: Optional[str] = None,
    overwrite: bool = False,
    kwargs: str = "",
) -> int: ...
def collect(
    env_id: str,
    expert: Union[str, Callable[[npt.NDArray[np.float32], npt.NDArray[np.float64]], Any]],
    episodes: int,
    seed: int = 0,
    out: Optional[Union[str, PathLike[str]]] = None,
    overwrite: bool = False,
    kwargs: str = "",
) -> dict[str, Any]: ...
def dagger(
    env_id: str,
    expert: Union[str, Callable[[npt.NDArray[np.float32], npt.NDArray[np.float64]], Any]],
    rounds: Optional[int] = None,
    seed: int = 0,
    report_episodes: int = 20,
    out: Optional[Union[str, PathLike[str]]] = None,
) -> dict[str, Any]: ...
