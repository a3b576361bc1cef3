"""From the evaluation cases' results to the ``results.json`` document (schema ``bipedbc.evaluate/1``):
rows per part, the FRC family's front, the impulse statistics (Welch's t-test) and the goals."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy import stats

from bipedbc.evaluation.goals import goals
from bipedbc.evaluation.protocol import IMPULSE_BINS, Case
from bipedbc.evaluation.seeds import combine

SCHEMA = "bipedbc.evaluate/1"
UNITS = {"amplitude": "N", "impulse": "N·s", "J_L": "(m/s^3)^2 summed over 1.8 ms samples",
         "J_A": "(rad/s^3)^2 summed over 1.8 ms samples", "fraction": "1 (of the reference limit)",
         "time": "s", "width_ms": "ms"}


def assemble(cases: list[Case], results: dict[str, dict], cfg, meta: dict) -> dict:
    out: dict = {"schema": SCHEMA, **meta, "units": UNITS}
    by_part: dict[str, list[tuple[Case, dict]]] = {}
    seeds_of: dict[str, dict[int, dict]] = {}
    first_of: dict[str, Case] = {}
    for c in cases:
        if c.key not in results:
            continue
        if c.part == "impulse":  # every (evaluation seed, set) is a set of its own
            by_part.setdefault(c.part, []).append((c, results[c.key]))
            continue
        one = replace(c, seed=0).key  # the case, whatever its seed
        first_of.setdefault(one, c)
        seeds_of.setdefault(one, {})[c.seed] = results[c.key]
    for one, c in first_of.items():
        by_part.setdefault(c.part, []).append((c, combine(seeds_of[one], c.kind)))
    out["pulses"] = [{"controller": c.spec["label"], "width_ms": c.meta["width_ms"], "series": c.meta["series"],
                      "push": c.push, **{k: r[k] for k in ("reference_limit_N", "contact_loss_N", "foot_slip_N",
                                                           "contact_loss_fraction", "foot_slip_fraction",
                                                           "bc_fallbacks", "episodes")},
                      "bc_fallbacks_survived": r["bc_fallbacks_survived"], **_spread(r)}
                     for c, r in by_part.get("pulses", [])]
    out["jerk"] = [{"controller": c.spec["label"], "amplitude_N": r["amplitude_N"], "lost": r["lost"],
                    "J_L": r["J_L"], "J_A": r["J_A"],
                    **{k: r[k] for k in ("lost_per_seed", "J_L_per_seed", "J_A_per_seed") if k in r}}
                   for c, r in by_part.get("jerk", [])]
    out["ramps"] = [{"controller": c.spec["label"], "rise_s": c.meta["rise_s"], "hold_s": cfg.ramp_hold_s,
                     "push": c.push, **{k: r[k] for k in ("reference_limit_N", "static_lean_N", "contact_loss_N",
                                                          "foot_slip_N", "contact_loss_fraction",
                                                          "contact_loss_static_lean_fraction", "bc_fallbacks")},
                     "bc_fallbacks_survived": r["bc_fallbacks_survived"], **_spread(r)}
                    for c, r in by_part.get("ramps", [])]
    out["points"] = [{"controller": c.spec["label"], "point": c.meta["point"], "shape": c.meta["shape"],
                      "push": c.push, **{k: r.get(k) for k in ("reference_limit_N", "contact_loss_N", "foot_slip_N",
                                                               "contact_loss_fraction", "hold_sway_m",
                                                               "hold_sway_amplitude_N", "bc_fallbacks")},
                      **_spread(r), **({"hold_sway_per_seed_m": r["hold_sway_per_seed_m"]}
                                       if "hold_sway_per_seed_m" in r else {})}
                     for c, r in by_part.get("points", [])]
    out["front"] = _front(by_part.get("front", []))
    out["impulse"] = _impulse(by_part.get("impulse", []))
    out["goals"] = goals(out)
    return out


def _spread(r: dict) -> dict:
    """A threshold row's distribution over evaluation seeds (seeds, per-seed values, interval, pooled 50 %)."""
    keys = ("evaluation_seeds", "contact_loss_per_seed_N", "foot_slip_per_seed_N", "contact_loss_ci95_N",
            "contact_loss_p50_N")
    return {k: r[k] for k in keys if k in r}


