"""Thresholds at the suite's push points, side by side for several evaluations (docs/bc.md, "Pushes away from
the CoM").

    python experiments/points_table.py LABEL=RESULTS.json [LABEL=RESULTS.json ...]

Each RESULTS.json is a ``bipedbc evaluate --parts points`` output; every controller of every file gets a column
(``LABEL:controller``). A cell is the first failing amplitude (N) with its fraction of the point's reference limit,
and, for the ramps, the CoM's peak-to-peak sway over the last second of the hold (mm) at the largest force
survived.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _point(p) -> str:
    return "CoM" if p is None else f"{p[0]:g}:{p[1]:g}"


def main(args: list[str]) -> None:
    columns, cells, rows = [], {}, []
    for arg in args:
        label, path = arg.split("=", 1)
        res = json.loads(Path(path).read_text())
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


if __name__ == "__main__":
    main(sys.argv[1:])
