"""Run one episode: simulator, sensors, controller and balance monitor in lockstep at 1.8 ms.

Per tick: sample the sensors (the controller gets the sample of ``latency`` ticks ago), compute the
torques, advance the physics one control period, check balance on the new ground truth.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bipedbc import __version__
from bipedbc.control.estimator import FEATURE_NAMES
from bipedbc.control.frc import BalanceController
from bipedbc.control.registry import make_controller
from bipedbc.evaluation.balance import BalanceMonitor
from bipedbc.robot.mjcf import JOINT_NAMES
from bipedbc.sim.pushes import Push, format_push
from bipedbc.sim.sensing import SensorModel
from bipedbc.sim.simulator import Simulator

COLUMNS = (
    ["t", "push_fx"]
    + [f"true_{n}" for n in FEATURE_NAMES]
    + [f"est_{n}" for n in FEATURE_NAMES]
    + ["wrench_fx", "wrench_fz", "wrench_my"]
    + ["grf_cmd_left_x", "grf_cmd_left_z", "grf_cmd_right_x", "grf_cmd_right_z"]
    + ["grf_left_x", "grf_left_z", "grf_right_x", "grf_right_z"]
    + [f"tau_{n}" for n in JOINT_NAMES]
    + ["foot_left_x", "foot_left_z", "foot_right_x", "foot_right_z"]
)
"""Columns of ``timeseries.csv`` (see docs/timeseries.md for units)."""


@dataclass
class Episode:
    summary: dict
    log: dict[str, np.ndarray] = field(default_factory=dict)
    qpos: np.ndarray | None = None
    """(ticks, nq) simulator qpos after each tick, for replay in the viewer or a video."""

    def write(self, out: Path, figure: bool = True) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(self.summary, indent=2) + "\n")
        if self.log:
            names = list(self.log)
            data = np.column_stack([self.log[c] for c in names])
            np.savetxt(out / "timeseries.csv", data, delimiter=",", header=",".join(names), comments="",
                       fmt="%.7g")
            if figure:
                from bipedbc.viz.episode_plot import plot_episode

                plot_episode(self, out / "episode.png")


def run_episode(
    controller: str | BalanceController,
    pushes: list[Push] | tuple[Push, ...] = (),
    duration: float = 4.0,
    seed: int = 0,
    sensing: str = "realistic",
    record: bool = True,
    stop_after_loss: float | None = 0.5,
    stop_on: tuple[str, ...] = ("contact_loss", "dcm_outside_support", "trunk_tilt"),
    model_dir: str | Path | None = None,
    operator: str | None = None,
) -> Episode:
    """Simulate ``duration`` seconds. The episode ends ``stop_after_loss`` s after the first event in
    ``stop_on`` (None: never early). ``record`` keeps the per-tick time series."""
    ctl = (make_controller(controller, model_dir=model_dir, seed=seed, operator=operator)
           if isinstance(controller, str) else controller)
    ctl.reset()
    sim = Simulator(pushes, duration)
    sensors = SensorModel(sensing, seed=seed)
    monitor = BalanceMonitor(initial_feet=sim.foot_positions().copy(), initial_roll=sim.foot_roll_angles())
    n = sim.n_ticks
    rows = np.zeros((n, len(COLUMNS))) if record else None
    qpos = np.zeros((n, sim.model.nq)) if record else None
    extra_names: list[str] = []
    extra = None
    stop_tick = n
    t0 = time.perf_counter()
    k = 0
    while k < min(n, stop_tick):
        t = sim.time
        q, qd = sim.joint_state()
        angle, rate = sim.imu_truth()
        tau = ctl.step(sensors.measure(angle, rate, q, qd))
        if record:
            truth = sim.true_features()
            grf = sim.foot_contact_forces()
            feet = sim.foot_positions()
            rows[k, 0] = t
            rows[k, 2:11] = truth
            rows[k, 11:20] = ctl.last_estimate.features
            rows[k, 20:23] = ctl.last_wrench
            rows[k, 23:27] = ctl.last_grf
            rows[k, 27:31] = grf[:, [0, 2]].ravel()
            rows[k, 37:41] = feet[:, [0, 2]].ravel()
            signals = ctl.log_signals()
            if extra is None:
                extra_names = list(signals)
                extra = np.zeros((n, len(extra_names)))
            extra[k] = [signals[c] for c in extra_names]
        sim.step(tau)
        if record:
            rows[k, 1] = sim.push_force_now
            rows[k, 31:37] = sim.applied_torque
            qpos[k] = sim.data.qpos
        feet, roll, dcm_x, angle, normal = sim.balance_reading()
        monitor.update(sim.time, feet, roll, dcm_x, angle, normal)
        k += 1
        if stop_tick == n and stop_after_loss is not None:
            first = [monitor.first[r] for r in stop_on if monitor.first[r] is not None]
            if first:
                stop_tick = k + int(round(stop_after_loss / sim.dt))
    wall = time.perf_counter() - t0
    summary = episode_summary(ctl, sim, monitor, pushes, duration, seed, sensing, wall)
    log = {c: rows[:k, i] for i, c in enumerate(COLUMNS)} if record else {}
    if record and extra_names:
        log.update({c: extra[:k, i] for i, c in enumerate(extra_names)})
    return Episode(summary, log, qpos[:k] if record else None)


def episode_summary(ctl: BalanceController, sim: Simulator, monitor: BalanceMonitor, pushes, duration: float,
                    seed: int, sensing: str, wall: float) -> dict:
    """``summary.json`` of a finished episode (closes the monitor)."""
    monitor.close(sim.time)
    summary = {
        "controller": ctl.name,
        "pushes": [format_push(p) for p in pushes],
        "duration_s": duration,
        "simulated_s": sim.time,
        "seed": seed,
        "sensing": sensing,
        **monitor.summary(),
        "wall_time_s": wall,
        "real_time_factor": sim.time / wall if wall > 0 else None,
        "bipedbc_version": __version__,
    }
    summary.update(ctl.episode_stats())
    return summary
