"""External pushes on the trunk in the frontal plane (equation 1 of the paper).

A push is a lateral force profile F_x(t) applied at a point of the trunk. At the CoM it is a pure
force; anywhere else it is applied as the equivalent force and moment about the CoM,
M_y = r_z F_x (r from the CoM to the point), which is the paper's internal force and moment between
an upper body doing a manipulation task and the lower body.

Spec strings (command line, ``--push``; several add up)::

    square:amp=25,width=0.1,start=1.0                   one square pulse
    square:amp=25,width=0.1,start=1.0,count=5,interval=0.4   a series (interval between pulse starts)
    ramp:peak=12,rise=1.0,hold=2.0,start=1.0            linear rise, hold, then release
    irregular:impulse=2.5,duration=0.3,start=1.0,seed=3 smooth random hand-like push

Units: N, s, N·s. ``point=X:Z`` (trunk frame, m, from the trunk's CoM) is optional on any; without
it the force acts at the whole-body CoM. Negative amplitudes push towards -x.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from bipedbc.core.errors import ConfigError


class PushSpecError(ConfigError):
    """A malformed push spec; the message names the bad field."""


@dataclass(frozen=True)
class Push:
    """One push. ``kind`` is 'square', 'ramp' or 'irregular'; the profile is amplitude x shape."""

    kind: str
    amplitude: float
    """Square: pulse force (N). Ramp: peak force (N). Irregular: peak force (N), derived from the impulse."""
    start: float = 1.0
    width: float = 0.1
    """Square: pulse width (s). Ramp: rise time (s). Irregular: duration (s)."""
    count: int = 1
    interval: float = 0.4
    """Square series: time from one pulse start to the next (s)."""
    hold: float = 2.0
    """Ramp: hold time at the peak (s)."""
    point: tuple[float, float] | None = None
    """Application point (x, z) in the trunk frame (m), or None for the whole-body CoM."""
    seed: int = 0
    lobes: tuple[tuple[float, float, float], ...] = field(default=(), repr=False)
    """Irregular: (centre, half-width, weight) of raised-cosine lobes, as fractions of the duration."""

    def scaled(self, amplitude: float) -> Push:
        """The same push shape with a different amplitude (N)."""
        return replace(self, amplitude=float(amplitude))

    @property
    def end(self) -> float:
        """Time after which the force is zero (s)."""
        if self.kind == "square":
            return self.start + (self.count - 1) * self.interval + self.width
        if self.kind == "ramp":
            return self.start + self.width + self.hold
        return self.start + self.width

    def shape(self, t: np.ndarray | float) -> np.ndarray:
        """Profile with unit amplitude at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        tau = t - self.start
        if self.kind == "square":
            k = np.floor(tau / self.interval) if self.count > 1 else np.zeros_like(tau)
            k = np.clip(k, 0, self.count - 1)
            local = tau - k * self.interval
            return ((tau >= 0) & (local >= 0) & (local < self.width)).astype(float)
        if self.kind == "ramp":
            rise = np.clip(tau / self.width, 0.0, 1.0) if self.width > 0 else (tau >= 0).astype(float)
            return np.where((tau >= 0) & (tau < self.width + self.hold), rise, 0.0)
        u = tau / self.width
        out = np.zeros_like(u)
        for c, hw, w in self.lobes:
            x = (u - c) / hw
            out += w * np.where(np.abs(x) < 1.0, 0.5 * (1.0 + np.cos(np.pi * x)), 0.0)
        return np.where((u >= 0) & (u <= 1), out, 0.0)

    def force(self, t: np.ndarray | float) -> np.ndarray:
        """Lateral force F_x (N) at times ``t`` (s)."""
        return self.amplitude * self.shape(t)

    @property
    def impulse(self) -> float:
        """Time integral of the force (N·s), integrated on a fine grid (:func:`_impulse`)."""
        return _impulse(self, math.copysign(1.0, self.amplitude))


@functools.lru_cache(maxsize=4096)
def _impulse(p: Push, sign: float) -> float:
    """:attr:`Push.impulse`, kept per push: 20001 samples of an irregular profile cost about a millisecond, and an
    impulse search names its push (:func:`format_push`) and scales it (:func:`irregular_push`) many times per
    episode. ``sign`` tells -0 N from 0 N, which compare equal."""
    t = np.linspace(p.start, p.end, 20001)
    return float(np.trapezoid(p.force(t), t))


