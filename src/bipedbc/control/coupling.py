"""The robot side of the teleoperation loop, shared by the teleoperated and the cloned controller:
the external-wrench momentum observer (what the BFI feeds the operator, and the cloned controller's
felt-wrench inputs) and the DCM term of equation 4."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from bipedbc.control.scaling import robot_inertia, scale_factors
from bipedbc.core.errors import ConfigError, ModelError
from bipedbc.core.filters import LowPass, lowpass_gain
from bipedbc.core.ops import join, take
from bipedbc.core.params import (
    HUMAN,
    ROBOT,
    SIM,
    TELEOP,
    TELEOP_LATENCY_ROBUST,
    TELEOP_OF_UNRECORDED_MODELS,
    TeleopParams,
)

COUPLINGS = {"default": TELEOP, "latency-robust": TELEOP_LATENCY_ROBUST}
"""The couplings a demonstration can be collected with, by the name ``--coupling`` takes (docs/robustness.md,
"Latency and the trunk loop"): today's, and the one whose trunk loop stays calm under three ticks of latency."""


def named_coupling(name: str | None) -> TeleopParams:
    """The TeleopParams of a ``--coupling`` name (None: the default)."""
    if name is None:
        return TELEOP
    if name not in COUPLINGS:
        raise ConfigError(f"--coupling: expected one of {', '.join(COUPLINGS)}, got {name!r}")
    return COUPLINGS[name]


def coupling_record(params: TeleopParams) -> dict:
    """The ``coupling`` entry of a model's ``model.json``: the TeleopParams fields that shape equation 4's robot-side
    term, which a cloned controller must run as its demonstrations ran it."""
    return {"K": list(params.K), "dcm_filter_hz": params.dcm_filter_hz, "dcm_filter_axes": params.dcm_filter_axes}


def coupling_of(record: dict | None, where: str = "model") -> TeleopParams:
    """The TeleopParams of a recorded coupling (a ``coupling`` entry, or a dataset header's ``teleop``); None:
    :data:`TELEOP_OF_UNRECORDED_MODELS`. A header written before ``dcm_filter_axes`` existed filtered every
    axis. Refuses a record that is not one (ModelError, one line)."""
    if record is None:
        return TELEOP_OF_UNRECORDED_MODELS
    try:
        params = dataclasses.replace(
            TELEOP, K=tuple(float(k) for k in record["K"]), dcm_filter_hz=float(record["dcm_filter_hz"]),
            dcm_filter_axes=str(record.get("dcm_filter_axes", "xzy")))
    except (KeyError, TypeError, ValueError) as e:
        raise ModelError(f"{where}: not a coupling record ({e!r}): expected {{K: [3 numbers], dcm_filter_hz, "
                         f"dcm_filter_axes}}") from None
    if len(params.K) != 3 or not all(math.isfinite(k) and k >= 0 for k in params.K) \
            or not (math.isfinite(params.dcm_filter_hz) and params.dcm_filter_hz >= 0) \
            or not set(params.dcm_filter_axes) <= set("xzy"):
        raise ModelError(f"{where}: not a coupling record: {record}")
    return params


