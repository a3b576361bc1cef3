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
from bipedbc.robot.mjcf import JOINT_NAMES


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
    grid: tuple[float, float]
    """A low and a high value a real robot of this class plausibly has (a tenth to a fifth of a mass or a torque
    constant, a centimetre of CoM, a degree of IMU mounting, a tick or three of latency): the robustness grid
    (``evaluate --robustness``) and the range ``collect --randomise`` draws from."""
    integer: bool = False
    single: bool = True
    """Part of the robustness grid's single mismatches by default (``evaluate --robustness --variants`` names any
    key); the per-motor keys are not: six motors at two values each would add twelve variants."""


MOTOR_KEYS = tuple(f"motor_scale_{j}" for j in JOINT_NAMES)
"""One key per motor: a factor on that motor's torque alone, on top of ``torque_scale``."""

KEYS: dict[str, Key] = {
    "trunk_mass": Key("factor on the trunk's mass and rotational inertia (1.1 = 10 % heavier)", "factor",
                      1.0, 0.5, 2.0, (0.9, 1.2)),
    "trunk_com_x": Key("lateral shift of the trunk's centre of mass", "m", 0.0, -0.05, 0.05, (-0.01, 0.01)),
    "trunk_com_z": Key("vertical shift of the trunk's centre of mass", "m", 0.0, -0.05, 0.05, (-0.02, 0.02)),
    "thigh_length": Key("factor on the hip-to-knee distance", "factor", 1.0, 0.8, 1.2, (0.95, 1.05)),
    "shank_length": Key("factor on the knee-to-foot distance", "factor", 1.0, 0.8, 1.2, (0.95, 1.05)),
    "friction": Key("foot-ground Coulomb friction coefficient", "coefficient", ROBOT.friction, 0.05, 2.0, (0.4, 1.2)),
    "contact_stiffness": Key("factor on the foot-ground contact stiffness", "factor", 1.0, 0.1, 10.0, (0.5, 2.0)),
    "contact_damping": Key("factor on the foot-ground contact damping", "factor", 1.0, 0.1, 10.0, (0.5, 2.0)),
    "torque_scale": Key("factor on the torque every motor delivers for a command (torque constant)", "factor",
                        1.0, 0.3, 1.5, (0.85, 1.1)),
    "speed_scale": Key("factor on the motors' no-load speed (the torque-speed line)", "factor", 1.0, 0.3, 2.0,
                       (0.7, 1.3)),
    "joint_friction": Key("Coulomb friction at every leg joint", "N·m", 0.0, 0.0, 2.0, (0.05, 0.2)),
    "latency_ticks": Key("actuation latency: torques act this many 1.8 ms ticks after they are commanded",
                         "ticks", 0, 0, 10, (1, 3), integer=True),
    "imu_offset": Key("IMU mounting offset about the forward axis (the IMU reads tilt + offset)", "rad",
                      0.0, -0.2, 0.2, (-0.02, 0.02)),
    "ground_tilt": Key("slope of the ground in the frontal plane (positive: the ground falls towards +x)", "rad",
                       0.0, -0.1, 0.1, (-0.03, 0.03)),
    "torque_ripple": Key("amplitude of the motors' torque ripple, relative to the torque (it varies with the joint "
                         "angle, RIPPLE_CYCLES cycles per radian)", "fraction", 0.0, 0.0, 0.3, (0.05, 0.15)),
} | {k: Key(f"factor on the {k.removeprefix('motor_scale_').replace('_', ' ')} motor's torque alone (one module "
            "weaker or stronger than its siblings: torque-constant spread, a derated or worn motor), on top of "
            "torque_scale", "factor", 1.0, 0.0, 1.5, (0.8, 1.1), single=False) for k in MOTOR_KEYS}
"""The mismatch keys, in the order of a canonical spec."""

RIPPLE_CYCLES = 126.0
"""Torque-ripple cycles per radian of joint travel: one per electrical cycle of a 21-pole-pair motor behind a 6:1
gear (the MIT mini-cheetah module's numbers, Katz 2018); the ripple's amplitude is ``torque_ripple``."""

