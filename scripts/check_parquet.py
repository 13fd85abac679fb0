#!/usr/bin/env python3
"""Check a dataset that mimic wrote, reading it with pyarrow alone (pandas and Minari if installed).

Usage: python3 scripts/check_parquet.py PATH [PATH ...]
       python3 scripts/check_parquet.py --make-minari-fixture DIR [parquet|arrow|hdf5]

The second form writes, with Minari itself (needs `minari` and `pillow`, and `h5py` for hdf5), the
reference dataset that mimic's tests read: 2 CartPole-v1 episodes (max_episode_steps=5, reset
seeds 0 and 1, action i % 2 at step i) in one of Minari's formats (default parquet), as
DIR/data/... (the fixtures minari-0.5.4-cartpole and minari-0.5.4-cartpole-arrow in
crates/mimic/tests/fixtures).

PATH is either a single `.parquet` file (all episodes, `episode_id` column, Minari metadata under
the Parquet key-value key `minari_metadata`) or a Minari dataset directory
(`PATH/data/metadata.json`, `PATH/data/<episode_id>/part-0.parquet`). For each it checks:

- the columns `observations`, `actions`, `rewards` (float64), `terminations`, `truncations` (bool),
  plus `episode_id` (int64) in the single file, and that observations/actions are
  fixed_size_list<float32> for Box spaces and int64 for Discrete spaces;
- T + 1 rows per episode, the padding row (actions 0, reward 0.0, both flags false) and that only
  the last real step may carry a flag, never both;
- the totals in the metadata;

then prints episodes, steps and return statistics (mean, population std as numpy's default,
min, max). With pandas installed it also builds a DataFrame; with Minari installed it loads a
directory with `minari.MinariDataset(PATH/data)` and compares the episodes. Exits 1 on a failed check.
"""

import json
import pathlib
import sys

import numpy as np
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq


def fail(msg):
    raise SystemExit(f"FAIL: {msg}")


def space_type(space_json):
    space = json.loads(space_json)  # Python's json reads Infinity, as Minari writes it
    return space["type"], space


def check_column_types(schema, meta, where):
    for name, key in (("observations", "observation_space"), ("actions", "action_space")):
        kind, space = space_type(meta[key])
        t = schema.field(name).type
        if kind == "Discrete":
            if t != pa.int64():
                fail(f"{where}: {name} is {t}, expected int64 for {kind}")
        elif kind == "Box":
            dim = int(np.prod(space["shape"]))
            if not (pa.types.is_fixed_size_list(t) and t.value_type == pa.float32() and t.list_size == dim):
                fail(f"{where}: {name} is {t}, expected fixed_size_list<float32>[{dim}]")
        else:
            fail(f"{where}: unexpected space type {kind}")
    for name, want in (("rewards", pa.float64()), ("terminations", pa.bool_()), ("truncations", pa.bool_())):
        if schema.field(name).type != want:
            fail(f"{where}: {name} is {schema.field(name).type}, expected {want}")


def check_episode(table, where):
    """Checks one episode's rows; returns (steps, return)."""
    n = table.num_rows
    if n < 1:
        fail(f"{where}: no rows")
    steps = n - 1
    acts = table.column("actions").combine_chunks()
    rew = np.asarray(table.column("rewards").to_numpy(), dtype=np.float64)
    term = np.asarray(table.column("terminations").to_numpy(zero_copy_only=False), dtype=bool)
    trunc = np.asarray(table.column("truncations").to_numpy(zero_copy_only=False), dtype=bool)
    pad_act = acts[n - 1].as_py()
    if (pad_act != 0) if not isinstance(pad_act, list) else any(x != 0 for x in pad_act):
        fail(f"{where}: padding action is {pad_act}, expected zeros")
    if rew[-1] != 0.0 or term[-1] or trunc[-1]:
        fail(f"{where}: padding row is reward {rew[-1]}, terminated {term[-1]}, truncated {trunc[-1]}")
    if steps > 1 and (term[: steps - 1].any() or trunc[: steps - 1].any()):
        fail(f"{where}: a flag before the last step")
    if steps > 0 and term[steps - 1] and trunc[steps - 1]:
        fail(f"{where}: both terminated and truncated")
    for name in table.column_names:
        if table.column(name).null_count:
            fail(f"{where}: nulls in {name}")
    end = "terminated" if steps and term[steps - 1] else "truncated" if steps and trunc[steps - 1] else "unfinished"
    return steps, float(rew[:steps].sum()), end


