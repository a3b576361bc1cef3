"""``bipedbc dataset export``: the demonstrations in the layouts other robot-learning tools read.

**LeRobot v3.0** (``--format lerobot``, a directory), written with pyarrow alone:

- ``data/chunk-000/file-000.parquet``: one row per 1.8 ms sample, every episode; columns ``observation.state``
  (the nine estimated robot features, FEATURE_NAMES), ``observation.felt_wrench``, ``observation.operator.xi_H``,
  ``observation.operator.W_H``, ``action`` (the nets' targets: xi_ref then W_ref), ``action.wrench`` (W_D, the
  wrench commanded to the robot), ``observation.push_force`` (for analysis, never an input), ``timestamp``,
  ``frame_index``, ``episode_index``, ``index``, ``task_index``;
- ``meta/info.json`` (``codebase_version`` v3.0, ``fps`` = 1 / 1.8 ms, ``features`` with dtype, shape and names,
  ``splits`` as episode ranges: the episodes are ordered train, valid, test), ``meta/stats.json`` (mean, std,
  min, max, count per feature), ``meta/tasks.parquet`` (the task, its index), ``meta/episodes/chunk-000/
  file-000.parquet`` (per episode: its length, its rows, its source episode, origin and split).

**robomimic** (``--format robomimic``, one HDF5 file): ``data`` (attrs ``total``, ``env_args``), ``data/demo_N``
(attr ``num_samples``) with ``obs/robot_features``, ``obs/felt_wrench``, ``obs/xi_H``, ``obs/W_H``, ``actions``
(xi_ref then W_ref), ``rewards`` (zeros), ``dones`` (1 on the last sample), ``states`` (the robot's qpos where
recorded, else the features), and ``mask/train``, ``mask/valid``, ``mask/test``.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from bipedbc import __version__
from bipedbc.core.errors import ConfigError
from bipedbc.core.features import FEATURE_NAMES
from bipedbc.data.dataset import SPLITS, episode_origin, open_dataset, trains

TASK = "keep standing balance against lateral pushes (teleoperated through the Balance Feedback Interface)"
AXES = ("x", "z", "y")
FEATURES = {
    "observation.state": ("robot_features", list(FEATURE_NAMES)),
    "observation.felt_wrench": ("felt_wrench", ["F_ext_est", "M_ext_est"]),
    "observation.operator.xi_H": ("xi_H", [f"xi_H_{a}" for a in AXES]),
    "observation.operator.W_H": ("W_H", [f"W_H_{a}" for a in AXES]),
    "action": (("xi_ref", "W_ref"), [f"xi_ref_{a}" for a in AXES] + [f"W_ref_{a}" for a in AXES]),
    "action.wrench": ("W_D", [f"W_D_{a}" for a in AXES]),
    "observation.push_force": ("F_ext", ["F_ext"]),
}
"""LeRobot feature -> (dataset array(s), names)."""


def _episodes(f: h5py.File, operator: str) -> list[tuple[str, str]]:
    """(name, split) of the exported episodes, train first, then valid, then test."""
    data = f["data"]
    names = [n for n in sorted(data.keys()) if trains(data[n].attrs, operator)]
    return sorted(((n, str(data[n].attrs["split"])) for n in names), key=lambda e: (SPLITS.index(e[1]), e[0]))


def _column(g: h5py.Group, source) -> np.ndarray:
    keys = source if isinstance(source, tuple) else (source,)
    return np.column_stack([g[k][()].reshape(len(g["t"]), -1) for k in keys])


def export_dataset(path: str | Path, fmt: str, out: str | Path, operator: str = "all") -> dict:
    if fmt == "lerobot":
        return export_lerobot(path, out, operator)
    if fmt == "robomimic":
        return export_robomimic(path, out, operator)
    raise ConfigError(f"--format must be lerobot or robomimic, not {fmt!r}")


def export_lerobot(path: str | Path, out: str | Path, operator: str = "all") -> dict:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError("the LeRobot export needs pyarrow: pip install 'bipedbc[export]'") from None
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out} is not empty: export into a new directory")
    with open_dataset(path) as f:
        period = float(f.attrs["sample_period_s"])
        fps = 1.0 / period
        episodes = _episodes(f, operator)
        if not episodes:
            raise ConfigError(f"{path}: no episodes to export (operator {operator})")
        cols = {k: [] for k in FEATURES}
        ts, frame, ep_idx, rows = [], [], [], []
        start = 0
        for i, (name, split) in enumerate(episodes):
            g = f["data"][name]
            n = len(g["t"])
            for key, (source, _) in FEATURES.items():
                cols[key].append(_column(g, source).astype(np.float32))
            ts.append((np.arange(n) * period).astype(np.float32))
            frame.append(np.arange(n, dtype=np.int64))
            ep_idx.append(np.full(n, i, dtype=np.int64))
            rows.append({"episode_index": i, "tasks": [TASK], "length": n, "data/chunk_index": 0, "data/file_index": 0,
                         "dataset_from_index": start, "dataset_to_index": start + n,
                         "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                         "bipedbc/source_episode": name, "bipedbc/origin": episode_origin(g.attrs),
                         "bipedbc/split": split})
            start += n
    total = start
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    table = {k: pa.FixedSizeListArray.from_arrays(pa.array(v.ravel()), v.shape[1]) for k, v in arrays.items()}
    table.update(timestamp=pa.array(np.concatenate(ts)), frame_index=pa.array(np.concatenate(frame)),
                 episode_index=pa.array(np.concatenate(ep_idx)), index=pa.array(np.arange(total, dtype=np.int64)),
                 task_index=pa.array(np.zeros(total, dtype=np.int64)))
    (out / "data" / "chunk-000").mkdir(parents=True)
    pq.write_table(pa.table(table), out / "data" / "chunk-000" / "file-000.parquet")
    (out / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    # tasks: the task string is the (pandas) index, as LeRobot writes and reads it
    tasks = pa.table({"task_index": pa.array([0], pa.int64()), "task": pa.array([TASK])})
    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
         "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    tasks = tasks.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    pq.write_table(tasks, out / "meta" / "tasks.parquet")
    counts = {s: sum(1 for _, sp in episodes if sp == s) for s in SPLITS}
    splits, lo = {}, 0
    for s in SPLITS:
        if counts[s]:
            splits[s] = f"{lo}:{lo + counts[s]}"
            lo += counts[s]
    features = {k: {"dtype": "float32", "shape": [arrays[k].shape[1]], "names": names}
                for k, (_, names) in FEATURES.items()}
    features.update({"timestamp": {"dtype": "float32", "shape": [1], "names": None},
                     **{k: {"dtype": "int64", "shape": [1], "names": None}
                        for k in ("frame_index", "episode_index", "index", "task_index")}})
    info = {"codebase_version": "v3.0", "robot_type": "little_hermes_frontal", "total_episodes": len(episodes),
            "total_frames": total, "total_tasks": 1, "chunks_size": 1000, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200, "fps": fps, "splits": splits,
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet", "video_path": None,
            "features": features, "bipedbc": {"version": __version__, "source": str(path), "operator": operator}}
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=2) + "\n")
    stats = {k: {"mean": v.mean(axis=0).tolist(), "std": v.std(axis=0).tolist(), "min": v.min(axis=0).tolist(),
                 "max": v.max(axis=0).tolist(), "count": [int(len(v))]} for k, v in arrays.items()}
    (out / "meta" / "stats.json").write_text(json.dumps(stats, indent=2) + "\n")
    return {"episodes": len(episodes), "frames": total, "fps": fps}


def export_robomimic(path: str | Path, out: str | Path, operator: str = "all") -> dict:
    out = Path(out)
    if out.exists():
        raise ConfigError(f"{out} exists: export into a new file")
    with open_dataset(path) as f:
        header = json.loads(f.attrs["header"])
        episodes = _episodes(f, operator)
        if not episodes:
            raise ConfigError(f"{path}: no episodes to export (operator {operator})")
        out.parent.mkdir(parents=True, exist_ok=True)
        total = 0
        with h5py.File(out, "w") as o:
            data = o.create_group("data")
            masks = {s: [] for s in SPLITS}
            for i, (name, split) in enumerate(episodes):
                g = f["data"][name]
                n = len(g["t"])
                d = data.create_group(f"demo_{i}")
                d.attrs["num_samples"] = n
                d.attrs["bipedbc_episode"] = name
                d.attrs["origin"] = episode_origin(g.attrs)
                obs = d.create_group("obs")
                for key in ("robot_features", "felt_wrench", "xi_H", "W_H"):
                    obs.create_dataset(key, data=g[key][()])
                d.create_dataset("actions", data=np.column_stack([g["xi_ref"][()], g["W_ref"][()]]))
                d.create_dataset("rewards", data=np.zeros(n))
                dones = np.zeros(n, dtype=np.int64)
                dones[-1:] = 1
                d.create_dataset("dones", data=dones)
                d.create_dataset("states", data=g["qpos"][()] if "qpos" in g else g["robot_features"][()])
                masks[split].append(f"demo_{i}")
                total += n
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps({
                "env_name": "bipedbc-frontal-balance", "type": 0,
                "env_kwargs": {"sensing": header.get("sensing"), "pushes": header.get("pushes"),
                               "control_period_s": float(f.attrs["sample_period_s"]),
                               "observation": list(FEATURE_NAMES), "action": list(FEATURES["action"][1])}})
            m = o.create_group("mask")
            for s, names in masks.items():
                m.create_dataset(s, data=np.array(names, dtype="S"))
    return {"episodes": len(episodes), "frames": total, "fps": 1.0 / float(header["sample_period_s"])}
