"""ONNX export with a parity check against PyTorch (``bipedbc export``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedbc.learning.artifact import export_onnx, load_net

PARITY_TOL = 1e-5


def onnx_session(path: Path):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def export_and_check(model_dir: str | Path, windows: np.ndarray | None = None, seed: int = 0) -> dict:
    """Export, then compare ONNX Runtime with PyTorch on ``windows`` (default: 256 random windows
    drawn from the training feature distribution). Raises if they differ by more than 1e-5."""
    model_dir = Path(model_dir)
    onnx_path = export_onnx(model_dir)
    net = load_net(model_dir)
    if windows is None:
        rng = np.random.default_rng(seed)
        windows = (rng.normal(size=(256, net.window, 9)) * net.norm.x_std + net.norm.x_mean).astype(np.float32)
    ref = net.predict(windows)
    got = onnx_session(onnx_path).run(None, {"window": windows.astype(np.float32)})[0]
    diff = float(np.max(np.abs(got - ref)))
    if not diff < PARITY_TOL:
        raise ValueError(f"{onnx_path}: ONNX differs from PyTorch by {diff:.2e} (> {PARITY_TOL})")
    return {"onnx": str(onnx_path), "max_abs_diff": diff, "windows": len(windows)}
