"""The behaviour-cloning balance controller (figure 6 of the paper).

Every 1.8 ms tick: the newest estimated state enters a ring buffer of the last 100 states (filled
with the first state at start-up); DCM Net gives xi_ref and W Net W_ref from that window; then

    W_D = W_ref + K (.) (xi_ref - gamma (.) xi_R)          (equation 4 with the operator's terms replaced)

goes to the same joint torque controller as FRC. K, gamma and the 40 Hz low-pass on xi_R are the
teleoperation loop's (``TeleopParams``), so the robot tracks the cloned operator exactly as it tracked
the operator. Guard: a non-finite or physically absurd wrench falls back to the FRC wrench for that
tick; fallbacks are counted in the episode summary (a healthy model has none).

The ring buffer stores every state twice (at i and i + 100), so the window is always one contiguous
slice: no copy of 900 numbers per tick. Inference uses ONNX Runtime when ``model.onnx`` exists in the
model directory (``bipedbc export``), else PyTorch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedbc.control.estimator import FEATURE_NAMES, StateEstimate
from bipedbc.control.frc import BalanceController, make_frc
from bipedbc.errors import CliError
from bipedbc.learning.config import WINDOW
from bipedbc.params import GRAVITY, ROBOT, SIM, TELEOP

WRENCH_BOUNDS = (2.0 * ROBOT.total_mass * GRAVITY, 3.0 * ROBOT.total_mass * GRAVITY, 20.0)
"""|F_x| (N), F_z upper bound (N; lower bound 0) and |M_y| (N·m) beyond which a wrench is not trusted."""


_LOADED: dict[str, tuple] = {}
"""Per-process cache of loaded networks (path -> (LoadedNet, ONNX session, dtype)): an evaluation
builds a fresh controller for every episode, but loads each model once."""


class _Net:
    """One network behind a single call: raw window (1, 100, 9) -> physical target (3,)."""

    def __init__(self, path: Path):
        files = [path / n for n in ("model.json", "weights.pt", "model.onnx")]
        key = str(Path(path).resolve()) + "".join(f":{f.stat().st_mtime_ns}" for f in files if f.exists())
        if key not in _LOADED:
            from bipedbc.learning.artifact import load_net

            loaded = load_net(path, feature_names=FEATURE_NAMES, window=WINDOW, control_period=SIM.control_period)
            onnx = path / "model.onnx"
            session, dtype = None, np.float32
            if onnx.exists():
                from bipedbc.learning.onnx_check import onnx_input_dtype, onnx_session

                session = onnx_session(onnx)
                dtype = onnx_input_dtype(session)
            _LOADED[key] = (loaded, session, dtype)
        self.loaded, self.session, self.dtype = _LOADED[key]

    def __call__(self, window: np.ndarray) -> np.ndarray:
        if self.session is not None:
            return self.session.run(None, {"window": window[None].astype(self.dtype)})[0][0]
        return self.loaded.predict(window[None])[0]


class BCController(BalanceController):
    name = "bc"

    def __init__(self, model_dir: str | Path):
        super().__init__()
        model_dir = Path(model_dir)
        missing = [n for n in ("dcm", "w") if not (model_dir / n / "model.json").exists()]
        if missing:
            raise CliError(f"{model_dir}: a bc model directory holds dcm/ and w/ (from bipedbc train --net both); "
                           f"missing {', '.join(missing)}")
        self.dcm_net = _Net(model_dir / "dcm")
        self.w_net = _Net(model_dir / "w")
        from bipedbc.teleop.bfi import DCMCoupling

        self.coupling = DCMCoupling(TELEOP)
        self.fallback = make_frc("frc")
        self.ring = np.zeros((2 * WINDOW, len(FEATURE_NAMES)), dtype=np.float32)
        self.reset()

    def reset(self) -> None:
        self.fallback.reset()
        self.filled = False
        self.head = 0
        self.fallbacks = 0
        self.coupling.reset()
        self.last_xi_ref = np.zeros(3)
        self.last_w_ref = np.zeros(3)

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
        f = est.features
        window = self._push(f)
        frc_w = self.fallback.wrench(est)  # keeps the fallback's state (integrator) current every tick
        xi_ref = self.dcm_net(window)
        w_ref = self.w_net(window)
        w = self.coupling(w_ref, xi_ref, f[6:9])
        bx, bz, bm = WRENCH_BOUNDS
        if not (np.all(np.isfinite(w)) and abs(w[0]) <= bx and 0.0 <= w[1] <= bz and abs(w[2]) <= bm):
            self.fallbacks += 1
            w = frc_w
        self.last_xi_ref, self.last_w_ref = xi_ref, w_ref
        return w

    def episode_stats(self) -> dict:
        return {"bc_fallbacks": self.fallbacks}

    def log_signals(self) -> dict[str, float]:
        return {f"xi_ref_{a}": float(self.last_xi_ref[i]) for i, a in enumerate("xzy")} | \
               {f"W_ref_{a}": float(self.last_w_ref[i]) for i, a in enumerate("xzy")}
