"""The demonstration dataset: HDF5 in a robomimic-like layout.

::

    /                       attrs: format, bipedbc_version, sample_period_s, feature_names, units (JSON),
                                   robot, human, teleop (JSON of the parameters), alpha, beta, gamma, K,
                                   seed, pushes, sensing, created
    /data/ep_000000/        one group per episode, arrays with one row per 1.8 ms sample:
        t (T,)               s
        robot_features (T,9) the nine estimated robot features of Figure 5a (FEATURE_NAMES order)
        xi_R (T,3)           robot DCM [x, z, y] (m, m, rad)
        xi_H (T,3)           operator DCM
        W_H (T,3)            operator wrench at its CoM [F_x, F_z, M_y] (N, N, N·m)
        xi_ref (T,3)         target of DCM Net: beta (.) xi_H
        W_ref (T,3)          target of W Net: alpha (.) W_H
        W_D (T,3)            the wrench commanded to the robot (equation 4)
        F_ext (T,)           the push force on the robot (N) -- for analysis only, never a network input
        felt_wrench (T,2)    the robot's own estimate of its external force and moment (momentum
                             observer on its estimated state and produced wrench; what the BFI feeds
                             the operator), N and N·m -- an optional network input ("robot+felt")
                            attrs: seed, split ('train'|'valid'|'test'), pushes (JSON list of specs),
                                   balance_lost, loss_reason, loss_time_s, kept_until_s, num_samples
    /mask/train, /mask/valid, /mask/test    names of the episodes in each split (bytes)

Episodes are written one by one and flushed, so a file interrupted between episodes is valid and
holds every finished one. Splits are by episode, drawn from the dataset seed and the episode index.
"""

from __future__ import annotations

import json
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from bipedbc import __version__
from bipedbc.control.bc.guard import labels_are_physical
from bipedbc.core.errors import DataError
from bipedbc.core.features import FEATURE_UNITS

FORMAT = "bipedbc-demonstrations-1"

COMPRESSION_LEVEL = 4
"""Every array is stored as one chunk through HDF5's shuffle and deflate filters at this level: readable by any
HDF5 reader (h5py, HDFView, MATLAB), and about 27 % smaller than raw for a demonstration's float64 signals."""
ARRAYS = {
    "t": 1, "robot_features": 9, "xi_R": 3, "xi_H": 3, "W_H": 3, "xi_ref": 3, "W_ref": 3, "W_D": 3, "F_ext": 1,
    "felt_wrench": 2,
}
UNITS = {
    "t": "s",
    "robot_features": list(FEATURE_UNITS),
    "xi_R": ["m", "m", "rad"], "xi_H": ["m", "m", "rad"], "xi_ref": ["1", "1", "1"],
    "W_H": ["N", "N", "N*m"], "W_ref": ["N", "N", "N*m"], "W_D": ["N", "N", "N*m"], "F_ext": "N",
    "felt_wrench": ["N", "N*m"],
}
OPTIONAL_ARRAYS = {"qpos": None, "operator_body": 4, "plate": 3}
"""Arrays a console episode adds (:mod:`bipedbc.console`): the robot's configuration (T, nq) after each tick, for
the episode viewer; the operator body (T, 4): CoM x, CoM z (m), trunk angle (rad), CoP x (m); for a board, the
plate (T, 3): the person's CoP (m), vertical load (N) and CoM estimated from the CoP (m)."""
ORIGINS = ("synthetic", "human")
DEVICES = ("keyboard", "gamepad", "board", "file")
HUMAN_ATTRS = ("operator_kind", "device", "operator_name", "recorded_at", "time_scale", "lateness_ms", "ticks_late",
               "outcome", "aborted")
"""The attributes of an episode a person recorded at the console: its origin."""
OUTCOMES = ("survived", "lost", "stopped", "aborted")
SPLITS = ("train", "valid", "test")
SPLIT_FRACTIONS = (0.8, 0.1, 0.1)


RESUME_KEYS = ("seed", "pushes", "sensing", "operator_noise", "mismatch", "randomise", "coupling", "push_limits")
"""Header keys a resumed file must share with the request: episodes of one file come from one recipe."""


class DatasetError(DataError):
    """A dataset file that is missing, truncated, corrupt or not ours."""


def episode_name(index: int) -> str:
    return f"ep_{index:06d}"


