"""Two evaluations of one controller side by side, paired by case and evaluation seed.

    python examples/compare_models.py A/results.json B/results.json [--controller bc] [--names A,B]

For every pulse and ramp-and-hold case: each model's median threshold over the evaluation seeds and the
median of the paired differences B - A (the same push, the same seed) with its 95 % bootstrap interval;
then the impulse threshold (mean over sets, paired by set), the angular jerk of the jerk pulses and
fallback ticks. Both files must come from ``bipedbc evaluate`` on the same suite and the same evaluation
seeds (say, a distilled student against its teacher: docs/bc.md). Markdown on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from bipedbc.evaluation.seeds import interval


def _load(path: str) -> dict:
    try:
        res = json.loads(open(path).read())
    except (OSError, ValueError) as e:
        sys.exit(f"error: {path}: not readable as JSON ({e})")
    if res.get("schema") != "bipedbc.evaluate/1":
        sys.exit(f"error: {path}: not a bipedbc evaluate results.json")
    return res


def _ci(values) -> str:
    ci = interval(values, np.median)
    return "n/a" if ci is None else f"[{ci[0]:+.1f}, {ci[1]:+.1f}]"


def _median(values) -> str:
    v = [x for x in values if x is not None]
    return f"{np.median(v):.1f}" if v else "-"


def _rows(res: dict, part: str, ctl: str) -> dict:
    key = (lambda r: (r["width_ms"], r["series"])) if part == "pulses" else (lambda r: r["rise_s"])
    return {key(r): r for r in res[part] if r["controller"] == ctl}


def compare(a: dict, b: dict, ctl: str, names: tuple[str, str]) -> list[str]:
    if a["evaluation_seeds"] != b["evaluation_seeds"]:
        sys.exit(f"error: the evaluations used different seeds ({a['evaluation_seeds']}, {b['evaluation_seeds']})")
    L = [f"Evaluation seeds {a['evaluation_seeds']}; thresholds in N (first amplitude lost, 1 N grid); "
         f"difference = {names[1]} - {names[0]} on the same push and seed, median and 95 % bootstrap interval.", "",
         f"| case | {names[0]} | {names[1]} | difference | interval |", "|---|---|---|---|---|"]
    for part in ("pulses", "ramps"):
        ra, rb = _rows(a, part, ctl), _rows(b, part, ctl)
        for k in sorted(set(ra) & set(rb), key=str):
            pa, pb = ra[k]["contact_loss_per_seed_N"], rb[k]["contact_loss_per_seed_N"]
            diff = [y - x for x, y in zip(pa, pb, strict=True) if x is not None and y is not None]
            name = (f"{k[0]} ms {'series' if k[1] else 'pulse'}" if part == "pulses"
                    else f"{k:g} s ramp-and-hold")
            L.append(f"| {name} | {_median(pa)} | {_median(pb)} | "
                     f"{np.median(diff) if diff else float('nan'):+.1f} | {_ci(diff)} |")
    imp = []
    for res in (a, b):
        per = res["impulse"]["per_controller"].get(ctl) if res.get("impulse") else None
        imp.append(per)
    if all(imp):
        da = dict(zip(map(tuple, imp[0]["sets"]), imp[0]["set_thresholds_Ns"], strict=True))
        db = dict(zip(map(tuple, imp[1]["sets"]), imp[1]["set_thresholds_Ns"], strict=True))
        diff = [db[s] - da[s] for s in sorted(set(da) & set(db))]
        ci = interval(diff)
        L.append(f"| irregular pushes, mean over sets (N·s) | {imp[0]['mean_Ns']:.2f} | {imp[1]['mean_Ns']:.2f} | "
                 f"{np.mean(diff):+.2f} | " + ("n/a" if ci is None else f"[{ci[0]:+.2f}, {ci[1]:+.2f}]") + " |")
    ja = {r["amplitude_N"]: r for r in a["jerk"] if r["controller"] == ctl}
    jb = {r["amplitude_N"]: r for r in b["jerk"] if r["controller"] == ctl}
    ratios = [np.median(jb[k]["J_A_per_seed"]) / np.median(ja[k]["J_A_per_seed"])
              for k in sorted(set(ja) & set(jb)) if not ja[k]["lost"] and not jb[k]["lost"]]
    if ratios:
        L += ["", f"Angular jerk J_A, {names[1]} / {names[0]} at the same pulse (median over seeds): "
                  + ", ".join(f"{r:.2f}" for r in ratios) + "."]
    fb = [sum(r.get("bc_fallbacks", 0) or 0 for r in res["pulses"] + res["ramps"] if r["controller"] == ctl)
          for res in (a, b)]
    L += ["", f"Fallback ticks in pulses and ramps: {names[0]} {fb[0]}, {names[1]} {fb[1]}."]
    return L


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--controller", default="bc")
    p.add_argument("--names", default="A,B", help="column names for A and B. Default: A,B")
    args = p.parse_args()
    names = tuple(args.names.split(","))
    if len(names) != 2:
        sys.exit("error: --names takes two comma-separated names")
    print("\n".join(compare(_load(args.a), _load(args.b), args.controller, names)))


if __name__ == "__main__":
    main()
