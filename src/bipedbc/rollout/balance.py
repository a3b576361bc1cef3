"""Balance-loss detection (sections 2.3.1 and 2.4.1 of the paper), from simulator ground truth.

Balance is lost at the first of
- ``contact_loss``: a foot's vertical displacement exceeds ``contact_loss_height`` (5 mm, the
  paper's criterion on the robot);
- ``dcm_outside_support``: the DCM in x (equation 3) leaves the support line between the two feet;
- ``trunk_tilt``: the trunk angle exceeds 20 degrees.
Foot slip (lateral sliding over ``slip_distance``) is reported with its time but is not a loss. Sliding
is the displacement of the ball's centre less what rolling without slipping explains (r times the
change of the ball's rotation about y): a spherical foot rolls as the leg tilts, and that is no slip.
A foot whose normal force falls below ``unloaded_force`` is reported as unloaded, with the start and
duration of each such interval; that alone is no loss either (a point foot can unload and reload).
"""

from __future__ import annotations

import math

import numpy as np

from bipedbc.control import base as control_base
from bipedbc.core.ops import ARRAY, SCALAR, join, joined, rows_of, take
from bipedbc.core.params import ROBOT, THRESHOLDS, BalanceThresholds

LOSS_REASONS = ("contact_loss", "dcm_outside_support", "trunk_tilt")


EVENTS = LOSS_REASONS + ("foot_slip",)
"""The events whose first time the monitor keeps (the columns of ``BalanceMonitors.first``)."""


class BalanceMonitors:
    """The balance monitors of B robots in lockstep: one :meth:`update` per tick with (B, ...) arrays, the
    first time of each event per robot (NaN: not yet). :class:`BalanceMonitor` is one of them."""

    def __init__(self, initial_feet: np.ndarray, initial_roll: np.ndarray, foot_radius: float = ROBOT.foot_radius,
                 thresholds: BalanceThresholds = THRESHOLDS):
        f = np.asarray(initial_feet, dtype=float)  # (B, 2, 3)
        self.f0 = f[:, :, [0, 2]].reshape(len(f), 4)  # left x, left z, right x, right z
        self.r0 = np.asarray(initial_roll, dtype=float).reshape(len(f), 2)
        self.radius, self.th = foot_radius, thresholds
        n = len(f)
        self.first = np.full((n, len(EVENTS)), np.nan)
        self.max_lift, self.max_slip, self.max_angle = np.zeros(n), np.zeros(n), np.zeros(n)
        self.unloaded: list[list[dict]] = [[] for _ in range(n)]
        self.since = np.full((n, 2), np.nan)

    def keep(self, idx: np.ndarray) -> None:
        self.unloaded = rows_of(self.unloaded, idx)
        take(self, idx, ("f0", "r0", "first", "max_lift", "max_slip", "max_angle", "since"))

    def join(self, other: BalanceMonitors, idx: np.ndarray) -> None:
        """Append copies of robots ``idx`` of ``other``."""
        self.unloaded = joined(self.unloaded, other.unloaded, idx)
        join(self, other, idx, ("f0", "r0", "first", "max_lift", "max_slip", "max_angle", "since"))

    def update(self, t: float | np.ndarray, feet: np.ndarray, roll: np.ndarray, dcm_x: np.ndarray, angle: np.ndarray,
               normal_force: np.ndarray) -> None:
        """One tick: ``feet`` (B, 4) = (left x, left z, right x, right z) of the foot centres (m), ``roll`` (B, 2)
        the feet's rotation about y (rad), ``dcm_x`` (B,) (m), ``angle`` (B,) the trunk angle (rad),
        ``normal_force`` (B, 2) (N). At most ``ROW_BY_ROW_MAX`` robots (:mod:`bipedbc.control.base`) go robot by
        robot (:meth:`update_row`)."""
        if len(feet) <= control_base.ROW_BY_ROW_MAX:
            for i, args in enumerate(zip(feet.tolist(), roll.tolist(), np.asarray(dcm_x).tolist(),
                                         np.asarray(angle).tolist(), normal_force.tolist(), strict=True)):
                self.update_row(i, float(t[i]) if np.ndim(t) else t, *args)
            return
        th, f0, r0 = self.th, self.f0, self.r0
        lift, slip, tilt, events = _criteria(ARRAY, th, self.radius, tuple(f0.T), tuple(r0.T), tuple(feet.T),
                                             tuple(roll.T), dcm_x, angle)
        np.maximum(self.max_lift, lift, out=self.max_lift)
        np.maximum(self.max_slip, slip, out=self.max_slip)
        np.maximum(self.max_angle, tilt, out=self.max_angle)
        hit = np.stack(events, axis=1)
        first = self.first
        rows_t = np.ndim(t) > 0  # one time per robot (robots of a batch at ticks of their own)
        new = hit & np.isnan(first)
        first[new] = np.broadcast_to(t[:, None], first.shape)[new] if rows_t else t
        low = normal_force < th.unloaded_force
        open_ = ~np.isnan(self.since)
        start = low & ~open_
        self.since[start] = np.broadcast_to(t[:, None], start.shape)[start] if rows_t else t
        for i, side in zip(*np.nonzero(~low & open_), strict=True):
            self._close(i, side, float(t[i]) if rows_t else t)

    def update_row(self, i: int, t: float, feet, roll, dcm_x: float, angle: float, normal_force) -> None:
        """:meth:`update` of robot ``i`` alone, on plain numbers: the same criteria (:func:`_criteria`) and the same
        bookkeeping, a few microseconds where NumPy's arrays of a handful of robots cost tens."""
        th = self.th
        lift, slip, tilt, events = _criteria(SCALAR, th, self.radius, self.f0[i].tolist(), self.r0[i].tolist(),
                                             feet, roll, dcm_x, angle)
        for arr, v in ((self.max_lift, lift), (self.max_slip, slip), (self.max_angle, tilt)):
            if v > arr[i]:  # np.maximum of two non-negative numbers
                arr[i] = v
        first = self.first[i]
        for c, hit in enumerate(events):
            if hit and first[c] != first[c]:  # not yet (NaN)
                first[c] = t
        since = self.since[i]
        for side in range(2):
            low, open_ = normal_force[side] < th.unloaded_force, since[side] == since[side]
            if low and not open_:
                since[side] = t
            elif open_ and not low:
                self._close(i, side, t)

    def _close(self, i: int, side: int, t: float) -> None:
        since = float(self.since[i, side])
        self.unloaded[i].append({"foot": ("left", "right")[side], "start_s": since, "duration_s": t - since})
        self.since[i, side] = np.nan

    def close(self, t: float, i: int) -> None:
        """Close robot ``i``'s open unloaded intervals at the end of its episode."""
        for side in range(2):
            if not np.isnan(self.since[i, side]):
                self._close(i, side, t)

    def events(self, i: int) -> dict[str, float | None]:
        return {e: (None if np.isnan(v) else float(v)) for e, v in zip(EVENTS, self.first[i], strict=True)}

    def summary(self, i: int) -> dict:
        """The balance part of robot ``i``'s ``summary.json``. Times carry their unit, ``_s``, like every other
        key; the unit-less names (``loss_time``, ``slip_time``, ``<event>_time``) are kept as aliases for
        existing readers."""
        first = self.events(i)
        reason, t = loss_of(first)
        times = {"loss_time": t, "slip_time": first["foot_slip"],
                 **{f"{e}_time": first[e] for e in LOSS_REASONS}}
        return {
            "balance_lost": reason is not None,
            "loss_reason": reason,
            "foot_slip": first["foot_slip"] is not None,
            **{f"{k}_s": v for k, v in times.items()},
            **times,
            "max_trunk_angle_deg": float(np.degrees(self.max_angle[i])),
            "max_foot_lift_m": float(self.max_lift[i]),
            "max_foot_slip_m": float(self.max_slip[i]),
            "unloaded_intervals": self.unloaded[i],
        }


