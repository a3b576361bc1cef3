"""Push schedules of demonstration episodes (section 2.3.1 of the paper).

Each episode is a sequence of pushes with random amplitudes and directions, each applied after the
robot has recovered from the previous one (a fixed recovery gap after the previous push ends).
Amplitudes are drawn as a fraction of each push shape's reference limit (:data:`AMPLITUDE_RANGES`),
so that every kind of push spans easy to (nearly) impossible, and some demonstrations end in a loss
(then only the part before that push is kept). The pushes of an episode come in order of rising
difficulty, so that a loss costs only the hardest push.

- ``paper``: the paper's protocol in the simulator, square waves of a fixed 180 ms width at the CoM.
- ``mixed`` (default): square pulses 50-600 ms, series of 2-4 pulses, ramp-and-hold forces (rise
  0.3-2.5 s, hold 0.5-2 s), half of them at the CoM and half at a random point of the trunk, and irregular
  hand-like pushes at random trunk points, so that the demonstrations cover what the evaluation asks. Each push's
  point is in its spec (``point=X:Z``), stored with the episode.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.core.params import ROBOT
from bipedbc.sim.limit import PendulumModel, reference_limit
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

POINT_SHARE = 0.5
"""Of the ``mixed`` set's pulses, series and ramps, the share applied at a point of the trunk rather than at the
whole-body CoM. A task puts its forces at the hands, above the CoM, where they carry a moment as well (a push dz
above the CoM acts as (1 + dz/h) times its force, :mod:`bipedbc.sim.limit`); demonstrations drawn at the CoM
alone never showed the nets such a moment, and the cloned controller fell where its teacher stood
(docs/bc.md)."""

_LIMITS: dict[tuple, float] = {}
_PENDULUM = PendulumModel()


def _limit(p: Push, model: PendulumModel = _PENDULUM) -> float:
    """The reference limit of ``p``'s shape at its point for the robot ``model`` describes: the shape's limit at the
    CoM over the point's moment-arm factor (the reference model's own rule, so a limit is computed once per shape
    and robot, not once per drawn point)."""
    key = (p.kind, p.width, p.count, p.interval, p.hold, p.lobes, model)
    if key not in _LIMITS:
        _LIMITS[key] = reference_limit(replace(p.scaled(1.0), point=None), model)["reference_limit_N"]
    return _LIMITS[key] / model.arm_factor(p.point)


def _trunk_point(rng: np.random.Generator) -> tuple[float, float]:
    """A point on the trunk (trunk frame X:Z, m), uniform over its frontal face, to the millimetre."""
    hx, _, hz = ROBOT.trunk_half_size
    return round(float(rng.uniform(-hx, hx)), 3), round(float(rng.uniform(-hz, hz)), 3)


def _shape(rng: np.random.Generator, kind_set: str) -> tuple[str, Push]:
    """A push kind and its unit-amplitude shape, starting at 0 (the schedule sets the start); in ``mixed``, a pulse,
    series or ramp lands at a trunk point with probability POINT_SHARE (irregular pushes always do)."""
    start = 0.0
    if kind_set == "paper":
        return "square", Push("square", 1.0, start=start, width=0.18)
    kind = rng.choice(["square", "series", "ramp", "irregular"], p=[0.35, 0.15, 0.3, 0.2])
    if kind == "irregular":
        point = _trunk_point(rng)
        return kind, irregular_push(1.0, round(float(rng.uniform(0.1, 0.5)), 3), start,
                                    int(rng.integers(0, 2**31 - 1)), point=point)
    if kind == "square":
        push = Push("square", 1.0, start=start, width=round(float(rng.uniform(0.05, 0.6)), 3))
    elif kind == "series":
        push = Push("square", 1.0, start=start, width=round(float(rng.uniform(0.05, 0.2)), 3),
                    count=int(rng.integers(2, 5)), interval=0.4)
    else:
        push = Push("ramp", 1.0, start=start, width=round(float(rng.uniform(0.3, 2.5)), 2),
                    hold=round(float(rng.uniform(0.5, 2.0)), 2))
    if rng.random() < POINT_SHARE:
        push = replace(push, point=_trunk_point(rng))
    return kind, push


def episode_schedule(seed: int, kind_set: str = "mixed", n_pushes: int = PUSHES_PER_EPISODE,
                     robot: PendulumModel = _PENDULUM, nominal_kinds: tuple[str, ...] = ()) -> tuple[list[Push], float]:
    """The pushes of one episode and its duration (s), from ``seed``, for the robot whose reference model is
    ``robot`` (default: the nominal one; :func:`~bipedbc.sim.limit.pendulum_of` gives another's). Pushes of the
    kinds in ``nominal_kinds`` (of "square", "series", "ramp", "irregular") are fractions of the nominal robot's
    limits whatever ``robot`` is. The draws do not depend on either: only the amplitudes scale.

    The pushes come in order of rising difficulty (amplitude as a fraction of its kind's range), so
    that a loss, which ends the episode, costs only the hardest push and not the easier ones after it. The fractions
    are of ``robot``'s limits: a 20 % heavier trunk resists 16 % more force, and drawn against the nominal limits
    its demonstrations stop short of the pushes it can just survive (``collect --push-limits robot`` draws against
    its own; docs/robustness.md, ``collect --randomise``)."""
    if kind_set not in PUSH_SETS:
        raise ConfigError(f"pushes must be one of {PUSH_SETS}, not {kind_set!r}")
    rng = np.random.default_rng(seed)
    drawn = []
    for _ in range(n_pushes):
        kind, shape = _shape(rng, kind_set)
        lo, hi = AMPLITUDE_RANGES[str(kind)]
        frac = float(rng.uniform(lo, hi))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        limit = _limit(shape, _PENDULUM if kind in nominal_kinds else robot)
        drawn.append(((frac - lo) / (hi - lo), shape.scaled(round(sign * frac * limit, 1))))
    pushes = []
    t = FIRST_PUSH
    for _, push in sorted(drawn, key=lambda d: d[0]):
        push = replace(push, start=t)
        pushes.append(push)
        t = push.end + RECOVERY_GAP
    return pushes, t
