"""Push schedules of demonstration episodes (section 2.3.1 of the paper).

Each episode is a sequence of pushes with random amplitudes and directions, each applied after the
robot has recovered from the previous one (a fixed recovery gap after the previous push ends).
Amplitudes are drawn as a fraction of each push shape's reference limit (:data:`AMPLITUDE_RANGES`),
so that every kind of push spans easy to (nearly) impossible, and some demonstrations end in a loss
(then only the part before that push is kept). The pushes of an episode come in order of rising
difficulty, so that a loss costs only the hardest push.

- ``paper``: the paper's protocol in the simulator, square waves of a fixed 180 ms width at the CoM.
- ``mixed`` (default): square pulses 50-600 ms, series of 2-4 pulses, ramp-and-hold forces (rise
  0.3-2.5 s, hold 0.5-2 s) at the CoM, and irregular hand-like pushes at random trunk points, so that
  the demonstrations cover what the evaluation asks.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.core.params import ROBOT
from bipedbc.sim.limit import reference_limit
from bipedbc.sim.pushes import Push, irregular_push

PUSH_SETS = ("paper", "mixed")
FIRST_PUSH = 1.0
"""Time of the first push (s): the robot stands still before it."""
RECOVERY_GAP = 2.0
"""Time from the end of one push to the start of the next (s)."""
PUSHES_PER_EPISODE = 4
AMPLITUDE_RANGES = {"square": (0.2, 1.0), "series": (0.2, 1.0), "irregular": (0.1, 0.9), "ramp": (0.1, 0.8)}
"""Amplitude as a fraction of each kind's reference limit, from easy to beyond what the operator
holds, so that some pushes end in a loss: the operator survives brief pulses up to ~0.95 of the
limit and ramp-and-hold forces up to ~0.7. Demonstrations must include recoveries from near-limit
pulses, since that is where the pulse thresholds are measured: with (0.1, 0.7) for every kind (the
first version) the cloned controller never saw a recovery from beyond 0.7 of the limit and lost 1-4 N
to FRC on pulse series (`bipedbc reproduce`; CHANGELOG.md, 0.1.0 development record)."""

_LIMITS: dict[tuple, float] = {}


def _limit(p: Push) -> float:
    key = (p.kind, p.width, p.count, p.interval, p.hold, p.lobes, p.point)  # the point: a push above the CoM has less
    if key not in _LIMITS:
        _LIMITS[key] = reference_limit(p.scaled(1.0))["reference_limit_N"]
    return _LIMITS[key]


def _shape(rng: np.random.Generator, kind_set: str) -> tuple[str, Push]:
    """A push kind and its unit-amplitude shape, starting at 0 (the schedule sets the start)."""
    start = 0.0
    if kind_set == "paper":
        return "square", Push("square", 1.0, start=start, width=0.18)
    kind = rng.choice(["square", "series", "ramp", "irregular"], p=[0.35, 0.15, 0.3, 0.2])
    if kind == "square":
        return kind, Push("square", 1.0, start=start, width=round(float(rng.uniform(0.05, 0.6)), 3))
    if kind == "series":
        return kind, Push("square", 1.0, start=start, width=round(float(rng.uniform(0.05, 0.2)), 3),
                          count=int(rng.integers(2, 5)), interval=0.4)
    if kind == "ramp":
        return kind, Push("ramp", 1.0, start=start, width=round(float(rng.uniform(0.3, 2.5)), 2),
                          hold=round(float(rng.uniform(0.5, 2.0)), 2))
    hx, _, hz = ROBOT.trunk_half_size
    point = (round(float(rng.uniform(-hx, hx)), 3), round(float(rng.uniform(-hz, hz)), 3))
    return kind, irregular_push(1.0, round(float(rng.uniform(0.1, 0.5)), 3), start, int(rng.integers(0, 2**31 - 1)),
                                point=point)


def episode_schedule(seed: int, kind_set: str = "mixed",
                     n_pushes: int = PUSHES_PER_EPISODE) -> tuple[list[Push], float]:
    """The pushes of one episode and its duration (s), from ``seed``.

    The pushes come in order of rising difficulty (amplitude as a fraction of its kind's range), so
    that a loss, which ends the episode, costs only the hardest push and not the easier ones after it."""
    if kind_set not in PUSH_SETS:
        raise ConfigError(f"pushes must be one of {PUSH_SETS}, not {kind_set!r}")
    rng = np.random.default_rng(seed)
    drawn = []
    for _ in range(n_pushes):
        kind, shape = _shape(rng, kind_set)
        lo, hi = AMPLITUDE_RANGES[str(kind)]
        frac = float(rng.uniform(lo, hi))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        drawn.append(((frac - lo) / (hi - lo), shape.scaled(round(sign * frac * _limit(shape), 1))))
    pushes = []
    t = FIRST_PUSH
    for _, push in sorted(drawn, key=lambda d: d[0]):
        push = replace(push, start=t)
        pushes.append(push)
        t = push.end + RECOVERY_GAP
    return pushes, t
