"""The GRF distribution QP: feasible wrenches reproduced, infeasible ones within every constraint,
and an independent solver (quadprog) agrees."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
import quadprog

from bipedbc.control.joint_torque import GRFQP
from bipedbc.core.params import JOINT_TORQUE, ROBOT

CONTACTS = ((-0.09, 0.0, 0.0), (0.09, 0.0, 0.0))
MG = ROBOT.total_mass * 9.81


def _check_constraints(f, qp, tol=1e-7):
    mu = qp.mu
    for fx, fz in (f[0:2], f[2:4]):
        assert JOINT_TORQUE.fz_min - tol <= fz <= JOINT_TORQUE.fz_max + tol
        assert abs(fx) <= mu * fz + tol


@pytest.mark.parametrize("wrench", [(0.0, MG, 0.0), (8.0, MG, 0.3), (-5.0, MG + 20.0, -1.0), (3.0, 30.0, 0.5)])
def test_feasible_wrench_is_reproduced(wrench):
    qp = GRFQP()
    com = (0.005, 0.0, 0.40)
    f = qp.solve(qp.moment_row(CONTACTS, com), np.array(wrench))
    A = qp.wrench_matrix(CONTACTS, com)
    assert np.max(np.abs(A @ f - wrench)) < 1e-6
    _check_constraints(f, qp)


@pytest.mark.parametrize("wrench", [(40.0, MG, 0.0), (0.0, 400.0, 0.0), (0.0, MG, 15.0), (-30.0, 5.0, -3.0)])
def test_infeasible_wrench_respects_every_constraint(wrench):
    qp = GRFQP()
    com = (0.0, 0.0, 0.40)
    f = qp.solve(qp.moment_row(CONTACTS, com), np.array(wrench))
    A = qp.wrench_matrix(CONTACTS, com)
    assert np.max(np.abs(A @ f - wrench)) > 1e-3  # really infeasible
    _check_constraints(f, qp)


def test_daqp_and_quadprog_agree():
    qp = GRFQP()
    rng = np.random.default_rng(0)
    w = np.array(JOINT_TORQUE.wrench_weights)
    for _ in range(50):
        com = (rng.normal(0, 0.02), 0.0, 0.40 + rng.normal(0, 0.01))
        wrench = np.array([rng.normal(0, 15), MG + rng.normal(0, 20), rng.normal(0, 2)])
        f = qp.solve(qp.moment_row(CONTACTS, com), wrench)
        A = qp.wrench_matrix(CONTACTS, com)
        rho = wrench[0] / wrench[1]
        T = np.array([[1.0, -rho, 0, 0], [0, 0, 1.0, -rho]])
        H = 2 * (A.T @ np.diag(w) @ A + qp.eps_t * T.T @ T + qp.eps * np.eye(4))
        g = -2 * A.T @ np.diag(w) @ wrench
        # quadprog: min 1/2 x^T G x - a^T x  s.t. C^T x >= b
        C = np.vstack([-qp.C, np.eye(4)[[1, 3]], -np.eye(4)[[1, 3]]]).T
        b = np.r_[np.zeros(4), [JOINT_TORQUE.fz_min] * 2, [-JOINT_TORQUE.fz_max] * 2]
        ref = quadprog.solve_qp(H, -g, C, b)[0]
        cost_f, cost_ref = 0.5 * f @ H @ f + g @ f, 0.5 * ref @ H @ ref + g @ ref
        assert cost_f == pytest.approx(cost_ref, rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(A @ f, A @ ref, atol=1e-4)


def test_the_batched_exact_solver_agrees_with_daqp_on_every_constraint():
    """Random stances and wrenches, from standing to far beyond what the feet give, so that each of the eight
    constraints (friction both ways and both f_z bounds, per foot) is active in many problems: the batched
    solver gives, bit for bit, the forces of the one-problem solver; both agree with DAQP alone (on every
    problem) to 1e-9 of the force scale (max |f|, at least 1 N), the objective is never worse than DAQP's, and
    no constraint is violated."""
    qp = GRFQP()
    rng = np.random.default_rng(0)
    n = 4000
    lx, rx = -0.09 + rng.normal(0, 0.01, n), 0.09 + rng.normal(0, 0.01, n)
    cx, cz = rng.normal(0, 0.03, n), 0.40 + rng.normal(0, 0.02, n)
    rows = np.stack([-cz, cx - lx, -cz, cx - rx], axis=1)
    wrenches = np.stack([rng.normal(0, 40, n), rng.uniform(-20, 400, n), rng.normal(0, 8, n)], axis=1)
    batched = qp.solve_batch(rows, wrenches)
    assert np.array_equal(batched, np.array([qp.solve(r, w) for r, w in zip(rows, wrenches, strict=True)]))
    H, g = qp.cost_terms(rows, wrenches)
    serial = np.array([daqp.solve(H[i], g[i], qp.C, qp.bupper, qp.blower)[0] for i in range(n)])
    G, h = qp.inequalities()
    active = np.abs(serial @ G.T - h) < 1e-7
    assert (active.sum(axis=0) > 100).all(), active.sum(axis=0)  # every constraint exercised
    scale = np.maximum(1.0, np.abs(serial).max(axis=1))
    assert (np.abs(batched - serial).max(axis=1) / scale).max() < 1e-9

    def objective(x):
        return 0.5 * np.einsum("bi,bij,bj->b", x, H, x) + np.einsum("bi,bi->b", g, x)

    assert (objective(batched) <= objective(serial) + 1e-9 * np.abs(objective(serial)).max()).all()
    assert (batched @ G.T - h).max() < 1e-9
    # the constraints as G x <= h restate the solver's own: friction at 75 % of mu = 0.8, f_z in [3, 150] N
    mu = 0.75 * 0.8
    assert np.allclose(G[:4], [[1, -mu, 0, 0], [-1, -mu, 0, 0], [0, 0, 1, -mu], [0, 0, -1, -mu]])
    assert np.allclose(h[4:], [-3.0, 150.0, -3.0, 150.0])


def test_the_batched_solver_reproduces_feasible_wrenches():
    qp = GRFQP()
    com = (0.005, 0.0, 0.40)
    wrenches = np.array([(0.0, MG, 0.0), (8.0, MG, 0.3), (-5.0, MG + 20.0, -1.0), (3.0, 30.0, 0.5)])
    rows = np.tile(qp.moment_row(CONTACTS, com), (len(wrenches), 1))
    f = qp.solve_batch(rows, wrenches)
    A = qp.wrench_matrix(CONTACTS, com)
    assert np.max(np.abs(f @ A.T - wrenches)) < 1e-6


@pytest.mark.parametrize("seed", range(3))
def test_joint_torques_are_the_feet_forces_through_mujocos_jacobians_plus_the_legs_weight(seed):
    """tau = J^T (-f) + g: each leg pushes the ground with the opposite of the QP's ground reaction force (plus
    the sagittal posture force -200 N/m * y - 4 N·s/m * v_y), and carries its own weight; J from MuJoCo at the
    contact point, g = MuJoCo's bias force on the leg joints at rest. Clipped to the 17 N·m peak torque."""
    import mujoco

    from bipedbc.control.estimator import StateEstimator
    from bipedbc.control.joint_torque import JointTorqueController
    from bipedbc.core.types import Measurement
    from bipedbc.robot.model import load_model

    robot = load_model("planar", with_scene=False)
    m = robot.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    q = robot.stance_qpos.copy()
    q[2] += rng.normal(0.0, 0.05)
    q[3:] += rng.normal(0.0, 0.05, 6)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    est = StateEstimator().update(Measurement(float(q[2]), 0.0, q[3:].copy(), np.zeros(6)))
    ctl = JointTorqueController()
    wrench = np.array([6.0, MG + 3.0, 0.4])
    tau = ctl.torques(wrench, est)
    f = ctl.last_grf
    radius = m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_foot")][0]
    expected = []
    for i in range(2):
        contact = d.xpos[robot.foot_bodies[i]] - [0.0, 0.0, radius]
        jac = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jac, None, contact, robot.foot_bodies[i])
        y = contact[1] - 0.0  # the posture spring's rest is the frontal plane
        push = np.array([-f[2 * i], -200.0 * y, -f[2 * i + 1]])
        legs = robot.joint_dofs[3 * i:3 * i + 3]
        expected += list(jac[:, legs].T @ push + d.qfrc_bias[legs])
    np.testing.assert_allclose(tau, np.clip(expected, -17.0, 17.0), atol=1e-9)
    assert np.max(np.abs(tau)) < 17.0  # an ordinary wrench: nothing clipped, so the law itself was checked
    # the sagittal damping acts on the contact points' y velocity: a hip-flex rate moves the foot forward
    qd = np.zeros(6)
    qd[1] = 0.5
    moving = StateEstimator().update(Measurement(float(q[2]), 0.0, q[3:].copy(), qd))
    tau_moving = JointTorqueController().torques(wrench, moving)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jac, None, d.xpos[robot.foot_bodies[0]] - [0.0, 0.0, radius], robot.foot_bodies[0])
    legs = robot.joint_dofs[:3]
    v_y = float(jac[1, legs] @ qd[:3]) - 0.5 * float(jac[1, legs] @ qd[:3])  # the trunk moves by the feet's mean
    np.testing.assert_allclose(tau_moving[:3] - tau[:3], jac[1, legs] * (-4.0 * v_y), atol=1e-9)
    # and a wrench the actuators cannot make is clipped at the peak torque, never beyond
    huge = JointTorqueController().torques(np.array([0.0, 3000.0, 0.0]), est)
    assert np.max(np.abs(huge)) == pytest.approx(17.0, abs=1e-12)


