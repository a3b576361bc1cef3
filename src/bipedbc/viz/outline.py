"""The robot in the frontal plane as a few lines, for the operator console and its episode viewer.

A stick figure from the simulator's own kinematics (body positions after ``mj_kinematics``): the trunk as its
box's four corners, each leg as hip, knee and foot. World x (lateral) and z (up), metres."""

from __future__ import annotations

import mujoco
import numpy as np

from bipedbc.core.params import ROBOT

LEGS = (("left_thigh", "left_shank", "left_foot"), ("right_thigh", "right_shank", "right_foot"))


class Outline:
    """The outline of one model's robot, for any of its states."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        body = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self.trunk = body("trunk")
        self.legs = [[body(n) for n in leg] for leg in LEGS]
        hx, _, hz = ROBOT.trunk_half_size
        self.corners = np.array([[-hx, 0, -hz], [hx, 0, -hz], [hx, 0, hz], [-hx, 0, hz]])

    def of(self, data: mujoco.MjData) -> dict:
        """The outline of the state in ``data`` (its kinematics must be current, as after ``mj_step``)."""
        R = data.xmat[self.trunk].reshape(3, 3)
        corners = data.xpos[self.trunk] + self.corners @ R.T
        return {"trunk": np.round(corners[:, [0, 2]], 4).tolist(),
                "legs": [np.round(data.xpos[leg][:, [0, 2]], 4).tolist() for leg in self.legs],
                "com": np.round(data.subtree_com[self.trunk][[0, 2]], 4).tolist(),
                "origin": np.round(data.xpos[self.trunk][[0, 2]], 4).tolist(),
                "angle": float(np.arctan2(R[0, 2], R[2, 2]))}

    def of_qpos(self, qpos: np.ndarray) -> dict:
        """The outline of a recorded configuration."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        return self.of(self.data)
