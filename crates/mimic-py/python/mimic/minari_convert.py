"""Minari datasets in every format, for mimic: read one, or convert it to mimic's Parquet layout.

mimic's Rust reader takes Minari's ``"parquet"`` and ``"arrow"`` formats itself. Minari's default
format, ``"hdf5"`` (``main_data.hdf5``), is read here with h5py: no HDF5 crate builds from the
package registries without the HDF5 C library, so the Python package does the conversion.

    python -m mimic.minari_convert SRC DST [--overwrite]

reads the Minari dataset folder SRC (any format; the folder that holds ``data/`` or ``data/``
itself) and writes DST as a mimic dataset (a ``.parquet`` file or a Minari parquet folder), which
``mimic inspect``, ``mimic bc --demos`` and ``mimic train fqi --dataset`` read.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile

import numpy as np

from . import _core


def _data_dir(path) -> pathlib.Path:
    p = pathlib.Path(path)
    if (p / "data" / "metadata.json").is_file():
        return p / "data"
    if (p / "metadata.json").is_file():
        return p
    raise ValueError(f"{p}: not a Minari dataset folder (no data/metadata.json)")


def data_format(path) -> str | None:
    """Minari's ``data_format`` of the dataset folder at ``path`` (``None`` for a single file)."""
    p = pathlib.Path(path)
    if p.is_file():
        return None
    meta = json.loads((_data_dir(p) / "metadata.json").read_text())
    return meta.get("data_format", "parquet")


def _env_id_and_kwargs(meta: dict) -> tuple[str, str]:
    spec = meta.get("env_spec")
    if not spec:
        raise ValueError("the dataset records no env_spec: mimic needs the env it was collected on")
    spec = json.loads(spec) if isinstance(spec, str) else spec
    if spec.get("entry_point") == "mimic:MimicEnv":
        # mimic's own envs: kwargs {"id": ..., key: value as strings} (mimic's env_spec_json)
        kw = {k: v for k, v in (spec.get("kwargs") or {}).items() if k != "id"}
        return spec["id"], ",".join(f"{k}={v}" for k, v in kw.items())
    return spec["id"], ""


def read_hdf5_episodes(path) -> tuple[dict, list[dict]]:
    """Minari's metadata and the episodes (as :func:`mimic.read_dataset` gives them) of an
    ``"hdf5"`` dataset folder, read with h5py."""
    import h5py

    data = _data_dir(path)
    meta = json.loads((data / "metadata.json").read_text())
    episodes = []
    with h5py.File(data / "main_data.hdf5", "r") as f:
        for k in range(int(meta["total_episodes"])):
            g = f[f"episode_{k}"]
            for key in ("observations", "actions", "rewards", "terminations", "truncations"):
                if not isinstance(g.get(key), h5py.Dataset):
                    raise ValueError(
                        f"{data / 'main_data.hdf5'}: episode_{k}/{key} is not an array (mimic takes Box and "
                        "Discrete spaces; Dict and Tuple spaces are stored as groups)"
                    )
            seed = g.attrs.get("seed")
            episodes.append({
                "observations": np.asarray(g["observations"], dtype=np.float32),
                "actions": np.asarray(g["actions"]),
                "rewards": np.asarray(g["rewards"], dtype=np.float64),
                "terminations": np.asarray(g["terminations"], dtype=bool),
                "truncations": np.asarray(g["truncations"], dtype=bool),
                "seed": None if seed is None else int(seed),
            })
    return meta, episodes


def read(path) -> dict:
    """A Minari dataset in any of its formats, as :func:`mimic.read_dataset` returns it."""
    if data_format(path) != "hdf5":
        return _core.read_dataset(str(path))
    meta, episodes = read_hdf5_episodes(path)
    env_id, kwargs = _env_id_and_kwargs(meta)
    # Through mimic's own writer and reader: the same checks (spaces, flags, lengths) and the
    # same metadata dictionary as the other formats.
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "dataset.parquet"
        _core.write_dataset(str(out), env_id, episodes, meta.get("dataset_id", "minari/hdf5-v0"),
                            meta.get("algorithm_name"), False, kwargs)
        return _core.read_dataset(str(out))


def convert(src, dst, overwrite: bool = False) -> int:
    """Write the Minari dataset ``src`` (any format) as the mimic dataset ``dst``; returns the
    number of episodes."""
    d = read(src)
    meta = d["metadata"]
    return _core.write_dataset(str(dst), meta["env_id"], d["episodes"], meta["dataset_id"],
                               meta.get("algorithm_name"), overwrite, meta.get("env_kwargs") or "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mimic.minari_convert", description=__doc__.split("\n\n")[0])
    ap.add_argument("src", help="a Minari dataset folder (hdf5, arrow or parquet)")
    ap.add_argument("dst", help="the mimic dataset to write: a .parquet file or a folder")
    ap.add_argument("--overwrite", action="store_true", help="replace dst if it exists")
    a = ap.parse_args(argv)
    try:
        n = convert(a.src, a.dst, a.overwrite)
    except Exception as e:  # mimic's errors name the file, field or value
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"wrote {n} episodes to {a.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
