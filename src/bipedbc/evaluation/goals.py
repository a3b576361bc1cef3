"""The goals of the cloned controller, checked against an evaluation's numbers. What each goal asks (its
baseline controller, tolerance or ratio) is data, in ``goals.json``; here is only how each kind of goal
reads the results.

Each goal gets ``met`` (the point estimate - the median thresholds - clears the bar: True, False, or None
when the chosen controllers cannot measure it) and, over the evaluation seeds, a ``verdict``: ``met`` (the
95 % interval of the paired per-seed quantity clears the bar in every cell of the goal), ``missed`` (it falls
short in some cell), ``not shown`` (it straddles the bar, or there is only one seed and so no interval),
with ``estimate`` and ``ci`` of the worst cell (:mod:`bipedbc.evaluation.seeds`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bipedbc.evaluation.front import front_cells
from bipedbc.evaluation.seeds import combine_verdicts, nested_interval, verdict

GOALS_FILE = Path(__file__).with_name("goals.json")


def load_goals() -> list[dict]:
    return json.loads(GOALS_FILE.read_text())["goals"]


def survived(first):
    """What a controller *held*: the largest amplitude survived on the grid, one step below its *threshold*
    (the first failing amplitude). The project's two words for the two numbers."""
    return None if first is None else first - 1


def find_row(rows, **kw):
    for r in rows:
        if all(r.get(k) == v for k, v in kw.items()):
            return r
    return None


def per_seed(row: dict, key: str = "contact_loss_N") -> dict:
    """Seed -> value of a threshold row (one entry when the evaluation ran one seed)."""
    per = row.get(key.replace("_N", "_per_seed_N"))
    if per is None:
        return {0: row[key]}
    return dict(zip(row["evaluation_seeds"], per, strict=True))


def paired(a: dict, b: dict, fn) -> list[float]:
    """fn(a_s, b_s) over the seeds both have a value for (None: no failure up to the cap, left out)."""
    return [fn(a[s], b[s]) for s in a if s in b and a[s] is not None and b[s] is not None]


class Cells:
    """The cells of one goal (widths, rises, amplitudes...): each a paired per-seed quantity against a bar. The
    goal's estimate and interval are its worst cell's (the one whose interval reaches deepest past the bar);
    :meth:`merge` judges the same cells over several models (training seeds) with a nested bootstrap."""

    def __init__(self, bar: float, at_least: bool = True):
        self.bar, self.at_least = bar, at_least
        self.values: dict = {}
        self.exact: tuple[float, str] | None = None
        """(estimate, verdict) of a goal that is a count, not a statistic (no fallback tick)."""

    def add(self, key, values: list[float]) -> None:
        if values:
            self.values[key] = list(values)

    def _summary(self, cells: dict) -> dict:
        """``cells``: key -> list of groups (one per model) of values."""
        items = []
        for groups in cells.values():
            flat = [v for g in groups for v in g]
            ci = nested_interval(groups)
            items.append((float(np.mean(flat)), ci, verdict(ci, self.bar, self.at_least)))
        if not items:
            return {"estimate": None, "ci": None, "verdict": "not shown"}

        def depth(item):  # how far the interval (or the estimate, with none) reaches past the bar
            est, ci, _ = item
            edge = (ci[0] if self.at_least else ci[1]) if ci else est
            return edge - self.bar if self.at_least else self.bar - edge

        est, ci, _ = min(items, key=depth)
        return {"estimate": est, "ci": None if ci is None else list(ci),
                "verdict": combine_verdicts([v for _, _, v in items])}

    def summary(self) -> dict:
        if self.exact is not None:
            est, v = self.exact
            return {"estimate": est, "ci": [est, est], "verdict": v}
        return self._summary({k: [v] for k, v in self.values.items()})

    def merge(self, others: list[Cells]) -> dict:
        """The same goal over this model and ``others``: a cell's interval comes from every model's values."""
        everyone = [self, *others]
        if all(c.exact is not None for c in everyone):
            est = float(sum(c.exact[0] for c in everyone))
            return {"estimate": est, "ci": [est, est],
                    "verdict": "met" if all(c.exact[1] == "met" for c in everyone) else "missed"}
        keys = list(dict.fromkeys(k for c in everyone for k in c.values))
        return self._summary({k: [c.values[k] for c in everyone if k in c.values] for k in keys})


