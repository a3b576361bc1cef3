"""How much support is left in the holds the points' sway goal reads (docs/bc.md, "Paper-scale demonstrations at the
points"): every ramp-and-hold at the largest force a search survived, per model, point and evaluation seed, run
again with its log, and over the last second of the hold the CoM's sway beside how often the GRF QP held the lighter
foot at its preload floor (``JointTorqueParams.fz_min``: the centre of pressure as far towards the edge of the
support as the controller lets it go).

    python experiments/hold_margin.py --points runs/points_full --models f0=DIR,f1=DIR,f2=DIR \
        --controllers bc,teleop --out runs/hold_margin.json

``--points`` is the output directory of ``experiments/points_over_seeds.py`` (``OUT/LABEL/results.json`` per
model); ``--models`` names each label's model directory. The baselines are the same in every label's file, so they
are run from the first label only. The largest force survived is the first failing amplitude less 1 N (the 1 N
grid); every hold's sway is checked against the one the evaluation stored (``sway_matches`` in the output).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from bipedbc.cli.parser import labelled_paths
from bipedbc.control.bc.model_dir import ModelDir
from bipedbc.core.errors import BipedbcError, ConfigError
from bipedbc.core.params import JOINT_TORQUE
from bipedbc.evaluation.goals import load_goals
from bipedbc.evaluation.protocol import episode_duration
from bipedbc.evaluation.results_table import load_evaluation
from bipedbc.evaluation.searches import hold_sway, hold_window
from bipedbc.evaluation.threshold import failed
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push

FLOOR_TOLERANCE_N = 1e-3
"""A commanded normal force within this of the preload counts as the QP's bound being active (N)."""
AT_THE_EDGE = 0.2
"""The share of the last second with the lighter foot at its floor from which a hold counts as pressed to the edge."""
MAX_SWAY_MM = next(g["max_sway_mm"] for g in load_goals() if g["id"] == "points_sway")
"""The sway goal's bar (goals.json)."""


def _hold(controller: str, spec: str, seed: int, model: str) -> dict:
    push = parse_push(spec)
    ep = run_episode(controller, [push], duration=episode_duration(push), seed=seed, model_dir=model)
    log = ep.log
    sel = hold_window(push, log["t"])
    cmd = np.minimum(log["grf_cmd_left_z"], log["grf_cmd_right_z"])[sel]
    return {"sway_mm": 1000 * hold_sway(push, log["t"], log["true_com_x"]),
            "floor_share": float(np.mean(cmd <= JOINT_TORQUE.fz_min + FLOOR_TOLERANCE_N)),
            "lighter_foot_median_N": float(np.median(cmd)),
            "com_x_mean_mm": 1000 * float(np.mean(log["true_com_x"][sel])),
            "trunk_max_deg": float(np.degrees(np.max(np.abs(log["true_trunk_angle"][sel])))),
            "survived": not failed(ep.summary)}


def _summary(rows: list[dict]) -> dict:
    out = {}
    for ctl in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == ctl]
        edge = [r for r in mine if r["floor_share"] >= AT_THE_EDGE]
        inside = [r for r in mine if r["floor_share"] < AT_THE_EDGE]
        out[ctl] = {"holds": len(mine), "sway_5mm_or_more": sum(r["sway_mm"] >= MAX_SWAY_MM for r in mine),
                    "at_the_edge": len(edge),
                    "at_the_edge_sway_5mm_or_more": sum(r["sway_mm"] >= MAX_SWAY_MM for r in edge),
                    "inside_max_sway_mm": max((r["sway_mm"] for r in inside), default=None),
                    "touching_the_floor": sum(r["floor_share"] > 0 for r in mine),
                    "com_x_mean_mm_range": [min(r["com_x_mean_mm"] for r in mine),
                                            max(r["com_x_mean_mm"] for r in mine)]}
    return out


