"""How far ahead of its window a net should learn the operator's command: both nets trained on one study's
dataset (the study's recipe: paper MLPs, robot+felt inputs, 8 epochs of 100,000 windows, seed 0, one thread each)
with W Net's target W_ref, or both targets, taken some ms after the window's last sample, and each model measured
beside frc on the quick suite's pulses, 1 s ramp-and-hold and irregular pushes (docs/bc.md, "Cloning without the
operator's reaction time").

    python experiments/target_lead.py --data runs/reproduce/seed_0/demos.h5 --w-leads 0,30,60,90,150 \
        [--both-leads 30,60] [--eval-seeds 0-4] --out runs/target_lead

Writes ``OUT/target_lead.json`` (per model the per-seed thresholds, the impulse sets and their mean, frc's beside
them) and prints it as a markdown table. Models and evaluations resume from what ``OUT`` holds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from bipedbc.cli.parser import seed_list
from bipedbc.core.errors import BipedbcError
from bipedbc.evaluation.protocol import SuiteConfig
from bipedbc.evaluation.suite import evaluate
from bipedbc.studies.reproduce import SIZES, _train_net

PARTS = ("pulses", "ramps", "impulse")


def _leads(text: str) -> list[float]:
    if not text:
        return []
    try:
        leads = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected leads in ms like 0,60,90, got {text!r}") from None
    if any(not 0 <= v <= 200 for v in leads):
        raise argparse.ArgumentTypeError(f"expected leads from 0 to 200 ms, got {text!r}")
    return leads


def train_model(data: Path, out: Path, w_lead_ms: float, dcm_lead_ms: float) -> Path:
    """Both nets of the study's round on ``data`` (its own training job, ``reproduce._train_net``), W Net's (and
    DCM Net's) target that many ms ahead, and their fused graph."""
    from bipedbc.learning.onnx_check import export_fused_and_check

    if (out / "bc.onnx").exists():
        return out
    size = SIZES["default"]
    for net, lead in (("dcm", dcm_lead_ms), ("w", w_lead_ms)):
        _train_net((str(data), str(out), net, "robot+felt", size.epochs, size.train_windows, 0, lead / 1e3, False))
    export_fused_and_check(out)
    return out


def cells(res: dict, controller: str) -> dict:
    row = {}
    for r in res["pulses"]:
        if r["controller"] == controller:
            row[f"{r['width_ms']} ms" + (" series" if r["series"] else "")] = r["contact_loss_per_seed_N"]
    for r in res["ramps"]:
        if r["controller"] == controller:
            row[f"ramp {r['rise_s']:g} s"] = r["contact_loss_per_seed_N"]
    imp = res["impulse"]["per_controller"][controller]
    row["impulse sets (N·s)"] = [round(v, 2) for v in imp["set_thresholds_Ns"]]
    row["impulse mean (N·s)"] = round(imp["mean_Ns"], 3)
    return row


def table(doc: dict) -> str:
    rows = doc["rows"]
    cols = list(next(iter(rows.values())))
    lines = ["| model | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]
    for name, row in rows.items():
        lines.append(f"| {name} | " + " | ".join(
            " / ".join(map(str, v)) if isinstance(v, list) else str(v) for v in row.values()) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="a study's dataset (OUT/seed_K/demos.h5)")
    ap.add_argument("--w-leads", type=_leads, default=[0.0, 90.0], help="W Net leads (ms), DCM Net at 0")
    ap.add_argument("--both-leads", type=_leads, default=[], help="leads (ms) of both nets' targets")
    ap.add_argument("--eval-seeds", type=seed_list, default=(0, 1, 2, 3, 4))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    variants = {f"W {v:g} ms": (v, 0.0) for v in args.w_leads} | {f"both {v:g} ms": (v, v) for v in args.both_leads}
    store = args.out / "store"
    seeds = tuple(args.eval_seeds)
    try:
        frc = evaluate(SuiteConfig.quick(controllers=("frc",), parts=PARTS, evaluation_seeds=seeds),
                       args.out / "eval_frc", args.workers, command="target_lead frc", progress=False, store=store)
        rows = {"frc": cells(frc, "frc")}
        for name, (w, d) in variants.items():
            print(f"=== {name} ===", flush=True)
            model = train_model(args.data, args.out / name.replace(" ", "_"), w, d)
            cfg = SuiteConfig.quick(controllers=("bc",), model=str(model), parts=PARTS, evaluation_seeds=seeds)
            res = evaluate(cfg, args.out / f"eval_{model.name}", args.workers, command=f"target_lead {name}",
                           progress=False, store=store)
            rows[name] = cells(res, "bc")
    except BipedbcError as e:
        print(f"target_lead: {e}", file=sys.stderr)
        return 2
    doc = {"schema": "bipedbc.target_lead/1", "command": "python experiments/target_lead.py " + " ".join(argv),
           "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "data": str(args.data),
           "evaluation_seeds": list(seeds), "rows": rows}
    (args.out / "target_lead.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(table(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
