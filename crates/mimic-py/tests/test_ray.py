"""mimic envs as Ray tasks on a local 2-worker Ray cluster that the test starts and stops itself.

Skipped when ray is not installed (CI installs only the package's own requirements).
"""

import numpy as np
import pytest

import mimic

ray = pytest.importorskip("ray", reason="ray is not installed (pip install ray; see docs/scale.md)")


@pytest.fixture(scope="module")
def cluster():
    # Two worker CPUs on this machine, no dashboard; bounded: the test's own work is a few seconds.
    # Loopback only: the cluster's processes talk over 127.0.0.1.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             _node_ip_address="127.0.0.1")
    try:
        yield
    finally:
        ray.shutdown()


def test_ray_collect_equals_one_process_and_reads_back(cluster, tmp_path):
    import mimic.distributed as md

    out = tmp_path / "ray-demos"

    def _lean(obs, state):  # local, so cloudpickle ships it by value to the workers
        return int(obs[2] + 0.5 * obs[3] > 0)

    # 6 episodes in chunks of 2: three tasks over the two workers; a callable expert and the
    # heuristic spec, the callable pickled to the workers.
    data = md.collect("CartPole-v1", _lean, episodes=6, seed=100, chunk=2, out=str(out))
    serial = mimic.collect("CartPole-v1", _lean, episodes=6, seed=100)
    assert [e["seed"] for e in data["episodes"]] == list(range(100, 106))
    for a, b in zip(data["episodes"], serial["episodes"]):
        for k in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(a[k], b[k])
    back = mimic.read_dataset(str(out))
    assert len(back["episodes"]) == 6
    steps = sum(len(e["actions"]) for e in back["episodes"])
    # Ray Data reads the same folder: one row per observation (T + 1 per episode).
    rows = ray.data.read_parquet(str(out / "data"), file_extensions=["parquet"]).count()
    assert rows == steps + 6
    h = md.collect("MountainCar-v0", "heuristic", episodes=3, seed=0)
    assert len(h["episodes"]) == 3


def test_ray_seed_sweep(cluster):
    import mimic.distributed as md

    def run(seed):
        d = mimic.collect("CartPole-v1", "heuristic", episodes=2, seed=seed)
        return [float(e["rewards"].sum()) for e in d["episodes"]]

    got = md.map_seeds(run, [0, 10, 20])
    assert got == [run(0), run(10), run(20)]
    with pytest.raises(mimic.MimicError, match="at least 1"):
        md.collect("CartPole-v1", "heuristic", episodes=0)