class ExternalWrenchEstimator:
    """F_ext and M_ext of the robot from its estimated motion and the wrench it produced: a momentum
    observer (first order, bandwidth L), which unlike a differentiated velocity does not amplify
    sensor noise:  r = L (m (v - v0) - integral(F_produced + r) dt)  ->  F_ext. The same arithmetic serves one
    robot (floats) and a batch ((B,) arrays)."""
    def __init__(self, params: TeleopParams = TELEOP):
        self.m = ROBOT.total_mass
        self.I = robot_inertia()
        self.dt = SIM.control_period
        self.L = 2 * math.pi * params.external_force_filter_hz
        self.reset()

    def reset(self) -> None:
        self.v0: tuple | None = None
        self.int_f = self.int_m = 0.0
        self.f = self.mom = 0.0

    def keep(self, idx) -> None:
        """Batch only: keep robots ``idx``."""
        if self.v0 is not None:
            self.v0 = (self.v0[0][idx], self.v0[1][idx])
        take(self, idx, ("int_f", "int_m", "f", "mom"))

    def join(self, other: ExternalWrenchEstimator, idx) -> None:
        """Batch only: append copies of robots ``idx`` of ``other`` (:func:`bipedbc.core.ops.join`)."""
        if (self.v0 is None) != (other.v0 is None):
            raise ValueError("cannot join momentum observers of which one has not started")
        if self.v0 is not None:
            self.v0 = tuple(np.concatenate([a, b[idx]]) for a, b in zip(self.v0, other.v0, strict=True))
        join(self, other, idx, ("int_f", "int_m", "f", "mom"))

    def update(self, vx, rate, produced: np.ndarray) -> tuple:
        """Floats, or (B,) arrays for a batch; ``produced`` (3,) or (B, 3). One robot's values are taken as Python
        floats (the same double arithmetic, without numpy's cost per operation on scalars)."""
        if np.ndim(produced) == 1:
            vx, rate = float(vx), float(rate)
            p_f, _, p_m = produced.tolist()
        else:
            p_f, p_m = produced[:, 0], produced[:, 2]
        if self.v0 is None:
            self.v0 = (vx, rate)
        dt, L = self.dt, self.L
        self.int_f = self.int_f + (p_f + self.f) * dt
        self.int_m = self.int_m + (p_m + self.mom) * dt
        self.f = L * (self.m * (vx - self.v0[0]) - self.int_f)
        self.mom = L * (self.I * (rate - self.v0[1]) - self.int_m)
        return self.f, self.mom


class DCMCoupling:
    """The robot-side term of equation 4, W_D = W_ref + K (.) (xi_ref - gamma (.) xi_R), with xi_R
    low-passed at ``dcm_filter_hz`` on ``dcm_filter_axes``. Shared by the teleoperated and the behaviour-cloned
    controller, so the robot tracks the cloned operator exactly as it tracked the operator."""
    def __init__(self, params: TeleopParams = TELEOP):
        self.K = np.asarray(params.K, dtype=float)
        self.gamma = scale_factors(HUMAN, ROBOT).gamma
        g = lowpass_gain(params.dcm_filter_hz, SIM.control_period)
        self._gains = [g if a in params.dcm_filter_axes else 1.0 for a in "xzy"]
        self.filter = LowPass(np.array(self._gains))  # an unfiltered axis: y + 1 (x - y), in both paths alike
        self._K, self._gamma = self.K.tolist(), self.gamma.tolist()
        self.reset()

    def reset(self) -> None:
        self.filter.reset()

    @property
    def xi_used(self) -> np.ndarray | None:
        """This tick's low-passed robot DCM (None before the first tick)."""
        return self.filter.y

    def __call__(self, w_ref: np.ndarray, xi_ref: np.ndarray, xi_r: np.ndarray) -> np.ndarray:
        """W_D for (3,) inputs, or (B, 3) for a batch."""
        if np.ndim(xi_r) == 1:
            return np.array(self._one(w_ref.tolist(), xi_ref.tolist(), xi_r.tolist()))
        return w_ref + self.K * (xi_ref - self.gamma * self.filter(xi_r))

    def _one(self, w_ref: list, xi_ref: list, xi_r: list) -> list:
        """One robot's W_D in Python floats: the array formula's arithmetic, operation for operation (each an
        IEEE double operation in both, so the results are equal bit for bit), without numpy's per-call cost on
        three-element arrays, which was a tenth of the cloned controller's tick."""
        f = self.filter
        r0, r1, r2 = xi_r
        if f.y is not None:
            g0, g1, g2 = self._gains
            y0, y1, y2 = f.y.tolist()
            r0, r1, r2 = y0 + g0 * (r0 - y0), y1 + g1 * (r1 - y1), y2 + g2 * (r2 - y2)
        f.y = np.array((r0, r1, r2))
        (w0, w1, w2), (k0, k1, k2), (x0, x1, x2), (c0, c1, c2) = w_ref, self._K, xi_ref, self._gamma
        return [w0 + k0 * (x0 - c0 * r0), w1 + k1 * (x1 - c1 * r1), w2 + k2 * (x2 - c2 * r2)]
