"""Distillation: a smaller student learns what a trained model (the teacher) answers, window for window.

The BC tick is mostly the networks' first layers (1100 inputs x 256 for each net). A student with a
window read in blocks (``ArchConfig.stride``) and narrower layers costs a fraction of that; trained on the
teacher's own predictions rather than the operator's labels it copies the controller we measured,
not a new one, so its closed-loop results can be compared with the teacher's directly.

:func:`relabel` writes a copy of a demonstration dataset whose targets (``xi_ref``, ``W_ref``) are the
teacher's predictions on exactly the windows training builds (each episode padded at its start as the
controller's ring buffer is), through the teacher's ONNX graph as the controller runs it. The dataset
that suits best is one the teacher drove (``bipedbc collect --dagger-model TEACHER --beta 0``): the
states the student will meet in closed loop. Everything else is plain training (:mod:`.train`).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from bipedbc.control.bc.model_dir import ModelDir
from bipedbc.control.bc.nets import BCNets
from bipedbc.control.coupling import coupling_record
from bipedbc.data.dataset import DatasetError, open_dataset
from bipedbc.learning.config import WINDOW

CHUNK = 4096
"""Windows per teacher call (bounded memory: 4096 x 100 x 11 floats)."""


def teacher_id(model: ModelDir) -> str:
    """The teacher's path and the sha256 of its fused graph: what a relabelled dataset says it learnt from."""
    digest = hashlib.sha256(model.fused_onnx.read_bytes()).hexdigest()[:16] if model.fused_onnx.exists() else "-"
    return f"{model.path.resolve()} (bc.onnx {digest})"


