"""One teleoperated episode with a real person as the operator, advanced one 1.8 ms tick at a time.

The robot side is exactly the collection's (:class:`~bipedbc.control.teleop.TeleopController`'s equation 4
through the same episode machinery, the same sensing and balance monitor); only the operator differs
(:mod:`bipedbc.teleop.device`). Every tick is recorded with the columns a demonstration keeps
(:data:`bipedbc.data.collect.LOG`), the robot's configuration for the viewer, and the operator body's state.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bipedbc.control.coupling import named_coupling
from bipedbc.core.features import FEATURE_NAMES
from bipedbc.core.params import HUMAN
from bipedbc.data.collect import LOG, demonstration
from bipedbc.rollout.episode import STOP_AFTER_LOSS, STOP_ON, EpisodeRun
from bipedbc.sim.pushes import Push
from bipedbc.teleop.bfi import TeleopController
from bipedbc.teleop.device import com_from_cop
from bipedbc.viz.outline import Outline

SETTLE = 2.0
"""Seconds of standing after the last push before the episode ends by itself (``--settle``)."""
COUNTDOWN = 1.5
"""``next push`` starts the coming push this many seconds from now (the operator sees the countdown)."""
BODY = ("human_com_x", "human_com_z", "human_angle", "human_cop_x")
"""The operator body's signals recorded with a console episode (m, m, rad, m)."""
_EST = tuple(f"est_{n}" for n in FEATURE_NAMES)
_SIGNALS = tuple(c for c in LOG if c not in ("t", "push_fx") and not c.startswith(("est_", "wrench_")))
"""The demonstration columns the teleoperated controller logs as signals (the rest: time, push, estimate, wrench)."""