def _no_fallback(res, g) -> tuple[bool | None, str]:
    rows = [r for r in res["pulses"] + res["ramps"] if r["controller"] == "bc"]
    fb = sum(int(r.get("bc_fallbacks") or 0) for r in rows)
    surv = sum(int(r["bc_fallbacks_survived"]) for r in rows)
    where = "" if fb == 0 else f" ({surv} of them in episodes the robot survived, {fb - surv} in episodes it lost)"
    ok = fb <= g["max_fallback_ticks"]
    cells = Cells(g["max_fallback_ticks"], at_least=False)
    cells.exact = (float(fb), "met" if ok else "missed")
    return ok, f"{fb} fallback ticks over the pulse and ramp searches{where}", cells


def _pulses(res, g):
    worst, lines = None, []
    cells = Cells(-g["tolerance_N"])
    for r in res["pulses"]:
        if r["controller"] != "bc":
            continue
        f = find_row(res["pulses"], controller=g["baseline"], width_ms=r["width_ms"], series=r["series"])
        if f:
            cells.add((r["width_ms"], r["series"]), paired(per_seed(r), per_seed(f), lambda a, b: a - b))
        if f and r["contact_loss_N"] is not None and f["contact_loss_N"] is not None:
            d = r["contact_loss_N"] - f["contact_loss_N"]
            worst = d if worst is None else min(worst, d)
            lines.append(f"{r['width_ms']} ms{' series' if r['series'] else ''}: bc {r['contact_loss_N']} N "
                         f"({r['contact_loss_fraction']:.2f}), {g['baseline']} {f['contact_loss_N']} N "
                         f"({f['contact_loss_fraction']:.2f})")
    return (None if worst is None else worst >= -g["tolerance_N"]), "; ".join(lines), cells


def _ratio(a, b):
    return survived(a) / max(survived(b), 1)


def _ramps(res, g):
    lines, ok = [], []
    cells = Cells(g["ratio"])
    for r in res["ramps"]:
        if r["controller"] != "bc" or r["rise_s"] not in g["rises_s"]:
            continue
        f = find_row(res["ramps"], controller=g["baseline"], rise_s=r["rise_s"])
        if f:
            cells.add(r["rise_s"], paired(per_seed(r), per_seed(f), _ratio))
        if f and r["contact_loss_N"] and f["contact_loss_N"]:
            ratio = survived(r["contact_loss_N"]) / max(survived(f["contact_loss_N"]), 1)
            ok.append(ratio >= g["ratio"])
            lines.append(f"{r['rise_s']:g} s rise: bc holds {survived(r['contact_loss_N'])} N, {g['baseline']} "
                         f"{survived(f['contact_loss_N'])} N ({ratio:.2f}x)")
    return (all(ok) if ok else None), "; ".join(lines), cells


def jerk_per_seed(row: dict, key: str) -> dict:
    """Seed -> ``key`` (J_A or J_L) of a jerk row, None where the episode was lost."""
    if f"{key}_per_seed" not in row:
        return {0: None if row["lost"] else row[key]}
    return {i: (None if lost else v) for i, (v, lost) in enumerate(zip(row[f"{key}_per_seed"], row["lost_per_seed"],
                                                                       strict=True))}


class JerkCells:
    """The jerk goal's two families of cells (J_A below the baseline's, J_L within its ratio): the estimate and
    interval of the angular one, the verdict of both."""

    def __init__(self, angular: Cells, linear: Cells):
        self.angular, self.linear = angular, linear

    def _join(self, a: dict, lin: dict) -> dict:
        return {**a, "verdict": combine_verdicts([a["verdict"], lin["verdict"]])}

    def summary(self) -> dict:
        return self._join(self.angular.summary(), self.linear.summary())

    def merge(self, others: list) -> dict:
        return self._join(self.angular.merge([o.angular for o in others]),
                          self.linear.merge([o.linear for o in others]))


def _jerk(res, g):
    lines, ok_a, ok_l = [], [], []
    angular, linear = Cells(1.0, at_least=False), Cells(g["linear_ratio"], at_least=False)
    for r in res["jerk"]:
        if r["controller"] != "bc":
            continue
        f = find_row(res["jerk"], controller=g["baseline"], amplitude_N=r["amplitude_N"])
        if f:
            angular.add(("J_A", r["amplitude_N"]),
                        paired(jerk_per_seed(r, "J_A"), jerk_per_seed(f, "J_A"), lambda a, b: a / max(b, 1e-12)))
            linear.add(("J_L", r["amplitude_N"]),
                       paired(jerk_per_seed(r, "J_L"), jerk_per_seed(f, "J_L"), lambda a, b: a / max(b, 1e-12)))
        if r["lost"]:
            continue
        if f and not f["lost"]:
            ok_a.append(r["J_A"] < f["J_A"])
            ok_l.append(r["J_L"] <= g["linear_ratio"] * f["J_L"])
            lines.append(f"{r['amplitude_N']:g} N: J_A bc/{g['baseline']} {r['J_A'] / max(f['J_A'], 1e-12):.2f}, "
                         f"J_L bc/{g['baseline']} {r['J_L'] / max(f['J_L'], 1e-12):.2f}")
    return ((all(ok_a) and all(ok_l)) if ok_a else None), "; ".join(lines), JerkCells(angular, linear)


