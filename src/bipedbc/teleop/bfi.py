"""The Balance Feedback Interface loop on the robot side (figure 4, equation 4).

Every tick:
1. the robot's external force and moment are estimated from its own state estimate (no force
   sensor): a momentum observer on m_R v_CoM and I_R dtheta with the wrench the GRF QP produced in
   the previous tick (F_ext = m_R a_CoM - F_produced, without differentiating noisy velocities);
2. the BFI arms apply to the operator
       F_fb = F_ext / alpha_x,        M_fb = M_ext / alpha_y.
   The force is scaled by 1 / alpha_x rather than Ramos & Kim's mass-height ratio, and their relative-velocity
   term is left out (docs/teleop.md): alpha_x is the ratio of the two bodies' static balance capacities
   (m d / h), so a push that uses half of the robot's capacity uses half of the operator's, and an
   operator who exactly resists the feedback commands (through alpha_x W_H) a robot wrench that exactly
   resists the push;
3. the operator answers with W_H and xi_H, and
       W_D = alpha (.) W_H + K (.) (beta (.) xi_H - gamma (.) xi_R)                     (equation 4)
   goes to the joint torque controller.
"""

from __future__ import annotations

import numpy as np

from bipedbc.control.base import BalanceController
from bipedbc.control.coupling import DCMCoupling, ExternalWrenchEstimator, named_coupling
from bipedbc.control.estimator import StateEstimate
from bipedbc.control.registry import register
from bipedbc.control.scaling import scale_factors
from bipedbc.core.errors import ConfigError
from bipedbc.core.params import HUMAN, ROBOT, TELEOP, TeleopParams
from bipedbc.teleop.human import SyntheticHuman, SyntheticHumans
from bipedbc.teleop.operator import BFIFeedback, Operator, OperatorOutput, ReplayOperator

TELEOP_SIGNALS = ("W_H_x", "W_H_z", "W_H_y", "xi_H_x", "xi_H_z", "xi_H_y", "xi_ref_x", "xi_ref_z", "xi_ref_y",
                  "W_ref_x", "W_ref_z", "W_ref_y", "xi_R_used_x", "xi_R_used_z", "xi_R_used_y", "F_ext_est",
                  "M_ext_est")


def make_operator(spec: str | None, seed: int = 0, human=None) -> Operator:
    """``None`` or 'human': the synthetic human (seeded; ``human``: its HumanParams, default
    ``params.HUMAN``); anything else: a recording to replay (which takes no parameters)."""
    if spec in (None, "human"):
        return SyntheticHuman(HUMAN if human is None else human, seed=seed)
    if human is not None:
        raise ConfigError("a recorded operator takes no HumanParams")
    return ReplayOperator(spec)


@register("teleop", randomised=True)
def make_teleop(seed: int = 0, operator: str | None = None, human=None, coupling: str | None = None,
                **_) -> TeleopController:
    """``coupling``: a name of :data:`~bipedbc.control.coupling.COUPLINGS` (None: today's)."""
    return TeleopController(make_operator(operator, seed, human), named_coupling(coupling))


class TeleopController(BalanceController):
    """The robot under teleoperation: equation 4 with an operator in the loop. For a batch (``batch=B``) the
    operator is a :class:`SyntheticHumans` of B."""
    name = "teleop"
    batch_state = ("produced",)

    def __init__(self, operator, params: TeleopParams = TELEOP, batch: int | None = None):
        super().__init__(batch=batch)
        self.operator = operator
        self.params = params
        sf = scale_factors(HUMAN, ROBOT)
        self.alpha, self.beta = sf.alpha, sf.beta
        self.coupling = DCMCoupling(params)
        self.K, self.gamma = self.coupling.K, self.coupling.gamma
        self.ext = ExternalWrenchEstimator(params)
        self.reset()

    def batch_of(self, ctls: list) -> TeleopController | None:
        ops = [c.operator for c in ctls]
        if not all(type(c) is TeleopController and c.params == self.params for c in ctls) or \
                not all(isinstance(o, SyntheticHuman) and o.p == ops[0].p for o in ops):
            return None  # a recorded operator: one instance per robot
        return TeleopController(SyntheticHumans(ops[0].p, [o.seed for o in ops]), self.params, batch=len(ctls))

    def keep(self, idx) -> None:
        super().keep(idx)
        self.coupling.filter.keep(idx)
        self.ext.keep(idx)
        self.operator.keep(idx)

    def join(self, other: TeleopController, idx) -> None:
        super().join(other, idx)
        self.coupling.filter.join(other.coupling.filter, idx)
        self.ext.join(other.ext, idx)
        self.operator.join(other.operator, idx)

    def reset(self) -> None:
        self.coupling.reset()
        self.ext.reset()
        self.produced = np.zeros(3) if self.batch is None else np.zeros((self.batch, 3))
        if self.batch is None:
            self.out: OperatorOutput = self.operator.reset()
        else:
            self.operator.reset()
        self.signals = dict.fromkeys(TELEOP_SIGNALS, 0.0)

    def wrench(self, est: StateEstimate) -> np.ndarray:
        f = est.features
        f_ext, m_ext = self.ext.update(f[..., 2], f[..., 5], self.produced)
        if self.batch is None:
            out = self.operator.step(BFIFeedback(force_x=f_ext / self.alpha[0], moment_y=m_ext / self.alpha[2]))
            self.out = out
            w_h, xi_h, human = out.wrench, out.dcm, out.signals
        else:
            w_h, xi_h, human = self.operator.step(f_ext / self.alpha[0], m_ext / self.alpha[2])
        w_ref = self.alpha * w_h
        xi_ref = self.beta * xi_h
        w = self.coupling(w_ref, xi_ref, f[..., 6:9])
        xi_r = self.coupling.xi_used
        s = self.signals
        for i, ax in enumerate("xzy"):
            s[f"W_H_{ax}"] = w_h[..., i]
            s[f"xi_H_{ax}"] = xi_h[..., i]
            s[f"xi_ref_{ax}"] = xi_ref[..., i]
            s[f"W_ref_{ax}"] = w_ref[..., i]
            s[f"xi_R_used_{ax}"] = xi_r[..., i]
        s["F_ext_est"], s["M_ext_est"] = f_ext, m_ext
        s.update(human)
        return w

    def step(self, meas):
        tau = super().step(meas)
        # the wrench the QP actually produced, for next tick's external-force estimate
        self.produced = self.produced_wrench()
        return tau

    def log_signals(self) -> dict:
        return self.signals