def test_the_wrench_of_the_ground_forces_is_restated_by_hand_about_the_com():
    """F_x = sum f_x, F_z = sum f_z and M_y = sum (z_i - c_z) f_x,i - (x_i - c_x) f_z,i about the CoM, for
    contact points and a CoM off every axis (the QP must reproduce a feasible wrench with these arms)."""
    qp = GRFQP()
    contacts = ((-0.085, 0.004, 0.012), (0.095, -0.003, -0.006))
    com = (0.011, 0.02, 0.41)
    for wrench in ((4.0, MG, 0.3), (-6.0, MG - 10.0, -0.5)):
        f = qp.solve(qp.moment_row(contacts, com), np.array(wrench))
        (xl, _, zl), (xr, _, zr) = contacts
        fx = f[0] + f[2]
        fz = f[1] + f[3]
        my = (zl - com[2]) * f[0] - (xl - com[0]) * f[1] + (zr - com[2]) * f[2] - (xr - com[0]) * f[3]
        np.testing.assert_allclose((fx, fz, my), wrench, atol=1e-6)
        rows = np.asarray(qp.moment_row(contacts, com))
        np.testing.assert_allclose(qp.solve_batch(np.stack([rows, rows]), np.array([wrench, wrench])),
                                   np.stack([f, f]), atol=1e-9)


