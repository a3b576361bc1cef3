"""Closed-form kinematics of the planar-base robot, from :mod:`bipedbc.core.params` alone (no MuJoCo).

The controllers run on the robot's computer, so their kinematics must not need a simulator: this
module computes, for a trunk pose (x, z, theta) and the six joint angles, the foot positions, the
contact-point Jacobians, the whole-body CoM and its Jacobian, and the joint torques that hold the
legs' weight. ``tests/test_kinematics.py`` checks every quantity against MuJoCo on the generated
MJCF, so both stay one model.

Chain of one leg (as in robot/mjcf.py): trunk R_y(theta) -> hip at (+-hip_lateral, 0, hip_vertical)
-> abduction R_y(phi) -> flexion R_x(alpha) -> thigh (0, 0, -L1) -> knee R_x(-beta) -> shank
(0, 0, -L2) -> foot. Rotations about y commute, so with psi = theta + phi the thigh direction is
R_y(psi) R_x(alpha) (0, 0, -1) and the shank direction R_y(psi) R_x(alpha - beta) (0, 0, -1).

Generalised coordinates, as MuJoCo's planar model orders them: [x, z, theta, left(phi, alpha, beta),
right(phi, alpha, beta)]. Every quantity is written once over floats (one robot: several times faster
than NumPy for 3-vectors) or (B,) arrays (a batch of robots), :mod:`bipedbc.core.ops`.
"""

from __future__ import annotations

from dataclasses import dataclass

from bipedbc.core.ops import SCALAR
from bipedbc.core.params import GRAVITY, ROBOT, RobotParams


@dataclass
class LegTerms:
    """One leg in the frame of the trunk origin (world axes, trunk at x = z = 0, rotated by theta)."""

    foot: tuple[float, float, float]
    """Foot sphere centre."""
    contact: tuple[float, float, float]
    """Lowest point of the foot sphere (the contact point on flat ground)."""
    roll: float
    """Rotation of the foot about y (theta + phi): a ball rolling without slip moves r * roll."""
    jac_contact: tuple[tuple[float, float, float], ...]
    """3x3 Jacobian of the contact point w.r.t. the leg's (phi, alpha, beta); rows x, y, z."""
    jac_contact_theta: tuple[float, float, float]
    """Column of the contact-point Jacobian for the trunk rotation theta."""
    mass_moment: tuple[float, float, float]
    """Sum of m_b * p_b over the leg's three links."""
    jac_com_moment: tuple[tuple[float, float, float], ...]
    """Columns (phi, alpha, beta) of d(mass_moment)/dq, each an (x, y, z) triple."""
    gravity: tuple[float, float, float]
    """Joint torques (phi, alpha, beta) that hold the leg's weight (N·m)."""


class PlanarKinematics:
    """Kinematics of the planar-base robot built from :class:`RobotParams`."""

    def __init__(self, p: RobotParams = ROBOT):
        self.hips = ((-p.hip_lateral_offset, p.hip_vertical_offset), (p.hip_lateral_offset, p.hip_vertical_offset))
        self.l1, self.l2 = p.thigh_length, p.shank_length
        self.m1, self.m2, self.m3 = p.thigh_mass, p.shank_mass, p.foot_mass
        self.mass = p.total_mass
        self.radius = p.foot_radius

    def leg(self, theta, phi, alpha, beta, side: int, ops=SCALAR) -> LegTerms:
        """One leg's terms; angles are floats, or (B,) arrays with ``ops`` = ARRAY."""
        hx, hz = self.hips[side]
        ct, st = ops.cos(theta), ops.sin(theta)
        px = ct * hx + st * hz  # hip: R_y(theta) (hx, 0, hz)
        pz = -st * hx + ct * hz
        psi = theta + phi
        c, s = ops.cos(psi), ops.sin(psi)
        ca, sa = ops.cos(alpha), ops.sin(alpha)
        ab = alpha - beta
        cg, sg = ops.cos(ab), ops.sin(ab)
        l1, l2 = self.l1, self.l2
        m1, m2, m3 = self.m1, self.m2, self.m3
        # knee and foot relative to the hip; shank direction (unit) from the knee
        kx, ky, kz = -l1 * s * ca, l1 * sa, -l1 * c * ca
        ux, uy, uz = -s * cg, sg, -c * cg
        fx, fy, fz = kx + l2 * ux, ky + l2 * uy, kz + l2 * uz
        r = self.radius
        # contact point relative to hip and to knee
        cx, cy, cz = fx, fy, fz - r
        # mass moments about the hip of all links (S1) and of the links below the knee about the knee (S2)
        m23 = m2 + m3
        s2x = m2 * 0.5 * l2 * ux + m3 * l2 * ux
        s2y = m2 * 0.5 * l2 * uy + m3 * l2 * uy
        s2z = m2 * 0.5 * l2 * uz + m3 * l2 * uz
        s1x = m1 * 0.5 * kx + m23 * kx + s2x
        s1y = m1 * 0.5 * ky + m23 * ky + s2y
        s1z = m1 * 0.5 * kz + m23 * kz + s2z
        ax, az = c, -s  # flexion axis (world); knee axis is its negative
        # joint columns: abad (0,1,0) x r = (r_z, 0, -r_x); flex a x r = (-az r_y, az r_x - ax r_z, ax r_y)
        dcx, dcy, dcz = cx - kx, cy - ky, cz - kz
        jac_contact = (
            (cz, -az * cy, az * dcy),
            (0.0, az * cx - ax * cz, -(az * dcx - ax * dcz)),
            (-cx, ax * cy, -ax * dcy),
        )
        # rotation theta about the trunk origin: (r_z, 0, -r_x) with r from the trunk origin
        jac_theta = (pz + cz, 0.0, -(px + cx))
        m_leg = m1 + m23
        jcm = (
            (s1z, 0.0, -s1x),
            (-az * s1y, az * s1x - ax * s1z, ax * s1y),
            (az * s2y, -(az * s2x - ax * s2z), -ax * s2y),
        )
        g = GRAVITY
        gravity = (g * jcm[0][2], g * jcm[1][2], g * jcm[2][2])
        mm = (m_leg * px + s1x, s1y, m_leg * pz + s1z)
        return LegTerms(
            foot=(px + fx, fy, pz + fz),
            contact=(px + cx, cy, pz + cz),
            roll=psi,
            jac_contact=jac_contact,
            jac_contact_theta=jac_theta,
            mass_moment=mm,
            jac_com_moment=jcm,
            gravity=gravity,
        )

    def com(self, legs: tuple[LegTerms, LegTerms]) -> tuple[float, float, float]:
        """Whole-body CoM relative to the trunk origin (the trunk's own CoM is at its origin)."""
        inv = 1.0 / self.mass
        a, b = legs[0].mass_moment, legs[1].mass_moment
        return ((a[0] + b[0]) * inv, (a[1] + b[1]) * inv, (a[2] + b[2]) * inv)

    def com_velocity(self, legs: tuple[LegTerms, LegTerms], com: tuple[float, float, float],
                     v_trunk: tuple[float, float], rate: float, qd) -> tuple[float, float]:
        """CoM velocity (x, z) from the trunk's velocity and rate and the joint rates ``qd`` (6)."""
        inv = 1.0 / self.mass
        vx = v_trunk[0] + rate * com[2]
        vz = v_trunk[1] - rate * com[0]
        for side in (0, 1):
            jcm = legs[side].jac_com_moment
            for j in range(3):
                w = qd[3 * side + j] * inv
                vx += jcm[j][0] * w
                vz += jcm[j][2] * w
        return vx, vz
