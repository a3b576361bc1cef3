"""Model mismatch: a simulated robot that differs from the one the controllers were designed for.

Every controller keeps reading :mod:`bipedbc.core.params` (its model of the robot); a mismatch changes only
what the simulator simulates, as a real robot differs from its parameter file. Spec strings (``--mismatch``)::

    trunk_mass=1.1,friction=0.5,latency_ticks=1,torque_scale=0.9

Every key, its unit and its allowed range are in :data:`KEYS`; the nominal value of each leaves the robot
as it is. A mismatch is immutable and has one canonical spec string (:meth:`Mismatch.spec`), which is how it
travels through episode summaries, caches and cluster tasks.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from bipedbc.core.errors import ConfigError
from bipedbc.core.params import ROBOT


class MismatchError(ConfigError):
    """A malformed mismatch spec: unknown key, not a number, or outside the key's range."""


@dataclass(frozen=True)
class Key:
    """One kind of mismatch: what it changes, its unit, its nominal value and the range a spec may ask for."""

    what: str
    unit: str
    nominal: float
    low: float
    high: float
    integer: bool = False


KEYS: dict[str, Key] = {
    "trunk_mass": Key("factor on the trunk's mass and rotational inertia (1.1 = 10 % heavier)", "factor",
                      1.0, 0.5, 2.0),
    "trunk_com_x": Key("lateral shift of the trunk's centre of mass", "m", 0.0, -0.05, 0.05),
    "trunk_com_z": Key("vertical shift of the trunk's centre of mass", "m", 0.0, -0.05, 0.05),
    "thigh_length": Key("factor on the hip-to-knee distance", "factor", 1.0, 0.8, 1.2),
    "shank_length": Key("factor on the knee-to-foot distance", "factor", 1.0, 0.8, 1.2),
    "friction": Key("foot-ground Coulomb friction coefficient", "coefficient", ROBOT.friction, 0.05, 2.0),
    "contact_stiffness": Key("factor on the foot-ground contact stiffness", "factor", 1.0, 0.1, 10.0),
    "contact_damping": Key("factor on the foot-ground contact damping", "factor", 1.0, 0.1, 10.0),
    "torque_scale": Key("factor on the torque every motor delivers for a command (torque constant)", "factor",
                        1.0, 0.3, 1.5),
    "speed_scale": Key("factor on the motors' no-load speed (the torque-speed line)", "factor", 1.0, 0.3, 2.0),
    "joint_friction": Key("Coulomb friction at every leg joint", "N·m", 0.0, 0.0, 2.0),
    "latency_ticks": Key("actuation latency: torques act this many 1.8 ms ticks after they are commanded",
                         "ticks", 0, 0, 10, integer=True),
    "imu_offset": Key("IMU mounting offset about the forward axis (the IMU reads tilt + offset)", "rad",
                      0.0, -0.2, 0.2),
    "ground_tilt": Key("slope of the ground in the frontal plane (positive: the ground falls towards +x)", "rad",
                       0.0, -0.1, 0.1),
}
"""The mismatch keys, in the order of a canonical spec."""


@dataclass(frozen=True)
class Mismatch:
    """A set of mismatches (key -> value), nominal where not given."""

    values: tuple[tuple[str, float], ...] = ()

    def get(self, key: str) -> float:
        return dict(self.values).get(key, KEYS[key].nominal)

    @property
    def nominal(self) -> bool:
        return not self.values

    def spec(self) -> str:
        """The canonical spec string: keys in :data:`KEYS` order, nominal values left out ('' when nominal)."""
        return ",".join(f"{k}={_fmt(v)}" for k, v in self.values)

    def as_dict(self) -> dict[str, float]:
        """The non-nominal values, as ``summary.json`` records them under ``mismatch``."""
        return {k: (int(v) if KEYS[k].integer else v) for k, v in self.values}


