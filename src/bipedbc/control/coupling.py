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
        """Floats, or (B,) arrays for a batch; ``produced`` (3,) or (B, 3)."""
        if self.v0 is None:
            self.v0 = (vx, rate)
        dt, L = self.dt, self.L
        self.int_f = self.int_f + (produced[..., 0] + self.f) * dt
        self.int_m = self.int_m + (produced[..., 2] + self.mom) * dt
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
        self.reset()

    def reset(self) -> None:
        self.filter.reset()

    @property
    def xi_used(self) -> np.ndarray | None:
        """This tick's low-passed robot DCM (None before the first tick)."""
        return self.filter.y

    def __call__(self, w_ref: np.ndarray, xi_ref: np.ndarray, xi_r: np.ndarray) -> np.ndarray:
        return w_ref + self.K * (xi_ref - self.gamma * self.filter(xi_r))
