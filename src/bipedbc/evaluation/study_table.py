"""A multi-seed study's thresholds and its published table (``bipedbc reproduce --seeds``, then ``bipedbc results``).

Every final model of a study and the baselines run the same suite on the same evaluation seeds, so a threshold is a
two-level sample: training seeds (the pipeline: demonstrations, training, DAgger, selection), each with its evaluation
seeds (sensor noise and bias, the operator's randomness). :func:`thresholds_over_models` gives, per push and
controller, each training seed's median and the mean over every (training, evaluation) seed pair with its 95 %
interval from the nested bootstrap the goals use (:func:`bipedbc.evaluation.seeds.nested_interval`). The baselines do
not depend on the training seed: their groups are the same evaluation seeds again, and so is their interval."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bipedbc.evaluation.seeds import nested_interval

PULSE_KEY = "contact_loss_N"
ORDER = ("frc", "frc_i", "teleop", "bc")
"""The columns of every results table: the baselines, the teacher, the cloned controller; others after them."""


def in_table_order(controllers) -> list[str]:
    seen = list(dict.fromkeys(controllers))
    return [c for c in ORDER if c in seen] + [c for c in seen if c not in ORDER]


def pulse_name(row: dict, series_count: int) -> str:
    """The table's name of a pulses row: ``100 ms square`` or ``3 x 100 ms square``."""
    w = row["width_ms"]
    return f"{series_count} x {w} ms square" if row["series"] else f"{w} ms square"


def ramp_name(row: dict) -> str:
    return f"ramp {row['rise_s']:g} s + {row['hold_s']:g} s hold"


def _summary(groups: dict[int, list], medians: dict[int, float | None], limit: float | None) -> dict:
    values = [x for g in groups.values() for x in g if x is not None]
    mean = float(np.mean(values)) if values else None
    ci = nested_interval(list(groups.values()))
    return {"per_training_seed": {str(k): v for k, v in medians.items()},
            "per_evaluation_seed": {str(k): g for k, g in groups.items()},
            "mean": mean, "ci95": None if ci is None else list(ci),
            "fraction": None if (mean is None or not limit) else mean / limit}


def thresholds_over_models(results: dict[int, dict]) -> list[dict]:
    """Per push of the suite (square pulses, ramp-and-hold forces, the irregular pushes) and per controller: every
    training seed's median threshold, each one's per-evaluation-seed values, their mean, its 95 % interval and its
    fraction of the push's reference limit. ``results``: training seed -> that seed's evaluation results.json."""
    seeds = sorted(results)
    first = results[seeds[0]]
    series_count = first["config"]["series_count"]
    out: list[dict] = []

    def rows_of(part: str, match) -> dict[int, dict[str, dict]]:
        return {k: {r["controller"]: r for r in results[k][part] if match(r)} for k in seeds}

    pulse_keys = sorted({(r["series"], r["width_ms"]) for r in first["pulses"]})
    for series, w in pulse_keys:
        by_seed = rows_of("pulses", lambda r, s=series, w=w: r["series"] == s and r["width_ms"] == w)
        out.append(_push_row("pulse", pulse_name({"series": series, "width_ms": w}, series_count), by_seed))
    for rise in sorted({r["rise_s"] for r in first["ramps"]}):
        by_seed = rows_of("ramps", lambda r, rise=rise: r["rise_s"] == rise)
        out.append(_push_row("ramp", ramp_name(next(iter(by_seed[seeds[0]].values()))), by_seed))
    per = {k: results[k]["impulse"]["per_controller"] for k in seeds}
    if per[seeds[0]]:
        ctls = list(per[seeds[0]])
        out.append({"push": "irregular pushes", "kind": "impulse", "unit": "N·s", "reference_limit": None,
                    "controllers": {c: _summary({k: per[k][c]["set_thresholds_Ns"] for k in seeds if c in per[k]},
                                                {k: per[k][c]["mean_Ns"] for k in seeds if c in per[k]}, None)
                                    for c in ctls}})
    return out


