"""Amplitude thresholds: the first amplitude on a 1 N grid at which a push makes a foot lose contact
(or slip).

The paper raises the amplitude from 0 N in 1 N steps until loss of foot contact. Running every step
is slow, so :func:`first_failing_amplitude` brackets the answer by doubling and then bisects on the
integer grid. It returns the same answer as the linear scan whenever the outcome is monotone in the
amplitude (survives below, fails above); :func:`linear_scan` is the reference, and a test checks
that both agree.

With ``width`` k > 1 the search is k-ary: each round asks for k amplitudes at once (k doublings, then k
points splitting the bracket into k + 1 parts), so a batched runner advances them together and the answer
(the same, for a monotone outcome) takes about log(k + 1)/log 2 times fewer sequential rounds. The width is
part of the search, not of how it is run: a serial run asks for the same amplitudes.
"""

from __future__ import annotations

from collections.abc import Callable

from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import Push

RECOVERY_TIME = 1.5
"""Time simulated after a push ends to see whether the robot recovers (s)."""

FAILURE_EVENTS = ("contact_loss", "trunk_tilt")
"""What ends a threshold episode as a failure: a foot lifts off (the paper's criterion), or the robot
topples with its feet still down (trunk beyond 20 degrees, the legs folding under it). Without the
second, a fall that keeps both feet on the ground would count as survived."""


SEARCH_START_FRACTION = 0.6
"""Every threshold search (the suite, the model selection, FRC tuning, ``bipedbc threshold``) starts at this
fraction of the push's reference limit: well below any controller's threshold, so the doubling phase ends
after one or two steps."""
SEARCH_CAP_FACTOR = 4.0
SEARCH_CAP_MARGIN = 20
"""...and gives up (no failure: threshold None) at SEARCH_CAP_FACTOR x the limit + SEARCH_CAP_MARGIN grid
steps, far beyond what a robot with planted feet can resist."""


SUITE_SEARCH_WIDTH = 1
"""Amplitudes per round of the evaluation suite's searches (batched or not, the same rounds). The full suite
has hundreds of searches, enough to fill every batch with one amplitude each, so the fewest episodes win:
measured on 2 workers (the shipped model, all four controllers), bisection 2235 episodes in 163 s, 4-ary
bracketing 3834 episodes in 230 s. Wider searches pay where few searches run at once."""


DEFAULT_START = 8
"""Where a search without a reference limit starts (N): it doubles from here."""
DEFAULT_CAP = 2000
"""Where a search without a reference limit gives up (N): no failure up to here is reported as None."""


def search_bounds(limit: float) -> tuple[int, int]:
    """(start, cap) of the search, in grid steps, for a push whose reference limit is ``limit`` grid steps."""
    return max(2, int(SEARCH_START_FRACTION * limit)), int(SEARCH_CAP_FACTOR * limit) + SEARCH_CAP_MARGIN


def push_outcome(controller: str | Callable, push: Push, sensing: str = "realistic", seed: int = 0,
                 model_dir=None, mismatch: str | None = None, faults: str | tuple = ()) -> dict:
    """Run the push once; stop at the first failure event. Returns the episode summary."""
    ctl = controller() if callable(controller) else controller
    ep = run_episode(ctl, [push], duration=push.end + RECOVERY_TIME, seed=seed, sensing=sensing, record=False,
                     stop_after_loss=0.0, stop_on=FAILURE_EVENTS, model_dir=model_dir, mismatch=mismatch,
                     faults=faults)
    return ep.summary


def failed(summary: dict) -> bool:
    """A foot lost contact or the robot toppled (see FAILURE_EVENTS), or the simulation diverged. Also accepts an
    outcome that already says so (``{"failed": bool}``, the evaluation suite's cached form)."""
    if "failed" in summary:
        return bool(summary["failed"])
    return summary.get("sim_unstable_time_s") is not None or \
        any(summary[f"{e}_time_s"] is not None for e in FAILURE_EVENTS)


def linear_scan(fails: Callable[[int], bool], max_amp: int) -> int | None:
    """First integer amplitude in 1..max_amp for which ``fails`` is true (None if none)."""
    for a in range(1, max_amp + 1):
        if fails(a):
            return a
    return None


def first_failing_amplitude(fails: Callable[[int], bool], start: int = DEFAULT_START,
                            max_amp: int = DEFAULT_CAP, width: int = 1) -> int | None:
    """Same answer as :func:`linear_scan` for a monotone outcome, in O(log) evaluations.

    ``fails(a)`` runs the episode at integer amplitude ``a``; each amplitude is run at most once."""
    return drive(_bracket(bool, start, max_amp, {}, width), fails)