def episode_origin(attrs) -> str:
    """``human`` for an episode recorded at the console, ``synthetic`` for one of the synthetic operator."""
    return "human" if attrs.get("operator_kind") == "human" else "synthetic"


def trains(attrs, operator: str = "all") -> bool:
    """Whether an episode with ``attrs`` is used for training with ``--operator`` (human, synthetic, all): never an
    aborted one."""
    if operator not in (*ORIGINS, "all"):
        raise DataError(f"operator must be human, synthetic or all, not {operator!r}")
    if bool(attrs.get("aborted", False)):
        return False
    return operator == "all" or episode_origin(attrs) == operator


def split_of(seed: int, index: int) -> str:
    """Deterministic split of episode ``index`` (by episode, never by sample)."""
    u = np.random.default_rng([seed, index, 7919]).random()
    return "train" if u < SPLIT_FRACTIONS[0] else ("valid" if u < SPLIT_FRACTIONS[0] + SPLIT_FRACTIONS[1] else "test")


def open_dataset(path: str | Path, mode: str = "r") -> h5py.File:
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such dataset file")
    try:
        f = h5py.File(path, mode)
    except OSError as e:
        if "unable to lock file" in str(e):  # HDF5's file lock: another process has it open for writing
            raise DatasetError(f"{path}: in use by another process (is a collect still writing it?)") from None
        raise DatasetError(f"{path}: not a readable HDF5 file ({e})") from None
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise DatasetError(f"{path}: not a bipedbc demonstration dataset (format attribute missing or foreign)")
    return f


@dataclass(frozen=True)
class EncodedArray:
    """A float64 array already through the file's filters, as the bytes of its one chunk (:func:`encode_array`)."""
    shape: tuple[int, ...]
    chunk: bytes


def encode_array(a) -> EncodedArray | np.ndarray:
    """``a`` as float64, byte-shuffled and deflated exactly as HDF5's shuffle and deflate filters store one chunk of
    it. Compression is most of the cost of writing an episode (about 37 of 41 ms for a 12 s demonstration), so a
    collection worker encodes its episodes where they were simulated, in parallel, and the driver, which writes
    every episode, only copies the bytes (``write_direct_chunk``). An empty array stays as it is (a chunk cannot be
    empty)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.size == 0:
        return a
    shuffled = a.view(np.uint8).reshape(-1, 8).T.tobytes()
    return EncodedArray(a.shape, zlib.compress(shuffled, COMPRESSION_LEVEL))


def encode_arrays(arrays: dict) -> dict:
    """:func:`encode_array` of every array of an episode."""
    return {k: encode_array(v) for k, v in arrays.items()}


def _write_array(group: h5py.Group, key: str, a) -> None:
    a = a if isinstance(a, EncodedArray) else encode_array(a)
    filters = {"compression": "gzip", "compression_opts": COMPRESSION_LEVEL, "shuffle": True}
    if isinstance(a, np.ndarray):  # empty
        group.create_dataset(key, data=a, **filters)
        return
    ds = group.create_dataset(key, shape=a.shape, dtype=np.float64, chunks=a.shape, **filters)
    ds.id.write_direct_chunk((0,) * len(a.shape), a.chunk)


def _checked(name: str, key: str, a, width: int | None, two_d: bool):
    """``a`` (an array or an :class:`EncodedArray`) if its shape is (T, ``width``) (any width for None); else
    DataError. Only ``two_d`` arrays and those of several columns are checked: a required one-column array may be
    (T,)."""
    if not isinstance(a, EncodedArray):
        a = np.asarray(a, dtype=np.float64)
    shape = tuple(a.shape)
    if (two_d or (width or 1) > 1) and (len(shape) != 2 or (width is not None and shape[1] != width)):
        raise DataError(f"episode {name}: array {key} has shape {shape}, expected (T, {width or 'n'})")
    return a


class DatasetWriter:
    """Create (or, with ``resume``, continue) a dataset file."""

    def __init__(self, path: str | Path, header: dict, resume: bool = False):
        self.path = Path(path)
        if self.path.exists() and not resume:
            raise DatasetError(f"{self.path} exists: resume it, or write to another file")
        if resume and self.path.exists():
            self.f = open_dataset(self.path, "a")
            stored = json.loads(self.f.attrs["header"])
            for key in RESUME_KEYS:
                want, have = header.get(key), stored.get(key)
                if want != have:
                    self.f.close()
                    raise DatasetError(f"{self.path}: resumed with a different {key} ({want!r}, file has {have!r})")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.f = h5py.File(self.path, "w")
            self.f.attrs["format"] = FORMAT
            self.f.attrs["bipedbc_version"] = __version__
            self.f.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S")
            self.f.attrs["units"] = json.dumps(UNITS)
            self.f.attrs["header"] = json.dumps(header)
            for k, v in header.items():
                self.f.attrs[k] = json.dumps(v) if isinstance(v, (dict, list, tuple)) else v
            self.f.create_group("data")
            self.f.flush()
        self.seed = int(json.loads(self.f.attrs["header"])["seed"])
        self._splits = {n: g.attrs["split"] for n, g in self.f["data"].items()}
        """Each episode's split (the masks are rewritten from it after every episode, without reading the file)."""

    def done(self) -> set[int]:
        return {int(n.split("_")[1]) for n in self.f["data"].keys()}

    def write_episode(self, index: int, arrays: dict, attrs: dict) -> None:
        """Write episode ``index``: its ``arrays`` (NumPy arrays, or :class:`EncodedArray` from
        :func:`encode_arrays`) and ``attrs``; then the split masks, and flush."""
        name = episode_name(index)
        # every array checked before anything is written: a refused episode leaves no trace
        checked = {key: _checked(name, key, arrays[key], width, False) for key, width in ARRAYS.items()}
        checked.update({key: _checked(name, key, arrays[key], width, True)
                        for key, width in OPTIONAL_ARRAYS.items() if key in arrays})
        if name in self.f["data"]:
            del self.f["data"][name]
        g = self.f["data"].create_group(name)
        for key, a in checked.items():
            _write_array(g, key, a)
        split = split_of(self.seed, index)
        for k, v in {**attrs, "split": split}.items():
            g.attrs[k] = json.dumps(v) if isinstance(v, (dict, list, tuple)) or v is None else v
        self._splits[name] = split
        self._write_masks()
        self.f.flush()

    def delete_episode(self, index: int) -> bool:
        """Remove episode ``index`` (a discarded console recording); False if it is not in the file."""
        name = episode_name(index)
        if name not in self.f["data"]:
            return False
        del self.f["data"][name]
        self._splits.pop(name, None)
        self._write_masks()
        self.f.flush()
        return True

    def _write_masks(self) -> None:
        names = sorted(self._splits)
        if "mask" in self.f:
            del self.f["mask"]
        m = self.f.create_group("mask")
        for split in SPLITS:
            sel = [n for n in names if self._splits[n] == split]
            m.create_dataset(split, data=np.array(sel, dtype="S"))

    def close(self) -> None:
        self.f.close()