def report(meta, episodes):
    steps = [s for s, _, _ in episodes]
    returns = np.array([g for _, g, _ in episodes])
    ends = {e: sum(1 for *_, x in episodes if x == e) for e in ("terminated", "truncated", "unfinished")}
    print(f"  dataset_id {meta['dataset_id']}, env {json.loads(meta['env_spec'])['id']}, "
          f"algorithm {meta.get('algorithm_name')}, minari_version {meta.get('minari_version')}")
    print(f"  observation_space {meta['observation_space']}")
    print(f"  action_space {meta['action_space']}")
    print(f"  episodes {len(episodes)}, steps {sum(steps)}, ends {ends}")
    if episodes:
        print(f"  return mean {returns.mean():.6g} std {returns.std():.6g} "
              f"min {returns.min():.6g} max {returns.max():.6g}; length mean {np.mean(steps):.6g}")
    if meta["total_episodes"] != len(episodes) or meta["total_steps"] != sum(steps):
        fail(f"metadata totals {meta['total_episodes']}/{meta['total_steps']} != data {len(episodes)}/{sum(steps)}")


def check_file(path):
    pf = pq.ParquetFile(path)
    kv = pf.metadata.metadata or {}
    if b"minari_metadata" not in kv:
        fail(f"{path}: no minari_metadata key")
    meta = json.loads(kv[b"minari_metadata"])
    print(f"{path}: single file, mimic_version {kv.get(b'mimic_version', b'?').decode()}")
    table = pf.read()
    if table.schema.field("episode_id").type != pa.int64():
        fail(f"{path}: episode_id is {table.schema.field('episode_id').type}")
    check_column_types(table.schema, meta, path)
    ids = table.column("episode_id").to_numpy()
    episodes = []
    for i in range(meta["total_episodes"]):
        rows = np.flatnonzero(ids == i)
        if len(rows) == 0 or rows[-1] - rows[0] + 1 != len(rows):
            fail(f"{path}: episode {i} rows missing or not contiguous")
        episodes.append(check_episode(table.slice(rows[0], len(rows)), f"{path} episode {i}"))
    if len(ids) != sum(s + 1 for s, _, _ in episodes):
        fail(f"{path}: rows with episode ids beyond total_episodes")
    report(meta, episodes)
    try:
        import pandas  # noqa: F401

        df = table.to_pandas()
        print(f"  pandas: DataFrame {df.shape}, columns {list(df.columns)}")
    except ImportError:
        print("  pandas: not installed, skipped")


