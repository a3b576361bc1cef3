"""Where the evaluation suite's time goes: every lockstep batch of a suite run in this process (one worker), with
its episodes, its ticks, the robots stepped over those ticks and its wall time (docs/scaling.md, "Where the
suite's time goes").

    python experiments/suite_ticks.py --out runs/suite_ticks [--controllers frc,frc_i,bc,teleop] [--eval-seeds 0]

The engine is instrumented, not changed: ``Lockstep.step`` and the suite's ``run_batch`` are wrapped to count.
Writes ``OUT/suite_ticks.json`` (one row per batch, the totals) beside the suite's own results, and prints the
totals per controller.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import bipedbc.evaluation.searches as searches
import bipedbc.rollout.batch as batch
from bipedbc.cli.parser import seed_list
from bipedbc.evaluation.protocol import SuiteConfig
from bipedbc.evaluation.suite import evaluate

SMALL = 8
"""A tick with fewer robots than this pays the batch's fixed cost per tick for almost no physics."""


def instrument(rows: list[dict]) -> None:
    step, run_batch = batch.Lockstep.step, searches.run_batch
    current: dict = {}

    def counted_step(self, tau):
        n = len(self.sims)
        current["ticks"] = current.get("ticks", 0) + 1
        current["robot_ticks"] = current.get("robot_ticks", 0) + n
        current["small_ticks"] = current.get("small_ticks", 0) + (n < SMALL)
        return step(self, tau)

    def counted_run_batch(controllers, pushes, durations, seeds, **kw):
        current.clear()
        t0 = time.perf_counter()
        out = run_batch(controllers, pushes, durations, seeds, **kw)
        rows.append({"controller": controllers[0].name, "episodes": len(pushes), "wall_s": time.perf_counter() - t0,
                     "kinds": dict(collections.Counter(p[0].kind for p in pushes)), "ticks": 0, "robot_ticks": 0,
                     "small_ticks": 0, **current})
        return out

    batch.Lockstep.step = counted_step
    searches.run_batch = counted_run_batch


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--controllers", default="frc,frc_i,bc,teleop")
    ap.add_argument("--model", default="pretrained")
    ap.add_argument("--eval-seeds", type=seed_list, default=(0,))
    args = ap.parse_args(argv)
    rows: list[dict] = []
    instrument(rows)
    t0 = time.perf_counter()
    cfg = SuiteConfig(controllers=tuple(args.controllers.split(",")), model=args.model,
                      evaluation_seeds=tuple(args.eval_seeds))
    evaluate(cfg, args.out, workers=1, progress=False, command="python experiments/suite_ticks.py " + " ".join(argv))
    wall = time.perf_counter() - t0
    per: dict = {}
    for r in rows:
        p = per.setdefault(r["controller"], collections.Counter())
        p.update({k: r[k] for k in ("episodes", "ticks", "robot_ticks", "small_ticks")} | {"batches": 1})
        p["wall_s"] += r["wall_s"]
    totals = {k: sum(p[k] for p in per.values()) for k in ("batches", "episodes", "ticks", "robot_ticks",
                                                            "small_ticks", "wall_s")}
    doc = {"command": "python experiments/suite_ticks.py " + " ".join(argv), "wall_s": wall, "totals": totals,
           "per_controller": {c: dict(p) for c, p in per.items()}, "batches": rows}
    (args.out / "suite_ticks.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{'controller':12} {'batches':>7} {'episodes':>8} {'ticks':>8} {'robot-ticks':>11} {'<8 robots':>9} "
          f"{'wall s':>7}")
    for c, p in [*per.items(), ("all", totals)]:
        print(f"{c:12} {p['batches']:7d} {p['episodes']:8d} {p['ticks']:8d} {p['robot_ticks']:11d} "
              f"{p['small_ticks']:9d} {p['wall_s']:7.1f}")
    print(f"suite wall time on one worker: {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
