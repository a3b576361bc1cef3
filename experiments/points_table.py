"""Thresholds at the suite's push points, side by side for several evaluations (docs/bc.md, "Pushes away from
the CoM").

    python experiments/points_table.py LABEL=RESULTS.json [LABEL=RESULTS.json ...]

Each RESULTS.json is a ``bipedbc evaluate --parts points`` output; every controller of every file gets a column
(``LABEL:controller``). A cell is the first failing amplitude (N) with its fraction of the point's reference limit,
and, for the ramps, the CoM's peak-to-peak sway over the last second of the hold (mm) at the largest force
survived.
"""

from __future__ import annotations

import sys

from bipedbc.cli.parser import labelled_paths
from bipedbc.core.errors import BipedbcError
from bipedbc.evaluation.results_table import load_evaluation


def _point(p) -> str:
    return "CoM" if p is None else f"{p[0]:g}:{p[1]:g}"


def main(args: list[str]) -> int:
    try:
        runs = {label: load_evaluation(path) for label, path in labelled_paths(args, "argument").items()}
        missing = [label for label, res in runs.items() if not res.get("points")]
        if missing:
            raise BipedbcError(f"{', '.join(missing)}: no points part in the file (bipedbc evaluate --parts points)")
    except BipedbcError as e:
        print(f"points_table: {e}", file=sys.stderr)
        return 2
    columns, cells, rows = [], {}, []
    for label, res in runs.items():
        for r in res["points"]:
            col = f"{label}:{r['controller']}"
            if col not in columns:
                columns.append(col)
            row = (r["shape"], _point(r["point"]))
            if row not in rows:
                rows.append(row)
            sway = r.get("hold_sway_m")
            cell = f"{r['contact_loss_N']:g} ({r['contact_loss_fraction']:.2f})"
            if sway is not None:
                cell += f", sway {sway * 1000:.1f} mm"
            cells[(row, col)] = cell
    print("| shape | point | " + " | ".join(columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for row in rows:
        print(f"| {row[0]} | {row[1]} | " + " | ".join(cells.get((row, c), "") for c in columns) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
