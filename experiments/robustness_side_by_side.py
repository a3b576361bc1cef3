"""Several robustness runs side by side (``bipedbc evaluate --robustness`` outputs): one row per variant and
measure, one column per (file, controller); a cell is the median over the evaluation seeds with its fraction of
that controller's own nominal value and the 95 % interval of the per-seed fractions. Prints Markdown; the numbers
come from the files alone (docs/robustness.md, "Training on randomised robots").

    python experiments/robustness_side_by_side.py LABEL=robustness.json [LABEL=robustness.json ...] [--controllers bc]
"""

from __future__ import annotations

import argparse
import sys

from bipedbc.cli.parser import labelled_paths
from bipedbc.core.errors import BipedbcError
from bipedbc.evaluation.robustness import load_robustness


def _cell(r: dict | None) -> str:
    if r is None:
        return ""
    if r["median"] is None:
        return "none"
    s = f"{r['median']:g}"
    if r.get("fraction_of_nominal") is not None:
        s += f" ({r['fraction_of_nominal']:.2f}"
        ci = r.get("fraction_ci")
        s += (f" [{ci[0]:.2f}, {ci[1]:.2f}])" if ci else ")")
    return s


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", metavar="LABEL=robustness.json")
    ap.add_argument("--controllers", default=None, help="only these controllers (comma-separated)")
    args = ap.parse_args(argv)
    try:
        docs = {label: load_robustness(path) for label, path in labelled_paths(args.files, "argument").items()}
    except BipedbcError as e:
        print(f"robustness_side_by_side: {e}", file=sys.stderr)
        return 2
    wanted = None if args.controllers is None else args.controllers.split(",")
    cols, rows = [], []
    for label, doc in docs.items():
        for r in doc["rows"]:
            if wanted is not None and r["controller"] not in wanted:
                continue
            if (label, r["controller"]) not in [c[:2] for c in cols]:
                cols.append((label, r["controller"], {}))
            col = next(c for c in cols if c[:2] == (label, r["controller"]))
            col[2][(r["variant"], r["measure"])] = r
            if (r["variant"], r["measure"]) not in rows:
                rows.append((r["variant"], r["measure"]))
    print("| variant | measure | " + " | ".join(f"{label}: {c}" for label, c, _ in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for variant, measure in rows:
        print(f"| {variant} | {measure} | " + " | ".join(_cell(c[2].get((variant, measure))) for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
