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
    serial = np.array([daqp.solve(H[i], g[i], qp.C, qp.bupper, qp.blower, qp.sense)[0] for i in range(n)])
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
