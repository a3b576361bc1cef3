"""Faults: what goes wrong on a real robot for a moment, injected into an episode at a given time.

A fault spec (``--fault``) is a comma-separated list of ``KIND[:ARG]@TIME`` (TIME in seconds from the start)::

    nan@1.2,freeze:20@1.5,motor_half:left_knee@2.0

=================  ==========================================================================================
kind               what happens at TIME
=================  ==========================================================================================
``freeze:TICKS``   every sensor repeats the reading of TIME for TICKS ticks (a stalled sensor bus)
``spike:JOINT``    that joint's encoder reads :data:`ENCODER_SPIKE` rad too much for one tick
``imu_bias:RAD``   the IMU's tilt reads RAD more from TIME on (a bias step of its orientation filter)
``motor_half:JOINT`` that motor delivers half the commanded torque from TIME on
``nan[:SIGNAL]``   one measurement is NaN for one tick: ``imu`` (default), ``gyro`` or a joint's encoder
``late:TICKS``     the controller's tick overruns by TICKS ticks: the motors hold the previous command
                   meanwhile, then the late command acts; the controller misses the samples in between
``skip[:TICKS]``   TICKS ticks (default 1) never arrive: the motors hold the previous command, the
                   controller misses those samples
``low_friction:FOOT`` that foot (``left`` or ``right``) stands on a patch of friction
                   :data:`LOW_FRICTION` from TIME on
=================  ==========================================================================================

Sensor and timing faults act between the sensors and the controller (:class:`FaultInjector`, applied by
the episode runner); motor and ground faults act in the simulator. A spec is immutable and has one
canonical form (:func:`format_fault`), which is how it is recorded in episode summaries under ``faults``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.core.types import Measurement
from bipedbc.robot.mjcf import JOINT_NAMES

ENCODER_SPIKE = 0.5
"""What a ``spike`` adds to one encoder's reading for one tick (rad): a glitch on the encoder line, far more
than the joint can move in a tick (its motor's no-load speed covers 0.07 rad)."""
LOW_FRICTION = 0.15
"""Friction coefficient of a ``low_friction`` patch (a wet or polished floor; the nominal foot has 0.8)."""
NAN_SIGNALS = ("imu", "gyro") + JOINT_NAMES
FEET = ("left", "right")


class FaultError(ConfigError):
    """A malformed fault spec: unknown kind, a missing or bad argument, or a bad time."""


@dataclass(frozen=True)
class Kind:
    """One kind of fault: its argument (None: takes none), the argument's default and what it is."""

    arg: str | None
    default: str | None = None
    choices: tuple[str, ...] = ()


KINDS: dict[str, Kind] = {
    "freeze": Kind("ticks"),
    "spike": Kind("joint", choices=JOINT_NAMES),
    "imu_bias": Kind("rad"),
    "motor_half": Kind("joint", choices=JOINT_NAMES),
    "nan": Kind("signal", "imu", NAN_SIGNALS),
    "late": Kind("ticks"),
    "skip": Kind("ticks", "1"),
    "low_friction": Kind("foot", choices=FEET),
}
"""The fault kinds and their argument."""

MAX_TICKS = 5000
"""The longest freeze, overrun or skip a spec may ask for (9 s of ticks)."""


@dataclass(frozen=True)
class Fault:
    kind: str
    arg: str | float | int | None
    time: float


def format_fault(f: Fault) -> str:
    """The canonical spec of one fault (``kind[:arg]@time``)."""
    arg = "" if f.arg is None else f":{f.arg:.10g}" if isinstance(f.arg, float) else f":{f.arg}"
    return f"{f.kind}{arg}@{f.time:.10g}"


def parse_faults(spec: str | None) -> tuple[Fault, ...]:
    """``KIND[:ARG]@TIME,...`` -> faults in time order ('' or None: none). Raises :class:`FaultError` naming the
    bad item."""
    if spec is None or not spec.strip():
        return ()
    return tuple(sorted((_parse_one(spec, item.strip()) for item in spec.split(",")), key=lambda f: f.time))


def _parse_one(spec: str, item: str) -> Fault:
    head, at, when = item.partition("@")
    kind, colon, arg = head.strip().partition(":")
    kind, arg = kind.strip(), arg.strip()
    where = f"fault {item!r}" if item == spec.strip() else f"fault {spec!r}: {item!r}"
    if not at or not kind:
        raise FaultError(f"{where} is not KIND[:ARG]@TIME")
    if kind not in KINDS:
        raise FaultError(f"{where}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    try:
        t = float(when)
    except ValueError:
        raise FaultError(f"{where}: the time must be a number of seconds, got {when.strip()!r}") from None
    if not (math.isfinite(t) and t >= 0.0):
        raise FaultError(f"{where}: the time must be finite and >= 0 s, got {when.strip()!r}")
    k = KINDS[kind]
    if k.arg is None and colon:
        raise FaultError(f"{where}: {kind} takes no argument")
    if not arg:
        if k.default is None:
            raise FaultError(f"{where}: {kind} needs its {k.arg} ({kind}:{k.arg.upper()}@TIME)")
        arg = k.default
    if k.choices:
        if arg not in k.choices:
            raise FaultError(f"{where}: {k.arg} must be one of {', '.join(k.choices)}, got {arg!r}")
        return Fault(kind, arg, t)
    if k.arg == "ticks":
        if not arg.isdigit() or not 1 <= int(arg) <= MAX_TICKS:
            raise FaultError(f"{where}: ticks must be a whole number in 1..{MAX_TICKS}, got {arg!r}")
        return Fault(kind, int(arg), t)
    try:
        x = float(arg)
    except ValueError:
        raise FaultError(f"{where}: {k.arg} must be a number, got {arg!r}") from None
    if not (math.isfinite(x) and abs(x) <= 1.0):
        raise FaultError(f"{where}: {k.arg} must be finite and within [-1, 1], got {arg!r}")
    return Fault(kind, x, t)


class FaultInjector:
    """The sensor and timing faults of one episode, tick by tick, between the sensors and the controller
    (the motor and ground faults are the simulator's: :meth:`physical`)."""

    def __init__(self, faults: tuple[Fault, ...], dt: float):
        self.faults = faults
        self.tick_of = [int(round(f.time / dt)) for f in faults]
        self._frozen: Measurement | None = None
        self._freeze_until = -1
        self.bias = 0.0
        self._busy_until = -1
        self._pending: tuple[int, np.ndarray] | None = None

    def measurement(self, k: int, m: Measurement) -> Measurement:
        """The measurement the controller receives at tick ``k`` instead of the sensors' ``m``."""
        for f, t in zip(self.faults, self.tick_of, strict=True):
            if f.kind == "freeze" and t == k:
                self._frozen, self._freeze_until = m, k + f.arg
            elif f.kind == "imu_bias" and t == k:
                self.bias += f.arg
        if k < self._freeze_until and self._frozen is not None:
            m = self._frozen
        if self.bias:
            m = replace(m, imu_angle=m.imu_angle + self.bias)
        for f, t in zip(self.faults, self.tick_of, strict=True):
            if t != k:
                continue
            if f.kind == "spike":
                q = np.array(m.q, dtype=float)
                q[JOINT_NAMES.index(f.arg)] += ENCODER_SPIKE
                m = replace(m, q=q)
            elif f.kind == "nan":
                if f.arg == "imu":
                    m = replace(m, imu_angle=float("nan"))
                elif f.arg == "gyro":
                    m = replace(m, gyro=float("nan"))
                else:
                    q = np.array(m.q, dtype=float)
                    q[JOINT_NAMES.index(f.arg)] = np.nan
                    m = replace(m, q=q)
        return m

    def controller_runs(self, k: int) -> bool:
        """Whether the controller gets tick ``k``'s sample (False while a late tick overruns, or a tick is
        skipped)."""
        for f, t in zip(self.faults, self.tick_of, strict=True):
            if t == k and f.kind == "skip":
                self._busy_until = max(self._busy_until, k + f.arg)
        return k >= self._busy_until

    def command(self, k: int, tau, held):
        """The command the motors get at tick ``k``: the controller's ``tau`` of this tick (None: it did not
        run), or ``held``, the previous one, while a late command is pending."""
        for f, t in zip(self.faults, self.tick_of, strict=True):
            if t == k and f.kind == "late" and tau is not None:
                self._pending, self._busy_until = (k + f.arg, tau), k + f.arg + 1
                return held
        if self._pending is not None and self._pending[0] == k:
            tau, self._pending = self._pending[1], None
            return tau
        return held if tau is None else tau

    def physical(self, k: int, sim) -> None:
        """Start the motor and ground faults due at tick ``k`` in ``sim``."""
        for f, t in zip(self.faults, self.tick_of, strict=True):
            if t != k:
                continue
            if f.kind == "motor_half":
                sim.weaken_motor(JOINT_NAMES.index(f.arg), 0.5)
            elif f.kind == "low_friction":
                sim.set_foot_friction(FEET.index(f.arg), LOW_FRICTION)
