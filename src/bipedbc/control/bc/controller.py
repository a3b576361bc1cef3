"""The behaviour-cloning balance controller (figure 6 of the paper).

Every 1.8 ms tick: the newest estimated state enters a ring buffer of the last 100 states (filled
with the first state at start-up); DCM Net gives xi_ref and W Net W_ref from that window; then

    W_D = W_ref + K (.) (xi_ref - gamma (.) xi_R)          (equation 4 with the operator's terms replaced)

goes to the same joint torque controller as FRC. Optionally (``MODEL/controller.json``,
``{"xi_ref_filter_hz": f1, "w_ref_filter_hz": f2}``) first-order low-passes on the networks' xi_ref
and W_ref: the cut-offs are part of the model, chosen with the DAgger round on FRC's tuning pushes
(``studies.reproduce.select_model``), never on the evaluation. K, gamma and the 40 Hz low-pass on xi_R are the
teleoperation loop's (``TeleopParams``), so the robot tracks the cloned operator exactly as it tracked
the operator. Guard: a non-finite or physically absurd prediction falls back to the FRC wrench for that
tick; fallbacks are counted in the episode summary (a healthy model has none).

The ring buffer stores every state twice (at i and i + 100), so the window is always one contiguous
slice: no copy of 900 numbers per tick. Inference: :class:`~bipedbc.control.bc.nets.BCNets` (ONNX Runtime).
Built with ``batch=B`` it runs B robots in lockstep: a (B, 200, F) ring, one network call per tick for
the (B, 100, F) windows, the guard, filters and fallback per robot.
"""

from __future__ import annotations

import json
import math

import numpy as np

from bipedbc.control.base import BalanceController
from bipedbc.control.bc.guard import labels_are_physical, prediction_is_physical
from bipedbc.control.bc.model_dir import ModelDir
from bipedbc.control.bc.nets import BCNets
from bipedbc.control.coupling import DCMCoupling, ExternalWrenchEstimator
from bipedbc.control.estimator import StateEstimate
from bipedbc.control.frc import make_frc
from bipedbc.control.registry import register
from bipedbc.core.errors import ModelError
from bipedbc.core.features import WINDOW
from bipedbc.core.filters import LowPass, lowpass_gain
from bipedbc.core.params import SIM

FILTER_KEYS = ("xi_ref_filter_hz", "w_ref_filter_hz")


def controller_settings(model: ModelDir) -> dict:
    """``MODEL/controller.json``, checked: cut-offs (Hz >= 0; 0 or absent: no filter) of first-order
    low-passes on DCM Net's xi_ref and W Net's W_ref, and the axes they act on."""
    path = model.controller_file
    out: dict = dict.fromkeys(FILTER_KEYS, 0.0) | {"filter_axes": "xzy"}
    if not path.exists():
        return out
    try:
        d = json.loads(path.read_text())
        out.update({k: float(d.get(k, 0.0)) for k in FILTER_KEYS})
        out["filter_axes"] = str(d.get("filter_axes", "xzy"))
    except (ValueError, TypeError, AttributeError) as e:
        raise ModelError(f"{path}: not a controller settings file ({e})") from None
    unknown = set(d) - set(out) - {"note"}
    if unknown or not all(np.isfinite(out[k]) and out[k] >= 0 for k in FILTER_KEYS) \
            or not set(out["filter_axes"]) <= set("xzy"):
        raise ModelError(f"{path}: expected {{{', '.join(FILTER_KEYS)}: Hz >= 0, filter_axes: subset of 'xzy'}}, "
                         f"got {d}")
    return out


