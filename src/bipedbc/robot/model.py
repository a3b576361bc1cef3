"""Load the MJCF and name its parts: the one place that knows MuJoCo indices of the robot."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.robot.mjcf import JOINT_NAMES, MODEL_DIR, MODEL_FILES, SIDES

BALANCE_SENSORS = ("left_foot_pos", "right_foot_pos", "left_foot_zaxis", "right_foot_zaxis", "com", "com_vel",
                   "left_foot_normal", "right_foot_normal")
"""The sensors the balance monitor reads, consecutive in ``sensordata`` (20 numbers): foot centres (2 x 3),
foot z axes (2 x 3), whole-body CoM and its velocity, each foot's normal contact force. MuJoCo computes them
inside ``mj_step`` from the state the step started from, as it does ``xpos`` and ``subtree_com``."""


@dataclass
class RobotModel:
    """A compiled model plus the indices every other module needs."""

    model: mujoco.MjModel
    base: str
    trunk_body: int
    foot_bodies: tuple[int, int]
    foot_sites: tuple[int, int]
    joint_qpos: np.ndarray
    """qpos addresses of the six leg joints (JOINT_NAMES order)."""
    joint_dofs: np.ndarray
    """dof addresses of the six leg joints."""
    leg_dofs: tuple[np.ndarray, np.ndarray]
    """dof addresses of the left and right leg's three joints."""
    base_dofs: np.ndarray
    """dof addresses of the trunk's own joints (3 planar or 6 free)."""
    actuators: np.ndarray
    """actuator ids in JOINT_NAMES order."""
    stance_qpos: np.ndarray
    """qpos of the nominal stance keyframe."""
    balance_sensors: slice
    """Where :data:`BALANCE_SENSORS` lie in ``sensordata``."""

    def reset(self, data: mujoco.MjData) -> None:
        """Put ``data`` into the nominal stance at rest and recompute derived quantities."""
        mujoco.mj_resetData(self.model, data)
        data.qpos[:] = self.stance_qpos
        mujoco.mj_forward(self.model, data)

    @property
    def total_mass(self) -> float:
        return float(self.model.body_subtreemass[self.trunk_body])


def load_model(base: str = "planar", with_scene: bool = True) -> RobotModel:
    """Compile the robot (with ground and light if ``with_scene``) for ``base`` 'planar' or 'free'."""
    if base not in MODEL_FILES:
        raise ConfigError(f"base must be one of {sorted(MODEL_FILES)}, not {base!r}")
    robot_file, scene_file = MODEL_FILES[base]
    path = MODEL_DIR / (scene_file if with_scene else robot_file)
    model = mujoco.MjModel.from_xml_path(str(path))

    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    joints = [jid(n) for n in JOINT_NAMES]
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    base_joint_ids = [j for j in range(model.njnt) if model.jnt_bodyid[j] == trunk]
    base_dofs = np.concatenate(
        [np.arange(model.jnt_dofadr[j], model.jnt_dofadr[j] + (6 if model.jnt_type[j] == 0 else 1))
         for j in base_joint_ids]
    )
    joint_dofs = np.array([model.jnt_dofadr[j] for j in joints])
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stance")
    return RobotModel(
        model=model,
        base=base,
        trunk_body=trunk,
        foot_bodies=tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{s}_foot") for s in SIDES),
        foot_sites=tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{s}_foot") for s in SIDES),
        joint_qpos=np.array([model.jnt_qposadr[j] for j in joints]),
        joint_dofs=joint_dofs,
        leg_dofs=(joint_dofs[:3], joint_dofs[3:]),
        base_dofs=base_dofs,
        actuators=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in JOINT_NAMES]),
        stance_qpos=model.key_qpos[key].copy(),
        balance_sensors=_sensor_slice(model, BALANCE_SENSORS),
    )


def _sensor_slice(model: mujoco.MjModel, names: tuple[str, ...]) -> slice:
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, n) for n in names]
    adr = [int(model.sensor_adr[i]) for i in ids]
    end = adr[-1] + int(model.sensor_dim[ids[-1]])
    if min(ids) < 0 or adr != sorted(adr) or end - adr[0] != sum(int(model.sensor_dim[i]) for i in ids):
        raise ConfigError(f"the model's balance sensors {names} are missing or not consecutive")
    return slice(adr[0], end)