def info(path: str | Path) -> dict:
    """Episodes, samples, duration, per-column statistics and splits."""
    with open_dataset(path) as f:
        data = f["data"]
        names = sorted(data.keys())
        period = float(f.attrs["sample_period_s"])
        samples = int(sum(data[n]["t"].shape[0] for n in names))
        stats = {}
        for key, width in ARRAYS.items():
            if not names or key not in data[names[0]]:
                continue
            arr = np.concatenate([data[n][key][()].reshape(-1, width) for n in names])
            stats[key] = {"mean": arr.mean(axis=0).tolist(), "std": arr.std(axis=0).tolist(),
                          "min": arr.min(axis=0).tolist(), "max": arr.max(axis=0).tolist()}
        splits = {s: [n.decode() for n in f["mask"][s][()]] if "mask" in f else [] for s in SPLITS}
        lost = sum(bool(data[n].attrs["balance_lost"]) for n in names)
        origins = {o: 0 for o in ORIGINS}
        aborted = 0
        for n in names:
            origins[episode_origin(data[n].attrs)] += 1
            aborted += bool(data[n].attrs.get("aborted", False))
        return {"file": str(path), "episodes": len(names), "samples": samples, "duration_s": samples * period,
                "sample_period_s": period, "episodes_ending_in_loss": lost,
                "splits": {s: len(v) for s, v in splits.items()}, "columns": stats,
                "origins": origins, "aborted": aborted,
                "pushes": json.loads(f.attrs["header"]).get("pushes"), "seed": int(f.attrs["seed"])}


