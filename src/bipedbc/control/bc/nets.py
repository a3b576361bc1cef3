"""DCM Net and W Net behind one call, in ONNX Runtime: raw window (100, F) -> (xi_ref (3,), W_ref (3,)).

The robot side runs only ONNX graphs (``bipedbc export``, which ``bipedbc train --net both`` runs at the
end): no PyTorch on a robot's computer. Preferred is ``MODEL/bc.onnx``, both nets in one graph, one call per
tick; else each net's ``model.onnx``. Both nets' ``model.json`` are checked (features, window, period)."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort

from bipedbc.control.bc.model_dir import NETS, WEIGHTS_DIGEST_KEY, ModelDir, ModelMismatchError, read_meta
from bipedbc.control.bc.onnx_runtime import onnx_session
from bipedbc.control.coupling import coupling_of
from bipedbc.core.errors import ModelError
from bipedbc.core.features import INPUT_SETS, WINDOW
from bipedbc.core.params import SIM

_LOADED: dict[str, BCNets] = {}
"""Per-process cache of loaded networks (directory and file times -> networks): an evaluation builds a
fresh controller for every episode, but loads each model once."""


def _check_exported_from(model: ModelDir, session: ort.InferenceSession) -> None:
    """Refuse a fused graph exported from other weights than the nets' (a net retrained after the export). The
    graph's recorded weights digest decides; a graph without one (exported before it was recorded) is refused
    when it is older than the weights, the rule it was exported under."""
    recorded = session.get_modelmeta().custom_metadata_map.get(WEIGHTS_DIGEST_KEY)
    if recorded is not None:
        current = model.weights_digest()
        if current is not None and current != recorded:
            raise ModelMismatchError(f"{model.fused_onnx} was exported from other weights (retrained?): "
                                     f"rerun bipedbc export {model.path}")
        return
    newest = max((model.weights(n).stat().st_mtime_ns for n in NETS if model.weights(n).exists()), default=0)
    if model.fused_onnx.stat().st_mtime_ns < newest:
        raise ModelMismatchError(f"{model.fused_onnx} is older than the weights (retrained?): "
                                 f"rerun bipedbc export {model.path}")


class BCNets:
    def __init__(self, model: ModelDir):
        self.meta = {n: read_meta(model.net(n), None, WINDOW, SIM.control_period) for n in NETS}
        names = [tuple(m["feature_names"]) for m in self.meta.values()]
        if names[0] != names[1]:
            raise ModelMismatchError(f"{model.path}: dcm and w nets take different inputs ({names[0]}, {names[1]})")
        self.feature_names = names[0]
        self.felt = self.feature_names == INPUT_SETS["robot+felt"]
        couplings = [m.get("coupling") for m in self.meta.values()]
        if couplings[0] != couplings[1]:
            raise ModelMismatchError(f"{model.path}: dcm and w nets were trained under different equation-4 "
                                     f"couplings ({couplings[0]}, {couplings[1]})")
        self.coupling = coupling_of(couplings[0], str(model.meta("dcm")))
        """The TeleopParams of the loop the nets' demonstrations ran (their ``model.json`` ``coupling``)."""
        if model.fused_onnx.exists():
            self.session = onnx_session(model.fused_onnx)
            _check_exported_from(model, self.session)
            self.kind = "onnx_fused"
        elif all(model.net_onnx(n).exists() for n in NETS):
            self.sessions = [onnx_session(model.net_onnx(n)) for n in NETS]
            self.kind = "onnx"
        else:
            raise ModelError(f"{model.path}: no ONNX graph ({model.fused_onnx.name} or {{dcm,w}}/"
                             f"{model.net_onnx('dcm').name}): run bipedbc export {model.path}")

    def __deepcopy__(self, memo) -> BCNets:
        """The networks are read-only and cached per process (:meth:`load`): a copied controller shares them."""
        return self

    @staticmethod
    def load(model: ModelDir) -> BCNets:
        key = str(model.path.resolve()) + "".join(f":{f}:{f.stat().st_mtime_ns}" for f in model.files())
        if key not in _LOADED:
            _LOADED[key] = BCNets(model)
        return _LOADED[key]

    def __call__(self, window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi, w = self.batch(window[None])  # a view of the ring buffer, no copy
        return xi[0], w[0]

    @property
    def can_bind(self) -> bool:
        """Whether :meth:`bind_ring` can bind this graph (the fused one)."""
        return self.kind == "onnx_fused"

    def bind_ring(self, ring: np.ndarray):
        """For the fused graph: one ONNX Runtime IO binding per window position of ``ring`` (the
        controller's doubled buffer), each reading its 100 rows in place and writing into two shared
        output arrays, so a tick is one ``run_with_iobinding`` call with no allocation and no copy.
        Returns (bindings, xi_ref (1, 3), W_ref (1, 3)), or None for per-net graphs."""
        if self.kind != "onnx_fused":
            return None
        xi, w = np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32)
        out_xi, out_w = ort.OrtValue.ortvalue_from_numpy(xi), ort.OrtValue.ortvalue_from_numpy(w)
        bindings = []
        for h in range(WINDOW):
            io = self.session.io_binding()
            io.bind_ortvalue_input("window", ort.OrtValue.ortvalue_from_numpy(ring[None, h:h + WINDOW]))
            io.bind_ortvalue_output("xi_ref", out_xi)
            io.bind_ortvalue_output("W_ref", out_w)
            bindings.append(io)
        return bindings, xi, w

    def batch(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, 100, F) float32 windows -> xi_ref (B, 3), W_ref (B, 3)."""
        if self.kind == "onnx_fused":
            xi, w = self.session.run(None, {"window": windows})
            return xi, w
        return tuple(s.run(None, {"window": windows})[0] for s in self.sessions)
