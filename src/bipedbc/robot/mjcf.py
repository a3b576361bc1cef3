"""Generate the Little-HERMES-class MJCF from :mod:`bipedbc.core.params`.

The XML files in ``robot/little_hermes/`` are the output of :func:`write_model_files`
(``bipedbc build-model``); ``tests/test_model.py`` checks that the committed files still match the
parameters, so the numbers live in one place only.

Kinematic tree (per leg, as on the real robot): hip abduction/adduction about y (frontal plane), hip
flexion/extension about x, knee flexion about -x (positive = flexed, foot moves back), point foot.
The legs carry their own small masses; the actuators sit in the trunk. Collisions: the feet and the
trunk against the floor only (collision bits 1 -> 2), never with each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from bipedbc.core.errors import ConfigError
from bipedbc.core.params import GRAVITY, ROBOT, SIM, RobotParams, SimParams

MODEL_DIR = Path(__file__).resolve().parent / "little_hermes"
SIDES = ("left", "right")
"""Left foot at -x, right at +x (x = y_forward x z_up points to the robot's right)."""
JOINTS_PER_LEG = ("hip_abad", "hip_flex", "knee")
JOINT_NAMES = tuple(f"{s}_{j}" for s in SIDES for j in JOINTS_PER_LEG)


@dataclass(frozen=True)
class Stance:
    """Nominal double-support stance: whole-body CoM at ``com_height`` above the foot midpoint."""

    trunk_height: float
    """Height of the trunk CoM (m)."""
    joints: tuple[float, ...]
    """Six joint angles in JOINT_NAMES order (rad)."""


def _leg_angles(p: RobotParams, trunk_height: float, side_sign: float) -> tuple[float, float, float]:
    """Analytic inverse kinematics of one leg with its foot straight below in y (knee bent forward-back
    symmetric: hip flex = a, knee = 2a, equal-length links)."""
    hip_x = side_sign * p.hip_lateral_offset
    hip_z = trunk_height + p.hip_vertical_offset
    dx = side_sign * p.stance_width / 2 - hip_x
    dz = p.foot_radius - hip_z
    length = math.hypot(dx, dz)
    # abduction about y: R_y(phi) (0, 0, -l) = (-l sin phi, 0, -l cos phi)
    phi = math.atan2(-dx, -dz)
    # thigh and shank of equal length in the sagittal plane of the leg
    a = math.acos(min(1.0, length / (p.thigh_length + p.shank_length)))
    return phi, a, 2.0 * a


def nominal_stance(p: RobotParams = ROBOT) -> Stance:
    """Solve for the trunk height that puts the whole-body CoM at ``com_height`` (fixed-point iteration)."""
    if abs(p.thigh_length - p.shank_length) > 1e-9:
        raise ValueError("nominal_stance assumes thigh_length == shank_length")
    z_t = p.com_height
    for _ in range(100):
        moment = p.trunk_mass * z_t
        for sign in (-1.0, 1.0):
            phi, a, _ = _leg_angles(p, z_t, sign)
            hip_z = z_t + p.hip_vertical_offset
            c = math.cos(phi)
            knee_z = hip_z - p.thigh_length * math.cos(a) * c
            moment += p.thigh_mass * (hip_z + knee_z) / 2
            moment += p.shank_mass * (knee_z + p.foot_radius) / 2
            moment += p.foot_mass * p.foot_radius
        com_z = moment / p.total_mass
        z_t += p.com_height - com_z
        if abs(p.com_height - com_z) < 1e-12:
            break
    joints: list[float] = []
    for sign in (-1.0, 1.0):
        joints.extend(_leg_angles(p, z_t, sign))
    return Stance(trunk_height=z_t, joints=tuple(joints))


def _f(x: float) -> str:
    return f"{x:.6g}"


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _leg_xml(p: RobotParams, side: str, sign: float) -> str:
    lr = p.link_radius
    hip = _vec(sign * p.hip_lateral_offset, 0.0, p.hip_vertical_offset)
    r_ab, r_fl, r_kn = p.hip_abad_range, p.hip_flex_range, p.knee_range

    def cyl_inertia(m: float, length: float) -> str:
        ixx = m * length**2 / 12
        return _vec(ixx, ixx, m * lr**2 / 2)

    foot_i = 2 / 5 * p.foot_mass * p.foot_radius**2
    return f"""
      <body name="{side}_thigh" pos="{hip}">
        <joint name="{side}_hip_abad" axis="0 1 0" range="{_vec(*r_ab)}"/>
        <joint name="{side}_hip_flex" axis="1 0 0" range="{_vec(*r_fl)}"/>
        <inertial pos="0 0 {_f(-p.thigh_length / 2)}" mass="{_f(p.thigh_mass)}"
                  diaginertia="{cyl_inertia(p.thigh_mass, p.thigh_length)}"/>
        <geom name="{side}_thigh" class="link" fromto="0 0 0 0 0 {_f(-p.thigh_length)}"/>
        <body name="{side}_shank" pos="0 0 {_f(-p.thigh_length)}">
          <joint name="{side}_knee" axis="-1 0 0" range="{_vec(*r_kn)}"/>
          <inertial pos="0 0 {_f(-p.shank_length / 2)}" mass="{_f(p.shank_mass)}"
                    diaginertia="{cyl_inertia(p.shank_mass, p.shank_length)}"/>
          <geom name="{side}_shank" class="link" fromto="0 0 0 0 0 {_f(-p.shank_length)}"/>
          <body name="{side}_foot" pos="0 0 {_f(-p.shank_length)}">
            <inertial pos="0 0 0" mass="{_f(p.foot_mass)}" diaginertia="{_vec(foot_i, foot_i, foot_i)}"/>
            <geom name="{side}_foot" class="foot" size="{_f(p.foot_radius)}"/>
            <site name="{side}_foot" size="0.004"/>
            <site name="{side}_foot_zone" size="{_f(1.5 * p.foot_radius)}" group="5" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>"""


def build_robot_xml(base: str = "planar", p: RobotParams = ROBOT, s: SimParams = SIM) -> str:
    """MJCF of the robot alone. ``base="planar"``: trunk free in x, z and rotation about y only (the
    paper's frontal-plane simulator). ``base="free"``: an unconstrained floating base."""
    if base not in ("planar", "free"):
        raise ConfigError(f"base must be 'planar' or 'free', not {base!r}")
    stance = nominal_stance(p)
    a = p.actuator
    if base == "planar":
        base_joints = """<joint name="trunk_x" type="slide" axis="1 0 0"/>
      <joint name="trunk_z" type="slide" axis="0 0 1"/>
      <joint name="trunk_rot_y" type="hinge" axis="0 1 0"/>"""
        key_base = "0 0 0"
    else:
        base_joints = '<freejoint name="trunk_free"/>'
        key_base = f"0 0 {_f(stance.trunk_height)} 1 0 0 0"
    legs = "".join(_leg_xml(p, side, sign) for side, sign in zip(SIDES, (-1.0, 1.0), strict=False))
    actuators = "\n    ".join(
        f'<motor name="{j}" joint="{j}" ctrlrange="{_vec(-a.peak_torque, a.peak_torque)}"/>'
        for j in JOINT_NAMES
    )
    key_q = _vec(*stance.joints)
    hx, hy, hz = p.trunk_half_size
    return f"""<!-- Little-HERMES-class lower-body biped ({base} base). Generated by `bipedbc build-model`
     from src/bipedbc/core/params.py: edit the parameters there, not this file. -->
<mujoco model="little_hermes_{base}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(s.physics_dt)}" gravity="0 0 {_f(-GRAVITY)}" integrator="implicitfast"
          cone="elliptic" impratio="{_f(s.impratio)}" noslip_iterations="{s.noslip_iterations}"/>
  <default>
    <joint damping="{_f(a.damping)}" armature="{_f(a.armature)}"/>
    <motor ctrllimited="true"/>
    <default class="link">
      <geom type="capsule" size="{_f(p.link_radius)}" contype="0" conaffinity="0" rgba="0.25 0.25 0.3 1"
            mass="0"/>
    </default>
    <default class="foot">
      <geom type="sphere" friction="{_f(p.friction)} 0.005 0.0001" condim="3" mass="0" contype="1" conaffinity="2"
            solref="{_f(-s.contact_stiffness)} {_f(-s.contact_damping)}"
            solimp="{_vec(*s.contact_solimp)}" rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>
  <worldbody>
    <body name="trunk" pos="0 0 {_f(stance.trunk_height)}">
      {base_joints}
      <inertial pos="0 0 0" mass="{_f(p.trunk_mass)}" diaginertia="{_vec(*p.trunk_inertia)}"/>
      <geom name="trunk" type="box" size="{_vec(hx, hy, hz)}" contype="1" conaffinity="2" mass="0"
            rgba="0.75 0.2 0.15 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>{legs}
    </body>
  </worldbody>
  <actuator>
    {actuators}
  </actuator>
  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <!-- ground truth for the balance monitor, read in one slice (robot/model.py BALANCE_SENSORS) -->
    <framepos name="left_foot_pos" objtype="xbody" objname="left_foot"/>
    <framepos name="right_foot_pos" objtype="xbody" objname="right_foot"/>
    <framezaxis name="left_foot_zaxis" objtype="xbody" objname="left_foot"/>
    <framezaxis name="right_foot_zaxis" objtype="xbody" objname="right_foot"/>
    <subtreecom name="com" body="trunk"/>
    <subtreelinvel name="com_vel" body="trunk"/>
    <touch name="left_foot_normal" site="left_foot_zone"/>
    <touch name="right_foot_normal" site="right_foot_zone"/>
  </sensor>
  <keyframe>
    <key name="stance" qpos="{key_base} {key_q}"/>
  </keyframe>
</mujoco>
"""


SCENE_XML = """<!-- Ground, light and camera for the Little-HERMES-class biped. -->
<mujoco model="little_hermes_scene">
  <include file="{robot_file}"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="960" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="512"
             height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 -1 2" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="2" conaffinity="1"/>
    <camera name="front" pos="0 -1.4 0.35" xyaxes="1 0 0 0 0 1"/>
  </worldbody>
</mujoco>
"""

MODEL_FILES = {
    "planar": ("little_hermes.xml", "scene.xml"),
    "free": ("little_hermes_free.xml", "scene_free.xml"),
}


def expected_model_files() -> dict[str, str]:
    """File name -> content for every generated XML file."""
    files = {}
    for base, (robot_file, scene_file) in MODEL_FILES.items():
        files[robot_file] = build_robot_xml(base)
        files[scene_file] = SCENE_XML.replace("{robot_file}", robot_file)
    return files


def write_model_files(directory: Path = MODEL_DIR) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in expected_model_files().items():
        path = directory / name
        path.write_text(text)
        written.append(path)
    return written
