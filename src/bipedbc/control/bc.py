"""The behaviour-cloning balance controller (figure 6 of the paper).

Every 1.8 ms tick: the newest estimated state enters a ring buffer of the last 100 states (filled
with the first state at start-up); DCM Net gives xi_ref and W Net W_ref from that window; then

    W_D = W_ref + K (.) (xi_ref - gamma (.) xi_R)          (equation 4 with the operator's terms replaced)

goes to the same joint torque controller as FRC. Optionally (``MODEL/controller.json``,
``{"xi_ref_filter_hz": f1, "w_ref_filter_hz": f2}``) first-order low-passes on the networks' xi_ref
and W_ref: the cut-offs are part of the model, chosen with the DAgger round on FRC's tuning pushes
(``reproduce.select_model``), never on the evaluation. K, gamma and the 40 Hz low-pass on xi_R are the
teleoperation loop's (``TeleopParams``), so the robot tracks the cloned operator exactly as it tracked
the operator. Guard: a non-finite or physically absurd prediction falls back to the FRC wrench for that
tick; fallbacks are counted in the episode summary (a healthy model has none).

The ring buffer stores every state twice (at i and i + 100), so the window is always one contiguous
slice: no copy of 900 numbers per tick. Inference: :class:`BCNets` (one fused ONNX graph when
``bipedbc export`` wrote ``bc.onnx``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedbc.control.estimator import INPUT_SETS, StateEstimate
from bipedbc.control.frc import BalanceController, make_frc
from bipedbc.errors import CliError
from bipedbc.learning.config import WINDOW
from bipedbc.params import JOINT_TORQUE, ROBOT, SIM, TELEOP

WRENCH_BOUNDS = (
    2.0 * JOINT_TORQUE.fz_max * ROBOT.friction,
    2.0 * JOINT_TORQUE.fz_max,
    2.0 * JOINT_TORQUE.fz_max * (ROBOT.stance_width / 2 + ROBOT.friction * ROBOT.com_height),
)
"""|F_x| (N), F_z upper bound (N; lower bound 0) and |M_y| (N·m) beyond which no pair of foot contacts
could produce a wrench (both feet at the QP's 150 N normal-force cap, full friction, the longest lever):
a W Net prediction W_ref beyond them is garbage, and the guard swaps in FRC for that tick."""


def _xi_ref_bounds() -> tuple[float, float, float]:
    from bipedbc.params import HUMAN
    from bipedbc.teleop.scaling import scale_factors

    beta_y = float(scale_factors(HUMAN, ROBOT).beta[2])
    return 3.0, 2.0, beta_y * np.pi / 2


XI_REF_BOUNDS = _xi_ref_bounds()
"""|xi_x|, xi_z upper bound (lower bound 0) and |xi_y| of a DCM Net prediction, in equation 4's normalised
operator units (beta xi_H: x per foot distance, z per CoM height, y the trunk DCM angle scaled by beta_y):
an operator DCM three support widths to the side, twice its height or 90 deg tilted is garbage. The guard
checks the networks' predictions (the issue's "out-of-range prediction"), not the final W_D: near a fall,
equation 4's feedback on the robot's own state asks for far more than the feet can give, which the QP clips
exactly as in the teleoperated loop (checking W_D made the guard fire on the last ticks of lost episodes
with the predictions in range)."""


CONTROLLER_FILE = "controller.json"
"""Per-model settings of the controller around the networks (output low-pass cut-offs; absent = none)."""


FILTER_KEYS = ("xi_ref_filter_hz", "w_ref_filter_hz")


def controller_settings(model_dir: Path) -> dict:
    """``MODEL/controller.json``, checked: cut-offs (Hz >= 0; 0 or absent: no filter) of first-order
    low-passes on DCM Net's xi_ref and W Net's W_ref."""
    import json

    path = Path(model_dir) / CONTROLLER_FILE
    out: dict = dict.fromkeys(FILTER_KEYS, 0.0) | {"filter_axes": "xzy"}
    if not path.exists():
        return out
    try:
        d = json.loads(path.read_text())
        out.update({k: float(d.get(k, 0.0)) for k in FILTER_KEYS})
        out["filter_axes"] = str(d.get("filter_axes", "xzy"))
    except (ValueError, TypeError, AttributeError) as e:
        raise CliError(f"{path}: not a controller settings file ({e})") from None
    unknown = set(d) - set(out) - {"note"}
    if unknown or not all(np.isfinite(out[k]) and out[k] >= 0 for k in FILTER_KEYS) \
            or not set(out["filter_axes"]) <= set("xzy"):
        raise CliError(f"{path}: expected {{{', '.join(FILTER_KEYS)}: Hz >= 0, filter_axes: subset of 'xzy'}}, "
                       f"got {d}")
    return out


def _lowpass_alpha(hz: float) -> float:
    """Per-tick gain of a first-order low-pass at ``hz`` (1: no filter)."""
    return 1.0 - float(np.exp(-2.0 * np.pi * hz * SIM.control_period)) if hz > 0 else 1.0


_LOADED: dict[str, object] = {}
"""Per-process cache of loaded networks (directory and file times -> networks): an evaluation builds a
fresh controller for every episode, but loads each model once."""


class BCNets:
    """DCM Net and W Net behind one call: raw window (100, 9) -> (xi_ref (3,), W_ref (3,)).

    Preferred: ``MODEL/bc.onnx`` (both networks in one graph, written by ``bipedbc export``): one ONNX
    Runtime call per tick, one thread, and no PyTorch import at all (so a robot's computer needs only
    numpy, onnxruntime and this package's control code). Else the two nets' ``model.onnx``, else PyTorch.
    ``model.json`` of both nets is checked (features, window, period) in every case."""

    def __init__(self, model_dir: Path):
        from bipedbc.learning.schema import ModelMismatchError, read_meta

        self.meta = {n: read_meta(model_dir / n, None, WINDOW, SIM.control_period) for n in ("dcm", "w")}
        names = [tuple(m["feature_names"]) for m in self.meta.values()]
        if names[0] != names[1]:
            raise ModelMismatchError(f"{model_dir}: dcm and w nets take different inputs ({names[0]}, {names[1]})")
        self.feature_names = names[0]
        self.felt = self.feature_names == INPUT_SETS["robot+felt"]
        fused = model_dir / "bc.onnx"
        weights = [model_dir / n / "weights.pt" for n in ("dcm", "w")]
        newest = max((w.stat().st_mtime_ns for w in weights if w.exists()), default=0)
        self.kind = "pytorch"
        if fused.exists():
            if fused.stat().st_mtime_ns < newest:
                raise ModelMismatchError(f"{fused} is older than the weights (retrained?): rerun bipedbc export")
            from bipedbc.learning.onnx_runtime import onnx_session

            self.session = onnx_session(fused)
            self.kind = "onnx_fused"
        elif all((model_dir / n / "model.onnx").exists() for n in ("dcm", "w")):
            from bipedbc.learning.onnx_runtime import onnx_session

            self.sessions = [onnx_session(model_dir / n / "model.onnx") for n in ("dcm", "w")]
            self.kind = "onnx"
        else:
            from bipedbc.learning.artifact import load_net

            self.nets = [load_net(model_dir / n, self.feature_names, WINDOW, SIM.control_period) for n in ("dcm", "w")]

    @staticmethod
    def load(model_dir: Path) -> BCNets:
        files = [model_dir / "bc.onnx"] + [model_dir / n / f for n in ("dcm", "w")
                                            for f in ("model.json", "weights.pt", "model.onnx")]
        key = str(model_dir.resolve()) + "".join(f":{f.stat().st_mtime_ns}" for f in files if f.exists())
        if key not in _LOADED:
            _LOADED[key] = BCNets(model_dir)
        return _LOADED[key]

    def __call__(self, window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi, w = self.batch(window[None])  # a view of the ring buffer, no copy
        return xi[0], w[0]

    def bind_ring(self, ring: np.ndarray):
        """For the fused graph: one ONNX Runtime IO binding per window position of ``ring`` (the
        controller's doubled buffer), each reading its 100 rows in place and writing into two shared
        output arrays, so a tick is one ``run_with_iobinding`` call with no allocation and no copy.
        Returns (bindings, xi_ref (1, 3), W_ref (1, 3)), or None for the other kinds."""
        if self.kind != "onnx_fused":
            return None
        import onnxruntime as ort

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
        """(B, 100, 9) float32 windows -> xi_ref (B, 3), W_ref (B, 3)."""
        if self.kind == "onnx_fused":
            xi, w = self.session.run(None, {"window": windows})
            return xi, w
        if self.kind == "onnx":
            return tuple(s.run(None, {"window": windows})[0] for s in self.sessions)
        return tuple(n.predict(windows) for n in self.nets)


class BCController(BalanceController):
    name = "bc"

    def __init__(self, model_dir: str | Path):
        super().__init__()
        model_dir = Path(model_dir)
        missing = [n for n in ("dcm", "w") if not (model_dir / n / "model.json").exists()]
        if missing:
            raise CliError(f"{model_dir}: a bc model directory holds dcm/ and w/ (from bipedbc train --net both); "
                           f"missing {', '.join(missing)}")
        self.nets = BCNets.load(model_dir)
        from bipedbc.teleop.bfi import DCMCoupling

        self.coupling = DCMCoupling(TELEOP)
        self.settings = controller_settings(model_dir)
        self._alpha = tuple(np.array([_lowpass_alpha(self.settings[k]) if a in self.settings["filter_axes"] else 1.0
                                      for a in "xzy"]) for k in FILTER_KEYS)
        self._filtering = any(np.any(a < 1.0) for a in self._alpha)
        self.fallback = make_frc("frc")
        self.ring = np.zeros((2 * WINDOW, len(self.nets.feature_names)), dtype=np.float32)
        self.felt = None
        if self.nets.felt:  # the robot's own external-wrench observer, as the BFI loop runs it
            from bipedbc.teleop.bfi import ExternalWrenchEstimator

            self.felt = ExternalWrenchEstimator(TELEOP)
        self._x = np.zeros(len(self.nets.feature_names), dtype=np.float32)
        self._bound = self.nets.bind_ring(self.ring)
        self.reset()

    def reset(self) -> None:
        self.fallback.reset()
        self.filled = False
        self.head = 0
        self.fallbacks = 0
        self._filtered = None
        self.coupling.reset()
        self.last_xi_ref = np.zeros(3)
        self.last_w_ref = np.zeros(3)
        self.produced = np.zeros(3)
        if self.felt is not None:
            self.felt.reset()

    def _inputs(self, est: StateEstimate) -> np.ndarray:
        """This tick's network inputs: the nine features (and the felt wrench)."""
        f = est.features
        if self.felt is None:
            return f
        x = self._x
        x[:9] = f
        x[9], x[10] = self.felt.update(f[2], f[5], self.produced)
        return x

    def _push(self, f: np.ndarray) -> np.ndarray:
        if not self.filled:
            self.ring[:] = f
            self.filled = True
        i = self.head
        self.ring[i] = f
        self.ring[i + WINDOW] = f
        self.head = (i + 1) % WINDOW
        # rows head .. head + WINDOW - 1 hold the last WINDOW states, oldest first
        return self.ring[self.head:self.head + WINDOW]

    def wrench(self, est: StateEstimate) -> np.ndarray:
        xi_ref, w_ref = self.nets(self._push(self._inputs(est)))
        return self._combine(est, xi_ref, w_ref)

    def _combine(self, est: StateEstimate, xi_ref: np.ndarray, w_ref: np.ndarray) -> np.ndarray:
        """The guard on the predictions, the output low-pass (if any), equation 4."""
        bx, bz, bm = WRENCH_BOUNDS
        cx, cz, cy = XI_REF_BOUNDS
        ok = bool(np.all(np.isfinite(xi_ref)) and np.all(np.isfinite(w_ref))
                  and abs(w_ref[0]) <= bx and 0.0 <= w_ref[1] <= bz and abs(w_ref[2]) <= bm
                  and abs(xi_ref[0]) <= cx and 0.0 < xi_ref[1] <= cz and abs(xi_ref[2]) <= cy)
        if ok and self._filtering:  # a rejected prediction never enters the filter
            if self._filtered is None:
                self._filtered = (np.array(xi_ref, dtype=float), np.array(w_ref, dtype=float))
            fx, fw = self._filtered
            fx += self._alpha[0] * (xi_ref - fx)
            fw += self._alpha[1] * (w_ref - fw)
            xi_ref, w_ref = fx, fw
        w = self.coupling(w_ref, xi_ref, est.features[6:9])  # advances the xi_R low-pass every tick
        if not (ok and np.all(np.isfinite(w))):
            self.fallbacks += 1
            w = self.fallback.wrench(est)  # plain FRC: no internal state, so computed only when needed
        self.last_xi_ref, self.last_w_ref = xi_ref, w_ref
        return w

    # The batched evaluation (evaluation/batch.py) splits a tick in two around one network call for
    # many robots: observe() every robot, run the nets on the stacked windows, act() every robot.
    # step() is exactly observe -> nets -> act, so both paths compute the same torques.

    def observe(self, meas) -> np.ndarray:
        """Estimate the state and push it into the window; returns the window (a view)."""
        self._est = self.estimator.update(meas)
        return self._push(self._inputs(self._est))

    def act(self, xi_ref: np.ndarray, w_ref: np.ndarray) -> np.ndarray:
        """Equation 4, guard, GRF QP and torques for the state of the last observe()."""
        est = self._est
        tau = self.torques(est, self._combine(est, xi_ref, w_ref))
        if self.felt is not None:  # the wrench actually produced, for next tick's felt-wrench estimate
            self.produced = self.produced_wrench()
        return tau

    def step(self, meas) -> np.ndarray:
        window = self.observe(meas)
        if self._bound is not None:  # the same graph on the same rows, bound in place (bind_ring)
            bindings, xi, w = self._bound
            self.nets.session.run_with_iobinding(bindings[self.head])
            return self.act(xi[0].copy(), w[0].copy())
        xi_ref, w_ref = self.nets(window)
        return self.act(xi_ref, w_ref)

    def episode_stats(self) -> dict:
        return {"bc_fallbacks": self.fallbacks}

    def log_signals(self) -> dict[str, float]:
        out = {f"xi_ref_{a}": float(self.last_xi_ref[i]) for i, a in enumerate("xzy")} | \
              {f"W_ref_{a}": float(self.last_w_ref[i]) for i, a in enumerate("xzy")}
        if self.felt is not None:
            out["felt_force_x"], out["felt_moment_y"] = float(self.felt.f), float(self.felt.mom)
        return out
