"""Push schedules of demonstration episodes (section 2.3.1 of the paper).

Each episode is a sequence of pushes with random amplitudes and directions, each applied after the
robot has recovered from the previous one (a fixed recovery gap after the previous push ends).
Amplitudes are drawn as a fraction of each push shape's reference limit, so that every kind of push
spans easy to (nearly) impossible, and some demonstrations end in a loss (then only the part before
that push is kept).

- ``paper``: the paper's protocol in the simulator, square waves of a fixed 180 ms width at the CoM.
- ``mixed`` (default): square pulses 50-600 ms, series of 2-4 pulses, ramp-and-hold forces (rise
  0.3-2.5 s, hold 0.5-2 s) at the CoM, and irregular hand-like pushes at random trunk points, so that
  the demonstrations cover what the evaluation asks.
"""

from __future__ import annotations

import numpy as np

from bipedbc.evaluation.limit import reference_limit
from bipedbc.params import ROBOT
from bipedbc.sim.pushes import Push, irregular_push

PUSH_SETS = ("paper", "mixed")
FIRST_PUSH = 1.0
"""Time of the first push (s): the robot stands still before it."""
RECOVERY_GAP = 2.0
"""Time from the end of one push to the start of the next (s)."""
PUSHES_PER_EPISODE = 4
AMPLITUDE_RANGE = (0.1, 0.7)
"""Amplitude as a fraction of the shape's reference limit: from easy to beyond what the operator
holds on a sustained push (about 0.6 of the limit), so that some episodes end in a loss."""

_LIMITS: dict[tuple, float] = {}


def _limit(p: Push) -> float:
    key = (p.kind, p.width, p.count, p.interval, p.hold, p.lobes)
    if key not in _LIMITS:
        _LIMITS[key] = reference_limit(p.scaled(1.0))["reference_limit_N"]
    return _LIMITS[key]


def _shape(rng: np.random.Generator, kind_set: str, start: float) -> Push:
    if kind_set == "paper":
        return Push("square", 1.0, start=start, width=0.18)
    kind = rng.choice(["square", "series", "ramp", "irregular"], p=[0.35, 0.15, 0.3, 0.2])
    if kind == "square":
        return Push("square", 1.0, start=start, width=round(float(rng.uniform(0.05, 0.6)), 3))
    if kind == "series":
        return Push("square", 1.0, start=start, width=round(float(rng.uniform(0.05, 0.2)), 3),
                    count=int(rng.integers(2, 5)), interval=0.4)
    if kind == "ramp":
        return Push("ramp", 1.0, start=start, width=round(float(rng.uniform(0.3, 2.5)), 2),
                    hold=round(float(rng.uniform(0.5, 2.0)), 2))
    hx, _, hz = ROBOT.trunk_half_size
    point = (round(float(rng.uniform(-hx, hx)), 3), round(float(rng.uniform(-hz, hz)), 3))
    return irregular_push(1.0, round(float(rng.uniform(0.1, 0.5)), 3), start, int(rng.integers(0, 2**31 - 1)),
                          point=point)


def episode_schedule(seed: int, kind_set: str = "mixed",
                     n_pushes: int = PUSHES_PER_EPISODE) -> tuple[list[Push], float]:
    """The pushes of one episode and its duration (s), from ``seed``."""
    if kind_set not in PUSH_SETS:
        raise ValueError(f"pushes must be one of {PUSH_SETS}, not {kind_set!r}")
    rng = np.random.default_rng(seed)
    pushes = []
    t = FIRST_PUSH
    for _ in range(n_pushes):
        shape = _shape(rng, kind_set, t)
        frac = float(rng.uniform(*AMPLITUDE_RANGE))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        amp = round(sign * frac * _limit(shape), 1)
        push = shape.scaled(amp)
        pushes.append(push)
        t = push.end + RECOVERY_GAP
    return pushes, t