def episode_windows(x: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """(T, F) features -> (T, window, F) windows ending at every sample, the first padded with the first
    state (the controller's ring buffer at start-up; :class:`~bipedbc.learning.windows.WindowSet`)."""
    padded = np.concatenate([np.repeat(x[:1], window - 1, axis=0), x]).astype(np.float32)
    return np.lib.stride_tricks.sliding_window_view(padded, window, axis=0).transpose(0, 2, 1)


def constant_axes(nets: BCNets) -> dict[str, dict[int, float]]:
    """Per net, the target axes that never varied in the teacher's training data (W_z = m g, the DCM's z), with
    their value. The teacher answers them up to float32 rounding (about 1e-7); copied as answered, that
    rounding would count as a varying axis of 1e-7 spread and, under ``axis_weighting = "variance"``, outweigh
    the real axes by seven orders of magnitude. The student is taught the constant itself."""
    out = {}
    for net in ("dcm", "w"):
        norm = nets.meta[net]["normalizer"]
        half, center = np.asarray(norm["y_half_range"]), np.asarray(norm["y_center"])
        out[net] = {int(i): float(center[i]) for i in np.flatnonzero(half * 0.9 <= 1.0001e-6)}
    return out


def teacher_labels(nets: BCNets, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The teacher's xi_ref (T, 3) and W_ref (T, 3) for one episode's (T, F) network inputs (its constant
    axes set to their constant: :func:`constant_axes`)."""
    views = episode_windows(x)
    xi, w = np.empty((len(x), 3), np.float32), np.empty((len(x), 3), np.float32)
    for a in range(0, len(x), CHUNK):
        xi[a:a + CHUNK], w[a:a + CHUNK] = nets.batch(np.ascontiguousarray(views[a:a + CHUNK]))
    for net, y in (("dcm", xi), ("w", w)):
        for i, value in constant_axes(nets)[net].items():
            y[:, i] = value
    return xi, w


def relabel(data: str | Path, teacher: str | Path, out: str | Path, progress: bool = True) -> dict:
    """Copy ``data`` to ``out`` with every episode's xi_ref and W_ref replaced by the teacher's predictions.
    The header records the teacher (so the copy has its own dataset fingerprint). Returns counts."""
    data, out = Path(data), Path(out)
    model = ModelDir(teacher).require()
    nets = BCNets.load(model)
    if out.resolve() == data.resolve():
        raise DatasetError(f"{out}: relabelling writes a copy; give another --out")
    with open_dataset(data) as f:
        header = json.loads(f.attrs["header"])
    if tuple(header["feature_names"]) != nets.feature_names[:len(header["feature_names"])]:
        raise DatasetError(f"{data}: features {header['feature_names']} are not the teacher's "
                           f"{list(nets.feature_names)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".part")
    shutil.copyfile(data, tmp)
    samples = 0
    with open_dataset(tmp, "r+") as f:
        names = sorted(f["data"].keys())
        it = names
        if progress:
            from tqdm import tqdm

            it = tqdm(names, desc="relabel", unit="ep")
        for n in it:
            g = f["data"][n]
            x = g["robot_features"][()].astype(np.float32)
            if nets.felt:
                x = np.concatenate([x, g["felt_wrench"][()].astype(np.float32)], axis=1)
            if len(x) == 0:
                continue
            g["xi_ref"][...], g["W_ref"][...] = teacher_labels(nets, x)
            samples += len(x)
        header["labels"] = f"teacher {teacher_id(model)}"
        # a student runs the equation-4 loop its teacher ran, whatever loop the copied episodes were collected with
        header["teleop"] = {**header.get("teleop", {}), **coupling_record(nets.coupling)}
        f.attrs["header"] = json.dumps(header)
    tmp.replace(out)  # a half-written copy never carries the final name
    return {"episodes": len(names), "samples": samples, "teacher": teacher_id(model), "out": str(out)}


STUDENT_STRIDE = 4
STUDENT_LAYERS = {"dcm": [128, 128, 64, 32], "w": [128, 64, 32]}
"""The default student: the teacher's activations and inputs, the window as 25 means of 4 rows and the
newest row, and layers of at most 128 (about a seventh of the shipped nets' multiply-adds)."""


def student_config(teacher_meta: dict, override: dict | None = None):
    """The student's ArchConfig and TrainConfig: the teacher's, with the stride and narrower layers
    above and the loss weighted by each axis' variance (the teacher's W_y varies little against its
    range), then ``override`` ({'arch': {...}, 'train': {...}}) on top."""
    from bipedbc.learning.config import ArchConfig, TrainConfig

    override = override or {}
    arch = {**teacher_meta["arch"], "stride": STUDENT_STRIDE, "fc_layers": STUDENT_LAYERS[teacher_meta["net"]],
            **override.get("arch", {})}
    train = {**teacher_meta["train"], "axis_weighting": "variance", **override.get("train", {})}
    return ArchConfig.from_dict(arch), TrainConfig.from_dict(train)


def distill(teacher: str | Path, data: str | Path, out: str | Path, override: dict | None = None,
            resume: bool = False, progress: bool = True) -> dict:
    """Relabel ``data`` with the teacher (OUT/teacher_labels.h5, kept for a rerun), train both student nets
    on it (OUT/dcm, OUT/w), export OUT/bc.onnx and copy the teacher's controller settings (its output
    filters are part of the controller). Returns what was done."""
    from bipedbc.control.bc.model_dir import NETS, read_meta
    from bipedbc.core.params import SIM
    from bipedbc.learning.onnx_check import export_fused_and_check
    from bipedbc.learning.train import train

    out = Path(out)
    model = ModelDir(teacher).require()
    labels = out / "teacher_labels.h5"
    if labels.exists() and resume:
        with open_dataset(labels) as f:
            said = json.loads(f.attrs["header"]).get("labels")
        if said != f"teacher {teacher_id(model)}":
            raise DatasetError(f"{labels}: labelled by {said}, not by {teacher_id(model)}: use another --out")
    else:
        if out.exists() and any(out.iterdir()) and not resume:
            raise DatasetError(f"{out} is not empty: resume its run (--resume), or distill into another directory")
        relabel(data, teacher, labels, progress)
    results = {}
    for net in NETS:
        arch, cfg = student_config(read_meta(model.net(net), None, WINDOW, SIM.control_period), override)
        results[net] = train(labels, net, arch, cfg, out / net, resume=resume, progress=progress)
    if model.controller_file.exists():
        shutil.copyfile(model.controller_file, ModelDir(out).controller_file)
    results["export"] = export_fused_and_check(out)
    results["teacher"] = teacher_id(model)
    return results


def graph_time_ms(model_dir: str | Path, calls: int = 2000, seed: int = 0) -> dict:
    """Median and p99 (ms) of one single-window call of the model's ONNX graph, one thread (the
    networks' share of a BC tick; ``bipedbc bench`` measures the whole tick in the closed loop)."""
    import time

    nets = BCNets(ModelDir(model_dir).require())
    window = np.random.default_rng(seed).normal(size=(WINDOW, len(nets.feature_names))).astype(np.float32)
    t = np.empty(calls)
    for i in range(calls):
        a = time.perf_counter()
        nets(window)
        t[i] = time.perf_counter() - a
    return {"median": 1e3 * float(np.median(t)), "p99": 1e3 * float(np.percentile(t, 99))}
