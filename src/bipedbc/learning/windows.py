"""From the demonstration dataset to network inputs: 9 x 100 windows of robot features and targets.

The narrow interface between data and method: :func:`load_split` reads one split of a dataset file as
per-episode arrays; :class:`WindowSet` serves windows without copying the data 100 times. Each episode
is padded at its start with 99 copies of its first state (what the controller's ring buffer holds at
start-up), and one big array holds all padded episodes back to back; a window is a strided view of 100
rows ending at a sample, so windows never cross episodes. Targets: DCM Net predicts xi_ref (3) and W
Net W_ref (3) at the window's last sample.

Normalisation statistics come from the training split only and travel inside the saved model: inputs
are z-scored per feature; targets are scaled into [-0.9, 0.9] over the training range, so that a tanh
output can reach them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bipedbc.control.coupling import coupling_of, coupling_record
from bipedbc.core.errors import ModelError
from bipedbc.data.dataset import DatasetError, open_dataset, trains
from bipedbc.learning.config import WINDOW

TARGETS = {"dcm": "xi_ref", "w": "W_ref"}
TARGET_NAMES = {"dcm": ("xi_ref_x", "xi_ref_z", "xi_ref_y"), "w": ("W_ref_x", "W_ref_z", "W_ref_y")}


@dataclass
class Split:
    features: list[np.ndarray]
    targets: list[np.ndarray]
    names: list[str]


def dataset_fingerprint(path: str | Path) -> str:
    """sha256 over the file's header and every episode's name, seed and length."""
    h = hashlib.sha256()
    with open_dataset(path) as f:
        h.update(str(f.attrs["header"]).encode())
        for n in sorted(f["data"].keys()):
            g = f["data"][n]
            h.update(f"{n}:{g.attrs['seed']}:{g['t'].shape[0]}".encode())
    return h.hexdigest()[:16]


def lead_samples(lead_s: float, period_s: float) -> int:
    """A target lead of ``lead_s`` seconds as samples of a dataset sampled every ``period_s`` (its schema's
    ``sample_period_s``)."""
    return int(round(lead_s / period_s))


def dataset_schema(path: str | Path) -> dict:
    """What a net trained on ``path`` records of it: the features, their units and period, and the equation-4
    coupling the demonstrations ran (a header without one: the loop before it was recorded)."""
    with open_dataset(path) as f:
        header = json.loads(f.attrs["header"])
        units = json.loads(f.attrs["units"])
    try:
        coupling = coupling_record(coupling_of(header.get("teleop"), str(path)))
    except ModelError as e:
        raise DatasetError(str(e)) from None
    return {"feature_names": header["feature_names"], "feature_units": units["robot_features"],
            "sample_period_s": header["sample_period_s"],
            "coupling": coupling}


DCM_FEATURES = slice(6, 9)
"""dcm_x, dcm_z, dcm_y in FEATURE_NAMES: the robot's xi_R, in the order of xi_ref's axes."""


def load_split(path: str | Path, split: str, net: str, residual_gamma=None, inputs: str = "robot",
               operator: str = "all", lead: int = 0) -> Split:
    """Per-episode inputs and targets. ``inputs``: "robot" (the nine features) or "robot+felt" (plus
    the felt wrench); with ``residual_gamma`` the target is xi_ref - gamma xi_R. ``operator``: the episodes of
    whose operator (human, synthetic, all; :func:`~bipedbc.data.dataset.trains`). ``lead``: each sample's target
    is the one ``lead`` samples later in its episode (the last one held at the episode's end;
    TrainConfig.target_lead_s)."""
    names, feats, targets = _read_split(Path(path), split, inputs, operator)
    key = TARGETS[net]
    if key not in targets:
        raise DatasetError(f"{path}: the '{split}' split has no '{key}' targets")
    targs = []
    for x, y in zip(feats, targets[key], strict=True):
        if lead:
            y = y[np.minimum(np.arange(len(y)) + lead, len(y) - 1)]
        if residual_gamma is not None:
            y = y - np.asarray(residual_gamma, dtype=np.float32) * x[:, DCM_FEATURES]
        targs.append(y)
    return Split(list(feats), targs, list(names))


_READ: dict[tuple, tuple] = {}
"""The last splits read (:func:`_read_split`), by file identity: a training round reads the same two splits for
each of its two nets, and reading a split (compressed per-episode datasets) takes seconds."""
_READ_KEEP = 2


def _read_split(path: Path, split: str, inputs: str, operator: str) -> tuple:
    """(names, features, {target key: targets}) of one split, every array read-only. Kept for the next call with
    the same file (path, size and modification time), split, inputs and operator."""
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns, split, inputs, operator)
    if key in _READ:
        return _READ[key]
    with open_dataset(path) as f:
        if "mask" not in f or split not in f["mask"]:
            raise DatasetError(f"{path}: no '{split}' split")
        names = [n.decode() for n in f["mask"][split][()]]
        names = [n for n in names if trains(f["data"][n].attrs, operator)]
        feats, targets = [], {k: [] for k in TARGETS.values()}
        for n in names:
            g = f["data"][n]
            x = g["robot_features"][()].astype(np.float32)
            if inputs == "robot+felt":
                x = np.concatenate([x, g["felt_wrench"][()].astype(np.float32)], axis=1)
            if len(x) == 0:
                continue
            feats.append(x)
            for k in list(targets):  # a key an episode lacks is no split's target
                if k in g:
                    targets[k].append(g[k][()].astype(np.float32))
                else:
                    del targets[k]
    for a in [*feats, *(y for ys in targets.values() for y in ys)]:
        a.flags.writeable = False
    out = (tuple(names), tuple(feats), {k: tuple(v) for k, v in targets.items()})
    while len(_READ) >= _READ_KEEP:
        _READ.pop(next(iter(_READ)))
    _READ[key] = out
    return out


def varying_axes(targets: np.ndarray) -> np.ndarray:
    """Per column of (N, 3) targets: does it vary? A constant target axis (W_z = m g, the DCM's z) says
    nothing about a network and is left out of normalised errors and loss weights. One rule everywhere: the
    standard deviation (float64) above 1e-4 of the column's magnitude (or of 1, if smaller)."""
    x = np.asarray(targets, dtype=np.float64)
    return x.std(axis=0) > 1e-4 * np.maximum(1.0, np.abs(x.mean(axis=0)))


@dataclass
class Normalizer:
    x_mean: np.ndarray
    x_std: np.ndarray
    y_center: np.ndarray
    y_half_range: np.ndarray

    @staticmethod
    def fit(split: Split) -> Normalizer:
        if not split.features:
            raise DatasetError("the training split is empty")
        # float64 statistics: in float32 the CoM height's standard deviation (7e-5 about 0.4 m) came out 1.5 %
        # off; the model keeps them as float32, as it runs
        x = np.concatenate(split.features).astype(np.float64)
        y = np.concatenate(split.targets).astype(np.float64)
        lo, hi = y.min(axis=0), y.max(axis=0)
        half = np.maximum((hi - lo) / 2, 1e-6) / 0.9
        stats = (x.mean(axis=0), np.maximum(x.std(axis=0), 1e-6), (hi + lo) / 2, half)
        return Normalizer(*(a.astype(np.float32) for a in stats))

    def constant_axes(self) -> np.ndarray:
        """Target axes whose training range is within the floor of :meth:`fit` (2e-6 in physical units):
        W_z = m g and the DCM's z, exactly or up to float rounding."""
        return np.asarray(self.y_half_range, dtype=np.float64) * 0.9 <= 1.0001e-6

    def x(self, a: np.ndarray) -> np.ndarray:
        return (a - self.x_mean) / self.x_std

    def y(self, a: np.ndarray) -> np.ndarray:
        return (a - self.y_center) / self.y_half_range

    def y_inverse(self, a: np.ndarray) -> np.ndarray:
        return a * self.y_half_range + self.y_center

    def to_dict(self) -> dict:
        return {k: getattr(self, k).astype(float).tolist() for k in ("x_mean", "x_std", "y_center", "y_half_range")}

    @staticmethod
    def from_dict(d: dict) -> Normalizer:
        keys = ("x_mean", "x_std", "y_center", "y_half_range")
        return Normalizer(*(np.asarray(d[k], dtype=np.float32) for k in keys))


class WindowSet:
    """All windows of a split, normalised, served by index (a batch is the only copy)."""

    def __init__(self, split: Split, norm: Normalizer, window: int = WINDOW):
        self.window = window
        pads, targets, ends = [], [], []
        offset = 0
        for x, y in zip(split.features, split.targets, strict=True):
            xn = norm.x(x).astype(np.float32)
            padded = np.concatenate([np.repeat(xn[:1], window - 1, axis=0), xn])
            pads.append(padded)
            targets.append(norm.y(y).astype(np.float32))
            # window k of this episode covers padded rows [k, k + window): it ends at sample k
            ends.append(offset + np.arange(len(x)))
            offset += len(padded)
        width = split.features[0].shape[1] if split.features else 9
        self.data = np.concatenate(pads) if pads else np.zeros((0, width), np.float32)
        self.targets = np.concatenate(targets) if targets else np.zeros((0, 3), np.float32)
        self.starts = np.concatenate(ends) if ends else np.zeros(0, dtype=np.int64)
        if len(self.data) >= window:
            self.views = np.lib.stride_tricks.sliding_window_view(self.data, window, axis=0)  # (N, 9, window)
        else:
            self.views = np.zeros((0, self.data.shape[1], window), np.float32)

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Windows (B, window, 9) and targets (B, 3) for window indices ``idx``."""
        x = self.views[self.starts[idx]].transpose(0, 2, 1)
        return np.ascontiguousarray(x), self.targets[idx]