HARDWARE = ("trunk_mass=1.1,trunk_com_x=0.005,trunk_com_z=0.01,friction=0.6,contact_stiffness=0.5,torque_scale=0.92,"
            "speed_scale=0.9,joint_friction=0.08,latency_ticks=1,imu_offset=0.01,torque_ripple=0.05")
"""``--robot hardware``: several plausible mismatches at once, a small torque-controlled biped as built rather than
as modelled. The values and where each comes from are in :data:`HARDWARE_SOURCES` (and docs/robustness.md)."""
HARDWARE_SOURCES = {
    "trunk_mass": "estimate: cables, fasteners and electronics a CAD model leaves out, 10 %",
    "trunk_com_x": "estimate: battery and boards off the centre line by 5 mm",
    "trunk_com_z": "estimate: the same, 10 mm higher than modelled",
    "friction": "estimate: rubber foot on a lab floor, below the model's 0.8 (0.5-0.8 is the usual range)",
    "contact_stiffness": "estimate: a rubber foot half as stiff as the model's contact",
    "torque_scale": "estimate: torque-constant spread of proprietary motor modules, 8 % low",
    "speed_scale": "estimate: battery sag under load lowers the no-load speed by 10 %",
    "joint_friction": "estimate: gear, belt and bearing friction of a 6:1 planetary module, 0.08 N·m at the joint",
    "latency_ticks": "estimate: one 1.8 ms tick of bus latency between the computer and the motor drivers",
    "imu_offset": "estimate: 0.6 degree of IMU mounting tolerance",
    "torque_ripple": "estimate: 5 % cogging and commutation ripple of a surface-mount PMSM (RIPPLE_CYCLES)",
}
ROBOTS = ("nominal", "hardware")
"""``--robot``: the model the controllers were designed for, or the hardware-like variant."""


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


def robot_mismatch(robot: str, mismatch: str | Mismatch | None = None) -> Mismatch:
    """The mismatch of ``--robot ROBOT`` combined with ``--mismatch``: the given keys override the variant's."""
    if robot not in ROBOTS:
        raise MismatchError(f"--robot must be one of {', '.join(ROBOTS)}, not {robot!r}")
    base = dict(parse_mismatch(HARDWARE if robot == "hardware" else "").values)
    base.update(parse_mismatch(mismatch).values)
    return Mismatch(tuple((k, base[k]) for k in KEYS if k in base))


COLLECTION_STREAM = 17
"""Random stream of the robots ``collect --randomise`` draws (one per episode seed)."""
SELECTION_STREAM = 18
"""Random stream of the robots a randomised study's model selection scores its candidates on: never a robot the
demonstrations were collected on, whatever the seeds."""


def draw_mismatch(seed: int, stream: int = COLLECTION_STREAM) -> Mismatch:
    """A robot drawn from the grid's ranges (``collect --randomise``): every key uniform between its grid's low and
    high value (an integer key: a whole number in that range), independently, from ``seed`` and ``stream`` alone."""
    import numpy as np

    rng = np.random.default_rng([seed, stream])
    spec = []
    for k, key in KEYS.items():
        lo, hi = key.grid
        x = float(rng.integers(int(lo), int(hi) + 1)) if key.integer else round(float(rng.uniform(lo, hi)), 4)
        spec.append(f"{k}={_fmt(x)}")
    return parse_mismatch(",".join(spec))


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
    constant off by that factor; a motor's own ``motor_scale_<joint>`` on top), times the ripple
    ``1 + torque_ripple sin(RIPPLE_CYCLES q)``."""

    def __init__(self, mismatch: Mismatch):
        overall = mismatch.get("torque_scale")
        # each motor's factor (torque_scale exactly where the motor's own factor is the nominal 1)
        self.scales = [overall * mismatch.get(k) for k in MOTOR_KEYS]
        self.ripple = mismatch.get("torque_ripple")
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

    def delivered(self, tau, q) -> list[float]:
        """What the motors deliver for the (delayed, saturated) command ``tau`` at joint angles ``q``."""
        if not self.ripple:
            return [t * s for t, s in zip(tau, self.scales, strict=True)]
        a, n = self.ripple, RIPPLE_CYCLES
        return [t * s * (1.0 + a * math.sin(n * x)) for t, s, x in zip(tau, self.scales, q, strict=True)]
