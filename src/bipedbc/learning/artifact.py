"""The saved model: one directory per network, owning its normaliser and everything needed to check
that it is used with the data it was trained for.

::

    DIR/weights.pt     best weights (state_dict)
    DIR/model.json     net, arch and train configs, normaliser, feature schema (names, units, order),
                       target names, window length, control period, dataset fingerprint, package
                       version, training history
    DIR/checkpoint.pt  the latest epoch (weights, optimiser, step, RNG state, history) for --resume
    DIR/model.onnx     written by ``bipedbc export``

:func:`load_net` refuses a mismatch (other features, window length or period) with a one-line message.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bipedbc import __version__
from bipedbc.control.estimator import FEATURE_NAMES
from bipedbc.learning.config import ArchConfig, TrainConfig, to_dict
from bipedbc.learning.models import build
from bipedbc.learning.windows import Normalizer
from bipedbc.params import SIM


class ModelMismatchError(ValueError):
    """A saved model that does not fit what the caller provides."""


@dataclass
class LoadedNet:
    net: str
    arch: ArchConfig
    train: TrainConfig
    norm: Normalizer
    module: torch.nn.Module
    meta: dict
    path: Path

    @property
    def window(self) -> int:
        return int(self.meta["window"])

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Physical targets (B, 3) for raw feature windows (B, window, 9), in float32 as trained."""
        x = torch.from_numpy(self.norm.x(np.asarray(windows, dtype=np.float32)).astype(np.float32))
        with torch.no_grad():
            y = self.module(x).numpy()
        return self.norm.y_inverse(y)

    def predict_float64(self, windows: np.ndarray) -> np.ndarray:
        """The same network evaluated in float64 (the reference of a float64 ONNX export)."""
        import copy

        m = copy.deepcopy(self.module).double()
        n = self.norm
        x = (np.asarray(windows, dtype=np.float64) - n.x_mean.astype(np.float64)) / n.x_std.astype(np.float64)
        with torch.no_grad():
            y = m(torch.from_numpy(x)).numpy()
        return y * n.y_half_range.astype(np.float64) + n.y_center.astype(np.float64)


def write_meta(out: Path, net: str, arch: ArchConfig, train: TrainConfig, norm: Normalizer, schema: dict,
               fingerprint: str, window: int, extra: dict) -> None:
    from bipedbc.learning.windows import TARGET_NAMES

    meta = {
        "net": net, "arch": to_dict(arch), "train": to_dict(train), "normalizer": norm.to_dict(),
        "feature_names": schema["feature_names"], "feature_units": schema["feature_units"],
        "target_names": list(TARGET_NAMES[net]), "window": window, "control_period_s": schema["sample_period_s"],
        "dataset_fingerprint": fingerprint, "bipedbc_version": __version__, **extra,
    }
    (out / "model.json").write_text(json.dumps(meta, indent=2) + "\n")


def load_net(path: str | Path, feature_names=FEATURE_NAMES, window: int | None = None,
             control_period: float = SIM.control_period, fingerprint: str | None = None) -> LoadedNet:
    path = Path(path)
    meta_path = path / "model.json"
    if not meta_path.exists() or not (path / "weights.pt").exists():
        raise ModelMismatchError(f"{path}: not a saved model (model.json and weights.pt expected)")
    try:
        meta = json.loads(meta_path.read_text())
        arch = ArchConfig.from_dict(meta["arch"])
        train = TrainConfig.from_dict(meta["train"])
        norm = Normalizer.from_dict(meta["normalizer"])
    except (KeyError, ValueError, TypeError) as e:
        raise ModelMismatchError(f"{meta_path}: unreadable model description ({e})") from None
    if list(meta["feature_names"]) != list(feature_names):
        raise ModelMismatchError(f"{path}: trained on features {meta['feature_names']}, "
                                 f"but the caller provides {list(feature_names)}")
    if window is not None and int(meta["window"]) != int(window):
        raise ModelMismatchError(f"{path}: trained on windows of {meta['window']} steps, not {window}")
    if abs(float(meta["control_period_s"]) - float(control_period)) > 1e-9:
        raise ModelMismatchError(f"{path}: trained at a {float(meta['control_period_s']) * 1000:.2f} ms period, "
                                 f"not {control_period * 1000:.2f} ms")
    if fingerprint is not None and meta["dataset_fingerprint"] != fingerprint:
        raise ModelMismatchError(f"{path}: trained on dataset {meta['dataset_fingerprint']}, not {fingerprint}")
    module = build(arch, int(meta["window"]))
    try:
        module.load_state_dict(torch.load(path / "weights.pt", map_location="cpu", weights_only=True))
    except (RuntimeError, OSError) as e:
        raise ModelMismatchError(f"{path}: weights do not match the architecture ({str(e).splitlines()[0]})") from None
    module.eval()
    return LoadedNet(meta["net"], arch, train, norm, module, meta, path)


def export_onnx(path: str | Path, precision: str = "float32") -> Path:
    """Write DIR/model.onnx: raw feature window (B, window, 9) in, physical targets (B, 3) out (the
    normaliser is folded into the graph, so the ONNX file alone is the network). ``float32`` (default)
    is what runs on the robot (0.04 ms for the paper's MLP); ``float64`` is 3x slower but agrees with
    PyTorch to 1e-14 in physical units."""
    if precision not in ("float32", "float64"):
        raise ValueError(f"precision must be float32 or float64, not {precision!r}")
    loaded = load_net(path)
    if precision == "float64" and loaded.arch.kind != "mlp":
        raise ValueError("float64 export is available for mlp only (ONNX Runtime has no float64 Conv or LSTM)")
    dt = torch.float64 if precision == "float64" else torch.float32

    class WithNorm(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.inner = loaded.module
            n = loaded.norm
            self.register_buffer("xm", torch.tensor(n.x_mean, dtype=dt))
            self.register_buffer("xs", torch.tensor(n.x_std, dtype=dt))
            self.register_buffer("yc", torch.tensor(n.y_center, dtype=dt))
            self.register_buffer("yh", torch.tensor(n.y_half_range, dtype=dt))

        def forward(self, x):
            return self.inner((x - self.xm) / self.xs) * self.yh + self.yc

    model = WithNorm().to(dt).eval()
    out = Path(path) / "model.onnx"
    dummy = torch.zeros(1, loaded.window, 9, dtype=dt)
    with warnings.catch_warnings():
        # the TorchScript exporter (no onnxscript needed) warns about its own deprecation and LSTM tracing
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (dummy,), str(out), input_names=["window"], output_names=["target"],
                          dynamic_axes={"window": {0: "batch"}, "target": {0: "batch"}}, opset_version=17,
                          dynamo=False)
    return out