def check_directory(path):
    data = path / "data" if (path / "data" / "metadata.json").is_file() else path
    meta = json.loads((data / "metadata.json").read_text())
    print(f"{path}: Minari directory, data_format {meta.get('data_format')}, mimic_version {meta.get('mimic_version')}")
    # Minari reads each episode folder as a pyarrow dataset (metadata.json ignored); here all at
    # once with the folder name as the episode_id partition key.
    # (pyarrow cannot infer the partition type of a dataset without episodes: skip the scan then.)
    table = None
    if meta["total_episodes"] > 0:
        ds = pads.dataset(data, format="parquet", partitioning=["episode_id"],
                          ignore_prefixes=["_", ".", "metadata.json"])
        table = ds.to_table()
        check_column_types(table.schema, meta, data)
    episodes, tables = [], []
    for i in range(meta["total_episodes"]):
        ep = pq.read_table(data / str(i) / "part-0.parquet")
        tables.append(ep)
        check_column_types(ep.schema, meta, data / str(i))
        if "episode_id" in ep.column_names:
            fail(f"{data / str(i)}: episode_id column in a partitioned file")
        emeta = json.loads((data / str(i) / "metadata.json").read_text())
        steps, ret, end = check_episode(ep, f"{data / str(i)}")
        if emeta["id"] != i or emeta["total_steps"] != steps:
            fail(f"{data / str(i)}/metadata.json: {emeta}")
        episodes.append((steps, ret, end))
    if table is not None and table.num_rows != sum(s + 1 for s, _, _ in episodes):
        fail(f"{data}: dataset scan found {table.num_rows} rows")
    report(meta, episodes)
    try:
        import minari
    except ImportError:
        print("  minari: not installed, skipped")
        return
    md = minari.MinariDataset(str(data))
    got = list(md.iterate_episodes())
    if len(got) != len(episodes):
        fail(f"minari loaded {len(got)} episodes")
    for e, (steps, ret, _), ep in zip(got, episodes, tables):
        if len(e) != steps or len(e.observations) != steps + 1 or len(e.actions) != steps:
            fail(f"minari episode {e.id}: {len(e)} steps, {len(e.observations)} observations, {len(e.actions)} actions")
        obs = np.array(ep.column("observations").to_pylist())
        acts = np.array(ep.column("actions").to_pylist()[:steps])
        same = (np.array_equal(np.asarray(e.observations).reshape(obs.shape), obs)
                and np.array_equal(np.asarray(e.actions).reshape(acts.shape), acts)
                and np.array_equal(e.rewards, ep.column("rewards").to_numpy()[:steps])
                and np.array_equal(e.terminations, ep.column("terminations").to_numpy(zero_copy_only=False)[:steps])
                and np.array_equal(e.truncations, ep.column("truncations").to_numpy(zero_copy_only=False)[:steps]))
        if not same or not np.isclose(float(np.sum(e.rewards)), ret):
            fail(f"minari episode {e.id} differs from the Parquet rows")
    print(f"  minari {minari.__version__}: MinariDataset loaded {md.total_episodes} episodes, "
          f"{md.total_steps} steps, spaces {md.observation_space} / {md.action_space}; episodes match")


def make_minari_fixture(out, data_format="parquet"):
    import gymnasium as gym
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    out = pathlib.Path(out).resolve()  # Minari 0.5.4 get_size() needs an absolute path
    if (out / "data").exists():
        fail(f"{out}/data exists")
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make("CartPole-v1", max_episode_steps=5)
    buffers = []
    for seed in (0, 1):
        o, _ = env.reset(seed=seed)
        obs, acts, rews, terms, truncs = [o], [], [], [], []
        while True:
            a = len(acts) % 2
            o, r, te, tr, _ = env.step(a)
            obs.append(o), acts.append(a), rews.append(r), terms.append(te), truncs.append(tr)
            if te or tr:
                break
        buffers.append(EpisodeBuffer(id=None, seed=seed, observations=np.array(obs), actions=np.array(acts),
                                     rewards=rews, terminations=terms, truncations=truncs, infos={}))
    storage = minari.dataset.minari_storage.MinariStorage.new(
        out / "data", observation_space=env.observation_space, action_space=env.action_space,
        env_spec=env.spec, data_format=data_format)
    storage.update_episodes(buffers)
    storage.update_metadata({"dataset_id": "cartpole/fixture-v0", "algorithm_name": "alternate",
                             "author": {"check_parquet.py"}, "minari_version": minari.__version__})
    print(f"wrote {out}/data ({data_format}) with minari {minari.__version__}")


def main(paths):
    if len(paths) in (2, 3) and paths[0] == "--make-minari-fixture":
        return make_minari_fixture(*paths[1:])
    if not paths:
        raise SystemExit(__doc__)
    for p in map(pathlib.Path, paths):
        if p.is_file():
            check_file(p)
        elif p.is_dir():
            check_directory(p)
        else:
            fail(f"{p}: no such file or directory")
    print("OK")


if __name__ == "__main__":
    main(sys.argv[1:])
