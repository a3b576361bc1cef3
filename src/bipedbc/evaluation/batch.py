"""Many independent episodes advanced together, tick by tick, with one network call per tick.

An evaluation runs hundreds of short, independent episodes. For the learned controller, most of a
tick's cost outside the physics is the fixed overhead of one inference call; advancing ``batch``
simulations in lockstep and evaluating the networks once per tick on the stacked windows (B, 100, 9)
pays it once for the whole batch. Each robot keeps its own simulator, sensors, estimator, ring
buffer, coupling and QP: the batched episode computes what :func:`~bipedbc.evaluation.episode.run_episode`
computes for it alone (``record=False``), up to the rounding of a batched matrix product
(``tests/test_batch.py`` checks outcomes and trajectories agree).
"""

from __future__ import annotations

import time

import numpy as np

from bipedbc.control.registry import make_controller
from bipedbc.evaluation.balance import BalanceMonitor
from bipedbc.evaluation.episode import episode_summary
from bipedbc.sim.sensing import SensorModel
from bipedbc.sim.simulator import Simulator


class _Env:
    def __init__(self, controller, pushes, duration, seed, sensing, model_dir, stop_after_loss, stop_on,
                 record_jerk=False):
        self.ctl = (make_controller(controller, model_dir=model_dir, seed=seed) if isinstance(controller, str)
                    else controller())
        self.ctl.reset()
        self.pushes, self.duration, self.seed, self.sensing = pushes, duration, seed, sensing
        self.sim = Simulator(pushes, duration)
        self.sensors = SensorModel(sensing, seed=seed)
        self.monitor = BalanceMonitor(initial_feet=self.sim.foot_positions().copy(),
                                      initial_roll=self.sim.foot_roll_angles())
        self.n = self.sim.n_ticks
        self.stop_tick = self.n
        self.k = 0
        self.stop_after_loss, self.stop_on = stop_after_loss, stop_on
        # the three true velocities the jerk cost differentiates (evaluation.jerk), one row per tick
        self.jerk_log = np.zeros((self.n, 4)) if record_jerk else None

    @property
    def running(self) -> bool:
        return self.k < min(self.n, self.stop_tick)

    def measure(self):
        sim = self.sim
        q, qd = sim.joint_state()
        angle, rate = sim.imu_truth()
        return self.sensors.measure(angle, rate, q, qd)

    def advance(self, tau) -> None:
        sim = self.sim
        if self.jerk_log is not None:
            f = sim.true_features()
            self.jerk_log[self.k] = (sim.time, f[2], f[3], f[5])
        sim.step(tau)
        feet, roll, dcm_x, angle, normal = sim.balance_reading()
        self.monitor.update(sim.time, feet, roll, dcm_x, angle, normal)
        self.k += 1
        if self.stop_tick == self.n and self.stop_after_loss is not None:
            if any(self.monitor.first[r] is not None for r in self.stop_on):
                self.stop_tick = self.k + int(round(self.stop_after_loss / sim.dt))

    def summary(self, wall: float) -> dict:
        s = episode_summary(self.ctl, self.sim, self.monitor, self.pushes, self.duration, self.seed,
                            self.sensing, wall)
        if self.jerk_log is not None:
            from bipedbc.evaluation.jerk import jerk_costs

            j = self.jerk_log[:self.k]
            log = {"t": j[:, 0], "true_com_vx": j[:, 1], "true_com_vz": j[:, 2], "true_trunk_rate": j[:, 3]}
            s["jerk"] = jerk_costs(log, self.pushes[0].start if self.pushes else 0.0)
        return s


def run_batch(controller, pushes: list[list], duration: float | list[float], seeds: list[int],
              sensing: str = "realistic", model_dir=None, batch: int = 64, stop_after_loss: float | None = 0.0,
              stop_on: tuple[str, ...] = ("contact_loss", "trunk_tilt"), record_jerk: bool = False) -> list[dict]:
    """Episode summaries for ``pushes[i]`` (a list of pushes per episode) with ``seeds[i]``, run
    ``batch`` at a time. ``controller`` is a name or a zero-argument factory. ``record_jerk`` adds
    ``summary["jerk"]`` (J_L, J_A from the first push's start, evaluation.jerk)."""
    durations = duration if isinstance(duration, list) else [duration] * len(pushes)
    out: list[dict] = []
    for lo in range(0, len(pushes), batch):
        idx = range(lo, min(lo + batch, len(pushes)))
        envs = [_Env(controller, pushes[i], durations[i], seeds[i], sensing, model_dir, stop_after_loss, stop_on,
                     record_jerk) for i in idx]
        t0 = time.perf_counter()
        bc = [e for e in envs if hasattr(e.ctl, "observe")]
        nets = bc[0].ctl.nets if bc else None
        while True:
            live = [e for e in envs if e.running]
            if not live:
                break
            live_bc = [e for e in live if hasattr(e.ctl, "observe")]
            if live_bc:
                windows = np.stack([e.ctl.observe(e.measure()) for e in live_bc])
                xi, w = nets.batch(windows)
                for j, e in enumerate(live_bc):
                    e.advance(e.ctl.act(xi[j], w[j]))
            for e in live:
                if not hasattr(e.ctl, "observe"):
                    e.advance(e.ctl.step(e.measure()))
        wall = (time.perf_counter() - t0) / len(envs)
        out += [e.summary(wall) for e in envs]
    return out