class LiveEpisode:
    """A teleoperated episode for an operator (a :class:`~bipedbc.teleop.device.DeviceOperator`): ``tick()``
    advances it, ``frame()`` tells what to draw, ``finish(...)`` turns it into a demonstration. With ``plate``, each
    tick also records the board's reading (CoP m, load N), and the finished episode the person's CoM estimated
    from it (:func:`~bipedbc.teleop.device.com_from_cop`)."""

    def __init__(self, index: int, seed: int, pushes: list[Push], operator, sensing: str = "realistic",
                 plate: bool = False, settle: float = SETTLE, coupling: str = "default"):
        self.index, self.seed = index, seed
        self.operator = operator
        self.ctl = TeleopController(operator, named_coupling(coupling))
        self.settle = settle
        duration = (max(p.end for p in pushes) if pushes else 0.0) + settle
        self.run = EpisodeRun(self.ctl, pushes, duration, seed, sensing, STOP_AFTER_LOSS, STOP_ON)
        self.sim = self.run.sim
        self.outline = Outline(self.sim.model)
        n = self.sim.n_ticks
        self.rows = {c: np.zeros(n) for c in (*LOG, *BODY)}
        self.qpos = np.zeros((n, self.sim.model.nq))
        self.plate = np.zeros((n, 2)) if plate else None
        self.stopped = False

    @property
    def pushes(self) -> list[Push]:
        return self.run.pushes

    @property
    def running(self) -> bool:
        return self.run.running and not self.stopped

    def tick(self, plate: tuple[float, float] | None = None) -> None:
        """One control period: sensors, the controller with the operator in the loop, physics, balance."""
        run, ctl, sim = self.run, self.ctl, self.sim
        k, t = run.k, sim.time
        if self.plate is not None and plate is not None:
            self.plate[k] = plate
        tau = run.control()
        rows = self.rows
        rows["t"][k] = t
        est = ctl.last_estimate.features
        for i, name in enumerate(_EST):
            rows[name][k] = est[i]
        w = ctl.last_wrench
        rows["wrench_fx"][k], rows["wrench_fz"][k], rows["wrench_my"][k] = w[0], w[1], w[2]
        signals = ctl.log_signals()
        for name in _SIGNALS:
            rows[name][k] = signals[name]
        for name in BODY:
            rows[name][k] = signals[name]
        run.advance(tau)
        rows["push_fx"][k] = sim.push_force_now
        self.qpos[k] = sim.data.qpos

    def next_push(self, countdown: float = COUNTDOWN) -> bool:
        """Bring the coming push (the first not yet started) forward to ``countdown`` s from now, and the ones after
        it by as much; False if no push is left or the coming one starts sooner anyway."""
        now = self.sim.time
        coming = [i for i, p in enumerate(self.pushes) if p.start > now]
        if not coming:
            return False
        shift = self.pushes[coming[0]].start - (now + countdown)
        if shift <= 0:
            return False
        pushes = [replace(p, start=round(p.start - shift, 6)) if i in coming else p for i, p in enumerate(self.pushes)]
        self.run.pushes = pushes
        old_n = self.run.n
        self.sim.set_pushes(pushes, max(p.end for p in pushes) + self.settle)
        self.run.n = self.sim.n_ticks
        if self.run.stop_tick >= old_n:  # no loss yet: the episode now ends with its new schedule
            self.run.stop_tick = self.run.n
        return True

    def state(self) -> str:
        """``lost`` after a balance loss, ``foot lifted`` while a foot is off the ground, else ``standing``."""
        if self.run.monitor.loss[0] is not None or self.sim.unstable is not None:
            return "lost"
        return "foot lifted" if min(self.sim.normal_forces()) < 1.0 else "standing"

    def frame(self) -> dict:
        """What the page draws now: the robot, the push (acting or coming), the BFI feedback, both supports."""
        sim, ctl = self.sim, self.ctl
        now = sim.time
        robot = self.outline.of(sim.data)
        feet = sim.foot_positions()
        robot["feet"] = np.round(feet[:, [0, 2]], 4).tolist()
        robot["dcm_x"] = round(float(sim.true_features()[6]), 4)
        nl, nr = sim.normal_forces()  # the centre of pressure between the point feet, weighted by their loads
        robot["cop_x"] = round(float((nl * feet[0, 0] + nr * feet[1, 0]) / (nl + nr)), 4) if nl + nr > 1e-6 else None
        coming = [p for p in self.pushes if p.start > now]
        acting = [p for p in self.pushes if p.start <= now < p.end]
        point = acting[0].point if acting else None
        push = {"force": round(float(sim.push_force_now), 3), "acting": bool(acting),
                "point": None if point is None else list(point),
                "next_in_s": round(coming[0].start - now, 3) if coming else None,
                "next_amplitude": coming[0].amplitude if coming else None, "left": len(coming)}
        s = {**self.operator.reset_signals, **ctl.log_signals()}  # before the first tick: the operator at rest
        op = {"com": [round(float(s["human_com_x"]), 4), round(float(s["human_com_z"]), 4)],
              "angle": round(float(s["human_angle"]), 4), "cop": round(float(s["human_cop_x"]), 4),
              "dcm_x": round(float(s["xi_H_x"]), 4), "half_feet": round(float(self.operator.half), 4)}
        f_fb = float(s["bfi_force_x"])
        feedback = {"force": round(f_fb, 3), "moment": round(float(s["bfi_moment_y"]), 3),
                    "fraction": round(min(1.0, abs(f_fb) / self.operator.capacity), 4)}
        return {"t": round(now, 4), "duration": round(sim.n_ticks * sim.dt, 3), "robot": robot, "push": push,
                "operator": op, "feedback": feedback, "state": self.state(), "episode": self.index}

    def finish(self, attrs: dict) -> tuple[int, dict, dict]:
        """The demonstration (index, arrays, attributes) the collection would write, plus the robot's configuration
        (``qpos``) and the operator body (``operator_body``); ``attrs`` (the origin) added."""
        run = self.run
        k = run.k
        summary = run.summary(0.0)
        summary["log"] = {c: v[:k] for c, v in self.rows.items()}
        kept_pushes = [p for p in self.pushes if p.start < self.sim.time]
        aborted = bool(attrs.get("aborted"))
        # an aborted episode keeps every sample (it never trains by default); a finished one what collection keeps
        kept = {**summary, "balance_lost": False} if aborted else summary
        index, arrays, base = demonstration(self.index, self.seed, kept_pushes, kept, None, 0.0)
        base.update(balance_lost=bool(summary["balance_lost"]), executor="console")
        n = base["num_samples"]
        arrays["qpos"] = self.qpos[:n]
        arrays["operator_body"] = np.column_stack([self.rows[c][:n] for c in BODY])
        if self.plate is not None and n:
            cop = self.plate[:n, 0]
            com = com_from_cop(cop, self.sim.dt, HUMAN.com_height)
            arrays["plate"] = np.column_stack([cop, self.plate[:n, 1], com])
        return index, arrays, {**base, **attrs}

