"""The interface every balance controller implements: a sensor measurement in, joint torques out.

The wrench-level controllers (FRC, the teleoperated loop, the cloned controller) differ only in the
desired CoM wrench; the state estimator and the joint torque controller of equation 5 are shared.

A controller is built for one robot or, with ``batch=B``, for B robots advanced in lockstep (the batched
evaluation): the same class and the same expressions (:mod:`bipedbc.core.ops`), its per-robot state held
in (B,) arrays, one measurement of B robots in, (B, 6) torques out."""

from __future__ import annotations

import numpy as np

from bipedbc.control.estimator import RowEstimates, StateEstimate, StateEstimator
from bipedbc.control.joint_torque import GRFQP, JointTorqueController
from bipedbc.core.ops import SCALAR, join, ops_for, take
from bipedbc.core.params import ROBOT, SIM
from bipedbc.core.types import Measurement

ROW_BY_ROW_MAX = 8
"""A batch of at most this many robots runs its state estimate and joint torque controller (stateless, and most
of a tick's fixed cost) robot by robot on the one-robot path, and so do its balance monitors
(:meth:`bipedbc.rollout.balance.BalanceMonitors.update_row`). On (B,) arrays the two cost about 0.3 ms per tick
whatever B up to a few dozen (NumPy's cost per operation); on floats about 30-40 us per robot in a pushed episode.
``experiments/row_by_row.py`` measures both in real batched episodes (docs/scaling.md): the break-even is near 8
robots for frc, teleop and bc. The same numbers either way (:mod:`bipedbc.core.ops`)."""


class BalanceController:
    """Measurement in, joint torques out; owns its state estimator and joint torque controller.

    Subclasses implement :meth:`wrench`. After each :meth:`step`, ``last_estimate``, ``last_wrench``
    and ``last_grf`` hold what the controller computed (for logging)."""
    name = "base"
    batch_state: tuple[str, ...] = ()
    """Attributes holding one row per robot in a batch (kept for the robots still running, :meth:`keep`)."""

    def __init__(self, estimator: StateEstimator | None = None, batch: int | None = None):
        self.batch = batch
        self.ops = ops_for(batch)
        self.estimator = estimator if estimator is not None else StateEstimator(ops=self.ops)
        self.jtc = JointTorqueController(ops=self.ops)
        if batch is not None:  # the one-robot forms of both, for small batches (ROW_BY_ROW_MAX)
            self._one_estimator = self.estimator.one_robot()
            self._one_jtc = JointTorqueController(self.jtc.p, SCALAR)
        self.mass = ROBOT.total_mass
        self.height = ROBOT.com_height
        self.dt = SIM.control_period
        self.last_estimate: StateEstimate | None = None
        self.last_wrench = np.zeros(3)
        self.last_grf = np.zeros(4)

    def reset(self) -> None:
        """Forget internal state (integrators, buffers) before a new episode."""

    def batch_of(self, ctls: list[BalanceController]) -> BalanceController | None:
        """One controller for the robots of ``ctls`` (this one among them) in lockstep, computing what each of
        them computes alone; None if they have no batched form together (the batched runner then steps each
        instance itself)."""
        return None

    def keep(self, idx: np.ndarray) -> None:
        """Batch only: keep the robots ``idx`` (the episodes still running), drop the others' state."""
        take(self, idx, self.batch_state)
        self.batch = len(idx)

    def join(self, other: BalanceController, idx: np.ndarray) -> None:
        """Batch only: append copies of robots ``idx`` of ``other`` (a batch of the same controller, at a tick of its
        own): episodes that join a running batch from a snapshot of their start (:mod:`bipedbc.rollout.stream`)."""
        join(self, other, idx, self.batch_state)
        self.batch += len(idx)

    @property
    def can_join(self) -> bool:
        """Whether this batch can take robots of another batch (:meth:`join`); a controller with state that
        :meth:`join` does not carry says no."""
        return type(self).join is not BalanceController.join or type(self).keep is BalanceController.keep
    def wrench(self, est: StateEstimate) -> np.ndarray:
        raise NotImplementedError

    def row_name(self, i: int) -> str:
        """The name of robot ``i`` of a batch (the same for all, unless the batch joins controllers that differ)."""
        return self.name

    def episode_stats(self, i: int | None = None) -> dict:
        """Extra entries for the episode summary (e.g. fallback counts of a learned controller); of robot ``i``
        for a batch."""
        return {}

    def log_signals(self) -> dict[str, float]:
        """Extra named signals of this tick for the time series (e.g. the operator's under teleop);
        the same names every tick."""
        return {}

    def step(self, meas: Measurement) -> np.ndarray:
        est = self.estimate(meas)
        return self.torques(est, self.wrench(est))

    def estimate(self, meas: Measurement) -> StateEstimate | RowEstimates:
        """The state estimate of this tick: a batch of at most ROW_BY_ROW_MAX robots robot by robot."""
        if self.batch is not None and self.batch <= ROW_BY_ROW_MAX:
            return RowEstimates.of([self._one_estimator.update(m) for m in meas.robots()])
        return self.estimator.update(meas)

    def torques(self, est: StateEstimate | RowEstimates, w: np.ndarray) -> np.ndarray:
        """The joint torque controller for wrench ``w``; keeps what it computed in ``last_*``."""
        if isinstance(est, RowEstimates):  # robot by robot (:meth:`estimate`)
            one = self._one_jtc
            taus, grfs = [], []
            for wi, e in zip(w, est.rows, strict=True):
                taus.append(one.torques(wi, e))
                grfs.append(one.last_grf)
            self.jtc.last_grf, self.jtc.last_wrench = np.array(grfs), w
            tau = np.array(taus)
        else:
            tau = self.jtc.torques(w, est)
        self.last_estimate = est
        self.last_wrench = w
        self.last_grf = self.jtc.last_grf
        return tau

    def produced_wrench(self) -> np.ndarray:
        """The CoM wrench [F_x, F_z, M_y] the last tick's foot forces make (what the QP achieved, not
        what was asked): the input of the momentum observers that estimate the external wrench."""
        est = self.last_estimate
        if isinstance(est, RowEstimates):
            m0, m1, m2, m3 = np.array([GRFQP.moment_row(r.contact_points, r.com3) for r in est.rows]).T
        else:
            m0, m1, m2, m3 = GRFQP.moment_row(est.contact_points, est.com3)
        f0, f1, f2, f3 = self.ops.columns(self.last_grf)
        return self.ops.pack((f0 + f2, f1 + f3, m0 * f0 + m1 * f1 + m2 * f2 + m3 * f3))
