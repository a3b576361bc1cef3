"""The front goal's statistic: how far a controller lies beyond the FRC family's resistance-smoothness front,
with a nested-bootstrap interval.

A point p = (T, J): T its 100 ms contact-loss threshold (higher is better), J its angular jerk cost J_A at the
front's common amplitude (lower is better). Its *margin* against one family member q is its larger relative
advantage, max((T_p - T_q) / T_q, (J_q - J_p) / J_q); against the family, the smallest of those. The margin is
positive exactly when no member is at least as good on both axes - p is on or beyond the family's front - and
it says by what fraction p would have to lose on its better axis to fall behind the closest member.

Each point is the median over seeds, as in the front figure. The interval resamples the training seeds, then the
evaluation seeds within each (the design of :func:`bipedbc.evaluation.seeds.nested_interval`); the family's
medians are taken over the same resampled evaluation seeds, since the family and the controller meet the same
sensor noise on the same seed. A lost jerk episode counts as an infinite J, a search with no failure up to its
cap as an infinite T: the median then treats them as the worst and the best values.
"""

from __future__ import annotations

import math

import numpy as np

from bipedbc.evaluation.seeds import BOOTSTRAP_SEED, CONFIDENCE, RESAMPLES


def _advantage(mine: np.ndarray, theirs: np.ndarray, higher_is_better: bool) -> np.ndarray:
    """Relative advantage of ``mine`` over ``theirs``, elementwise, with the infinities given their meaning:
    both infinite is a tie (0), an infinite edge on one side the whole scale (+-1)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        d = (mine - theirs) / theirs if higher_is_better else (theirs - mine) / theirs
    both = np.isinf(mine) & np.isinf(theirs)
    one = np.isinf(mine) ^ np.isinf(theirs)
    better = (np.isinf(mine) if higher_is_better else np.isinf(theirs)) & one
    return np.where(both, 0.0, np.where(one, np.where(better, 1.0, -1.0), d))


def margin(t: np.ndarray, j: np.ndarray, family_t: np.ndarray, family_j: np.ndarray) -> np.ndarray:
    """Margin of points (``t``, ``j``: shape (R,)) against a family (``family_*``: shape (R, M)), per row."""
    a = np.maximum(_advantage(t[:, None], family_t, True), _advantage(j[:, None], family_j, False))
    return a.min(axis=1)


def _inf(values) -> np.ndarray:
    return np.asarray([math.inf if v is None else float(v) for v in values], dtype=float)


class FrontCells:
    """The front goal of one model: the controller's per-seed (T, J) and the family's, on the same evaluation
    seeds. :meth:`summary` judges one model, :meth:`merge` several (training seeds) evaluated on the same seeds."""

    def __init__(self, seeds: list[int], t: list, j: list, family: dict[str, tuple[list, list]]):
        self.seeds, self.t, self.j, self.family = list(seeds), _inf(t), _inf(j), family

    def summary(self) -> dict:
        return self.merge([])

    def merge(self, others: list[FrontCells]) -> dict:
        models = [self, *others]
        if not all(isinstance(m, FrontCells) for m in models):  # a model without per-seed values
            return {"estimate": None, "ci": None, "verdict": "not shown"}
        labels = sorted(set.intersection(*(set(m.family) for m in models)))
        if not labels or any(m.seeds != self.seeds for m in models) or not self.seeds:
            return {"estimate": None, "ci": None, "verdict": "not shown"}
        t = np.stack([m.t for m in models])  # (K, S)
        j = np.stack([m.j for m in models])
        ft = np.stack([_inf(self.family[q][0]) for q in labels], axis=-1)  # (S, M): the same on every model
        fj = np.stack([_inf(self.family[q][1]) for q in labels], axis=-1)
        k, s = t.shape
        est = float(margin(np.array([np.median(t)]), np.array([np.median(j)]),
                           np.median(ft, axis=0)[None], np.median(fj, axis=0)[None])[0])
        if k * s < 2:
            return {"estimate": est, "ci": None, "verdict": "not shown"}
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        pick = rng.integers(0, k, (RESAMPLES, k))  # training seeds
        within = rng.integers(0, s, (RESAMPLES, k, s))  # evaluation seeds, within each picked training seed
        rows = np.repeat(pick[:, :, None], s, axis=2).reshape(RESAMPLES, -1)
        cols = within.reshape(RESAMPLES, -1)
        m = margin(np.median(t[rows, cols], axis=1), np.median(j[rows, cols], axis=1),
                   np.median(ft[cols], axis=1), np.median(fj[cols], axis=1))
        lo, hi = np.percentile(m, [100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2])
        verdict = "met" if lo > 0 else ("missed" if hi <= 0 else "not shown")
        return {"estimate": est, "ci": [float(lo), float(hi)], "verdict": verdict}


PER_SEED_KEYS = ("evaluation_seeds", "contact_loss_per_seed_N", "J_A_per_seed", "lost_per_seed")
"""What a point of a results document's ``front`` needs for the interval (older documents lack them)."""


def seed_values(point: dict) -> tuple[list, list]:
    """A front point's per-seed 100 ms thresholds and J_A, None where the search found no failure or the jerk
    episode was lost."""
    j = [None if lost else v for v, lost in zip(point["J_A_per_seed"], point["lost_per_seed"], strict=True)]
    return point["contact_loss_per_seed_N"], j


def front_cells(front: dict, label: str = "bc") -> FrontCells | None:
    """The :class:`FrontCells` of ``label`` from a results document's ``front`` object (None without the
    per-seed values)."""
    pts = {p["label"]: p for p in front["points"]}
    if label not in pts or not all(k in p for p in pts.values() for k in PER_SEED_KEYS):
        return None
    me = pts[label]
    family = {q: seed_values(p) for q, p in pts.items()
              if p["family"] and p["evaluation_seeds"] == me["evaluation_seeds"]}
    return FrontCells(me["evaluation_seeds"], *seed_values(me), family)