def _jobs(results: dict[str, dict], wanted: list[str]) -> list[tuple]:
    """One job per hold the sway goal reads: (label, controller, shape, point, seed, amplitude, push, stored sway)."""
    jobs = []
    for label, res in results.items():
        for r in res["points"]:
            ctl = r["controller"]
            if ctl not in wanted or not r["shape"].startswith("ramp") or (ctl != "bc" and label != next(iter(results))):
                continue
            one = len(r["evaluation_seeds"]) == 1  # an evaluation of one seed stores no per-seed lists
            firsts = r.get("contact_loss_per_seed_N") or ([r["contact_loss_N"]] if one else [])
            sways = r.get("hold_sway_per_seed_m") or ([r.get("hold_sway_m")] if one else [])
            if len(firsts) != len(r["evaluation_seeds"]) or len(sways) != len(firsts):
                raise ConfigError(f"--points: {label}'s results hold no per-seed thresholds and sways for "
                                  f"{ctl} {r['shape']} (an evaluation from before they were stored)")
            for seed, first, sway in zip(r["evaluation_seeds"], firsts, sways, strict=True):
                if first is None or first <= 1:
                    continue
                spec = r["push"].replace("peak=1,", f"peak={first - 1},")
                jobs.append((label, ctl, r["shape"], r["point"], seed, first - 1, spec, sway))
    return jobs


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=Path, required=True, help="experiments/points_over_seeds.py's output directory")
    ap.add_argument("--models", required=True, help="LABEL=DIR,... the model of each label")
    ap.add_argument("--controllers", default="bc", help="controllers to run (comma-separated). Default: bc")
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    ap.add_argument("--max-holds", type=int, default=None, help="run only the first N holds (a smoke test)")
    args = ap.parse_args(argv)
    try:
        models = labelled_paths(args.models, "--models", "DIR")
        results = {label: load_evaluation(args.points / label / "results.json") for label in models}
        if any(not r.get("points") for r in results.values()):
            raise ConfigError(f"--points: {args.points} holds evaluations without the points part")
        wanted = args.controllers.split(",")
        if "bc" in wanted:
            for path in models.values():
                ModelDir(path).require()
        jobs = _jobs(results, wanted)
    except BipedbcError as e:
        print(f"hold_margin: {e}", file=sys.stderr)
        return 2
    jobs = jobs[:args.max_holds] if args.max_holds is not None else jobs
    rows = []
    t0 = time.perf_counter()
    for i, (label, ctl, shape, point, seed, amp, spec, stored) in enumerate(jobs):
        h = _hold(ctl, spec, seed, str(models[label]))
        rows.append({"model": label, "controller": ctl, "shape": shape, "point": point, "seed": seed,
                     "amplitude_N": amp, "stored_sway_mm": None if stored is None else 1000 * stored, **h})
        print(f"[{i + 1}/{len(jobs)}] {label} {ctl} {shape} {point} seed {seed} {amp} N: sway {h['sway_mm']:.1f} mm, "
              f"floor {h['floor_share']:.2f}", file=sys.stderr, flush=True)
    matches = sum(r["stored_sway_mm"] is not None and abs(r["sway_mm"] - r["stored_sway_mm"]) < 0.5 for r in rows)
    doc = {"schema": "bipedbc.hold_margin/1", "command": "python experiments/hold_margin.py " + " ".join(argv),
           "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "models": {k: str(v) for k, v in models.items()}, "fz_min_N": JOINT_TORQUE.fz_min,
           "at_the_edge_share": AT_THE_EDGE, "sway_matches": [matches, len(rows)],
           "summary": _summary(rows), "holds": rows, "wall_s": time.perf_counter() - t0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    bar, edge = f"{MAX_SWAY_MM:g} mm", f"{100 * AT_THE_EDGE:g} %"
    print(f"| controller | holds | sway >= {bar} | lighter foot at its floor >= {edge} of the last second | of those, "
          f"sway >= {bar} | largest sway of the others (mm) |\n|---|---|---|---|---|---|")
    for ctl, s in doc["summary"].items():
        inside = "" if s["inside_max_sway_mm"] is None else f"{s['inside_max_sway_mm']:.1f}"
        print(f"| {ctl} | {s['holds']} | {s['sway_5mm_or_more']} | {s['at_the_edge']} | "
              f"{s['at_the_edge_sway_5mm_or_more']} | {inside} |")
    print(f"\nsway as stored by the evaluation (within 0.5 mm): {matches} of {len(rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
