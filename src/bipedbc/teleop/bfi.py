"""The Balance Feedback Interface loop on the robot side (figure 4, equation 4).

Every tick:
1. the robot's external force and moment are estimated from its own state estimate (no force
   sensor): a momentum observer on m_R v_CoM and I_R dtheta with the wrench the GRF QP produced in
   the previous tick (F_ext = m_R a_CoM - F_produced, without differentiating noisy velocities);
2. the BFI arms apply to the operator
       F_fb = F_ext / alpha_x + K_v (dx_R / h_R - dx_H / h_H)
       M_fb = M_ext / alpha_y + K_w (dtheta_R - dtheta_H).
   The velocity term is Ramos & Kim's; the force is scaled by 1 / alpha_x rather than their mass-height
   ratio (a documented equivalent): alpha_x is the ratio of the two bodies' static balance capacities
   (m d / h), so a push that uses half of the robot's capacity uses half of the operator's, and an
   operator who exactly resists the feedback commands (through alpha_x W_H) a robot wrench that exactly
   resists the push;
3. the operator answers with W_H and xi_H, and
       W_D = alpha (.) W_H + K (.) (beta (.) xi_H - gamma (.) xi_R)                     (equation 4)
   goes to the joint torque controller.
"""

from __future__ import annotations

import math

import numpy as np

from bipedbc.control.estimator import StateEstimate
from bipedbc.control.frc import BalanceController
from bipedbc.params import HUMAN, ROBOT, SIM, TELEOP, TeleopParams
from bipedbc.teleop.operator import BFIFeedback, Operator, OperatorOutput
from bipedbc.teleop.scaling import robot_inertia, scale_factors

TELEOP_SIGNALS = ("W_H_x", "W_H_z", "W_H_y", "xi_H_x", "xi_H_z", "xi_H_y", "xi_ref_x", "xi_ref_z", "xi_ref_y",
                  "W_ref_x", "W_ref_z", "W_ref_y", "xi_R_used_x", "xi_R_used_z", "xi_R_used_y", "F_ext_est",
                  "M_ext_est")


class ExternalWrenchEstimator:
    """F_ext and M_ext of the robot from its estimated motion and the wrench it produced: a momentum
    observer (first order, bandwidth L), which unlike a differentiated velocity does not amplify
    sensor noise:  r = L (m (v - v0) - integral(F_produced + r) dt)  ->  F_ext."""

    def __init__(self, params: TeleopParams = TELEOP):
        self.m = ROBOT.total_mass
        self.I = robot_inertia()
        self.dt = SIM.control_period
        self.L = 2 * math.pi * params.external_force_filter_hz
        self.reset()

    def reset(self) -> None:
        self.v0: tuple[float, float] | None = None
        self.int_f = self.int_m = 0.0
        self.f = self.mom = 0.0

    def update(self, vx: float, rate: float, produced: np.ndarray) -> tuple[float, float]:
        if self.v0 is None:
            self.v0 = (vx, rate)
        dt, L = self.dt, self.L
        self.int_f += (float(produced[0]) + self.f) * dt
        self.int_m += (float(produced[2]) + self.mom) * dt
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
        hz = params.dcm_filter_hz
        self.a = 1.0 - math.exp(-2 * math.pi * hz * SIM.control_period) if hz > 0 else 1.0
        self.reset()

    def reset(self) -> None:
        self.xi_used: np.ndarray | None = None

    def __call__(self, w_ref: np.ndarray, xi_ref: np.ndarray, xi_r: np.ndarray) -> np.ndarray:
        if self.xi_used is None or self.a >= 1.0:
            self.xi_used = np.array(xi_r, dtype=float)
        else:
            self.xi_used = self.xi_used + self.a * (xi_r - self.xi_used)
        return w_ref + self.K * (xi_ref - self.gamma * self.xi_used)


class TeleopController(BalanceController):
    """The robot under teleoperation: equation 4 with an operator in the loop."""

    name = "teleop"

    def __init__(self, operator: Operator, params: TeleopParams = TELEOP):
        super().__init__()
        self.operator = operator
        self.params = params
        sf = scale_factors(HUMAN, ROBOT)
        self.alpha, self.beta = sf.alpha, sf.beta
        self.coupling = DCMCoupling(params)
        self.K, self.gamma = self.coupling.K, self.coupling.gamma
        self.ext = ExternalWrenchEstimator(params)
        self.h_r, self.h_h = ROBOT.com_height, HUMAN.com_height
        self.reset()

    def reset(self) -> None:
        self.coupling.reset()
        self.ext.reset()
        self.out: OperatorOutput = self.operator.reset()
        self.produced = np.zeros(3)
        self.signals = dict.fromkeys(TELEOP_SIGNALS, 0.0)

    def wrench(self, est: StateEstimate) -> np.ndarray:
        f = est.features
        p = self.params
        f_ext, m_ext = self.ext.update(f[2], f[5], self.produced)
        out = self.out
        fb = BFIFeedback(
            force_x=f_ext / self.alpha[0] + p.velocity_feedback * (f[2] / self.h_r - out.com_vel_x / self.h_h),
            moment_y=m_ext / self.alpha[2] + p.rate_feedback * (f[5] - out.trunk_rate),
        )
        out = self.operator.step(fb)
        self.out = out
        w_ref = self.alpha * out.wrench
        xi_ref = self.beta * out.dcm
        w = self.coupling(w_ref, xi_ref, f[6:9])
        xi_r = self.coupling.xi_used
        s = self.signals
        for i, ax in enumerate("xzy"):
            s[f"W_H_{ax}"] = float(out.wrench[i])
            s[f"xi_H_{ax}"] = float(out.dcm[i])
            s[f"xi_ref_{ax}"] = float(xi_ref[i])
            s[f"W_ref_{ax}"] = float(w_ref[i])
            s[f"xi_R_used_{ax}"] = float(xi_r[i])
        s["F_ext_est"], s["M_ext_est"] = f_ext, m_ext
        s.update(out.signals)
        return w

    def step(self, meas):
        tau = super().step(meas)
        # the wrench the QP actually produced, for next tick's external-force estimate
        self.produced = self.produced_wrench()
        return tau

    def log_signals(self) -> dict:
        return self.signals