def _bracket(test, start: int, top: int, outcomes: dict, width: int):
    """Generator of the search: double from ``start`` until ``test(outcome)`` holds (or ``top`` is reached:
    None), then narrow the bracket on the integer grid, ``width`` amplitudes per round. Yields a round (a list
    of amplitudes), is sent their outcomes (a list, kept in ``outcomes``, so a second search over the same
    episodes asks only for new amplitudes)."""
    k = max(1, int(width))
    lo, hi = 0, max(1, min(start, top))  # lo: largest amplitude known to survive (0 always does)
    while True:  # bracketing: hi, 2 hi, 4 hi, ... (k of them per round)
        ladder = []
        a = hi
        while len(ladder) < k:
            ladder.append(a)
            if a >= top:
                break
            a = min(2 * a, top)
        yield from _ask(ladder, outcomes)
        first = next((a for a in ladder if test(outcomes[a])), None)
        if first is not None:
            lo = max([lo] + [a for a in ladder if a < first])
            hi = first
            break
        lo = ladder[-1]
        if lo >= top:
            return None
        hi = min(2 * lo, top)
    while hi - lo > 1:  # k points splitting (lo, hi) into k + 1 parts
        n = min(k, hi - lo - 1)
        points = sorted({lo + (i * (hi - lo)) // (n + 1) for i in range(1, n + 1)} - {lo, hi})
        yield from _ask(points, outcomes)
        for a in points:
            if test(outcomes[a]):
                hi = a
                break
            lo = a
    return hi


def _ask(amplitudes: list[int], outcomes: dict):
    """Yield the amplitudes of a round not yet run; store the outcomes sent back."""
    new = [a for a in amplitudes if a not in outcomes]
    if new:
        got = yield new
        outcomes.update(zip(new, got, strict=True))


def threshold_search(start: int, max_amp: int, slip: bool = True, *, width: int):
    """The searches of :func:`search_thresholds` as a generator, so that many of them can advance in
    lockstep (the batched evaluation): it yields the next round of integer amplitudes to run (a list), is sent
    those episodes' outcomes (a list of summaries, or of ``{"failed", "foot_slip"}``), and returns the
    thresholds. Each amplitude is asked for at most once."""
    outcomes: dict[int, dict] = {}
    contact = yield from _bracket(failed, start, max_amp, outcomes, width)
    out = {"contact_loss": contact, "foot_slip": None}
    if slip:
        bound = contact if contact is not None else max_amp
        out["foot_slip"] = yield from _bracket(lambda o: o["foot_slip"], min(start, bound), bound,
                                               outcomes, width)
    return out


def drive(search, run: Callable[[int], dict]):
    """Run a :func:`threshold_search` generator to its end with ``run(a)`` -> outcome, amplitude by amplitude."""
    try:
        rnd = next(search)
        while True:
            rnd = search.send([run(a) for a in rnd])
    except StopIteration as stop:
        return stop.value


def search_thresholds(run: Callable[[int], dict], start: int = DEFAULT_START, max_amp: int = DEFAULT_CAP,
                      slip: bool = True, width: int = 1) -> dict:
    """First failing grid amplitude (contact loss or fall) and, if ``slip``, first with foot slip, from
    ``run(a)`` -> episode summary."""
    return drive(threshold_search(start, max_amp, slip, width=width), run)


def contact_and_slip_thresholds(controller: str | Callable, push: Push, sensing: str = "realistic",
                                seed: int = 0, start: int = DEFAULT_START, max_amp: int = DEFAULT_CAP,
                                model_dir=None, mismatch: str | None = None, faults: str | tuple = ()) -> dict:
    """First amplitudes (N, 1 N grid) with loss of foot contact (or a fall) and with foot slip for
    ``push``'s shape (on a robot that differs from the controllers' model by ``mismatch``, and with ``faults``
    in every episode, if given)."""
    outcomes: dict[int, dict] = {}

    def run(a: int) -> dict:
        if a not in outcomes:
            outcomes[a] = push_outcome(controller, push.scaled(float(a)), sensing, seed, model_dir, mismatch, faults)
        return outcomes[a]

    r = search_thresholds(run, start, max_amp)
    return {"contact_loss_N": r["contact_loss"], "foot_slip_N": r["foot_slip"], "episodes": len(outcomes)}
