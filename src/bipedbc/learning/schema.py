"""The checks a saved model's ``model.json`` must pass before anything uses it, in plain Python (no
PyTorch): a robot's computer runs the ONNX file after these checks with ONNX Runtime alone."""

from __future__ import annotations

import json
from pathlib import Path


class ModelMismatchError(ValueError):
    """A saved model that does not fit what the caller provides."""


def read_meta(path: str | Path, feature_names, window: int | None = None, control_period: float | None = None,
              fingerprint: str | None = None) -> dict:
    """``DIR/model.json``, refused with a one-line message if it was trained on other features (None:
    any known input set), window length, control period or (when given) dataset."""
    path = Path(path)
    meta_path = path / "model.json"
    if not meta_path.exists():
        raise ModelMismatchError(f"{path}: not a saved model (model.json expected)")
    try:
        meta = json.loads(meta_path.read_text())
        names, win, period = list(meta["feature_names"]), int(meta["window"]), float(meta["control_period_s"])
    except (KeyError, ValueError, TypeError) as e:
        raise ModelMismatchError(f"{meta_path}: unreadable model description ({e})") from None
    if feature_names is None:  # any input set this package knows (the nine features, or with the felt wrench)
        from bipedbc.control.estimator import INPUT_SETS

        if names not in [list(v) for v in INPUT_SETS.values()]:
            raise ModelMismatchError(f"{path}: trained on unknown inputs {names}")
    elif names != list(feature_names):
        raise ModelMismatchError(f"{path}: trained on features {names}, but the caller provides {list(feature_names)}")
    if window is not None and win != int(window):
        raise ModelMismatchError(f"{path}: trained on windows of {win} steps, not {window}")
    if control_period is not None and abs(period - float(control_period)) > 1e-9:
        raise ModelMismatchError(f"{path}: trained at a {period * 1000:.2f} ms period, "
                                 f"not {control_period * 1000:.2f} ms")
    if fingerprint is not None and meta.get("dataset_fingerprint") != fingerprint:
        raise ModelMismatchError(f"{path}: trained on dataset {meta.get('dataset_fingerprint')}, not {fingerprint}")
    return meta
