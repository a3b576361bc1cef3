"""The layout of a saved behaviour-cloning model, and the checks a net's ``model.json`` must pass before
anything uses it, in plain Python (no PyTorch): a robot's computer runs the ONNX graph after these checks
with ONNX Runtime alone.

A model directory (``bipedbc train --net both`` writes it, ``bipedbc export`` completes it)::

    MODEL/dcm/model.json, weights.pt, model.onnx   DCM Net: meta (configs, normaliser, feature schema), weights, graph
    MODEL/w/...                                     W Net, the same files
    MODEL/bc.onnx                                   both nets in one graph (what the controller runs when present)
    MODEL/controller.json                           settings of the controller around the nets (optional)
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from bipedbc.core.errors import ModelError
from bipedbc.core.features import INPUT_SETS

NETS = ("dcm", "w")
"""DCM Net (xi_ref) and W Net (W_ref), the two networks of figure 6."""
META_FILE = "model.json"
WEIGHTS_FILE = "weights.pt"
NET_ONNX_FILE = "model.onnx"
FUSED_ONNX_FILE = "bc.onnx"
WEIGHTS_DIGEST_KEY = "bipedbc_weights_sha256"
"""The fused graph's metadata entry holding :meth:`ModelDir.weights_digest` of the weights it was exported from."""
CONTROLLER_FILE = "controller.json"
"""Per-model settings of the controller around the networks (output low-pass cut-offs; absent = none)."""
PRETRAINED = Path(__file__).resolve().parents[2] / "pretrained"
"""The model shipped inside the package (``--model pretrained``)."""


def shipped(name) -> Path | None:
    """The package folder of a shipped model: ``pretrained`` -> ``bipedbc/pretrained``, ``pretrained-X`` ->
    ``bipedbc/pretrained_X`` (``pretrained-student``: the small model distilled from ``pretrained``);
    None for any other name."""
    name = str(name)
    if name == "pretrained":
        return PRETRAINED
    if name.startswith("pretrained-") and name[11:].isidentifier():
        return PRETRAINED.parent / f"pretrained_{name[11:]}"
    return None


class ModelMismatchError(ModelError):
    """A saved model that does not fit what the caller provides."""


class ModelDir:
    """One model directory: where each file of the layout above lives. ``ModelDir("pretrained")`` is the
    shipped model."""
    def __init__(self, path: str | Path):
        self.path = shipped(path) or Path(path)

    def __fspath__(self) -> str:
        return str(self.path)

    def __repr__(self) -> str:
        return f"ModelDir({str(self.path)!r})"

    def net(self, name: str) -> Path:
        """The directory of one net (``dcm`` or ``w``)."""
        return self.path / name

    def meta(self, name: str) -> Path:
        return self.path / name / META_FILE

    def weights(self, name: str) -> Path:
        return self.path / name / WEIGHTS_FILE

    def weights_digest(self) -> str | None:
        """SHA-256 over both nets' weights files, or None where a net has none (a shipped model carries only its
        graphs). The fused graph records the digest of the weights it was exported from, so a copy that does not
        keep file times (``cp -r``, an archive, a checkout) is still recognised, and a retrained net is not."""
        if not all(self.weights(n).exists() for n in NETS):
            return None
        h = hashlib.sha256()
        for n in NETS:
            h.update(self.weights(n).read_bytes())
        return h.hexdigest()

    def net_onnx(self, name: str) -> Path:
        return self.path / name / NET_ONNX_FILE

    @property
    def fused_onnx(self) -> Path:
        return self.path / FUSED_ONNX_FILE

    @property
    def controller_file(self) -> Path:
        return self.path / CONTROLLER_FILE

    def missing_nets(self) -> list[str]:
        """Nets whose ``model.json`` is absent (empty: a complete bc model directory)."""
        return [n for n in NETS if not self.meta(n).exists()]

    @property
    def is_complete(self) -> bool:
        return not self.missing_nets()

    def files(self) -> list[Path]:
        """Every file of the layout that exists (what decides the controller's behaviour)."""
        paths = [self.fused_onnx, self.controller_file] + [
            f(n) for n in NETS for f in (self.meta, self.weights, self.net_onnx)]
        return [p for p in paths if p.exists()]

    def require(self) -> ModelDir:
        """Refuse a directory that is not a bc model (both nets' ``model.json``), with one line."""
        missing = self.missing_nets()
        if missing and self.path.parent == PRETRAINED.parent and self.path.name.startswith("pretrained"):
            raise ModelError(f"the shipped model {self.path.name.replace('_', '-')} is missing from this "
                             f"installation ({self.path})")
        if missing:
            raise ModelError(f"{self.path}: a bc model directory holds dcm/ and w/ (bipedbc train writes both); "
                             f"missing {', '.join(missing)}")
        return self


def net_dirs(paths) -> list[Path]:
    """Saved nets named by ``paths``: a net directory itself, or a model directory's ``dcm/`` and ``w/``."""
    out = []
    for p in map(Path, paths):
        if (p / META_FILE).exists():
            out.append(p)
        else:
            model = ModelDir(p)
            subs = [model.net(n) for n in NETS if model.meta(n).exists()]
            if not subs:
                raise ModelError(f"{p}: no saved model here ({META_FILE}) nor in {p}/dcm, {p}/w")
            out.extend(subs)
    return out


def read_meta(path: str | Path, feature_names, window: int | None = None, control_period: float | None = None,
              fingerprint: str | None = None) -> dict:
    """``DIR/model.json``, refused with a one-line message if it was trained on other features (None:
    any known input set), window length, control period or (when given) dataset."""
    path = Path(path)
    meta_path = path / META_FILE
    if not meta_path.exists():
        raise ModelMismatchError(f"{path}: not a saved model ({META_FILE} expected)")
    try:
        meta = json.loads(meta_path.read_text())
        names, win, period = list(meta["feature_names"]), int(meta["window"]), float(meta["control_period_s"])
    except (KeyError, ValueError, TypeError) as e:
        raise ModelMismatchError(f"{meta_path}: unreadable model description ({e})") from None
    if feature_names is None:  # any input set this package knows (the nine features, or with the felt wrench)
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


def resolve_model(model) -> str | None:
    """The directory a ``--model`` value names (``pretrained``: the shipped model), checked to be a complete
    bc model; None stays None."""
    if model is None:
        return None
    return str(ModelDir(model).require().path)
