"""Every amplitude of a push, not only the ones a threshold search visits: whether the robot falls at each, and
when. A search reports the first failing amplitude it meets; where the outcome is not monotone in the amplitude (a
band of failures below amplitudes that survive), the scan shows the band and the time of each fall.

    python experiments/amplitude_scan.py --controller bc --model MODEL --push "ramp:peak={a},rise=1,hold=2,start=1" \\
        --amplitudes 5-21 --mismatch "nominal;torque_scale=0.85;trunk_com_x=-0.01" --out runs/scan.json

Each episode is the suite's threshold episode (``evaluation.threshold.push_outcome``: it ends at a foot's contact
loss or a toppled trunk, or ``RECOVERY_TIME`` after the push). One line per robot: ``A:.`` survived, ``A:X@T``
failed with its loss at T s, ``A:.@T`` survived with a balance-loss event (such as the DCM leaving the support) at T
that is not a failure.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bipedbc.cli.parser import seed_list
from bipedbc.core.errors import BipedbcError
from bipedbc.evaluation.threshold import failed, push_outcome
from bipedbc.rollout.controllers import make_controller
from bipedbc.sim.pushes import parse_push


def scan(controller: str, model: str | None, push: str, amplitudes, mismatch: str, seed: int) -> list[dict]:
    out = []
    for a in amplitudes:
        s = push_outcome(lambda: make_controller(controller, model_dir=model, seed=seed), parse_push(push.format(a=a)),
                         seed=seed, mismatch=mismatch or None)
        out.append({"amplitude": a, "failed": failed(s), "loss_time_s": s["loss_time_s"],
                    "loss_reason": s["loss_reason"]})
    return out


def line(rows: list[dict]) -> str:
    def cell(r: dict) -> str:
        when = "" if r["loss_time_s"] is None else f"@{r['loss_time_s']:.2f}"
        return f"{r['amplitude']}:{'X' if r['failed'] else '.'}{when}"

    return " ".join(cell(r) for r in rows)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", default="bc")
    ap.add_argument("--model", default=None)
    ap.add_argument("--push", required=True, help="a push spec with {a} where the amplitude goes")
    ap.add_argument("--amplitudes", type=seed_list, required=True, help="integers: 5-21 or 8,9,12")
    ap.add_argument("--mismatch", default="nominal", help="robots: mismatch specs separated by ';' (nominal: none)")
    ap.add_argument("--seed", type=int, default=0, help="evaluation seed")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    robots = ["" if r.strip() == "nominal" else r.strip() for r in args.mismatch.split(";")]
    doc = {"command": "python experiments/amplitude_scan.py " + " ".join(argv), "controller": args.controller,
           "model": args.model, "push": args.push, "seed": args.seed, "robots": {}}
    for robot in robots:
        try:
            rows = scan(args.controller, args.model, args.push, args.amplitudes, robot, args.seed)
        except BipedbcError as e:  # a malformed push or mismatch spec, a missing model
            sys.exit(f"amplitude_scan: {e}")
        doc["robots"][robot or "nominal"] = rows
        print(f"{robot or 'nominal':20s} {line(rows)}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