def _front(res, g):
    fr = res["front"]
    on = fr["on_or_beyond_front"].get("bc")
    cells = front_cells(fr)
    if cells is None:
        return on, f"front of {len(fr['family_front'])} family members at {fr['amplitude_N']} N (no per-seed values: " \
                   "no interval)", Cells(1.0)
    return (on, f"margin to the front of {len(fr['family_front'])} of {len(cells.family)} family members at "
                f"{fr['amplitude_N']} N: the fraction of its threshold or J_A by which bc leads the closest member "
                "(positive: on or beyond the front)", cells)


def _impulse(res, g):
    imp, b = res["impulse"]["per_controller"], g["baseline"]
    if "bc" not in imp or b not in imp:
        return None, f"needs bc and {b}", Cells(0.0)
    t = next((x for x in res["impulse"]["welch"] if {x["a"], x["b"]} == {"bc", b}), {})
    mine = dict(zip(map(tuple, imp["bc"]["sets"]), imp["bc"]["set_thresholds_Ns"], strict=True))
    theirs = dict(zip(map(tuple, imp[b]["sets"]), imp[b]["set_thresholds_Ns"], strict=True))
    cells = Cells(0.0)
    cells.add("sets", [mine[k] - theirs[k] for k in mine
                       if k in theirs and np.isfinite(mine[k]) and np.isfinite(theirs[k])])
    return (imp["bc"]["mean_Ns"] >= imp[b]["mean_Ns"],
            f"bc {imp['bc']['mean_Ns']:.2f} ± {imp['bc']['std_Ns']:.2f} N·s, {b} "
            f"{imp[b]['mean_Ns']:.2f} ± {imp[b]['std_Ns']:.2f} N·s, Welch p = "
            f"{t.get('p') if t.get('p') is None else round(t['p'], 4)}; paired by push set and seed",
            cells)


def _teacher(res, g):
    lines, ok, teacher, need = [], [], g["teacher"], g["ratio"]
    cells = Cells(need)
    imp = res["impulse"]["per_controller"]
    for part in ("pulses", "ramps"):
        for r in res[part]:
            if r["controller"] != "bc" or r["contact_loss_N"] is None:
                continue
            key = ({"width_ms": r["width_ms"], "series": r["series"]} if part == "pulses" else {"rise_s": r["rise_s"]})
            t = find_row(res[part], controller=teacher, **key)
            if t:
                cells.add((part, *key.values()), paired(per_seed(r), per_seed(t), _ratio))
            if t and t["contact_loss_N"]:
                ratio = survived(r["contact_loss_N"]) / max(survived(t["contact_loss_N"]), 1)
                ok.append(ratio >= need)
                if ratio < need:
                    lines.append(f"{part} {key}: {ratio:.2f}")
    if "bc" in imp and teacher in imp:
        ratio = imp["bc"]["mean_Ns"] / max(imp[teacher]["mean_Ns"], 1e-9)
        ok.append(ratio >= need)
        if ratio < need:
            lines.append(f"impulse: {ratio:.2f}")
    detail = f"all cases >= {need:g}" if not lines else f"below {need:g}: " + "; ".join(lines)
    return (all(ok) if ok else None), detail, cells


def _point_label(r: dict) -> str:
    return "CoM" if r["point"] is None else f"{r['point'][0]:g}:{r['point'][1]:g}"


def _at_points(res, g, baseline: str, bar: float, fn, at_least: bool = True):
    """A goal over the ``points`` part: for every point and shape of ``g``, bc's per-seed threshold against
    ``baseline``'s on the same point, shape and seed (``fn(bc, baseline)``); the point estimate from the medians."""
    cells, ok, lines = Cells(bar, at_least), [], []
    for r in res.get("points", []):
        if r["controller"] != "bc" or r["shape"] not in g["shapes"]:
            continue
        b = find_row(res["points"], controller=baseline, point=r["point"], shape=r["shape"])
        if not b:
            continue
        cells.add((_point_label(r), r["shape"]), paired(per_seed(r), per_seed(b), fn))
        if r["contact_loss_N"] is not None and b["contact_loss_N"] is not None:
            v = fn(r["contact_loss_N"], b["contact_loss_N"])
            good = v >= bar if at_least else v <= bar
            ok.append(good)
            if not good:
                lines.append(f"{_point_label(r)} {r['shape']}: bc {r['contact_loss_N']} N, {baseline} "
                             f"{b['contact_loss_N']} N")
    detail = (f"every point and push clears {bar:g}" if not lines else "short at " + "; ".join(lines)) if ok else ""
    return (all(ok) if ok else None), detail, cells


