"""The robot computer's last line of defence around any controller: measurements it cannot use never reach
the controller, and torques the motors cannot take never leave it.

- A non-finite reading (a NaN from a driver, a dropped packet) is replaced by the last usable value of that
  signal (``measurement_holds`` counts the ticks).
- An encoder reading that jumped by more than :data:`ENCODER_JUMP` since the last accepted one is a glitch, not
  motion (the motor's no-load speed covers 0.07 rad per tick): the last accepted value is held, at most
  :data:`MAX_JUMP_HOLDS` ticks in a row, after which the new value is taken as real
  (``encoder_jumps_rejected``).
- A non-finite torque command (from a controller that met something it could not handle) is replaced by the
  last finite command (``torque_holds``), and every command is clipped to the motors' peak torque.

On clean readings and finite commands within the peak it changes nothing, so nominal episodes are exactly
what they were without it. One robot (floats and (6,) arrays) or a batch of B robots ((B,) and (B, 6) arrays).
"""

from __future__ import annotations

import math

import numpy as np

from bipedbc.core.params import ROBOT
from bipedbc.core.types import Measurement
from bipedbc.robot.mjcf import nominal_stance

ENCODER_JUMP = 0.2
"""The largest change of an encoder reading in one tick that the guard believes (rad)."""
MAX_JUMP_HOLDS = 3
"""Ticks in a row an encoder's jump is rejected before the new reading is taken as real."""
COUNTERS = ("measurement_holds", "encoder_jumps_rejected", "torque_holds")


class SafetyGuard:
    """Sanitise the measurements a controller gets and the torques it commands (see the module)."""

    def __init__(self, batch: int | None = None):
        self.batch = batch
        rows = 1 if batch is None else batch
        self.last = np.zeros((rows, 14))  # imu angle, gyro, q (6), qd (6): the last usable values
        self.last[:, 2:8] = nominal_stance(ROBOT).joints
        self.started = False
        self.jump_run = np.zeros((rows, 6), dtype=int)
        self.last_tau = np.zeros((rows, 6))
        self.peak = ROBOT.actuator.peak_torque
        self.counts = {c: np.zeros(rows, dtype=int) for c in COUNTERS}
        self._fast: list[float] | None = None  # one robot: the last accepted joint angles, as floats
        self._fresh: Measurement | None = None  # ...and the measurement the float path last passed
        self._fast_tau = None  # ...and the command the float path last passed

    def keep(self, idx: np.ndarray) -> None:
        """Batch only: keep the robots ``idx``."""
        self.last, self.jump_run, self.last_tau = self.last[idx], self.jump_run[idx], self.last_tau[idx]
        self.counts = {c: v[idx] for c, v in self.counts.items()}
        self.batch = len(idx)

    def join(self, other: SafetyGuard, idx: np.ndarray) -> None:
        """Batch only: append copies of robots ``idx`` of ``other`` (a guard that has seen its first tick too)."""
        if not (self.started and other.started):
            raise ValueError("cannot join safety guards before their first tick")
        self.last, self.jump_run, self.last_tau = (np.concatenate([a, b[idx]]) for a, b in (
            (self.last, other.last), (self.jump_run, other.jump_run), (self.last_tau, other.last_tau)))
        self.counts = {c: np.concatenate([v, other.counts[c][idx]]) for c, v in self.counts.items()}
        self.batch += len(idx)

    def stats(self, i: int | None = None) -> dict[str, int]:
        """The counters of robot ``i`` (or of the one robot)."""
        return {c: int(v[0 if i is None else i]) for c, v in self.counts.items()}

    def measurement(self, m: Measurement) -> Measurement:
        one = self.batch is None
        if one:
            # the common case in floats (a few microseconds; the array path below costs ten times more): every
            # reading finite (their sum is) and no encoder further than ENCODER_JUMP from its last value
            q = m.q.tolist()
            if self.started and self._fast is not None and math.isfinite(m.imu_angle + m.gyro + sum(q)
                                                                          + sum(m.qd.tolist())):
                last = self._fast
                if all(-ENCODER_JUMP <= a - b <= ENCODER_JUMP for a, b in zip(q, last, strict=True)):
                    self._fast = q
                    self._fresh = m
                    return m
            self._sync()
            x = np.concatenate(((m.imu_angle, m.gyro), m.q, m.qd))[None]
        else:
            x = np.column_stack((m.imu_angle, m.gyro, m.q, m.qd))
        changed = False
        if self.started:
            jump = np.abs(x[:, 2:8] - self.last[:, 2:8]) > ENCODER_JUMP  # False for NaN: handled below
            if jump.any():
                hold = jump & (self.jump_run < MAX_JUMP_HOLDS)
                self.counts["encoder_jumps_rejected"] += hold.any(axis=1)
                x[:, 2:8] = np.where(hold, self.last[:, 2:8], x[:, 2:8])
                changed = bool(hold.any())
            if jump.any() or self.jump_run.any():
                self.jump_run = np.where(jump, self.jump_run + 1, 0)
        self.started = True
        bad = ~np.isfinite(x)
        if bad.any():
            self.counts["measurement_holds"] += bad.any(axis=1)
            x = np.where(bad, self.last, x)
            changed = True
        self.last = x
        if one:
            self._fast = x[0, 2:8].tolist() if not self.jump_run.any() else None
            self._fresh = None
        if not changed:
            return m
        if one:
            return Measurement(float(x[0, 0]), float(x[0, 1]), x[0, 2:8].copy(), x[0, 8:14].copy())
        return Measurement(x[:, 0], x[:, 1], x[:, 2:8], x[:, 8:14])

    def _sync(self) -> None:
        """Bring the arrays up to the last measurement the float path passed (one robot)."""
        m = self._fresh
        if m is not None:
            self.last = np.concatenate(((m.imu_angle, m.gyro), m.q, m.qd))[None]
            self._fresh = None

    def torques(self, tau: np.ndarray) -> np.ndarray:
        if self.batch is None:
            tl = tau.tolist() if isinstance(tau, np.ndarray) else list(tau)
            if math.isfinite(sum(tl)) and max(tl) <= self.peak and min(tl) >= -self.peak:
                self._fast_tau = tau
                return tau
            if self._fast_tau is not None:
                self.last_tau = np.asarray(self._fast_tau, dtype=float)[None].copy()
                self._fast_tau = None
        t = np.asarray(tau, dtype=float)
        rows = t[None] if self.batch is None else t
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():
            self.counts["torque_holds"] += ~finite
            rows = np.where(finite[:, None], rows, self.last_tau)
        rows = np.clip(rows, -self.peak, self.peak)
        self.last_tau = rows.copy()
        return rows[0] if self.batch is None else rows
