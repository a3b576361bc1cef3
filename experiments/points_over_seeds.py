"""The ``points`` part over several trained models (one per training seed) and evaluation seeds, with the
intervals and goals of the multi-seed study (docs/bc.md, "Pushes away from the CoM").

    python experiments/points_over_seeds.py --models S0=DIR,S1=DIR,... --eval-seeds 0-2 --out runs/points_seeds

Every model is evaluated with frc, frc_i and teleop on the same evaluation seeds (one shared store: each
baseline case runs once). Writes ``OUT/LABEL/results.json`` per model, ``OUT/points_over_seeds.json`` (the goals
at the points judged over all models, ``goals_over_models``, and the table) and ``OUT/points_over_seeds.md``. A
cell is the mean first failing amplitude (N) over the (training seed, evaluation seed) pairs with its 95 %
nested-bootstrap interval; the baselines have one model, so their interval is over the evaluation seeds. Reruns
resume from the store.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from bipedbc.cli.parser import labelled_paths, seed_list
from bipedbc.core.errors import ConfigError
from bipedbc.evaluation.goals import goals_over_models, per_seed
from bipedbc.evaluation.protocol import POINT_PUSHES, POINTS, SuiteConfig
from bipedbc.evaluation.robustness import option_subset
from bipedbc.evaluation.seeds import nested_interval
from bipedbc.evaluation.suite import evaluate

BASELINES = ("frc", "frc_i", "teleop")


def _point(p) -> str:
    return "CoM" if p is None else f"{p[0]:g}:{p[1]:g}"


def _models(text: str) -> dict[str, Path]:
    out = labelled_paths(text, "--models", "DIR")
    for path in out.values():
        if not path.is_dir():
            raise ConfigError(f"--models: {path} is not a model directory")
    return out


def table(results: dict[str, dict]) -> list[dict]:
    """One row per (shape, point): each controller's per-(model, seed) thresholds, mean and interval."""
    rows: dict = {}
    for label, res in results.items():
        for r in res["points"]:
            if r["controller"] != "bc" and label != next(iter(results)):
                continue  # the baselines are the same in every model's file
            key = (r["shape"], _point(r["point"]))
            cell = rows.setdefault(key, {}).setdefault(r["controller"], {"groups": [], "sway_mm": []})
            cell["groups"].append([v for v in per_seed(r).values() if v is not None])
            sway = r.get("hold_sway_per_seed_m") or ([r["hold_sway_m"]] if r.get("hold_sway_m") is not None else [])
            cell["sway_mm"] += [1000 * v for v in sway if v is not None]
    out = []
    for (shape, point), cells in rows.items():
        row = {"shape": shape, "point": point}
        for ctl, c in cells.items():
            flat = [v for g in c["groups"] for v in g]
            ci = nested_interval(c["groups"])
            row[ctl] = {"mean_N": float(np.mean(flat)) if flat else None, "ci": None if ci is None else list(ci),
                        "per_model_seed_N": c["groups"],
                        "sway_median_mm": float(np.median(c["sway_mm"])) if c["sway_mm"] else None}
        out.append(row)
    return out


def markdown(doc: dict) -> str:
    ctls = [*BASELINES, "bc"]
    L = ["# The points part over training and evaluation seeds", "",
         f"`{doc['command']}` ({doc['created_utc']}); models {', '.join(doc['models'])}, evaluation seeds "
         f"{doc['evaluation_seeds']}. Cell: mean first failing amplitude (N) [95 % interval]; ramps also the median "
         "CoM sway over the last second of the hold (mm) at the largest force survived.", "",
         "| shape | point | " + " | ".join(ctls) + " |", "|---|---|" + "---|" * len(ctls)]
    for row in doc["table"]:
        cells = []
        for c in ctls:
            x = row.get(c)
            if not x or x["mean_N"] is None:
                cells.append("-")
                continue
            s = f"{x['mean_N']:.1f}" + (f" [{x['ci'][0]:.1f}, {x['ci'][1]:.1f}]" if x["ci"] else "")
            if x["sway_median_mm"] is not None:
                s += f", sway {x['sway_median_mm']:.1f} mm"
            cells.append(s)
        L.append(f"| {row['shape']} | {row['point']} | " + " | ".join(cells) + " |")
    L += ["", "| goal | verdict | estimate | 95 % interval |", "|---|---|---|---|"]
    for g in doc["goals"]:
        ci = "-" if g["ci"] is None else f"[{g['ci'][0]:.3g}, {g['ci'][1]:.3g}]"
        est = "-" if g["estimate"] is None else f"{g['estimate']:.3g}"
        L.append(f"| {g['goal']} | {g['verdict']} | {est} | {ci} |")
    return "\n".join(L) + "\n"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", required=True, help="LABEL=DIR,... one trained model per training seed")
    ap.add_argument("--eval-seeds", type=seed_list, default=(0, 1, 2))
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--points", default=None,
                    help="only these points (CoM, or X:Z as the table writes them), comma-separated")
    ap.add_argument("--shapes", default=None, help=f"only these of {', '.join(POINT_PUSHES)}, comma-separated")
    args = ap.parse_args(argv)
    try:
        models = _models(args.models)
        by_label = {_point(p): p for p in POINTS}
        points = tuple(by_label[n] for n in option_subset("points", args.points, tuple(by_label)) or by_label)
        shapes = option_subset("shapes", args.shapes, tuple(POINT_PUSHES)) or tuple(POINT_PUSHES)
    except ConfigError as e:
        print(f"points_over_seeds: {e}", file=sys.stderr)
        return 2
    store = args.out / "store"
    results = {}
    for label, model in models.items():
        print(f"=== {label}: {model} ===", flush=True)
        cfg = SuiteConfig(controllers=(*BASELINES, "bc"), model=str(model), parts=("points",),
                          evaluation_seeds=tuple(args.eval_seeds), points=points, point_pushes=shapes)
        results[label] = evaluate(cfg, args.out / label, workers=args.workers, store=store,
                                  command=" ".join(["points_over_seeds", *argv]))
    doc = {"schema": "bipedbc.points_over_seeds/1", "command": "python experiments/points_over_seeds.py " +
           " ".join(argv), "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "models": {k: str(v) for k, v in models.items()}, "evaluation_seeds": list(args.eval_seeds),
           "goals": goals_over_models(list(results.values())), "table": table(results)}
    (args.out / "points_over_seeds.json").write_text(json.dumps(doc, indent=1) + "\n")
    (args.out / "points_over_seeds.md").write_text(markdown(doc))
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
