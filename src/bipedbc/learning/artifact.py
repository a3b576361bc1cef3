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

import copy
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import torch

from bipedbc import __version__
from bipedbc.control.bc.model_dir import (
    META_FILE,
    NET_ONNX_FILE,
    NETS,
    WEIGHTS_DIGEST_KEY,
    WEIGHTS_FILE,
    ModelDir,
    ModelMismatchError,
    read_meta,
)
from bipedbc.core.errors import ConfigError
from bipedbc.core.params import SIM
from bipedbc.learning.config import ArchConfig, TrainConfig, to_dict
from bipedbc.learning.models import build
from bipedbc.learning.windows import TARGET_NAMES, Normalizer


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

    @property
    def residual_gamma(self) -> np.ndarray | None:
        """DCM Net learnt xi_ref - gamma xi_R (TrainConfig.dcm_residual): gamma, or None."""
        g = self.meta.get("residual_gamma")
        return None if g is None else np.asarray(g, dtype=np.float32)

    def _add_residual(self, y: np.ndarray, windows: np.ndarray) -> np.ndarray:
        g = self.residual_gamma
        return y if g is None else y + g.astype(y.dtype) * np.asarray(windows)[:, -1, 6:9].astype(y.dtype)

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Physical targets (B, 3) for raw feature windows (B, window, 9), in float32 as trained."""
        x = torch.from_numpy(self.norm.x(np.asarray(windows, dtype=np.float32)).astype(np.float32))
        with torch.no_grad():
            y = self.module(x).numpy()
        return self._add_residual(self.norm.y_inverse(y), windows)

    def predict_float64(self, windows: np.ndarray) -> np.ndarray:
        """The same network evaluated in float64 (the reference of a float64 ONNX export)."""
        m = copy.deepcopy(self.module).double()
        n = self.norm
        x = (np.asarray(windows, dtype=np.float64) - n.x_mean.astype(np.float64)) / n.x_std.astype(np.float64)
        with torch.no_grad():
            y = m(torch.from_numpy(x)).numpy()
        y = y * n.y_half_range.astype(np.float64) + n.y_center.astype(np.float64)
        g = self.residual_gamma
        return y if g is None else y + g.astype(np.float64) * np.asarray(windows, dtype=np.float64)[:, -1, 6:9]


def write_meta(out: Path, net: str, arch: ArchConfig, train: TrainConfig, norm: Normalizer, schema: dict,
               fingerprint: str, window: int, extra: dict) -> None:
    meta = {
        "net": net, "arch": to_dict(arch), "train": to_dict(train), "normalizer": norm.to_dict(),
        "feature_names": schema["feature_names"], "feature_units": schema["feature_units"],
        "target_names": list(TARGET_NAMES[net]), "window": window, "control_period_s": schema["sample_period_s"],
        "dataset_fingerprint": fingerprint, "bipedbc_version": __version__, **extra,
    }
    (out / META_FILE).write_text(json.dumps(meta, indent=2) + "\n")


def load_net(path: str | Path, feature_names=None, window: int | None = None,
             control_period: float = SIM.control_period, fingerprint: str | None = None) -> LoadedNet:
    path = Path(path)
    meta = read_meta(path, feature_names, window, control_period, fingerprint)
    meta_path = path / META_FILE
    if not (path / WEIGHTS_FILE).exists():
        raise ModelMismatchError(f"{path}: not a saved model (model.json and weights.pt expected)")
    try:
        arch = ArchConfig.from_dict(meta["arch"])
        train = TrainConfig.from_dict(meta["train"])
        norm = Normalizer.from_dict(meta["normalizer"])
    except (KeyError, ValueError, TypeError) as e:
        raise ModelMismatchError(f"{meta_path}: unreadable model description ({e})") from None
    module = build(arch, int(meta["window"]))
    try:
        module.load_state_dict(torch.load(path / "weights.pt", map_location="cpu", weights_only=True))
    except (RuntimeError, OSError) as e:
        raise ModelMismatchError(f"{path}: weights do not match the architecture ({str(e).splitlines()[0]})") from None
    module.eval()
    return LoadedNet(meta["net"], arch, train, norm, module, meta, path)


class _WithNorm(torch.nn.Module):
    """A network with its normaliser folded in: raw window in, physical target out."""

    def __init__(self, loaded: LoadedNet, dt=torch.float32):
        super().__init__()
        self.inner = loaded.module
        n = loaded.norm
        self.register_buffer("xm", torch.tensor(n.x_mean, dtype=dt))
        self.register_buffer("xs", torch.tensor(n.x_std, dtype=dt))
        self.register_buffer("yc", torch.tensor(n.y_center, dtype=dt))
        self.register_buffer("yh", torch.tensor(n.y_half_range, dtype=dt))
        g = loaded.residual_gamma
        self.residual = g is not None
        self.register_buffer("g", torch.tensor(g if g is not None else np.zeros(3), dtype=dt))

    def forward(self, x):
        y = self.inner((x - self.xm) / self.xs) * self.yh + self.yc
        return y + self.g * x[:, -1, 6:9] if self.residual else y


class _Fused(torch.nn.Module):
    """DCM Net and W Net behind one call (one ONNX graph: one inference per control tick)."""

    def __init__(self, dcm: LoadedNet, w: LoadedNet):
        super().__init__()
        self.dcm, self.w = _WithNorm(dcm), _WithNorm(w)

    def forward(self, x):
        return self.dcm(x), self.w(x)


def _export_bc_graph(model: torch.nn.Module, net: LoadedNet, out: Path) -> None:
    """Write ``model`` (window in; xi_ref and W_ref out) as the ONNX graph the BC controller runs, its input shaped
    as ``net``'s windows, the batch dimension free."""
    dummy = torch.zeros(1, net.window, net.arch.n_features)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (dummy,), str(out), input_names=["window"], output_names=["xi_ref", "W_ref"],
                          dynamic_axes={"window": {0: "batch"}, "xi_ref": {0: "batch"}, "W_ref": {0: "batch"}},
                          opset_version=17, dynamo=False)


