"""Sim-to-sim transfer as a table: the thresholds of several evaluations (results.json files of ``bipedbc evaluate``
or of a reproduce run's ``evaluation/``) side by side, one column per (file, controller), each cell the median
over the evaluation seeds with its 95 % interval. Prints Markdown; the numbers come from the files alone.

    python experiments/transfer_table.py LABEL=RESULTS.json [LABEL=RESULTS.json ...] [--controllers bc,frc]
"""

from __future__ import annotations

import argparse
import sys

from bipedbc.cli.parser import labelled_paths
from bipedbc.core.errors import BipedbcError
from bipedbc.evaluation.results_table import load_evaluation


def _cell(r: dict | None) -> str:
    if r is None:
        return ""
    c = r["contact_loss_N"]
    if c is None:
        return "none"
    ci = r.get("contact_loss_ci95_N")
    return f"{c:g}" + (f" [{ci[0]:g}, {ci[1]:g}]" if ci else "")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", metavar="LABEL=RESULTS.json")
    ap.add_argument("--controllers", default=None, help="only these controllers (comma-separated)")
    args = ap.parse_args(argv)
    try:
        runs = [(label, load_evaluation(path)) for label, path in labelled_paths(args.files, "argument").items()]
    except BipedbcError as e:
        print(f"transfer_table: {e}", file=sys.stderr)
        return 2
    wanted = None if args.controllers is None else args.controllers.split(",")
    cols = []
    for label, res in runs:
        ctls = list(dict.fromkeys(r["controller"] for r in res["pulses"] + res["ramps"]))
        cols += [(label, res, c) for c in ctls if wanted is None or c in wanted]
    print("| push | " + " | ".join(f"{label}: {c}" for label, _, c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    keys = []
    for _, res, _ in cols:
        keys += [("pulse", r["width_ms"], r["series"]) for r in res["pulses"]]
        keys += [("ramp", r["rise_s"], False) for r in res["ramps"]]
    for kind, x, series in dict.fromkeys(keys):
        cells = []
        for _, res, c in cols:
            rows = res["pulses"] if kind == "pulse" else res["ramps"]
            r = next((r for r in rows if r["controller"] == c and (
                (kind == "pulse" and r["width_ms"] == x and r["series"] == series) or
                (kind == "ramp" and r["rise_s"] == x))), None)
            cells.append(_cell(r))
        name = (f"{x} ms pulse" + (" series" if series else "")) if kind == "pulse" else f"ramp, {x:g} s rise"
        print(f"| {name} | " + " | ".join(cells) + " |")
    for label, res in runs:
        print(f"\n{label}: `{res['command']}`, evaluation seeds {res['evaluation_seeds']}, "
              f"mismatch {res['config'].get('mismatch') or 'none'}, commit {res.get('git_commit', '?')[:10]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
