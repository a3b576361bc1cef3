"""State estimation from the robot's own sensors: IMU tilt and gyro, six joint encoders, and leg
kinematics with the stance feet as anchors.

Given the measured trunk tilt and joint angles, closed-form kinematics (:mod:`kinematics`, no
simulator) gives the feet relative to the trunk; the trunk is then placed so that the feet sit at their
anchors (the nominal stance positions, shifted by r * roll for a ball that rolls without slipping as
the leg tilts). Trunk velocity follows from the same assumption (the contact points do not move):
v_trunk = -(J_theta * gyro + J_joints * qd), averaged over the two feet. The CoM and its velocity
come from the same kinematics.

The outputs are the nine features of Figure 5a (:data:`FEATURE_NAMES`) plus the kinematic quantities
the joint torque controller needs (contact points, contact Jacobians, leg gravity torques). One robot's
estimate holds floats; a batch's (``ops`` = ARRAY) the same fields as (B,) arrays and ``features`` (B, 9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bipedbc.control.kinematics import PlanarKinematics
from bipedbc.core.ops import SCALAR
from bipedbc.core.params import DCM_TIME_CONSTANT, ROBOT, RobotParams
from bipedbc.core.types import Measurement
from bipedbc.robot.mjcf import nominal_stance


@dataclass
class StateEstimate:
    """One tick's estimate. ``features`` holds FEATURE_NAMES in order."""

    features: np.ndarray
    contact_points: tuple[tuple[float, float, float], tuple[float, float, float]]
    """Estimated contact points of the left and right foot (world, m)."""
    com3: tuple[float, float, float]
    """Estimated whole-body CoM (world, m)."""
    leg_jacobians: tuple[tuple, tuple]
    """3x3 Jacobians (rows x, y, z) of each contact point w.r.t. that leg's three joints."""
    leg_gravity: tuple[float, ...]
    """Joint torques (6) that hold the legs' own weight."""
    foot_vel_y: tuple[float, float]
    """Sagittal (y) velocity of each contact point (m/s), for the posture term."""


@dataclass
class RowEstimates:
    """A small batch's estimate computed robot by robot on the one-robot path (floats): each robot's own
    :class:`StateEstimate` in ``rows`` and their features stacked (B, 9), the only field the wrench laws read.
    For a few robots this is several times faster than the same expressions on (B,) arrays, whose cost is
    NumPy's per operation, and the numbers are the same (:mod:`bipedbc.core.ops`)."""

    rows: list[StateEstimate]
    features: np.ndarray

    @classmethod
    def of(cls, rows: list[StateEstimate]) -> RowEstimates:
        return cls(rows, np.array([r.features for r in rows]))


class StateEstimator:
    """Leg-kinematics state estimator of the planar (frontal-plane) robot. No MuJoCo inside."""

    def __init__(self, params: RobotParams = ROBOT, ops=SCALAR):
        self.ops = ops
        self.params = params
        self.kin = PlanarKinematics(params)
        stance = nominal_stance(params)
        q = stance.joints
        legs = [self.kin.leg(0.0, *q[3 * i:3 * i + 3], i) for i in range(2)]
        zt = stance.trunk_height
        # anchors: foot sphere centres of the nominal stance (world) and the feet's roll there
        self.anchors = tuple((leg.foot[0], leg.foot[2] + zt) for leg in legs)
        self.anchor_roll = tuple(leg.roll for leg in legs)
        self.radius = params.foot_radius
        self.T = DCM_TIME_CONSTANT

    def one_robot(self) -> StateEstimator:
        """The same estimator for one robot (floats)."""
        return StateEstimator(self.params, SCALAR)

    def update(self, meas: Measurement) -> StateEstimate:
        kin, ops = self.kin, self.ops
        th, om = meas.imu_angle, meas.gyro
        q = ops.columns(meas.q)
        qd = ops.columns(meas.qd)
        legs = (kin.leg(th, q[0], q[1], q[2], 0, ops), kin.leg(th, q[3], q[4], q[5], 1, ops))
        (a0x, a0z), (a1x, a1z) = self.anchors
        l0, l1 = legs
        roll = 0.5 * self.radius * (l0.roll - self.anchor_roll[0] + l1.roll - self.anchor_roll[1])
        x = 0.5 * (a0x - l0.foot[0] + a1x - l1.foot[0]) + roll
        z = 0.5 * (a0z - l0.foot[2] + a1z - l1.foot[2])
        # contact-point velocity if the trunk did not translate; the trunk moves so their mean is zero
        fv = []
        for side, leg in enumerate(legs):
            J, jt = leg.jac_contact, leg.jac_contact_theta
            d0, d1, d2 = qd[3 * side:3 * side + 3]
            fv.append((jt[0] * om + J[0][0] * d0 + J[0][1] * d1 + J[0][2] * d2,
                       J[1][0] * d0 + J[1][1] * d1 + J[1][2] * d2,
                       jt[2] * om + J[2][0] * d0 + J[2][1] * d1 + J[2][2] * d2))
        vx = -0.5 * (fv[0][0] + fv[1][0])
        vy = -0.5 * (fv[0][1] + fv[1][1])
        vz = -0.5 * (fv[0][2] + fv[1][2])
        c = kin.com(legs)
        cvx, cvz = kin.com_velocity(legs, c, (vx, vz), om, qd)
        cx, cz = x + c[0], z + c[2]
        T = self.T
        f = ops.pack((cx, cz, cvx, cvz, th, om, cx + T * cvx, cz + T * cvz, th + T * om))
        cp = tuple((x + leg.contact[0], leg.contact[1], z + leg.contact[2]) for leg in legs)
        return StateEstimate(
            features=f,
            contact_points=cp,
            com3=(cx, c[1], cz),
            leg_jacobians=(l0.jac_contact, l1.jac_contact),
            leg_gravity=l0.gravity + l1.gravity,
            foot_vel_y=(fv[0][1] + vy, fv[1][1] + vy),
        )
