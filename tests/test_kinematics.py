"""The controllers' closed-form kinematics (no MuJoCo) agree with MuJoCo on the generated MJCF."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bipedbc.control.kinematics import PlanarKinematics
from bipedbc.robot.model import load_model


@pytest.mark.parametrize("seed", range(5))
def test_kinematics_match_mujoco(seed):
    robot = load_model("planar", with_scene=False)
    m = robot.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    q = robot.stance_qpos.copy()
    q[:3] += rng.normal(0.0, [0.02, 0.02, 0.2])
    q[3:] += rng.normal(0.0, 0.3, 6)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    kin = PlanarKinematics()
    origin = np.array([q[0], 0.0, q[1] + m.body_pos[robot.trunk_body][2]])
    legs = [kin.leg(q[2], *q[3 + 3 * i:6 + 3 * i], i) for i in range(2)]
    for i, leg in enumerate(legs):
        site = d.site_xpos[robot.foot_sites[i]]
        np.testing.assert_allclose(np.array(leg.foot) + origin, site, atol=1e-12)
        contact = site - [0.0, 0.0, m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_foot")][0]]
        np.testing.assert_allclose(np.array(leg.contact) + origin, contact, atol=1e-12)
        jac = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jac, None, contact, robot.foot_bodies[i])
        np.testing.assert_allclose(np.array(leg.jac_contact), jac[:, 3 + 3 * i:6 + 3 * i], atol=1e-12)
        np.testing.assert_allclose(leg.jac_contact_theta, jac[:, 2], atol=1e-12)
        # d(mass moment of the leg)/dq: the leg's mass times MuJoCo's Jacobian of the leg subtree's CoM
        thigh = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ("left_thigh", "right_thigh")[i])
        jcom = np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, jcom, thigh)
        leg_mass = m.body_subtreemass[thigh]
        np.testing.assert_allclose(np.array(leg.jac_com_moment), (leg_mass * jcom[:, 3 + 3 * i:6 + 3 * i]).T,
                                   atol=1e-12)
        np.testing.assert_allclose(leg.gravity, 9.81 * leg_mass * jcom[2, 3 + 3 * i:6 + 3 * i], atol=1e-12)
        xm = d.xmat[robot.foot_bodies[i]]
        assert leg.roll == pytest.approx(np.arctan2(xm[2], xm[8]), abs=1e-12)
    com = np.array(kin.com(legs)) + origin
    np.testing.assert_allclose(com, d.subtree_com[robot.trunk_body], atol=1e-12)
    jac_com = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, d, jac_com, robot.trunk_body)
    qd = rng.normal(0.0, 1.0, m.nv)
    v = kin.com_velocity(legs, kin.com(legs), (qd[0], qd[1]), qd[2], qd[3:])
    np.testing.assert_allclose(v, (jac_com @ qd)[[0, 2]], atol=1e-12)
    bias = np.zeros(m.nv)
    d.qvel[:] = 0.0
    mujoco.mj_rne(m, d, 0, bias)
    np.testing.assert_allclose(legs[0].gravity + legs[1].gravity, bias[3:], atol=1e-12)
