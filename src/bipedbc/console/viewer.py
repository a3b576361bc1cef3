"""The episode viewer's data: a recorded episode (a console or collection dataset) or a ``simulate`` output, as
frames at 30 per second and the time series of ``episode.png``, for the console page's time slider."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bipedbc.core.errors import DataError
from bipedbc.core.params import SIM
from bipedbc.data.dataset import open_dataset
from bipedbc.robot.model import load_model
from bipedbc.viz.outline import Outline

FPS = 30
SERIES = ("push_fx", "com_x", "dcm_x", "trunk_angle", "wrench_fx", "wrench_my")
"""The plotted signals (``episode.png``'s): push force (N), CoM and DCM x (m), trunk angle (rad), commanded wrench
F_x (N) and M_y (N·m)."""


def load_recording(path: str | Path, episode: int | None = None) -> dict:
    """Frames and series of ``path``: a ``simulate --out`` directory, a dataset file, or a console session
    directory (its ``demonstrations.h5``); ``episode``: which one of a dataset (default: the last)."""
    path = Path(path)
    if path.is_dir() and (path / "summary.json").exists():
        return _simulate_output(path)
    if path.is_dir() and (path / "demonstrations.h5").exists():
        path = path / "demonstrations.h5"
    if path.is_file():
        return _dataset_episode(path, episode)
    raise DataError(f"{path}: neither a simulate output (summary.json) nor a dataset (.h5) nor a console session")


def _simulate_output(d: Path) -> dict:
    summary = json.loads((d / "summary.json").read_text())
    csv = d / "timeseries.csv"
    if not csv.exists():
        raise DataError(f"{d}: no timeseries.csv (simulate with --no-record writes none)")
    arr = np.genfromtxt(csv, delimiter=",", names=True)
    log = {n: np.atleast_1d(arr[n]) for n in arr.dtype.names}
    qpos = np.load(d / "qpos.npy") if (d / "qpos.npy").exists() else None
    series = {"t": log["t"], "push_fx": log["push_fx"], "com_x": log["true_com_x"], "dcm_x": log["true_dcm_x"],
              "trunk_angle": log["true_trunk_angle"], "wrench_fx": log["wrench_fx"], "wrench_my": log["wrench_my"]}
    return _pack(f"simulate output {d}", series, qpos, summary.get("pushes", []),
                 {k: summary.get(k) for k in ("controller", "balance_lost", "loss_reason", "loss_time_s")})


def _dataset_episode(path: Path, episode: int | None) -> dict:
    with open_dataset(path) as f:
        names = sorted(f["data"].keys())
        if not names:
            raise DataError(f"{path}: no episodes")
        name = names[-1] if episode is None else f"ep_{episode:06d}"
        if name not in f["data"]:
            have = ", ".join(str(int(n.split("_")[1])) for n in names)
            raise DataError(f"{path}: no episode {episode} (it has {have})")
        g = f["data"][name]
        feats, wd = g["robot_features"][()], g["W_D"][()]
        series = {"t": g["t"][()], "push_fx": g["F_ext"][()], "com_x": feats[:, 0], "dcm_x": feats[:, 6],
                  "trunk_angle": feats[:, 4], "wrench_fx": wd[:, 0], "wrench_my": wd[:, 2]}
        qpos = g["qpos"][()] if "qpos" in g else None
        body = g["operator_body"][()] if "operator_body" in g else None
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in g.attrs.items()}
    pushes = json.loads(attrs["pushes"]) if isinstance(attrs.get("pushes"), str) else attrs.get("pushes", [])
    info = {k: attrs.get(k) for k in ("outcome", "balance_lost", "loss_reason", "loss_time_s", "operator_name",
                                      "device", "executor")}
    rec = _pack(f"{path} episode {name}", series, qpos, pushes, info)
    if body is not None:
        idx = _frame_index(series["t"])
        for fr, i in zip(rec["frames"], idx, strict=True):
            fr["operator"] = {"com": [float(body[i, 0]), float(body[i, 1])], "angle": float(body[i, 2]),
                              "cop": float(body[i, 3])}
    return rec


def _frame_index(t: np.ndarray) -> np.ndarray:
    step = max(1, int(round(1.0 / (FPS * SIM.control_period))))
    return np.arange(0, len(t), step)


def _pack(source: str, series: dict, qpos, pushes, info: dict) -> dict:
    t = np.asarray(series["t"])
    idx = _frame_index(t)
    outline = Outline(load_model("planar").model) if qpos is not None else None
    frames = []
    for i in idx:
        fr = {"t": round(float(t[i]), 4), "push": round(float(series["push_fx"][i]), 3),
              "com_x": round(float(series["com_x"][i]), 5), "dcm_x": round(float(series["dcm_x"][i]), 5),
              "angle": round(float(series["trunk_angle"][i]), 5)}
        if outline is not None:
            fr["robot"] = outline.of_qpos(qpos[i])
        frames.append(fr)
    plot_idx = np.arange(0, len(t), max(1, len(t) // 2000))
    return {"source": source, "frames": frames, "pushes": list(pushes), "info": info,
            "series": {k: np.round(np.asarray(v)[plot_idx], 5).tolist() for k, v in series.items()}}
