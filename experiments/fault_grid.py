"""What a fault does to each controller while it resists a push: every fault kind, alone, timed against a 100 ms
pulse at 25 N (0.74 of the reference limit, below every controller's nominal threshold of about 31 N), on the
nominal robot with realistic sensing. One episode per controller and fault (the sensor seed is the same for all),
so a row says what happens on that seed, not a rate: the point is which faults cost a robot its balance, which
the guard absorbs, and that none of them crashes anything (finite torques within the peak: tests/test_faults.py).

    python experiments/fault_grid.py --out docs/results/fault_grid.json   # then the Markdown table on stdout
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push

PUSH = "square:amp=25,width=0.1,start=1.0"
FAULTS = ("", "freeze:20@1.0", "spike:left_hip_abad@1.05", "imu_bias:0.05@0.5", "motor_half:left_hip_abad@0.5",
          "motor_half:left_knee@0.5", "nan@1.05", "nan:gyro@1.05", "late:5@1.02", "skip:3@1.02",
          "low_friction:left@0.5")
"""The faults (none first): the transient ones during the push, the lasting ones half a second before it."""
CONTROLLERS = ("frc", "frc_i", "teleop", "bc")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rows = []
    for fault in FAULTS:
        for c in CONTROLLERS:
            s = run_episode(c, [parse_push(PUSH)], 3.0, seed=args.seed, record=False, faults=fault,
                            model_dir="pretrained" if c == "bc" else None).summary
            rows.append({"fault": fault or "none", "controller": c, "balance_lost": s["balance_lost"],
                         "loss_reason": s["loss_reason"], "max_trunk_angle_deg": s["max_trunk_angle_deg"],
                         "guard": {k: v for k, v in s["faults"].items() if k != "injected"},
                         "bc_fallbacks": s.get("bc_fallbacks", 0)})
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"push": PUSH, "seed": args.seed, "rows": rows}, indent=2) + "\n")
    print("| fault | " + " | ".join(CONTROLLERS) + " |")
    print("|---|" + "---|" * len(CONTROLLERS))
    for fault in FAULTS:
        cells = []
        for c in CONTROLLERS:
            r = next(x for x in rows if x["fault"] == (fault or "none") and x["controller"] == c)
            cells.append(f"lost ({r['loss_reason']})" if r["balance_lost"] else
                         f"kept, {r['max_trunk_angle_deg']:.1f} deg")
        print(f"| `{fault or 'none'}` | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