def test_the_unconstrained_minimiser_answers_exactly_when_it_is_feasible():
    """The fast path is the QP's optimum only where it violates nothing: for random stances and wrenches (inside
    and beyond what the feet give) DAQP is called exactly for the problems whose unconstrained minimiser (here
    numpy's solve of H x = -g, the objective restated) breaks a constraint restated by hand (|f_x| <= 0.75 x
    0.8 f_z, 3 N <= f_z <= 150 N); otherwise the answer is that minimiser. One problem at a time and batched."""
    rng = np.random.default_rng(3)
    w = np.diag([1.0, 1.0, 10.0])
    mu = 0.75 * 0.8
    rows, wrenches, expect_daqp, minimisers = [], [], [], []
    for _ in range(400):
        contacts = ((-0.09 + rng.normal(0, 0.01), 0.0, rng.normal(0, 0.003)),
                    (0.09 + rng.normal(0, 0.01), 0.0, rng.normal(0, 0.003)))
        com = (rng.normal(0, 0.02), 0.0, 0.40 + rng.normal(0, 0.01))
        wrench = np.array([rng.normal(0, 25), MG + rng.normal(0, 40), rng.normal(0, 3)])
        row = GRFQP.moment_row(contacts, com)
        A = np.array([(1.0, 0.0, 1.0, 0.0), (0.0, 1.0, 0.0, 1.0), row])
        rho = wrench[0] / wrench[1]
        T = np.array([[1.0, -rho, 0, 0], [0, 0, 1.0, -rho]])
        H = 2 * (A.T @ w @ A + 1e-6 * T.T @ T + 1e-9 * np.eye(4))
        x = np.linalg.solve(H, 2 * A.T @ w @ wrench)
        margin = min(mu * x[1] - abs(x[0]), mu * x[3] - abs(x[2]), x[1] - 3.0, x[3] - 3.0, 150.0 - x[1],
                     150.0 - x[3])
        if abs(margin) < 1e-6:
            continue  # too close to a constraint to call from outside
        qp = GRFQP()
        f = qp.solve(row, wrench)
        assert qp.daqp_calls == (margin < 0)
        if margin > 0:
            np.testing.assert_allclose(f, x, rtol=1e-7, atol=1e-7)
        rows.append(row)
        wrenches.append(wrench)
        expect_daqp.append(margin < 0)
        minimisers.append(x)
    assert 50 < sum(expect_daqp) < len(expect_daqp) - 50  # both paths exercised
    qp = GRFQP()
    batch = qp.solve_batch(np.array(rows), np.array(wrenches))
    assert qp.daqp_calls == sum(expect_daqp)
    fast = ~np.array(expect_daqp)
    np.testing.assert_allclose(batch[fast], np.array(minimisers)[fast], rtol=1e-7, atol=1e-7)