@functools.lru_cache(maxsize=4096)
def irregular_lobes(seed: int) -> tuple[tuple[float, float, float], ...]:
    """Smooth random hand-like profile: 1-3 overlapping raised-cosine lobes, peak normalised to 1 (a function of
    ``seed`` alone, kept per seed)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 4))
    lobes = []
    for i in range(n):
        c = (i + 0.5 + rng.uniform(-0.25, 0.25)) / n
        hw = min(c, 1 - c, rng.uniform(0.6, 1.0) / n + 0.1)
        lobes.append((float(c), float(max(hw, 0.05)), float(rng.uniform(0.4, 1.0))))
    u = np.linspace(0, 1, 4001)
    probe = Push(kind="irregular", amplitude=1.0, start=0.0, width=1.0, lobes=tuple(lobes))
    peak = float(probe.shape(u).max())
    return tuple((c, hw, w / peak) for c, hw, w in lobes)


_FIELDS = {
    "square": {"amp", "width", "start", "count", "interval", "point"},
    "ramp": {"peak", "rise", "hold", "start", "point"},
    "irregular": {"impulse", "duration", "start", "seed", "point"},
}
_REQUIRED = {"square": {"amp", "width"}, "ramp": {"peak", "rise"}, "irregular": {"impulse", "duration"}}


def _number(spec: str, key: str, value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise PushSpecError(f"push spec {spec!r}: field '{key}' must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise PushSpecError(f"push spec {spec!r}: field '{key}' must be finite, got {value!r}")
    return x


def parse_push(spec: str) -> Push:
    """Parse one spec string (see the module docstring). Raises :class:`PushSpecError`."""
    kind, sep, rest = spec.strip().partition(":")
    if kind not in _FIELDS:
        raise PushSpecError(f"push spec {spec!r}: unknown kind {kind!r} (square, ramp, irregular)")
    if not sep or not rest.strip():
        raise PushSpecError(f"push spec {spec!r}: expected '{kind}:key=value,...'")
    values: dict[str, str] = {}
    for item in rest.split(","):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise PushSpecError(f"push spec {spec!r}: field {item!r} is not key=value")
        if key not in _FIELDS[kind]:
            raise PushSpecError(
                f"push spec {spec!r}: unknown field '{key}' for {kind} (allowed: {', '.join(sorted(_FIELDS[kind]))})"
            )
        if key in values:
            raise PushSpecError(f"push spec {spec!r}: field '{key}' given twice")
        values[key] = value.strip()
    missing = _REQUIRED[kind] - values.keys()
    if missing:
        raise PushSpecError(f"push spec {spec!r}: missing field '{sorted(missing)[0]}'")

    def num(key: str, default: float | None = None, positive: bool = False, nonneg: bool = False) -> float:
        """The field's number; ``default`` for an optional field that is absent (a required one is always there:
        checked above)."""
        if key not in values:
            return default
        x = _number(spec, key, values[key])
        if positive and x <= 0:
            raise PushSpecError(f"push spec {spec!r}: field '{key}' must be > 0, got {values[key]}")
        if nonneg and x < 0:
            raise PushSpecError(f"push spec {spec!r}: field '{key}' must be >= 0, got {values[key]}")
        return x

    point = None
    if "point" in values:
        parts = values["point"].split(":")
        if len(parts) != 2:
            raise PushSpecError(f"push spec {spec!r}: field 'point' must be X:Z in m, got {values['point']!r}")
        point = (_number(spec, "point", parts[0]), _number(spec, "point", parts[1]))
        if max(abs(point[0]), abs(point[1])) > 0.5:
            raise PushSpecError(f"push spec {spec!r}: field 'point' lies outside the trunk (|X|,|Z| <= 0.5 m)")
    start = num("start", 1.0, nonneg=True)
    if kind == "square":
        count_f = num("count", 1.0, positive=True)
        if count_f != int(count_f):
            raise PushSpecError(f"push spec {spec!r}: field 'count' must be a whole number, got {values['count']}")
        width = num("width", positive=True)
        interval = num("interval", 0.4, positive=True)
        if int(count_f) > 1 and interval < width:
            raise PushSpecError(f"push spec {spec!r}: field 'interval' must be >= width for a series")
        return Push("square", num("amp"), start=start, width=width, count=int(count_f),
                    interval=interval, point=point)
    if kind == "ramp":
        rise, hold = num("rise", nonneg=True), num("hold", 2.0, nonneg=True)
        if rise + hold <= 0:
            raise PushSpecError(f"push spec {spec!r}: fields 'rise' and 'hold' are both 0: the ramp never pushes")
        return Push("ramp", num("peak"), start=start, width=rise, hold=hold, point=point)
    seed_f = num("seed", 0.0, nonneg=True)
    if seed_f != int(seed_f):
        raise PushSpecError(f"push spec {spec!r}: field 'seed' must be a whole number, got {values['seed']}")
    duration = num("duration", positive=True)
    lobes = irregular_lobes(int(seed_f))
    unit = Push("irregular", 1.0, start=start, width=duration, seed=int(seed_f), point=point, lobes=lobes)
    return unit.scaled(num("impulse") / unit.impulse)


def irregular_push(impulse: float, duration: float, start: float, seed: int,
                   point: tuple[float, float] | None = None) -> Push:
    """An irregular push with the given impulse (N·s), as :func:`parse_push` builds it."""
    unit = Push("irregular", 1.0, start=start, width=duration, seed=seed, point=point,
                lobes=irregular_lobes(seed))
    return unit.scaled(impulse / unit.impulse)


def format_push(p: Push) -> str:
    """The spec string of a push (inverse of :func:`parse_push`)."""
    pt = "" if p.point is None else f",point={p.point[0]:g}:{p.point[1]:g}"
    if p.kind == "square":
        series = f",count={p.count},interval={p.interval:g}" if p.count > 1 else ""
        return f"square:amp={p.amplitude:g},width={p.width:g},start={p.start:g}{series}{pt}"
    if p.kind == "ramp":
        return f"ramp:peak={p.amplitude:g},rise={p.width:g},hold={p.hold:g},start={p.start:g}{pt}"
    return f"irregular:impulse={p.impulse:.6g},duration={p.width:g},start={p.start:g},seed={p.seed}{pt}"
