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

import numpy as np

from bipedbc.control.estimator import StateEstimate, StateEstimator
from bipedbc.control.joint_torque import GRFQP, JointTorqueController
from bipedbc.params import FRC_GAINS, FRC_I_GAINS, GRAVITY, ROBOT, SIM, FRCGains
from bipedbc.sim.sensing import Measurement


class BalanceController:
    """Measurement in, joint torques out; owns its state estimator and joint torque controller.

    Subclasses implement :meth:`wrench`. After each :meth:`step`, ``last_estimate``, ``last_wrench``
    and ``last_grf`` hold what the controller computed (for logging)."""

    name = "base"

    def __init__(self, estimator: StateEstimator | None = None):
        self.estimator = estimator if estimator is not None else StateEstimator()
        self.jtc = JointTorqueController()
        self.mass = ROBOT.total_mass
        self.height = ROBOT.com_height
        self.dt = SIM.control_period
        self.last_estimate: StateEstimate | None = None
        self.last_wrench = np.zeros(3)
        self.last_grf = np.zeros(4)

    def reset(self) -> None:
        """Forget internal state (integrators, buffers) before a new episode."""

    def wrench(self, est: StateEstimate) -> np.ndarray:
        raise NotImplementedError

    def episode_stats(self) -> dict:
        """Extra entries for the episode summary (e.g. fallback counts of a learned controller)."""
        return {}

    def log_signals(self) -> dict[str, float]:
        """Extra named signals of this tick for the time series (e.g. the operator's under teleop);
        the same names every tick."""
        return {}

    def step(self, meas: Measurement) -> np.ndarray:
        est = self.estimator.update(meas)
        return self.torques(est, self.wrench(est))

    def torques(self, est: StateEstimate, w: np.ndarray) -> np.ndarray:
        """The joint torque controller for wrench ``w``; keeps what it computed in ``last_*``."""
        tau = self.jtc.torques(w, est)
        self.last_estimate = est
        self.last_wrench = w
        self.last_grf = self.jtc.last_grf
        return tau

    def produced_wrench(self) -> np.ndarray:
        """The CoM wrench [F_x, F_z, M_y] the last tick's foot forces make (what the QP achieved, not
        what was asked): the input of the momentum observers that estimate the external wrench."""
        est = self.last_estimate
        return GRFQP.wrench_matrix(est.contact_points, est.com3) @ self.last_grf


class FRCController(BalanceController):
    """PD (and optionally integral) feedback toward the fixed upright reference."""

    def __init__(self, gains: FRCGains = FRC_GAINS, name: str = "frc", estimator: StateEstimator | None = None):
        super().__init__(estimator)
        self.gains = gains
        self.name = name
        self.kp = np.asarray(gains.kp, dtype=float)
        self.kd = np.asarray(gains.kd, dtype=float)
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def wrench(self, est: StateEstimate) -> np.ndarray:
        f = est.features
        kp, kd, g = self.kp, self.kd, self.gains
        fx = -kp[0] * f[0] - kd[0] * f[2]
        if g.ki_x > 0.0:
            self.integral += f[0] * self.dt
            lim = g.integral_limit / g.ki_x
            self.integral = min(max(self.integral, -lim), lim)
            fx -= g.ki_x * self.integral
        fz = self.mass * GRAVITY - kp[1] * (f[1] - self.height) - kd[1] * f[3]
        my = -kp[2] * f[4] - kd[2] * f[5]
        return np.array([fx, fz, my])


def make_frc(name: str = "frc", gains: FRCGains | None = None) -> FRCController:
    """``frc`` (PD) or ``frc_i`` (PD + integral) with the tuned gains from params."""
    if name == "frc":
        return FRCController(gains or FRC_GAINS, "frc")
    if name == "frc_i":
        return FRCController(gains or FRC_I_GAINS, "frc_i")
    raise ValueError(f"unknown FRC controller {name!r} (frc, frc_i)")
