"""Thresholds as distributions over evaluation seeds, and the statistics the goals are judged with.

A case of the suite runs once per evaluation seed (sensor noise and bias, the synthetic operator's
randomness). :func:`combine` turns the seeds' results of one case into one result: the median threshold
(the number every table shows), each seed's value, a 95 % confidence interval of the median, and the 50 %
survival amplitude of the pooled outcomes (a logistic fit of failed-or-not against the amplitude over
every episode the seeds' searches ran). :func:`interval` and :func:`verdict` are the goals' statistics:
a percentile bootstrap over seeds (``scipy.stats.bootstrap``, seeded: the same inputs give the same
interval) and the three-way verdict - met (the whole interval clears the bar), not shown (it straddles
the bar, or there is one seed and so no interval), missed (the whole interval falls short).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, stats

CONFIDENCE = 0.95
RESAMPLES = 4999
BOOTSTRAP_SEED = 20221124
"""Fixed, so an interval is a function of the data alone."""


def interval(values, statistic=np.mean) -> tuple[float, float] | None:
    """95 % percentile-bootstrap interval of ``statistic`` over the values (one per seed, or per paired unit);
    None for fewer than two values; a point interval when every value is the same."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if len(v) < 2:
        return None
    if np.all(v == v[0]):
        return float(v[0]), float(v[0])
    r = stats.bootstrap((v,), statistic, confidence_level=CONFIDENCE, n_resamples=RESAMPLES, method="percentile",
                        random_state=np.random.default_rng(BOOTSTRAP_SEED))
    return float(r.confidence_interval.low), float(r.confidence_interval.high)


def nested_interval(groups: list[list[float]]) -> tuple[float, float] | None:
    """95 % interval of the mean over a two-level design - training seeds, each with its evaluation seeds -
    by a stratified (nested) percentile bootstrap: resample the training seeds, then within each its values.
    One group is :func:`interval`."""
    groups = [[float(x) for x in g if x is not None and np.isfinite(x)] for g in groups]
    groups = [g for g in groups if g]
    if len(groups) <= 1:
        return interval(groups[0]) if groups else None
    flat = np.concatenate(groups)
    if np.all(flat == flat[0]):
        return float(flat[0]), float(flat[0])
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    arrays = [np.asarray(g) for g in groups]
    means = np.empty(RESAMPLES)
    for b in range(RESAMPLES):
        pick = rng.integers(0, len(arrays), len(arrays))
        means[b] = np.mean(np.concatenate([arrays[i][rng.integers(0, len(arrays[i]), len(arrays[i]))]
                                           for i in pick]))
    lo, hi = np.percentile(means, [100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2])
    return float(lo), float(hi)


def verdict(ci: tuple[float, float] | None, bar: float, at_least: bool = True) -> str:
    """``met`` if the whole interval clears ``bar`` (>= if ``at_least``, else <=), ``missed`` if it all falls
    short, ``not shown`` if it straddles the bar or there is no interval."""
    if ci is None:
        return "not shown"
    lo, hi = ci
    if at_least:
        return "met" if lo >= bar else ("missed" if hi < bar else "not shown")
    return "met" if hi <= bar else ("missed" if lo > bar else "not shown")


def combine_verdicts(verdicts: list[str]) -> str:
    """A goal over several cells: missed if any cell is missed, met if every cell is met, else not shown."""
    if not verdicts:
        return "not shown"
    if "missed" in verdicts:
        return "missed"
    return "met" if all(v == "met" for v in verdicts) else "not shown"


def _median(values: list) -> float | None:
    """Median threshold over seeds; None (no failure up to the search's cap) counts as above every number."""
    v = sorted(math.inf if x is None else float(x) for x in values)
    m = float(np.median(v))
    return None if math.isinf(m) else m


def p50(outcomes: list[tuple[float, bool]]) -> float | None:
    """Amplitude at which half of the pooled episodes fail: a logistic fit of failed against amplitude (maximum
    likelihood); with the outcomes perfectly separated, the midpoint between the largest survived and the
    smallest failed amplitude. None if nothing failed."""
    a = np.array([x for x, _ in outcomes], dtype=float)
    y = np.array([f for _, f in outcomes], dtype=float)
    if not y.any():
        return None
    if y.all():
        return float(a.min())
    survived_max, failed_min = a[y == 0].max(), a[y == 1].min()
    if survived_max < failed_min:
        return float(0.5 * (survived_max + failed_min))
    scale = max(1.0, float(np.std(a)))

    def nll(p):
        z = (a - p[0]) / (scale * math.exp(p[1]))
        return float(np.sum(np.logaddexp(0.0, z) - y * z))

    r = optimize.minimize(nll, x0=[0.5 * (survived_max + failed_min), -1.0], method="Nelder-Mead")
    return float(r.x[0])


def combine(results: dict[int, dict], kind: str) -> dict:
    """One result for one case over its evaluation seeds (``results``: seed -> that seed's result)."""
    seeds = sorted(results)
    first = dict(results[seeds[0]])
    if len(seeds) == 1:
        return {**first, "evaluation_seeds": seeds}
    out = dict(first)
    out["evaluation_seeds"] = seeds
    if kind == "threshold":
        for key in ("contact_loss_N", "foot_slip_N"):
            per = [results[s][key] for s in seeds]
            out[key] = _median(per)
            out[f"{key[:-2]}_per_seed_N"] = per
        cl = [results[s]["contact_loss_N"] for s in seeds]
        out["contact_loss_ci95_N"] = interval(cl, np.median)
        pooled = [tuple(o) for s in seeds for o in results[s].get("outcomes", [])]
        out["contact_loss_p50_N"] = p50(pooled) if pooled else None
        lim, lean = first["reference_limit_N"], first.get("static_lean_N")
        c, sl = out["contact_loss_N"], out["foot_slip_N"]
        out["contact_loss_fraction"] = None if c is None else c / lim
        out["foot_slip_fraction"] = None if sl is None else sl / lim
        if lean:
            out["contact_loss_static_lean_fraction"] = None if c is None else c / lean
        if "hold_sway_m" in first:  # a ramp at a point: its sway on each seed, and their median
            sway = [results[s].get("hold_sway_m") for s in seeds]
            held = [x for x in sway if x is not None]
            out["hold_sway_per_seed_m"] = sway
            out["hold_sway_m"] = float(np.median(held)) if held else None
        for key in ("episodes", "bc_fallbacks", "bc_fallbacks_survived"):
            out[key] = int(sum(results[s].get(key, 0) for s in seeds))
    elif kind == "jerk":
        lost = [bool(results[s]["lost"]) for s in seeds]
        out["lost"] = sum(lost) * 2 > len(lost)
        out["lost_per_seed"] = lost
        for key in ("J_L", "J_A", "max_trunk_angle_deg"):
            per = [results[s].get(key) for s in seeds]
            out[f"{key}_per_seed"] = per
            ok = [v for v, gone in zip(per, lost, strict=True) if v is not None and not gone]
            out[key] = float(np.median(ok)) if ok else None
    return out