def human_attr_problems(attrs) -> list[str]:
    """What is wrong with the origin attributes of a console episode (empty: nothing)."""
    problems = [f"lacks attribute {k}" for k in HUMAN_ATTRS if k not in attrs]
    if problems:
        return problems
    if attrs["device"] not in DEVICES:
        problems.append(f"device {attrs['device']!r} is not one of {', '.join(DEVICES)}")
    if not isinstance(attrs["operator_name"], str) or not attrs["operator_name"].strip():
        problems.append("operator_name is empty")
    try:
        time.strptime(str(attrs["recorded_at"]), "%Y-%m-%dT%H:%M:%S")
    except ValueError:
        problems.append(f"recorded_at {attrs['recorded_at']!r} is not YYYY-MM-DDTHH:MM:SS")
    scale = float(attrs["time_scale"])
    if not (np.isfinite(scale) and scale >= 1.0):
        problems.append(f"time_scale {scale} is not a finite factor >= 1")
    try:
        late = json.loads(attrs["lateness_ms"])
        if not all(np.isfinite(float(late[k])) and float(late[k]) >= 0 for k in ("median", "p99")):
            problems.append("lateness_ms has a negative or non-finite value")
    except (ValueError, KeyError, TypeError):
        problems.append("lateness_ms is not a JSON object with median and p99")
    if int(attrs["ticks_late"]) < 0:
        problems.append("ticks_late is negative")
    if attrs["outcome"] not in OUTCOMES:
        problems.append(f"outcome {attrs['outcome']!r} is not one of {', '.join(OUTCOMES)}")
    if bool(attrs["aborted"]) != (attrs["outcome"] == "aborted"):
        problems.append("aborted and outcome disagree")
    return problems


def validate(path: str | Path) -> list[str]:
    """Every problem found (empty list: valid). Raises DatasetError if the file cannot be read at all."""
    problems = []
    with open_dataset(path) as f:
        try:
            period = float(f.attrs["sample_period_s"])
            units = json.loads(f.attrs["units"])
        except (KeyError, ValueError) as e:
            raise DatasetError(f"{path}: file attributes incomplete ({e})") from None
        if set(units) != set(ARRAYS):
            problems.append("units attribute does not list every column")
        if "data" not in f:
            raise DatasetError(f"{path}: no /data group")
        names = sorted(f["data"].keys())
        for n in names:
            g = f["data"][n]
            try:
                lengths = set()
                for key, width in ARRAYS.items():
                    a = g[key][()]
                    lengths.add(a.shape[0])
                    if width > 1 and (a.ndim != 2 or a.shape[1] != width):
                        problems.append(f"{n}/{key}: shape {a.shape}, expected (T, {width})")
                    if not np.isfinite(a).all():
                        problems.append(f"{n}/{key}: NaN or inf")
                if len(lengths) != 1:
                    problems.append(f"{n}: arrays of different lengths {sorted(lengths)}")
                bad = ~labels_are_physical(g["xi_ref"][()], g["W_ref"][()])
                if bad.any():
                    problems.append(f"{n}: {int(bad.sum())} samples with non-physical labels "
                                    "(beyond the bounds of control.bc.guard)")
                t = g["t"][()]
                if len(t) > 1 and not np.allclose(np.diff(t), period, rtol=1e-6, atol=1e-9):
                    problems.append(f"{n}: samples not {period * 1000:.1f} ms apart")
                for key in OPTIONAL_ARRAYS:
                    if key in g:
                        a = g[key][()]
                        if a.ndim != 2 or a.shape[0] not in lengths:
                            problems.append(f"{n}/{key}: shape {a.shape} does not match the episode's samples")
                        if not np.isfinite(a).all():
                            problems.append(f"{n}/{key}: NaN or inf")
                if g.attrs.get("split") not in SPLITS:
                    problems.append(f"{n}: no valid split attribute")
                if episode_origin(g.attrs) == "human":
                    problems.extend(f"{n}: {p}" for p in human_attr_problems(g.attrs))
            except (KeyError, OSError) as e:
                problems.append(f"{n}: unreadable or incomplete ({e})")
        if "mask" in f:
            seen: dict[str, str] = {}
            for s in SPLITS:
                for name in (x.decode() for x in f["mask"][s][()]):
                    if name in seen:
                        problems.append(f"episode {name} is in both {seen[name]} and {s}")
                    seen[name] = s
                    if name not in f["data"]:
                        problems.append(f"split {s} names a missing episode {name}")
            if set(seen) != set(names):
                problems.append("splits do not cover every episode")
        elif names:
            problems.append("no /mask group (splits)")
    return problems