class BCController(BalanceController):
    """Figure 6: the two cloned networks on a window of the estimated state, equation 4, the shared joint
    torque controller."""
    name = "bc"
    batch_state = ("ring", "_x", "fallbacks", "produced", "last_xi_ref", "last_w_ref")

    def __init__(self, model_dir, batch: int | None = None):
        super().__init__(batch=batch)
        self.model_dir = model_dir
        model = ModelDir(model_dir).require()
        self.nets = BCNets.load(model)
        self.coupling = DCMCoupling(self.nets.coupling)  # the loop the demonstrations ran
        self.settings = controller_settings(model)
        gains = [np.array([lowpass_gain(self.settings[k], SIM.control_period)
                           if a in self.settings["filter_axes"] else 1.0 for a in "xzy"]) for k in FILTER_KEYS]
        self._filters = (LowPass(gains[0]), LowPass(gains[1]))
        self._filtering = any(np.any(g < 1.0) for g in gains)
        self.fallback = make_frc("frc", batch=batch)
        rows = () if batch is None else (batch,)
        self.ring = np.zeros(rows + (2 * WINDOW, len(self.nets.feature_names)), dtype=np.float32)
        # the robot's own external-wrench observer, as the BFI loop runs it
        self.felt = ExternalWrenchEstimator(self.nets.coupling) if self.nets.felt else None
        self._x = np.zeros(rows + (len(self.nets.feature_names),), dtype=np.float32)
        self._bound = None  # one robot: the IO bindings of bind_ring, made at its first tick (a controller built
        # to join a batch never needs them)
        self.reset()

    def batch_of(self, ctls: list) -> BCController | None:
        if not all(type(c) is BCController and c.model_dir == self.model_dir for c in ctls):
            return None
        return BCController(self.model_dir, batch=len(ctls))

    def keep(self, idx) -> None:
        super().keep(idx)
        for f in self._filters:
            f.keep(idx)
        self.coupling.filter.keep(idx)
        if self.felt is not None:
            self.felt.keep(idx)

    def join(self, other: BCController, idx) -> None:
        """Batch only: append copies of robots ``idx`` of ``other``. Their windows are rotated to this batch's
        ring position (the ring holds each window twice, so its first WINDOW rows say everything)."""
        if self.model_dir != other.model_dir or not (self.filled and other.filled):
            raise ValueError("cannot join cloned controllers of other models or before their first tick")
        idx = np.asarray(idx, dtype=int)
        base = np.roll(other.ring[idx, :WINDOW], self.head - other.head, axis=1)
        super().join(other, idx)
        self.ring[-len(idx):] = np.concatenate([base, base], axis=1)
        for f, g in zip(self._filters, other._filters, strict=True):
            f.join(g, idx)
        self.coupling.filter.join(other.coupling.filter, idx)
        if self.felt is not None:
            self.felt.join(other.felt, idx)

    def reset(self) -> None:
        self.fallback.reset()
        self.filled = False
        self.head = 0
        rows = () if self.batch is None else (self.batch,)
        self.fallbacks = 0 if self.batch is None else np.zeros(self.batch, dtype=int)
        for f in self._filters:
            f.reset()
        self.coupling.reset()
        self.last_xi_ref = np.zeros(rows + (3,))
        self.last_w_ref = np.zeros(rows + (3,))
        self.produced = np.zeros(rows + (3,))
        if self.felt is not None:
            self.felt.reset()

    def _inputs(self, est: StateEstimate) -> np.ndarray:
        """This tick's network inputs: the nine features (and the felt wrench)."""
        f = est.features
        if self.felt is None:
            return f
        x = self._x
        x[..., :9] = f
        x[..., 9], x[..., 10] = self.felt.update(f[..., 2], f[..., 5], self.produced)
        return x

    def _push(self, f: np.ndarray) -> np.ndarray:
        ring = self.ring if self.batch is None else self.ring.swapaxes(0, 1)  # (200, [B,] F)
        if not self.filled:
            ring[:] = f
            self.filled = True
        i = self.head
        ring[i] = f
        ring[i + WINDOW] = f
        self.head = (i + 1) % WINDOW
        # rows head .. head + WINDOW - 1 hold the last WINDOW states, oldest first
        return self.ring[..., self.head:self.head + WINDOW, :]

    def wrench(self, est: StateEstimate) -> np.ndarray:
        window = self._push(self._inputs(est))
        xi_ref, w_ref = self.nets(window) if self.batch is None else self.nets.batch(window)
        return self._combine(est, xi_ref, w_ref)

    def _combine(self, est: StateEstimate, xi_ref: np.ndarray, w_ref: np.ndarray) -> np.ndarray:
        """The guard on the predictions, the output low-pass (if any), equation 4."""
        if self.batch is not None:
            return self._combine_batch(est, xi_ref, w_ref)
        ok = prediction_is_physical(xi_ref, w_ref)
        if ok and self._filtering:  # a rejected prediction never enters the filter
            xi_ref, w_ref = self._filters[0](xi_ref), self._filters[1](w_ref)
        w = self.coupling(w_ref, xi_ref, est.features[6:9])  # advances the xi_R low-pass every tick
        if not (ok and all(map(math.isfinite, w.tolist()))):
            self.fallbacks += 1
            w = self.fallback.wrench(est)  # plain FRC: no internal state, so computed only when needed
        self.last_xi_ref, self.last_w_ref = xi_ref, w_ref
        return w

    def _combine_batch(self, est: StateEstimate, xi_ref: np.ndarray, w_ref: np.ndarray) -> np.ndarray:
        """:meth:`_combine` for B robots: the same rule per robot (a rejected prediction never enters the
        filter; FRC's wrench where the prediction or W_D is not usable)."""
        ok = labels_are_physical(xi_ref, w_ref)
        if self._filtering:
            xi_ref, w_ref = self._filters[0].masked(xi_ref, ok), self._filters[1].masked(w_ref, ok)
        w = self.coupling(w_ref, xi_ref, est.features[:, 6:9])
        bad = ~(ok & np.isfinite(w).all(axis=1))
        if bad.any():
            self.fallbacks += bad
            w = np.where(bad[:, None], self.fallback.wrench(est), w)
        self.last_xi_ref, self.last_w_ref = xi_ref, w_ref
        return w

    # The batched evaluation (rollout/batch.py) splits a tick in two around one network call for
    # many robots: observe() every robot, run the nets on the stacked windows, act() every robot.
    # step() is exactly observe -> nets -> act, so both paths compute the same torques.

    def observe(self, meas) -> np.ndarray:
        """Estimate the state and push it into the window; returns the window (a view)."""
        self._est = self.estimate(meas)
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
        if self.batch is not None:
            return self.act(*self.nets.batch(window))
        if self._bound is None and self.nets.can_bind:
            self._bound = self.nets.bind_ring(self.ring)
        if self._bound is not None:  # the same graph on the same rows, bound in place (bind_ring)
            bindings, xi, w = self._bound
            self.nets.session.run_with_iobinding(bindings[self.head])
            return self.act(xi[0].copy(), w[0].copy())
        xi_ref, w_ref = self.nets(window)
        return self.act(xi_ref, w_ref)

    def episode_stats(self, i: int | None = None) -> dict:
        return {"bc_fallbacks": int(self.fallbacks if i is None else self.fallbacks[i])}

    def log_signals(self) -> dict:
        """The nets' answers this tick (floats; for a batch, arrays of one value per robot)."""
        one = float if self.batch is None else np.asarray
        out = {f"xi_ref_{a}": one(self.last_xi_ref[..., i]) for i, a in enumerate("xzy")} | \
              {f"W_ref_{a}": one(self.last_w_ref[..., i]) for i, a in enumerate("xzy")}
        if self.felt is not None:
            out["felt_force_x"], out["felt_moment_y"] = one(self.felt.f), one(self.felt.mom)
        return out


@register("bc", needs_model=True)
def make_bc(model_dir=None, **_) -> BCController:
    return BCController(model_dir)