def _push_row(kind: str, name: str, by_seed: dict[int, dict[str, dict]]) -> dict:
    seeds = sorted(by_seed)
    ctls = list(by_seed[seeds[0]])
    limit = next(iter(by_seed[seeds[0]].values()))["reference_limit_N"]
    return {"push": name, "kind": kind, "unit": "N", "reference_limit": limit,
            "controllers": {c: _summary({k: by_seed[k][c].get("contact_loss_per_seed_N")
                                         or [by_seed[k][c][PULSE_KEY]] for k in seeds if c in by_seed[k]},
                                        {k: by_seed[k][c][PULSE_KEY] for k in seeds if c in by_seed[k]}, limit)
                            for c in ctls}}


def _controllers(rows: list[dict]) -> list[str]:
    return in_table_order(c for r in rows for c in r["controllers"])


def _cell(c: dict | None, unit: str) -> str:
    if c is None or c["mean"] is None:
        return "" if c is None else "none"
    ci = c["ci95"]
    txt = f"{c['mean']:.3g}" + ("" if ci is None else f" [{ci[0]:.3g}, {ci[1]:.3g}]")
    if c["fraction"] is not None:
        txt += f" ({c['fraction']:.2f})"
    per = list(c["per_training_seed"].values())
    if len(per) > 1 and len(set(per)) > 1:  # a controller that depends on the training seed: each seed's median
        txt += "; seeds " + " / ".join(f"{v:.3g}" for v in per)
    return txt


def thresholds_table(rows: list[dict]) -> list[str]:
    ctls = _controllers(rows)
    L = ["| push | reference limit | " + " | ".join(ctls) + " |", "|---" * (len(ctls) + 2) + "|"]
    for r in rows:
        lim = "" if r["reference_limit"] is None else f"{r['reference_limit']:.1f} {r['unit']}"
        name = r["push"] + (f" ({r['unit']})" if r["kind"] == "impulse" else "")
        L.append(f"| {name} | {lim} | " + " | ".join(_cell(r["controllers"].get(c), r["unit"]) for c in ctls) + " |")
    return L


THRESHOLDS_NOTE = ("First amplitude (N, 1 N grid) at which a foot loses contact or the robot topples, and its "
                   "fraction of the push's reference limit; irregular pushes: the impulse threshold of each set "
                   "(N·s, 0.1 N·s grid). Each cell: the mean over every training seed and evaluation seed, its 95 % "
                   "interval (nested bootstrap: training seeds, then their evaluation seeds) and its fraction of the "
                   "limit; where a controller depends on the training seed (bc), each training seed's median after "
                   "it. The baselines do not: their interval is over the evaluation seeds alone.")


def _seeds(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def study_source_line(study: dict, path: Path) -> str:
    commit = study.get("git_commit")
    made = "unknown commit" if commit is None else f"commit {commit[:10]}" + (
        " (with local changes)" if study.get("git_dirty") else "")
    failed = study.get("failed_seeds") or {}
    return (f"From `{path}`: multi-seed study run {study.get('created_utc', '(date not recorded)')}, {made}, "
            f"bipedbc {study.get('bipedbc_version')}; size {study['size']}, sensing {study['sensing']}; training "
            f"seeds {_seeds(study['finished_seeds'])} ({len(study['finished_seeds'])} of "
            f"{len(study['training_seeds'])} finished" + (f"; failed: {_seeds(sorted(map(int, failed)))}" if failed
                                                          else "")
            + f"), evaluation seeds {_seeds(study['evaluation_seeds'])}; "
            f"command `{study.get('command', 'bipedbc reproduce --seeds ' + _seeds(study['training_seeds']))}`"
            + (f"; {study['total_s'] / 60:.1f} min" if study.get("total_s") else "") + ".")
