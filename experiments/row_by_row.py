"""Where a batch should run its state estimate, joint torque controller and balance monitors robot by robot (the
one-robot path, floats) rather than on (B,) arrays: the wall time per tick of real batched episodes (square pulses
at the CoM, each robot its own evaluation seed) both ways, for every controller and several batch sizes. Sets
``bipedbc.control.base.ROW_BY_ROW_MAX`` (docs/scaling.md).

    python experiments/row_by_row.py [--controllers frc,teleop,bc] [--sizes 2,4,8,12,16,24,32] [--out FILE]

Both ways compute the same numbers (tests/test_batch.py); this measures only their cost. Prints one line per
controller and size; ``--out`` writes the rows as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import bipedbc.control.base as base
from bipedbc.control.bc.model_dir import PRETRAINED
from bipedbc.rollout.batch import run_batch
from bipedbc.sim.pushes import parse_push

DURATION = 2.0
"""Seconds per episode: 1 s standing, a 100 ms pulse, the recovery."""


def per_tick_ms(controller: str, size: int, row_by_row: bool, repeats: int) -> float:
    """Best of ``repeats`` runs: wall time per lockstep tick (ms) of ``size`` episodes."""
    pushes = [[parse_push(f"square:amp={4 + 3 * (i % 5)},width=0.1,start=1")] for i in range(size)]
    model = PRETRAINED if controller == "bc" else None
    saved = base.ROW_BY_ROW_MAX
    base.ROW_BY_ROW_MAX = size if row_by_row else 0
    try:
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            run_batch(controller, pushes, DURATION, list(range(size)), stop_on=(), stop_after_loss=None,
                      model_dir=model, batch=size)
            best = min(best, time.perf_counter() - t0)
    finally:
        base.ROW_BY_ROW_MAX = saved
    return best / (DURATION / 0.0018) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="frc,teleop,bc")
    ap.add_argument("--sizes", default="2,4,8,12,16,24,32")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    rows = []
    for c in a.controllers.split(","):
        for b in (int(s) for s in a.sizes.split(",")):
            arrays, rowwise = (per_tick_ms(c, b, r, a.repeats) for r in (False, True))
            rows.append({"controller": c, "batch": b, "arrays_ms_per_tick": arrays, "row_by_row_ms_per_tick": rowwise})
            print(f"{c:7s} B={b:3d}  arrays {arrays:6.3f} ms/tick  row by row {rowwise:6.3f} ms/tick  "
                  f"({arrays / rowwise:4.2f}x)", flush=True)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"command": "python experiments/row_by_row.py", "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
