"""ONNX export with a parity check against PyTorch (``bipedbc export``).

Parity is measured on what the network computes, its normalised outputs (targets scaled into
[-0.9, 0.9] over the training range): max |ONNX - PyTorch| < 1e-5. In physical units the difference
is that times the target's half-range: float32 rounding of the last layer, about 1e-5 N on W Net's
+-40 N lateral force. ``--precision float64`` exports a float64 graph that agrees with PyTorch (run in
float64) to 1e-14 in physical units, at three times the inference time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedbc.control.bc.model_dir import NETS, ModelDir
from bipedbc.control.bc.onnx_runtime import onnx_session
from bipedbc.core.errors import ModelError
from bipedbc.learning.artifact import export_ensemble_onnx, export_fused_onnx, export_onnx, load_net

PARITY_TOL = 1e-5
PARITY_WINDOWS = 256
"""Random windows a fused or ensemble graph is compared with PyTorch on."""


def export_and_check(model_dir: str | Path, windows: np.ndarray | None = None, seed: int = 0,
                     precision: str = "float32") -> dict:
    """Export, then compare ONNX Runtime with PyTorch on ``windows`` (raw feature windows; default:
    256 random windows drawn from the training feature distribution). Raises beyond the tolerance."""
    model_dir = Path(model_dir)
    onnx_path = export_onnx(model_dir, precision)
    net = load_net(model_dir)
    if windows is None:
        rng = np.random.default_rng(seed)
        windows = rng.normal(size=(256, net.window, net.arch.n_features)) * net.norm.x_std + net.norm.x_mean
    sess = onnx_session(onnx_path)
    if precision == "float64":
        w = np.asarray(windows, dtype=np.float64)
        ref = net.predict_float64(w)
        got = sess.run(None, {"window": w})[0]
        physical = diff = float(np.max(np.abs(got - ref)))
    else:
        w = np.asarray(windows, dtype=np.float32)
        ref = net.predict(w)
        got = sess.run(None, {"window": w})[0]
        physical = float(np.max(np.abs(got - ref)))
        diff = float(np.max(np.abs((got - ref) / net.norm.y_half_range)))
    if not diff < PARITY_TOL:
        raise ModelError(f"{onnx_path}: ONNX differs from PyTorch by {diff:.2e} (> {PARITY_TOL})")
    return {"onnx": str(onnx_path), "precision": precision, "max_abs_diff": diff,
            "max_abs_diff_physical": physical, "windows": len(windows)}


def _check_bc_graph(path: Path, members: list[list], seed: int) -> float:
    """Largest difference (in half ranges of the targets) between the BC graph at ``path`` and the mean of the
    members' PyTorch nets ((dcm, w) each; one member: the fused graph of those nets), on PARITY_WINDOWS windows drawn
    from the first member's input distribution. Raises beyond the tolerance."""
    rng = np.random.default_rng(seed)
    n0 = members[0][0]
    shape = (PARITY_WINDOWS, n0.window, n0.arch.n_features)
    windows = (rng.normal(size=shape) * n0.norm.x_std + n0.norm.x_mean).astype(np.float32)
    got = onnx_session(path).run(None, {"window": windows})
    diff = 0.0
    for k in range(len(NETS)):
        want = sum(m[k].predict(windows) for m in members) / len(members)
        diff = max(diff, float(np.max(np.abs((got[k] - want) / members[0][k].norm.y_half_range))))
    if not diff < PARITY_TOL:
        raise ModelError(f"{path}: ONNX differs from PyTorch by {diff:.2e} (> {PARITY_TOL})")
    return diff


def export_fused_and_check(model_dir: str | Path, seed: int = 0) -> dict:
    """Export MODEL/bc.onnx (both nets in one graph) and compare it with both PyTorch nets."""
    model_dir = Path(model_dir)
    path = export_fused_onnx(model_dir)
    diff = _check_bc_graph(path, [[load_net(ModelDir(model_dir).net(n)) for n in NETS]], seed)
    return {"onnx": str(path), "max_abs_diff": diff, "windows": PARITY_WINDOWS}


def export_ensemble_and_check(out_dir: str | Path, members: list[str | Path], seed: int = 0) -> dict:
    """Export OUT/bc.onnx, the mean of ``members`` (:func:`export_ensemble_onnx`), and compare it with the mean of
    the members' PyTorch nets."""
    path = export_ensemble_onnx(out_dir, members)
    diff = _check_bc_graph(path, [[load_net(ModelDir(m).net(n)) for n in NETS] for m in members], seed)
    return {"onnx": str(path), "max_abs_diff": diff, "windows": PARITY_WINDOWS, "members": [str(m) for m in members]}
