"""The joint torque controller (equation 5, figure 6d-e), shared by every balance controller.

1. Desired CoM wrench W_D = [F_x, F_z, M_y] -> ground reaction forces f = [f_xl, f_zl, f_xr, f_zr] of the
   two point feet in double support, by the QP

       minimise   (A f - W_D)^T S (A f - W_D) + eps_t sum_i (f_xi - rho f_zi)^2 + eps |f|^2
       subject to |f_x| <= mu f_z,  f_z_min <= f_z <= f_z_max          (per foot)

   where A maps foot forces to the wrench about the CoM: F = sum f, M_y = sum (r_z f_x - r_x f_z),
   r = contact point - CoM, and rho = W_x / W_z. The middle term picks, among the many exact solutions
   (the squeezing force between the feet is free), the one whose foot forces are parallel to the
   resultant, i.e. the one that uses the least friction on either foot; a plain |f|^2 would split F_x
   equally and make a lightly loaded foot slip. The preload f_z_min keeps a foot the QP unloads
   resting on the ground.
2. Joint torques tau = J^T (-f) per leg with the contact-point Jacobian (the leg pushes the ground
   with -f so the ground pushes the robot with f), plus the torques that carry the legs' own weight,
   plus a weak sagittal (y) posture force on each foot, the direction the frontal wrench leaves free.
3. Clip at the actuator's peak torque.
"""

from __future__ import annotations

import daqp
import numpy as np

from bipedbc.control.estimator import StateEstimate
from bipedbc.core.ops import ARRAY, SCALAR
from bipedbc.core.params import JOINT_TORQUE, ROBOT, JointTorqueParams


