"""The reference limit of a push: the largest amplitude a robot with both point feet planted could
survive, under stated idealisations, so that every controller's threshold can be reported as a
fraction of what physics allows.

Idealisations (the linear inverted pendulum of the whole robot):
1. The CoM stays at the nominal height h; no stepping; the feet never slip (friction is ample).
2. The centre of pressure p can be anywhere on the support line [-d/2, d/2] and moves instantly.
3. Angular momentum about the CoM is not used (no hip strategy): the feet carry the moment of a push applied
   away from the CoM. With the angular momentum held constant, the moment balance about the CoM gives the
   ground's horizontal force f_x = (m g (x - p) + dz F) / h for a force F applied dz above the CoM, so
   m x'' = m g (x - p) / h + F (1 + dz / h): the push acts as a force (1 + dz/h) F at the CoM. Above the CoM
   (dz > 0, where a task's forces act) the limit falls by that factor; below it rises; a sideways offset of
   the point changes nothing (its arm is vertical). dz is measured on the upright nominal stance: the
   point's height in the trunk frame plus the trunk origin's height above the whole-body CoM.
4. The robot is at rest upright when the push begins and knows nothing of it beforehand (causal):
   from the first instant of the force it drives its DCM xi = x + dx/dt / omega towards a lean
   target -sign(F) * lean (lean = d/2 - margin) as fast as the CoP allows, i.e. the CoP sits at the
   far foot from the first instant (the optimal response to a square pulse), and holds the lean
   while the force lasts; when the force is gone it returns to upright.
5. The push is survived if the DCM never leaves the support line: xi in [-d/2, d/2] at every time,
   until the force has ended and the pendulum is back.
The dynamics d(xi)/dt = omega (xi - p) + F / (m omega) are integrated exactly over steps of 0.1 ms
with F held; the limit is found by bisection on the amplitude (to 0.01 N).

For forces that build up slowly, the static bounds are also given: without lean m g (d/2) / h, and
with the CoM leaned into the push m g (d/2 + lean) / h. A controller that exceeds the reference
limit shows where the idealisations break (most often: it used trunk rotation, idealisation 3).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.signal import lfilter

from bipedbc.core.params import GRAVITY, LIMIT, ROBOT
from bipedbc.robot.mjcf import nominal_stance
from bipedbc.robot.model import load_model
from bipedbc.sim.mismatch import robot_for
from bipedbc.sim.pushes import Push, format_push

ASSUMPTIONS = (
    "linear inverted pendulum: CoM at the nominal height, no stepping, feet do not slip",
    "centre of pressure anywhere on the support line between the feet, moved instantly",
    "no use of angular momentum: a push dz above the CoM acts as (1 + dz/h) times its force at the CoM",
    "causal: from the first instant of the force the CoP goes to the far foot and the DCM is driven "
    "towards a lean of d/2 - margin into the push, held while the force lasts",
    "survived if the DCM stays on the support line at all times",
)


@dataclass(frozen=True)
class PendulumModel:
    mass: float = ROBOT.total_mass
    height: float = ROBOT.com_height
    half_support: float = ROBOT.stance_width / 2
    lean: float = ROBOT.stance_width / 2 - LIMIT.lean_margin
    trunk_above_com: float = nominal_stance(ROBOT).trunk_height - ROBOT.com_height
    """Height of the trunk frame's origin above the whole-body CoM on the nominal stance (m): where a push at
    ``point=X:0`` acts."""
    dt: float = 1e-4

    def arm_factor(self, point: tuple[float, float] | None) -> float:
        """1 + dz/h for a push at ``point`` (trunk frame; None: the whole-body CoM, factor 1)."""
        return 1.0 if point is None else 1.0 + (self.trunk_above_com + point[1]) / self.height

    @property
    def omega(self) -> float:
        return math.sqrt(GRAVITY / self.height)

    @property
    def static_no_lean(self) -> float:
        return self.mass * GRAVITY * self.half_support / self.height

    @property
    def static_lean(self) -> float:
        return self.mass * GRAVITY * (self.half_support + self.lean) / self.height


def _mass_and_com_height(robot) -> tuple[float, float]:
    """Total mass (kg) and whole-body CoM height (m) of a compiled robot on its stance."""
    d = mujoco.MjData(robot.model)
    robot.reset(d)
    mujoco.mj_forward(robot.model, d)
    return float(np.sum(robot.model.body_mass)), float(d.subtree_com[0][2])


@functools.cache
def _nominal_mass_and_com_height() -> tuple[float, float]:
    """:func:`_mass_and_com_height` of the nominal robot, once per process (a collection asks per episode)."""
    return _mass_and_com_height(load_model("planar"))


def pendulum_of(mismatch) -> PendulumModel:
    """The reference model of a robot that differs from the nominal one by ``mismatch`` (a
    :class:`~bipedbc.sim.mismatch.Mismatch`): the nominal pendulum with its mass and CoM height scaled by the
    compiled robots' ratios (a heavier trunk resists a proportionally larger force: every force of the pendulum's
    dynamics is a mass times an acceleration; longer legs raise the CoM). What acts only at run time (motors,
    latency, sensors) and the contact leave the idealised limit as it is."""
    if mismatch.nominal:
        return PendulumModel()
    m0, h0 = _nominal_mass_and_com_height()
    m1, h1 = _mass_and_com_height(robot_for(mismatch))
    base = PendulumModel()
    return PendulumModel(mass=base.mass * m1 / m0, height=base.height * h1 / h0)


def survives_stepwise(model: PendulumModel, force: np.ndarray, gain: float = 30.0) -> bool:
    """Integrate the DCM under the force samples (one per ``model.dt``) with the reference policy, one step at a
    time: the definition :func:`_survives` computes faster."""
    w, m, b = model.omega, model.mass, model.half_support
    e = math.exp(w * model.dt)
    u_all = force / (m * w * w)  # the force as an equivalent CoP offset
    target_all = np.where(force != 0.0, -np.copysign(model.lean, force), 0.0)
    xi = 0.0
    for u, target in zip(u_all.tolist(), target_all.tolist(), strict=True):
        p = xi + u + gain * (xi - target)
        if p > b:
            p = b
        elif p < -b:
            p = -b
        xi = (xi - p + u) * e + (p - u)
        if xi > b or xi < -b:
            return False
    return True


CHUNK = 4096
"""Steps :func:`_survives` integrates per call of the linear filter (measured: 4096 fastest of 512-16384)."""


def _survives(model: PendulumModel, force: np.ndarray, gain: float = 30.0) -> bool:
    """:func:`survives_stepwise`, a regime at a time. Between switches of the policy's regime (CoP free, or held at
    either foot) the DCM obeys one affine recurrence, xi' = a xi + c_k: free, a = 1 + g - g e and c_k = g T_k (e - 1)
    (T the lean target); at the foot s b (s = +-1), a = e and c_k = (u_k - s b) (e - 1). Each stretch runs in
    ``scipy.signal.lfilter`` up to the first step whose regime differs or whose DCM leaves the support, so a
    bisection step costs a few array passes instead of 10^4 Python steps (8x faster on the demonstrations' pushes).
    The sums differ from the step loop's in the last bits only; tests/test_limit.py checks that the decisions are
    the same."""
    w, m, b = model.omega, model.mass, model.half_support
    e = math.exp(w * model.dt)
    u_all = force / (m * w * w)
    target_all = np.where(force != 0.0, -np.copysign(model.lean, force), 0.0)
    n, k, xi = len(u_all), 0, 0.0
    while k < n:
        q = (1.0 + gain) * xi + u_all[k] - gain * target_all[k]
        regime = 1 if q > b else (-1 if q < -b else 0)
        end = min(n, k + CHUNK)
        u, target = u_all[k:end], target_all[k:end]
        if regime == 0:
            a, c = 1.0 + gain - gain * e, gain * target * (e - 1.0)
        else:
            a, c = e, (u - regime * b) * (e - 1.0)
        after = lfilter([1.0], [1.0, -a], c, zi=[a * xi])[0]  # the DCM after each step of the stretch
        before = np.concatenate(([xi], after[:-1]))
        q = (1.0 + gain) * before + u - gain * target
        switched = np.flatnonzero(np.where(q > b, 1, np.where(q < -b, -1, 0)) != regime)
        left = np.flatnonzero(np.abs(after) > b)
        j_switch = switched[0] if len(switched) else len(after)
        if len(left) and left[0] < j_switch:
            return False
        if j_switch == len(after):
            xi, k = float(after[-1]), end
        else:
            xi, k = float(before[j_switch]), k + int(j_switch)
    return True


def reference_limit(push: Push, model: PendulumModel | None = None) -> dict:
    """The reference limit of ``push`` (same shape, amplitude searched) and the static bounds."""
    model = model or PendulumModel()
    t_end = push.end + LIMIT.horizon_after_push
    t = np.arange(0.0, t_end, model.dt) + 0.5 * model.dt
    shape = push.shape(t)
    # only the shape after the onset matters: start the integration there (at rest, upright); and it can end at
    # the force's last sample: with no force, the policy (CoP at xi (1 + gain), or at the support's edge on the
    # side of xi) moves the DCM monotonically back to 0, so a DCM on the support line then stays on it
    nonzero = np.flatnonzero(shape != 0.0)
    arm = model.arm_factor(push.point)
    if arm <= 0.0:  # at or below the ground: the feet take it all (and friction, idealised away, would decide)
        nonzero = nonzero[:0]
    if len(nonzero):
        shape = arm * shape[nonzero[0]:nonzero[-1] + 1]  # the force a CoM push would need to act alike
        lo, hi = 0.0, 4.0 * model.static_lean / float(np.max(np.abs(shape)))
        while _survives(model, hi * shape):
            hi *= 2.0
        while hi - lo > 0.01:
            mid = 0.5 * (lo + hi)
            if _survives(model, mid * shape):
                lo = mid
            else:
                hi = mid
        limit: float | None = lo
    else:  # no force at any amplitude: no limit
        limit = None
    unit = push.scaled(1.0)
    out = {
        "push": format_push(push),
        "kind": push.kind,
        "reference_limit_N": limit,
        "reference_limit_impulse_Ns": None if limit is None else limit * unit.impulse,
        "static_no_lean_N": model.static_no_lean / arm if arm > 0 else None,
        "static_lean_N": model.static_lean / arm if arm > 0 else None,
        "point_above_com_m": None if push.point is None else (arm - 1.0) * model.height,
        "moment_arm_factor": arm,
        "lean_m": model.lean,
        "mass_kg": model.mass,
        "height_m": model.height,
        "support_width_m": 2 * model.half_support,
        "assumptions": list(ASSUMPTIONS),
    }
    if push.kind == "square" and push.count == 1:
        w = model.omega
        out["closed_form_square_N"] = (model.static_no_lean / arm / (1.0 - math.exp(-w * push.width))
                                       if arm > 0 else None)
    return out