def _net_pair(model_dir: Path) -> tuple:
    """A model directory's DCM Net and W Net, refused in one line unless one graph can take both: the same window
    and the same inputs."""
    dcm, w = (load_net(ModelDir(model_dir).net(n)) for n in NETS)
    if dcm.window != w.window:
        raise ModelMismatchError(f"{model_dir}: dcm and w nets use different windows ({dcm.window}, {w.window})")
    if dcm.arch.inputs != w.arch.inputs:
        raise ModelMismatchError(f"{model_dir}: dcm and w nets take different inputs ({dcm.arch.inputs}, "
                                 f"{w.arch.inputs})")
    return dcm, w


def export_fused_onnx(model_dir: str | Path) -> Path:
    """Write MODEL/bc.onnx: window (B, window, 9) in; xi_ref (B, 3) and W_ref (B, 3) out, both networks
    and their normalisers in one float32 graph. The BC controller uses it when present."""
    model_dir = Path(model_dir)
    dcm, w = _net_pair(model_dir)
    out = ModelDir(model_dir).fused_onnx
    _export_bc_graph(_Fused(dcm, w).eval(), dcm, out)
    digest = ModelDir(model_dir).weights_digest()
    if digest is not None:
        graph = onnx.load(str(out))
        onnx.helper.set_model_props(graph, {WEIGHTS_DIGEST_KEY: digest})
        onnx.save(graph, str(out))
    return out


class _MeanOfMembers(torch.nn.Module):
    """Several fused models behind one call: the mean of their xi_ref and of their W_ref."""

    def __init__(self, members: list[_Fused]):
        super().__init__()
        self.members = torch.nn.ModuleList(members)

    def forward(self, x):
        outs = [m(x) for m in self.members]
        return sum(o[0] for o in outs) / len(outs), sum(o[1] for o in outs) / len(outs)


def export_ensemble_onnx(out_dir: str | Path, members: list[str | Path]) -> Path:
    """Write OUT/bc.onnx answering the mean of the member models' outputs (each a model directory with both nets'
    weights), with the first member's ``model.json`` of both nets beside it: a model directory the controller loads
    as any other. An ensemble over initialisation seeds on one dataset averages out the seed's own error, which moves
    a held force by several newtons (docs/bc.md, "Where the spread comes from")."""
    out_dir, members = Path(out_dir), [Path(m) for m in members]
    nets = [_net_pair(m) for m in members]
    shapes = {(dcm.window, dcm.arch.inputs, w.window, w.arch.inputs) for dcm, w in nets}
    if not nets or len(shapes) != 1:
        raise ModelMismatchError(f"{out_dir}: ensemble members differ in window or inputs: {sorted(shapes)}")
    couplings = {json.dumps(net.meta.get("coupling")) for member in nets for net in member}
    if len(couplings) != 1:
        raise ModelMismatchError(f"{out_dir}: ensemble members were trained under different equation-4 couplings: "
                                 f"{sorted(couplings)}")
    for n in NETS:
        (out_dir / n).mkdir(parents=True, exist_ok=True)
        (out_dir / n / META_FILE).write_bytes((ModelDir(members[0]).meta(n)).read_bytes())
    out = ModelDir(out_dir).fused_onnx
    _export_bc_graph(_MeanOfMembers([_Fused(dcm, w).eval() for dcm, w in nets]).eval(), nets[0][0], out)
    return out


def export_onnx(path: str | Path, precision: str = "float32") -> Path:
    """Write DIR/model.onnx: raw feature window (B, window, 9) in, physical targets (B, 3) out (the
    normaliser is folded into the graph, so the ONNX file alone is the network). ``float32`` (default)
    is what runs on the robot (0.04 ms for the paper's MLP); ``float64`` is 3x slower but agrees with
    PyTorch to 1e-14 in physical units."""
    if precision not in ("float32", "float64"):
        raise ConfigError(f"precision must be float32 or float64, not {precision!r}")
    loaded = load_net(path)
    if precision == "float64" and loaded.arch.kind != "mlp":
        raise ConfigError("float64 export is available for mlp only (ONNX Runtime has no float64 Conv or LSTM)")
    dt = torch.float64 if precision == "float64" else torch.float32
    model = _WithNorm(loaded, dt).to(dt).eval()
    out = Path(path) / NET_ONNX_FILE
    dummy = torch.zeros(1, loaded.window, loaded.arch.n_features, dtype=dt)
    with warnings.catch_warnings():
        # the TorchScript exporter (no onnxscript needed) warns about its own deprecation and LSTM tracing
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (dummy,), str(out), input_names=["window"], output_names=["target"],
                          dynamic_axes={"window": {0: "batch"}, "target": {0: "batch"}}, opset_version=17,
                          dynamo=False)
    return out
