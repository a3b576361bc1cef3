"""The conventional balance controller with a fixed reference configuration (FRC, figure 8).

W_D = gravity compensation + PD of the CoM states toward the upright reference (CoM above the middle
of the feet at the nominal height, trunk upright):

    F_x = -kp_x x - kd_x vx [- ki_x * integral(x)]     (frc_i adds the integral term)
    F_z = m g - kp_z (z - h) - kd_z vz
    M_y = -kp_y theta - kd_y theta_dot

then the shared joint torque controller. ``frc`` is the paper's baseline; ``frc_i`` adds integral
action on the CoM x position so that a sustained force does not leave the CoM displaced.
"""

from __future__ import annotations

import copy

import numpy as np

from bipedbc.control.base import BalanceController
from bipedbc.control.estimator import StateEstimate, StateEstimator
from bipedbc.control.registry import register
from bipedbc.core.errors import ConfigError
from bipedbc.core.params import FRC_GAINS, FRC_I_GAINS, GRAVITY, FRCGains


class FRCController(BalanceController):
    """PD (and optionally integral) feedback toward the fixed upright reference."""

    batch_state = ("integral",)

    def __init__(self, gains: FRCGains = FRC_GAINS, name: str = "frc", estimator: StateEstimator | None = None,
                 batch: int | None = None, row_gains: list[FRCGains] | None = None):
        super().__init__(estimator, batch)
        self.gains = gains
        self.name = name
        self.kp = np.asarray(gains.kp, dtype=float)
        self.kd = np.asarray(gains.kd, dtype=float)
        self.names: list[str] | None = None
        if row_gains is not None:  # a batch of robots with gains of their own (the FRC family): kp[i] is (B,)
            self.kp = np.array([g.kp for g in row_gains], dtype=float).T
            self.kd = np.array([g.kd for g in row_gains], dtype=float).T
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0 if self.batch is None else np.zeros(self.batch)

    def batch_of(self, ctls: list) -> FRCController | None:
        """One controller for ``ctls``: the same gains, or PD controllers whose gains differ (each robot its own;
        the integral term and its limit must be the same for all)."""
        if not all(type(c) is FRCController for c in ctls):
            return None
        if all(c.gains == self.gains and c.name == self.name for c in ctls):
            return FRCController(self.gains, self.name, batch=len(ctls))
        if any((c.gains.ki_x, c.gains.integral_limit) != (self.gains.ki_x, self.gains.integral_limit) for c in ctls):
            return None
        out = FRCController(self.gains, self.name, batch=len(ctls), row_gains=[c.gains for c in ctls])
        out.names = [c.name for c in ctls]
        return out

    def keep(self, idx) -> None:
        super().keep(idx)
        if self.names is not None:
            self.kp, self.kd = self.kp[:, idx], self.kd[:, idx]
            self.names = [self.names[i] for i in idx]

    def join(self, other, idx) -> None:
        """Batch only: append copies of robots ``idx`` of ``other`` (a batch of FRC controllers with the same integral
        term); where the two batches' gains differ, each robot keeps its own (the FRC family's form)."""
        g, h = self.gains, other.gains
        if (g.ki_x, g.integral_limit) != (h.ki_x, h.integral_limit):
            raise ValueError("cannot join FRC batches with different integral terms")
        if self.names is not None or other.names is not None or g != h or self.name != other.name:
            self._gains_per_robot()
            other = copy.copy(other)
            other._gains_per_robot()
        super().join(other, idx)
        if self.names is not None:
            self.kp, self.kd = (np.concatenate([a, b[:, idx]], axis=1) for a, b in ((self.kp, other.kp),
                                                                                     (self.kd, other.kd)))
            self.names = self.names + [other.names[i] for i in idx]

    def _gains_per_robot(self) -> None:
        """The batch's gains as one column per robot (kp[i] (B,)): the same products for every robot."""
        if self.names is None:
            self.kp = np.repeat(self.kp[:, None], self.batch, axis=1)
            self.kd = np.repeat(self.kd[:, None], self.batch, axis=1)
            self.names = [self.name] * self.batch

    def row_name(self, i: int) -> str:
        return self.name if self.names is None else self.names[i]

    def wrench(self, est: StateEstimate) -> np.ndarray:
        f = est.features.T  # the nine features, each a float or a (B,) column
        kp, kd, g = self.kp, self.kd, self.gains
        fx = -kp[0] * f[0] - kd[0] * f[2]
        if g.ki_x > 0.0:
            self.integral += f[0] * self.dt
            lim = g.integral_limit / g.ki_x
            self.integral = self.ops.clip(self.integral, -lim, lim)
            fx -= g.ki_x * self.integral
        fz = self.mass * GRAVITY - kp[1] * (f[1] - self.height) - kd[1] * f[3]
        my = -kp[2] * f[4] - kd[2] * f[5]
        return self.ops.pack((fx, fz, my))


@register("frc")
def _make_frc(**_) -> FRCController:
    return make_frc("frc")


@register("frc_i")
def _make_frc_i(**_) -> FRCController:
    return make_frc("frc_i")


@register("frc_gains", listed=False)
def _make_frc_with_gains(gains: dict, label: str = "frc_gains", **_) -> FRCController:
    """FRC with the gains of a spec ({"kp": [...], "kd": [...], "ki_x": ...}): the FRC family of the tuning study."""
    return FRCController(FRCGains(kp=tuple(gains["kp"]), kd=tuple(gains["kd"]), ki_x=gains.get("ki_x", 0.0)), label)


def make_frc(name: str = "frc", gains: FRCGains | None = None, batch: int | None = None) -> FRCController:
    """``frc`` (PD) or ``frc_i`` (PD + integral) with the tuned gains from params (for ``batch`` robots)."""
    if name == "frc":
        return FRCController(gains or FRC_GAINS, "frc", batch=batch)
    if name == "frc_i":
        return FRCController(gains or FRC_I_GAINS, "frc_i", batch=batch)
    raise ConfigError(f"unknown FRC controller {name!r} (frc, frc_i)")
