"""mimic on Ray: expert rollouts and seed sweeps as Ray tasks, for work that outgrows one process.

mimic itself runs on one machine (vector envs and trees use its cores through rayon). Where the
work is many independent episodes or runs, Ray spreads it over worker processes on one machine
or a cluster; each task is an ordinary mimic call in a worker, and results come back through
Ray's object store::

    import ray, mimic.distributed as md
    ray.init(num_cpus=2)                        # or ray.init(address="auto") on a cluster
    data = md.collect("CartPole-v1", "heuristic", episodes=1000, seed=0, out="demos")
    results = md.map_seeds(lambda s: mimic.dagger("CartPole-v1", "heuristic", seed=s)["report"], range(5))

:func:`collect` splits the episodes into chunks, one task per chunk; episode k of the whole is
reset with seed ``seed + k`` whichever worker runs it, so the dataset equals what
``mimic.collect(env_id, expert, episodes, seed)`` makes in one process (tested). The driver
writes one Minari-layout dataset that ``ray.data.read_parquet``, pandas and ``minari`` read.
docs/scale.md says how this extends to a cluster and what was measured.

This module imports ``ray``; the rest of mimic does not need it.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Optional

import ray

from . import MimicError, collect as _collect, write_dataset

__all__ = ["collect", "map_seeds"]


@ray.remote
def _collect_chunk(env_id: str, expert, episodes: int, seed: int) -> list:
    return _collect(env_id, expert, episodes, seed=seed)["episodes"]


def collect(env_id: str, expert, episodes: int, seed: int = 0, chunk: Optional[int] = None,
            out: Optional[str] = None, dataset_id: str = "mimic/ray-v0", overwrite: bool = False) -> dict:
    """``episodes`` episodes of ``expert`` on ``env_id`` as Ray tasks of ``chunk`` episodes each.

    ``expert`` is a mimic expert spec or a picklable callable ``f(observation, state)``.
    ``chunk`` defaults to spreading the episodes over twice the cluster's CPUs. Returns
    ``{"episodes": [...]}`` as :func:`mimic.collect` does and writes them to ``out`` if given
    (``.parquet``: one file; else a Minari dataset folder). Needs ``ray.init()`` first.
    """
    if episodes < 1:
        raise MimicError(f"episodes must be at least 1, got {episodes}")
    if not ray.is_initialized():
        raise MimicError("mimic.distributed.collect needs a Ray cluster: call ray.init() first")
    if chunk is None:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        chunk = max(1, math.ceil(episodes / (2 * cpus)))
    if chunk < 1:
        raise MimicError(f"chunk must be at least 1, got {chunk}")
    refs = []
    for start in range(0, episodes, chunk):
        refs.append(_collect_chunk.remote(env_id, expert, min(chunk, episodes - start), seed + start))
    eps = [e for part in ray.get(refs) for e in part]
    if out is not None:
        name = expert if isinstance(expert, str) else f"python:{getattr(expert, '__name__', 'expert')}"
        write_dataset(str(out), env_id, eps, dataset_id=dataset_id, algorithm_name=name, overwrite=overwrite)
    return {"episodes": eps}


def map_seeds(fn: Callable[[int], Any], seeds: Iterable[int], num_cpus: float = 1) -> list:
    """``[fn(s) for s in seeds]``, each call a Ray task (a seed sweep: one run per seed).

    ``fn`` must be picklable and return something picklable (a dict of numbers, not a Policy).
    ``num_cpus`` is what each task reserves.
    """
    if not ray.is_initialized():
        raise MimicError("mimic.distributed.map_seeds needs a Ray cluster: call ray.init() first")
    task = ray.remote(num_cpus=num_cpus)(fn)
    return ray.get([task.remote(int(s)) for s in seeds])
