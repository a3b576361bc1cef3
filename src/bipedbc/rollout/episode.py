"""Run one episode: simulator, sensors, controller and balance monitor in lockstep at 1.8 ms.

Per tick: sample the sensors (the controller gets the sample of ``latency`` ticks ago), pass it through the
faults of the episode (if any) and the safety guard, compute the torques, advance the physics one control
period, check balance on the new ground truth. An episode whose physics diverges ends there, lost with reason
``sim_unstable``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bipedbc import __version__
from bipedbc.control.base import BalanceController
from bipedbc.control.safety import SafetyGuard
from bipedbc.core.features import FEATURE_NAMES
from bipedbc.robot.mjcf import JOINT_NAMES
from bipedbc.rollout.balance import BalanceMonitor
from bipedbc.rollout.controllers import make_controller
from bipedbc.rollout.jerk import jerk_costs
from bipedbc.sim.faults import FaultInjector, format_fault, parse_faults
from bipedbc.sim.pushes import Push, format_push
from bipedbc.sim.sensing import SensorModel
from bipedbc.sim.simulator import Simulator

STOP_ON = ("contact_loss", "dcm_outside_support", "trunk_tilt")
"""The balance-loss events after which an episode ends early (the monitor's reasons, rollout.balance)..."""
STOP_AFTER_LOSS = 0.5
"""...this many seconds after the first of them (None: never early), serial and batched alike."""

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
            if self.qpos is not None:  # the configuration after each tick: the console's episode viewer draws it
                np.save(out / "qpos.npy", self.qpos.astype(np.float32))
            if figure:
                from bipedbc.viz.episode_plot import plot_episode  # matplotlib: 0.5 s to import, figures only

                plot_episode(self, out / "episode.png")


class EpisodeRun:
    """One episode's machinery: simulator, sensors, balance monitor and the stop rule, for a built
    controller. :func:`run_episode` drives one (and records around it); the batched runner
    (:mod:`bipedbc.rollout.batch`) drives many in lockstep. ``measure()`` then ``advance(tau)`` is
    one tick (:meth:`control` instead of ``measure()`` and the controller's step adds the faults and the safety
    guard); ``record_jerk`` keeps the three true velocities the jerk cost needs."""

    def __init__(self, ctl: BalanceController, pushes, duration: float, seed: int, sensing: str,
                 stop_after_loss: float | None, stop_on: tuple[str, ...], record_jerk: bool = False,
                 mismatch: str | None = None, faults: str | tuple = ()):
        self.ctl = ctl
        ctl.reset()
        self.pushes, self.duration, self.seed, self.sensing = list(pushes), duration, seed, sensing
        self.sim = Simulator(pushes, duration, mismatch=mismatch)
        self.faults = parse_faults(faults) if isinstance(faults, str) else tuple(faults)
        self.injector = FaultInjector(self.faults, self.sim.dt) if self.faults else None
        self.guard = SafetyGuard()
        self.held = np.zeros(6)
        self.missed = 0
        self.sensors = SensorModel(sensing, seed=seed)
        self.monitor = BalanceMonitor(initial_feet=self.sim.foot_positions().copy(),
                                      initial_roll=self.sim.foot_roll_angles())
        self.n = self.sim.n_ticks
        self.stop_tick = self.n
        self.k = 0
        self.stop_after_loss, self.stop_on = stop_after_loss, stop_on
        self.jerk_log = np.zeros((self.n, 4)) if record_jerk else None

    @property
    def running(self) -> bool:
        return self.k < min(self.n, self.stop_tick)

    def measure(self):
        """The sensor sample the controller gets this tick."""
        q, qd = self.sim.joint_state()
        angle, rate = self.sim.imu_reading()
        return self.sensors.measure(angle, rate, q, qd)

    def control(self) -> np.ndarray:
        """This tick's torque command: the sensors' sample through the faults and the guard to the controller,
        its command back through the guard (held while a late or skipped tick keeps the controller away)."""
        m, guard = self.measure(), self.guard
        if self.injector is None:
            return guard.torques(self.ctl.step(guard.measurement(m)))
        k, inj = self.k, self.injector
        m = inj.measurement(k, m)
        tau = guard.torques(self.ctl.step(guard.measurement(m))) if inj.controller_runs(k) else None
        self.missed += tau is None
        self.held = inj.command(k, tau, self.held)
        return self.held

    def advance(self, tau: np.ndarray) -> None:
        """Apply the torques for one control period; check balance; apply the stop rule."""
        sim = self.sim
        if self.jerk_log is not None:
            self.jerk_log[self.k] = (sim.time, *sim.jerk_sample())
        if self.injector is not None:
            self.injector.physical(self.k, sim)
        sim.step(tau)
        if sim.unstable is not None:
            self.k += 1
            self.stop_tick = self.k
            return
        feet, roll, dcm_x, angle, normal = sim.balance_reading()
        self.monitor.update(sim.time, feet, roll, dcm_x, angle, normal)
        self.k += 1
        if self.stop_tick == self.n and self.stop_after_loss is not None:
            if self.monitor.any_of(self.stop_on):
                self.stop_tick = self.k + int(round(self.stop_after_loss / sim.dt))

    def summary(self, wall: float) -> dict:
        self.monitor.close(self.sim.time)
        s = episode_summary(self.ctl.name, self.sim, self.monitor.summary(), self.ctl.episode_stats(), self.pushes,
                            self.duration, self.seed, self.sensing, wall, self.fault_report())
        if self.jerk_log is not None:
            j = self.jerk_log[:self.k]
            log = {"t": j[:, 0], "true_com_vx": j[:, 1], "true_com_vz": j[:, 2], "true_trunk_rate": j[:, 3]}
            s["jerk"] = jerk_costs(log, self.pushes[0].start if self.pushes else 0.0)
        return s

    def fault_report(self) -> dict:
        """``summary["faults"]``: the faults injected and what the robot's software did about them."""
        return fault_report(self.faults, self.guard.stats(), self.missed)


def fault_report(faults, guard_stats: dict, missed: int) -> dict:
    return {"injected": [format_fault(f) for f in faults], **guard_stats, "ticks_missed": int(missed)}


def run_episode(
    controller: str | BalanceController,
    pushes: list[Push] | tuple[Push, ...] = (),
    duration: float = 4.0,
    seed: int = 0,
    sensing: str = "realistic",
    record: bool = True,
    stop_after_loss: float | None = STOP_AFTER_LOSS,
    stop_on: tuple[str, ...] = STOP_ON,
    model_dir: str | Path | None = None,
    operator: str | None = None,
    mismatch: str | None = None,
    faults: str | tuple = (),
) -> Episode:
    """Simulate ``duration`` seconds. The episode ends ``stop_after_loss`` s after the first event in
    ``stop_on`` (None: never early). ``record`` keeps the per-tick time series. ``mismatch`` (a spec, see
    :mod:`bipedbc.sim.mismatch`) makes the simulated robot differ from the controllers' model of it;
    ``faults`` (a spec or parsed faults, :mod:`bipedbc.sim.faults`) inject faults at their times."""
    ctl = (make_controller(controller, model_dir=model_dir, seed=seed, operator=operator)
           if isinstance(controller, str) else controller)
    run = EpisodeRun(ctl, pushes, duration, seed, sensing, stop_after_loss, stop_on, mismatch=mismatch,
                     faults=faults)
    sim, n = run.sim, run.n
    rows = np.zeros((n, len(COLUMNS))) if record else None
    qpos = np.zeros((n, sim.model.nq)) if record else None
    extra_names: list[str] = []
    extra = None
    t0 = time.perf_counter()
    while run.running:
        k, t = run.k, sim.time
        tau = run.control()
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
        run.advance(tau)
        if record:
            rows[k, 1] = sim.push_force_now
            rows[k, 31:37] = sim.applied_torque
            qpos[k] = sim.data.qpos
    wall = time.perf_counter() - t0
    summary = run.summary(wall)
    k = run.k
    log = {c: rows[:k, i] for i, c in enumerate(COLUMNS)} if record else {}
    if record and extra_names:
        log.update({c: extra[:k, i] for i, c in enumerate(extra_names)})
    return Episode(summary, log, qpos[:k] if record else None)


def episode_summary(controller: str, sim: Simulator, balance: dict, stats: dict, pushes, duration: float,
                    seed: int, sensing: str, wall: float, faults: dict) -> dict:
    """``summary.json`` of a finished episode: its balance monitor's summary, the controller's ``stats``, the
    ``faults`` report. A diverged simulation is a loss with reason ``sim_unstable`` (unless balance was lost
    before), ``sim_unstable_time_s`` its time and ``sim_warning`` MuJoCo's words."""
    if sim.unstable is not None:
        balance = dict(balance)
        if not balance["balance_lost"]:
            balance.update(balance_lost=True, loss_reason="sim_unstable", loss_time_s=sim.unstable_time,
                           loss_time=sim.unstable_time)
    summary = {
        "controller": controller,
        "pushes": [format_push(p) for p in pushes],
        "duration_s": duration,
        "simulated_s": sim.time,
        "seed": seed,
        "sensing": sensing,
        "mismatch": sim.mismatch.as_dict(),
        **balance,
        "sim_unstable_time_s": sim.unstable_time,
        "sim_warning": sim.unstable,
        "faults": faults,
        "wall_time_s": wall,
        "real_time_factor": sim.time / wall if wall > 0 else None,
        "bipedbc_version": __version__,
    }
    summary.update(stats)
    return summary