def test_batched_joint_torques_are_each_robots_own_torques():
    """Three robots in three postures with three wrenches (one beyond what the feet can give): the batched
    controller (arrays, the exact batched QP) gives each robot the torques and ground forces the one-robot
    controller (floats, DAQP) gives it, and keeps the wrench and forces it used."""
    from bipedbc.control.estimator import StateEstimator
    from bipedbc.control.joint_torque import JointTorqueController
    from bipedbc.core.ops import ARRAY
    from bipedbc.core.types import Measurement
    from bipedbc.robot.mjcf import nominal_stance

    stance = nominal_stance(ROBOT)
    rng = np.random.default_rng(11)
    thetas = rng.normal(0.0, 0.05, 3)
    qs = np.asarray(stance.joints) + rng.normal(0.0, 0.05, (3, 6))
    qds = rng.normal(0.0, 0.3, (3, 6))
    wrenches = np.array([[6.0, MG + 3.0, 0.4], [-20.0, MG - 5.0, -1.0], [150.0, MG, 9.0]])
    serial = []
    for k in range(3):
        est = StateEstimator().update(Measurement(float(thetas[k]), 0.1 * k, qs[k].copy(), qds[k].copy()))
        ctl = JointTorqueController()
        serial.append((ctl.torques(wrenches[k], est), ctl.last_grf))
    est = StateEstimator(ops=ARRAY).update(Measurement(thetas, 0.1 * np.arange(3), qs.copy(), qds.copy()))
    batch = JointTorqueController(ops=ARRAY)
    tau = batch.torques(wrenches, est)
    for k in range(3):
        np.testing.assert_allclose(tau[k], serial[k][0], atol=1e-7)
        np.testing.assert_allclose(batch.last_grf[k], serial[k][1], atol=1e-7)
    np.testing.assert_array_equal(batch.last_wrench, wrenches)
