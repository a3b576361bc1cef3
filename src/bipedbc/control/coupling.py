"""The robot side of the teleoperation loop, shared by the teleoperated and the cloned controller:
the external-wrench momentum observer (what the BFI feeds the operator, and the cloned controller's
felt-wrench inputs) and the DCM term of equation 4."""

from __future__ import annotations

import math

import numpy as np

from bipedbc.control.scaling import robot_inertia, scale_factors
from bipedbc.core.filters import LowPass
from bipedbc.core.ops import take
from bipedbc.core.params import HUMAN, ROBOT, SIM, TELEOP, TeleopParams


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
    low-passed at ``dcm_filter_hz``. Shared by the teleoperated and the behaviour-cloned controller, so
    the robot tracks the cloned operator exactly as it tracked the operator."""
    def __init__(self, params: TeleopParams = TELEOP):
        self.K = np.asarray(params.K, dtype=float)
        self.gamma = scale_factors(HUMAN, ROBOT).gamma
        self.filter = LowPass.at(params.dcm_filter_hz, SIM.control_period)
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
        if f.y is not None and f.gain < 1.0:
            g = f.gain
            y0, y1, y2 = f.y.tolist()
            r0, r1, r2 = y0 + g * (r0 - y0), y1 + g * (r1 - y1), y2 + g * (r2 - y2)
        f.y = np.array((r0, r1, r2))
        (w0, w1, w2), (k0, k1, k2), (x0, x1, x2), (c0, c1, c2) = w_ref, self._K, xi_ref, self._gamma
        return [w0 + k0 * (x0 - c0 * r0), w1 + k1 * (x1 - c1 * r1), w2 + k2 * (x2 - c2 * r2)]