NOMINAL = Mismatch()


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def parse_mismatch(spec: str | Mismatch | None) -> Mismatch:
    """``key=value,...`` (see :data:`KEYS`) -> :class:`Mismatch`; '' or None is the nominal robot.
    Raises :class:`MismatchError` naming the bad key."""
    if isinstance(spec, Mismatch):
        return spec
    if spec is None or not spec.strip():
        return NOMINAL
    given: dict[str, float] = {}
    for item in spec.split(","):
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise MismatchError(f"mismatch {spec!r}: {item.strip()!r} is not key=value")
        if key not in KEYS:
            raise MismatchError(f"mismatch {spec!r}: unknown key {key!r} (known: {', '.join(KEYS)})")
        if key in given:
            raise MismatchError(f"mismatch {spec!r}: key {key!r} given twice")
        k = KEYS[key]
        try:
            x = float(value)
        except ValueError:
            raise MismatchError(f"mismatch {spec!r}: {key} must be a number ({k.unit}), got {value!r}") from None
        if not math.isfinite(x):
            raise MismatchError(f"mismatch {spec!r}: {key} must be finite, got {value!r}")
        if k.integer and x != int(x):
            raise MismatchError(f"mismatch {spec!r}: {key} must be a whole number of {k.unit}, got {value!r}")
        if not k.low <= x <= k.high:
            raise MismatchError(f"mismatch {spec!r}: {key}={value} is outside [{_fmt(k.low)}, {_fmt(k.high)}] "
                                f"({k.unit})")
        given[key] = float(int(x)) if k.integer else x
    return Mismatch(tuple((k, given[k]) for k in KEYS if k in given and given[k] != KEYS[k].nominal))


_ROBOTS: dict[str, object] = {}


def robot_for(mismatch: Mismatch):
    """The compiled robot that ``mismatch`` describes (the nominal MJCF with its body, contact and joint values
    changed), one per distinct mismatch and process. What only acts at run time (motor torque, speed, latency,
    the IMU's mounting) is applied by the simulator and the sensors instead."""
    import mujoco
    import numpy as np

    from bipedbc.robot.model import load_model

    key = mismatch.spec()
    if key in _ROBOTS:
        return _ROBOTS[key]
    robot = load_model("planar")
    m = robot.model
    trunk = robot.trunk_body
    f = mismatch.get("trunk_mass")
    m.body_mass[trunk] *= f
    m.body_inertia[trunk] *= f
    m.body_ipos[trunk] += (mismatch.get("trunk_com_x"), 0.0, mismatch.get("trunk_com_z"))
    for side in ("left", "right"):
        for link, child, key_ in (("thigh", "shank", "thigh_length"), ("shank", "foot", "shank_length")):
            scale = mismatch.get(key_)
            if scale == 1.0:
                continue
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}")
            c = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{child}")
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_{link}")
            m.body_pos[c] *= scale  # the child hangs on the link's far end
            m.body_ipos[b] *= scale  # the link's CoM stays at its middle
            m.geom_pos[g] *= scale
            m.geom_size[g][1] *= scale  # capsule half-length (drawing only: the legs carry no collision)
    for side in ("left", "right"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        m.geom_friction[g][0] = mismatch.get("friction")
        m.geom_solref[g][0] *= mismatch.get("contact_stiffness")  # direct form: -stiffness, -damping
        m.geom_solref[g][1] *= mismatch.get("contact_damping")
    m.dof_frictionloss[robot.joint_dofs] = mismatch.get("joint_friction")
    tilt = mismatch.get("ground_tilt")
    m.opt.gravity[:] = (9.81 * np.sin(tilt), 0.0, -9.81 * np.cos(tilt))  # the ground frame is the model's frame
    mujoco.mj_setConst(m, mujoco.MjData(m))
    if mismatch.get("thigh_length") != 1.0 or mismatch.get("shank_length") != 1.0:
        robot.stance_qpos = _standing(robot)
    _ROBOTS[key] = robot
    return robot


def _standing(robot):
    """The nominal joint angles with the trunk lowered or raised until the feet rest on the ground (links of
    another length put them into or above it)."""
    import mujoco

    m = robot.model
    d = mujoco.MjData(m)
    q = robot.stance_qpos.copy()
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    radius = float(m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_foot")][0])
    lowest = min(float(d.xpos[b][2]) for b in robot.foot_bodies)
    q[robot.base_dofs[1]] += radius - lowest  # the planar base's vertical slide
    return q


class Motors:
    """What the six motors of a robot deliver besides the torque-speed line (the simulator's ``saturate``, whose
    no-load speed the mismatch scales): the command of ``latency_ticks`` ago, times ``torque_scale`` (a torque
    constant off by that factor)."""

    def __init__(self, mismatch: Mismatch):
        self.scale = mismatch.get("torque_scale")
        self.latency = int(mismatch.get("latency_ticks"))
        self._queue: deque = deque()

    def delayed(self, tau):
        """The command of ``latency_ticks`` ago (zero torques before the start)."""
        if not self.latency:
            return tau
        if not self._queue:
            self._queue.extend([[0.0] * len(tau)] * self.latency)
        self._queue.append(tau)
        return self._queue.popleft()