class GRFQP:
    """The 4-variable GRF distribution QP: the unconstrained minimiser where it is feasible, else DAQP (a dual
    active-set solver); for one problem or a batch, with the same numbers either way."""

    def __init__(self, params: JointTorqueParams = JOINT_TORQUE, friction: float = ROBOT.friction):
        self.p = params
        self.mu = params.friction_margin * friction
        mu = self.mu
        # general constraints: f_x - mu f_z <= 0 and -f_x - mu f_z <= 0 for each foot
        self.C = np.array(
            [[1.0, -mu, 0.0, 0.0], [-1.0, -mu, 0.0, 0.0], [0.0, 0.0, 1.0, -mu], [0.0, 0.0, -1.0, -mu]]
        )
        big = 1e6
        self.bupper = np.array([big, params.fz_max, big, params.fz_max, 0.0, 0.0, 0.0, 0.0])
        self.blower = np.array([-big, params.fz_min, -big, params.fz_min, -big, -big, -big, -big])
        self.w = tuple(float(v) for v in params.wrench_weights)
        self.eps = params.force_regularisation
        self.eps_t = params.tangential_regularisation
        self.daqp_calls = 0
        """How many problems went to DAQP (the unconstrained minimiser answers the others)."""

    @staticmethod
    def moment_row(contact_points, com) -> tuple[float, float, float, float]:
        """The M_y row of A: moment about ``com`` of [f_xl, f_zl, f_xr, f_zr] at the contact points."""
        (lx, _, lz), (rx, _, rz) = contact_points
        cx, cz = com[0], com[2]
        return (lz - cz, cx - lx, rz - cz, cx - rx)

    @staticmethod
    def wrench_matrix(contact_points, com) -> np.ndarray:
        """A (3x4): [F_x, F_z, M_y] about ``com`` produced by [f_xl, f_zl, f_xr, f_zr]."""
        return np.array(((1.0, 0.0, 1.0, 0.0), (0.0, 1.0, 0.0, 1.0), GRFQP.moment_row(contact_points, com)))

    def _terms(self, m, W, ops) -> tuple[tuple, tuple]:
        """H (its ten upper entries, row by row) and g of the objective 0.5 x^T H x + g^T x, from the M_y row
        ``m`` = (m0, m1, m2, m3) of A and the wrench ``W`` = (F_x, F_z, M_y): floats, or (B,) arrays."""
        wx, wz, wm = self.w
        Wx, Wz, My = W
        m0, m1, m2, m3 = m
        if ops.batched:
            rho = np.where(Wz > 1e-6, Wx / np.where(Wz > 1e-6, Wz, 1.0), 0.0)
        else:
            rho = Wx / Wz if Wz > 1e-6 else 0.0
        t, e = self.eps_t, self.eps
        # 0.5 H = A^T S A + T, T = eps_t * blockdiag([[1, -rho], [-rho, rho^2]]) + eps * I
        a, b, c, d = wm * m0, wm * m1, wm * m2, wm * m3
        h = (wx + a * m0 + t + e, a * m1 - t * rho, wx + a * m2, a * m3,
             wz + b * m1 + t * rho * rho + e, b * m2, wz + b * m3,
             wx + c * m2 + t + e, c * m3 - t * rho,
             wz + d * m3 + t * rho * rho + e)
        g = (wx * Wx + a * My, wz * Wz + b * My, wx * Wx + c * My, wz * Wz + d * My)
        return tuple(2.0 * v for v in h), tuple(-2.0 * v for v in g)

    @staticmethod
    def _unconstrained(h: tuple, g: tuple) -> tuple:
        """The minimiser of 0.5 x^T H x + g^T x (H x = -g) by an LDL^T factorisation of the 4x4 H, written out:
        floats or (B,) arrays, the same operations either way."""
        h00, h01, h02, h03, h11, h12, h13, h22, h23, h33 = h
        d0 = h00
        l10, l20, l30 = h01 / d0, h02 / d0, h03 / d0
        d1 = h11 - l10 * h01
        l21 = (h12 - l20 * h01) / d1
        l31 = (h13 - l30 * h01) / d1
        d2 = h22 - l20 * h02 - l21 * l21 * d1
        l32 = (h23 - l30 * h02 - l31 * l21 * d1) / d2
        d3 = h33 - l30 * h03 - l31 * l31 * d1 - l32 * l32 * d2
        y0 = -g[0]
        y1 = -g[1] - l10 * y0
        y2 = -g[2] - l20 * y0 - l21 * y1
        y3 = -g[3] - l30 * y0 - l31 * y1 - l32 * y2
        x3 = y3 / d3
        x2 = y2 / d2 - l32 * x3
        x1 = y1 / d1 - l21 * x2 - l31 * x3
        x0 = y0 / d0 - l10 * x1 - l20 * x2 - l30 * x3
        return x0, x1, x2, x3

    def _violations(self, x: tuple) -> tuple:
        """G x - h beyond the tolerance, per row of :meth:`inequalities` (True: violated)."""
        mu, p = self.mu, self.p
        f0, f1, f2, f3 = x
        tol0 = 1e-9
        return (f0 - mu * f1 > tol0, -f0 - mu * f1 > tol0, f2 - mu * f3 > tol0, -f2 - mu * f3 > tol0,
                p.fz_min - f1 > 1e-9 * (1.0 + p.fz_min), f1 - p.fz_max > 1e-9 * (1.0 + p.fz_max),
                p.fz_min - f3 > 1e-9 * (1.0 + p.fz_min), f3 - p.fz_max > 1e-9 * (1.0 + p.fz_max))

    def _daqp(self, h: tuple, g: tuple) -> np.ndarray:
        h00, h01, h02, h03, h11, h12, h13, h22, h23, h33 = h
        H = np.array(((h00, h01, h02, h03), (h01, h11, h12, h13), (h02, h12, h22, h23), (h03, h13, h23, h33)))
        self.daqp_calls += 1
        x, _, exitflag, _ = daqp.solve(H, np.array(g), self.C, self.bupper, self.blower)
        if exitflag < 1:
            raise RuntimeError(f"GRF QP failed (daqp exit flag {exitflag})")
        return x

    def solve(self, moment_row, wrench) -> np.ndarray:
        """Foot forces [f_xl, f_zl, f_xr, f_zr] (N) that best produce ``wrench`` = [F_x, F_z, M_y].

        ``moment_row`` is the M_y row of A (:meth:`moment_row`); the F_x and F_z rows are fixed. The
        unconstrained minimiser first (plain floats): where it violates no constraint it is the optimum (most
        ticks of a standing robot); otherwise DAQP, a dual active-set solver, solves the QP."""
        h, g = self._terms(moment_row, (float(wrench[0]), float(wrench[1]), float(wrench[2])), SCALAR)
        x = self._unconstrained(h, g)
        if any(self._violations(x)):
            return self._daqp(h, g)
        return np.array(x)

    def solve_batch(self, moment_rows: np.ndarray, wrenches: np.ndarray) -> np.ndarray:
        """Foot forces (B, 4) for B problems at once: :meth:`solve` on every row, the unconstrained minimisers of
        all B computed together on (B,) arrays and DAQP run only for the rows where that minimiser violates a
        constraint (15-25 % of the ticks of a threshold search). Each row's numbers are those :meth:`solve`
        computes for it alone, bit for bit."""
        m = np.asarray(moment_rows, dtype=float)
        W = np.asarray(wrenches, dtype=float)
        h, g = self._terms(tuple(m.T), tuple(W.T), ARRAY)
        x = np.stack(self._unconstrained(h, g), axis=1)
        bad = np.logical_or.reduce(self._violations(tuple(x.T)))
        for i in np.flatnonzero(bad):
            x[i] = self._daqp(tuple(float(v[i]) for v in h), tuple(float(v[i]) for v in g))
        return x

    def cost_terms(self, moment_rows: np.ndarray, wrenches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """H (B, 4, 4) and g (B, 4) of the QP (objective 0.5 x^T H x + g^T x) for B problems at once."""
        h, g = self._terms(tuple(np.asarray(moment_rows, dtype=float).T), tuple(np.asarray(wrenches, dtype=float).T),
                           ARRAY)
        h00, h01, h02, h03, h11, h12, h13, h22, h23, h33 = h
        H = np.stack([np.stack(r, axis=-1) for r in ((h00, h01, h02, h03), (h01, h11, h12, h13),
                                                      (h02, h12, h22, h23), (h03, h13, h23, h33))], axis=-2)
        return H, np.stack(g, axis=-1)

    def inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        """The constraints as G x <= h (8 rows): the four friction rows, then f_z >= f_z_min and
        f_z <= f_z_max for each foot."""
        G = np.zeros((8, 4))
        G[:4] = self.C
        G[4, 1], G[5, 1], G[6, 3], G[7, 3] = -1.0, 1.0, -1.0, 1.0
        p = self.p
        h = np.array([0.0, 0.0, 0.0, 0.0, -p.fz_min, p.fz_max, -p.fz_min, p.fz_max])
        return G, h


class JointTorqueController:
    """W_D -> GRFs -> joint torques, from the estimated state only; for one robot (floats, DAQP) or, with
    ``ops`` = ARRAY, a batch ((B,) arrays, :meth:`GRFQP.solve_batch`)."""

    def __init__(self, params: JointTorqueParams = JOINT_TORQUE, ops=SCALAR):
        self.p = params
        self.ops = ops
        self.qp = GRFQP(params)
        self.tau_max = ROBOT.actuator.peak_torque
        self.foot_y0 = 0.0
        self.last_grf = np.zeros(4)
        self.last_wrench = np.zeros(3)

    def torques(self, wrench: np.ndarray, est: StateEstimate) -> np.ndarray:
        cp, ops = est.contact_points, self.ops
        row = GRFQP.moment_row(cp, est.com3)
        f = self.qp.solve_batch(ops.pack(row), wrench) if ops.batched else self.qp.solve(row, wrench)
        self.last_grf = f
        self.last_wrench = wrench
        p = self.p
        fl = ops.columns(f)
        g = est.leg_gravity
        tau = []
        for i in range(2):
            # the ground pushes the robot with f, so the leg pushes the ground with -f; the sagittal
            # posture force acts on the foot directly
            fy = -p.foot_y_stiffness * (cp[i][1] - self.foot_y0) - p.foot_y_damping * est.foot_vel_y[i]
            fx, fz = -fl[2 * i], -fl[2 * i + 1]
            J = est.leg_jacobians[i]
            for j in range(3):
                t = J[0][j] * fx + J[1][j] * fy + J[2][j] * fz + g[3 * i + j]
                tau.append(ops.clip(t, -self.tau_max, self.tau_max))
        return ops.pack(tau)