def _criteria(ops, th: BalanceThresholds, radius: float, f0, r0, feet, roll, dcm_x, angle) -> tuple:
    """This tick's foot lift, foot slip (beyond what rolling explains) and trunk tilt, and the four events of
    EVENTS, from one robot's numbers or from (B,) columns (``ops``: :mod:`bipedbc.core.ops`; the same expressions
    either way). ``f0`` and ``feet`` are (left x, left z, right x, right z), ``r0`` and ``roll`` (left, right)."""
    lx, lz, rx, rz = feet
    lift = ops.maximum(abs(lz - f0[1]), abs(rz - f0[3]))
    slip = ops.maximum(abs(lx - f0[0] - radius * (roll[0] - r0[0])), abs(rx - f0[2] - radius * (roll[1] - r0[1])))
    tilt = abs(angle)
    inside = (ops.minimum(lx, rx) <= dcm_x) & (dcm_x <= ops.maximum(lx, rx))
    return lift, slip, tilt, (lift > th.contact_loss_height, ops.logical_not(inside), tilt > th.trunk_tilt,
                              slip > th.slip_distance)


def loss_of(first: dict[str, float | None]) -> tuple[str | None, float | None]:
    """(reason, time) of the first balance-loss criterion met, or (None, None)."""
    times = [(first[r], r) for r in LOSS_REASONS if first[r] is not None]
    if not times:
        return None, None
    t, r = min(times)
    return r, t


class BalanceMonitor:
    """One robot's balance monitor (a :class:`BalanceMonitors` of one), updated with plain numbers."""

    def __init__(self, initial_feet, initial_roll, foot_radius: float = ROBOT.foot_radius,
                 thresholds: BalanceThresholds = THRESHOLDS):
        self.all = BalanceMonitors(np.asarray(initial_feet, dtype=float)[None], np.asarray(initial_roll)[None],
                                   foot_radius, thresholds)

    def update(self, t: float | np.ndarray, feet, roll, dcm_x: float, angle: float, normal_force) -> None:
        self.all.update_row(0, t, [float(v) for v in feet], [float(v) for v in roll], float(dcm_x), float(angle),
                            [float(v) for v in normal_force])

    def close(self, t: float) -> None:
        self.all.close(t, 0)

    @property
    def first(self) -> dict[str, float | None]:
        return self.all.events(0)

    def any_of(self, events: tuple[str, ...]) -> bool:
        """Whether any of ``events`` has happened (what a stop rule asks every tick, without building
        :attr:`first`)."""
        first = self.all.first[0]
        return any(not math.isnan(first[EVENTS.index(e)]) for e in events)

    @property
    def max_lift(self) -> float:
        return float(self.all.max_lift[0])

    @property
    def max_slip(self) -> float:
        return float(self.all.max_slip[0])

    @property
    def max_angle(self) -> float:
        return float(self.all.max_angle[0])

    @property
    def unloaded(self) -> list[dict]:
        return self.all.unloaded[0]

    @property
    def loss(self) -> tuple[str | None, float | None]:
        return loss_of(self.first)

    def summary(self) -> dict:
        return self.all.summary(0)