def _points_pulses(res, g):
    return _at_points(res, g, g["baseline"], -g["tolerance_N"], lambda a, b: a - b)


def _points_ramps(res, g):
    return _at_points(res, g, g["baseline"], g["ratio"], _ratio)


def _points_teacher(res, g):
    return _at_points(res, g, g["teacher"], g["ratio"], _ratio)


def _sway_per_seed(row: dict) -> list[float]:
    per = row.get("hold_sway_per_seed_m")
    vals = per if per is not None else [row.get("hold_sway_m")]
    return [1000.0 * v for v in vals if v is not None]


def _points_sway(res, g):
    """The CoM's peak-to-peak sway (mm) over the last second of the hold at the largest amplitude survived, per
    seed; the cells are the points and rises, the bar an upper bound."""
    cells, worst, lines = Cells(g["max_sway_mm"], at_least=False), None, []
    for r in res.get("points", []):
        if r["controller"] != "bc" or r["shape"] not in g["shapes"]:
            continue
        mm = _sway_per_seed(r)
        cells.add((_point_label(r), r["shape"]), mm)
        if mm:
            m = float(np.median(mm))
            worst = m if worst is None else max(worst, m)
            if m >= g["max_sway_mm"]:
                lines.append(f"{_point_label(r)} {r['shape']}: {m:.1f} mm")
    if worst is None:
        return None, "", cells
    detail = f"largest median sway {worst:.1f} mm" + ("" if not lines else "; at or over the bar: " + "; ".join(lines))
    return worst < g["max_sway_mm"], detail, cells


CHECKS = {"no_fallback": _no_fallback, "pulses": _pulses, "ramps": _ramps, "jerk": _jerk, "front": _front,
          "impulse": _impulse, "teacher": _teacher, "points_pulses": _points_pulses, "points_ramps": _points_ramps,
          "points_teacher": _points_teacher, "points_sway": _points_sway}
"""How each kind of goal in goals.json reads the results."""


def goals(res: dict, spec: list[dict] | None = None) -> list[dict]:
    """Every goal of ``spec`` (default: goals.json) checked against ``res``: ``goal``, ``met``, ``verdict``,
    ``estimate``, ``ci``, ``detail``."""
    ctls = {r["controller"] for part in ("pulses", "ramps", "points") for r in res.get(part, [])}
    suite = bool(res["pulses"] or res["ramps"])  # a run of the points part alone has only the points' goals
    if not {"bc", "frc"} <= ctls:
        return [{"goal": "goals compare bc with frc, frc_i and teleop", "met": None, "verdict": "not shown",
                 "estimate": None, "ci": None, "detail": "not all of these controllers were evaluated"}]
    out = []
    for g in spec or load_goals():
        if g["id"] == "teacher" and g["teacher"] not in ctls:
            continue
        if g["id"] == "impulse" and not {"bc", g["baseline"]} <= set(res["impulse"]["per_controller"]):
            continue
        if g.get("part") == "points" and not res.get("points"):  # judged only where the points part ran
            continue
        if g.get("part") is None and not suite:
            continue
        met, detail, cells = CHECKS[g["id"]](res, g)
        stat = cells.summary()
        if met is None:
            stat = {**stat, "verdict": "not shown"}
        out.append({"id": g["id"], "goal": g["goal"].format(**g), "met": met, **stat, "detail": detail})
    return out


def goals_over_models(results: list[dict], spec: list[dict] | None = None) -> list[dict]:
    """The goals judged over several models (one ``results.json`` each, one per training seed) evaluated on the
    same suite and evaluation seeds: every cell's interval from a nested bootstrap over training seeds and
    their evaluation seeds; ``met`` (the point estimate) from the pooled mean against the bar."""
    if len(results) == 1:
        return goals(results[0], spec)
    per_model = [goals(r, spec) for r in results]
    out = []
    for g in spec or load_goals():
        rows = [next((x for x in gl if x.get("id") == g["id"]), None) for gl in per_model]
        if any(r is None for r in rows):
            continue
        checked = [CHECKS[g["id"]](res, g) for res in results]
        stat = checked[0][2].merge([c[2] for c in checked[1:]])
        mets = [m for m, _, _ in checked]
        met = None if any(m is None for m in mets) else all(mets)
        if met is None:
            stat = {**stat, "verdict": "not shown"}
        out.append({"id": g["id"], "goal": rows[0]["goal"], "met": met, **stat,
                    "detail": f"over {len(results)} training seeds; the first: {rows[0]['detail']}"})
    return out