def _front(items) -> dict:
    pts: dict[str, dict] = {}
    amp = None
    for c, r in items:
        p = pts.setdefault(c.spec["label"], {"label": c.spec["label"], "family": bool(c.spec.get("family"))})
        p["evaluation_seeds"] = r["evaluation_seeds"]
        if c.kind == "threshold":
            p["contact_loss_N"] = r["contact_loss_N"]
            p["contact_loss_per_seed_N"] = r.get("contact_loss_per_seed_N", [r["contact_loss_N"]])
        else:
            p["J_A"], p["J_L"], p["lost_at_common_amplitude"] = r["J_A"], r["J_L"], r["lost"]
            p["J_A_per_seed"] = r.get("J_A_per_seed", [r["J_A"]])
            p["lost_per_seed"] = r.get("lost_per_seed", [bool(r["lost"])])
            amp = r["amplitude_N"]
    points = [p for p in pts.values() if p.get("contact_loss_N") is not None and p.get("J_A") is not None]

    def dominates(a, b):
        return (a["contact_loss_N"] >= b["contact_loss_N"] and a["J_A"] <= b["J_A"]
                and (a["contact_loss_N"] > b["contact_loss_N"] or a["J_A"] < b["J_A"]))

    family = [p for p in points if p["family"]]
    front = [p["label"] for p in family if not any(dominates(q, p) for q in family)]
    beyond = {p["label"]: not any(dominates(q, p) for q in family) for p in points if not p["family"]}
    return {"amplitude_N": amp, "points": list(pts.values()), "family_front": front,
            "on_or_beyond_front": beyond}


def welch(a: list[float], b: list[float]) -> dict:
    """Welch's unequal-variance t-test (two-sided)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return {"t": None, "p": None, "note": "needs at least two sets per controller"}
    if np.var(a) == 0 and np.var(b) == 0:
        return {"t": None, "p": None if a.mean() == b.mean() else 0.0, "note": "zero variance"}
    t, p = stats.ttest_ind(a, b, equal_var=False)
    return {"t": float(t), "p": float(p)}


def _impulse(items) -> dict:
    per_case = []
    sets: dict[str, dict[int, list[float]]] = {}
    samples: dict[str, list[dict]] = {}
    for c, r in items:
        label = c.spec["label"]
        per_case.append({"controller": label, "set": c.meta["set"], "case": c.meta["case"], "seed": c.seed,
                         "push": c.push,
                         "sign": c.meta["sign"], "reference_limit_Ns": r["reference_limit_Ns"],
                         "contact_loss_Ns": r["contact_loss_Ns"], "contact_loss_fraction": r["contact_loss_fraction"]})
        v = r["contact_loss_Ns"] if r["contact_loss_Ns"] is not None else math.inf
        sets.setdefault(label, {}).setdefault((c.seed, c.meta["set"]), []).append(v)
        samples.setdefault(label, []).extend(r["jerk_samples"])
    per_ctl = {}
    for label, s in sets.items():
        th = [min(v) for _, v in sorted(s.items())]
        per_ctl[label] = {"set_thresholds_Ns": th, "sets": [list(k) for k in sorted(s)], "mean_Ns": float(np.mean(th)),
                          "std_Ns": float(np.std(th, ddof=1)) if len(th) > 1 else 0.0}
    labels = sorted(per_ctl)
    tests = [{"a": a, "b": b, **welch(per_ctl[a]["set_thresholds_Ns"], per_ctl[b]["set_thresholds_Ns"])}
             for i, a in enumerate(labels) for b in labels[i + 1:]]
    jerk = []
    for label, smp in samples.items():
        for lo, hi in zip(IMPULSE_BINS[:-1], IMPULSE_BINS[1:], strict=True):
            sel = [x for x in smp if lo <= x["impulse_Ns"] < hi]
            if sel:
                jerk.append({"controller": label, "range_Ns": [lo, hi], "n": len(sel),
                             "J_L_mean": float(np.mean([x["J_L"] for x in sel])),
                             "J_A_mean": float(np.mean([x["J_A"] for x in sel]))})
    return {"per_case": per_case, "per_controller": per_ctl, "welch": tests, "jerk_by_range": jerk}
