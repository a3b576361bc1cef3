"""How equation 4's robot-side coupling sets the teleoperated loop's delay margin: for couplings given as rows of
TeleopParams fields, the trunk moment's rms while standing under 0..N ticks of actuation latency (frc beside
them), and the operator's first failing amplitudes (1 N grid) of the suite's CoM pushes on the nominal robot and
under the robustness grid's latency (docs/robustness.md, "Latency and the trunk loop").

    python experiments/coupling_latency.py [--row K_y=300,dcm_filter_axes=xz ...] [--ticks 0,2,3,4,5,6] \
        [--latency 0,3] [--pushes pulse_100ms,pulse_500ms,ramp_1s,ramp_2s] [--seeds 0,1,2] [--out FILE]
    python experiments/coupling_latency.py --table FILE

Rows: ``today`` (params.TELEOP), ``latency-robust`` (params.TELEOP_LATENCY_ROBUST) and one per ``--row``, each
field changed from today's (``K_x``, ``K_z``, ``K_y``, ``dcm_filter_hz``,
``dcm_filter_axes``). Every threshold is the suite's search (``contact_and_slip_thresholds``) with realistic
sensing, the synthetic operator seeded by the evaluation seed.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from teacher_lean import seed_table  # this directory: a script's own directory is on sys.path

from bipedbc.control.coupling import coupling_record
from bipedbc.core.params import TELEOP, TELEOP_LATENCY_ROBUST, TeleopParams
from bipedbc.evaluation.threshold import contact_and_slip_thresholds
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push
from bipedbc.teleop.bfi import TeleopController, make_operator

PUSHES = {"pulse_100ms": "square:amp=1,width=0.1,start=1", "pulse_500ms": "square:amp=1,width=0.5,start=1",
          "ramp_1s": "ramp:peak=1,rise=1,hold=2,start=1", "ramp_2s": "ramp:peak=1,rise=2,hold=2,start=1"}
STAND_S, SETTLE_S = 3.0, 1.5
"""Standing episodes: 3 s, the moment's rms over the time after 1.5 s."""


def coupling(row: dict) -> TeleopParams:
    k = list(TELEOP.K)
    for i, ax in enumerate("xzy"):
        if f"K_{ax}" in row:
            k[i] = float(row[f"K_{ax}"])
    rest = {f: row[f] for f in ("dcm_filter_hz", "dcm_filter_axes") if f in row}
    return replace(TELEOP, K=tuple(k), **rest)


def rows_of(specs: list[str]) -> dict[str, TeleopParams]:
    out = {"today": TELEOP, "latency-robust": TELEOP_LATENCY_ROBUST}
    for spec in specs:
        row = {}
        for part in spec.split(","):
            name, _, value = part.partition("=")
            if name not in ("K_x", "K_z", "K_y", "dcm_filter_hz", "dcm_filter_axes") or not value:
                raise SystemExit(f"--row: expected K_x|K_z|K_y|dcm_filter_hz|dcm_filter_axes=V,..., got {spec!r}")
            row[name] = value if name == "dcm_filter_axes" else float(value)
        out[spec] = coupling(row)
    return out


def _latency(ticks: int) -> str | None:
    return f"latency_ticks={ticks}" if ticks else None


def job(args: tuple) -> tuple:
    kind, label, params, ticks, what, seed = args
    make = "frc" if params is None else (lambda: TeleopController(make_operator(None, seed), params))
    if kind == "stand":
        ep = run_episode(make if isinstance(make, str) else make(), [], duration=STAND_S, seed=seed,
                         mismatch=_latency(ticks))
        moment = ep.log["wrench_my"][ep.log["t"] > SETTLE_S]
        return kind, label, ticks, what, seed, (None if ep.summary["balance_lost"] else float(np.std(moment)))
    r = contact_and_slip_thresholds(make, parse_push(PUSHES[what]), seed=seed, start=8, mismatch=_latency(ticks))
    return kind, label, ticks, what, seed, r["contact_loss_N"]


def markdown_table(doc: dict) -> str:
    """Two tables: the standing trunk moment's rms per latency, and the thresholds per push and latency."""
    stand = doc["standing_moment_rms_Nm"]
    ticks = sorted({int(t) for r in stand.values() for t in r}, key=int)
    lines = ["| loop | " + " | ".join(f"{t} ticks" for t in ticks) + " |", "|---" * (len(ticks) + 1) + "|"]
    for label, r in stand.items():
        cells = ["lost" if r[str(t)] is None else f"{r[str(t)]:.2f}" for t in ticks]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    found = doc["thresholds_N"]
    return "\n".join(lines + [""] + seed_table("push, latency", list(found), list(found.values())))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", type=Path, metavar="FILE", help="print the markdown tables of a results file and stop")
    ap.add_argument("--row", action="append", default=[], metavar="FIELD=V,FIELD=V")
    ap.add_argument("--ticks", default="0,2,3,4,5,6", help="latencies of the standing episodes (ticks)")
    ap.add_argument("--latency", default="0,3", help="latencies of the threshold searches (ticks)")
    ap.add_argument("--pushes", default=",".join(PUSHES))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    if a.table:
        print(markdown_table(json.loads(a.table.read_text())))
        return
    rows = rows_of(a.row)
    pushes = a.pushes.split(",")
    if not set(pushes) <= set(PUSHES):
        raise SystemExit(f"--pushes: expected some of {', '.join(PUSHES)}, got {a.pushes!r}")
    ticks, latency = [int(t) for t in a.ticks.split(",")], [int(t) for t in a.latency.split(",")]
    seeds = [int(s) for s in a.seeds.split(",")]
    jobs = [("stand", label, p, t, "", 0) for label, p in {"frc": None, **rows}.items() for t in ticks]
    jobs += [("search", label, p, t, push, s) for label, p in rows.items() for push in pushes for t in latency
             for s in seeds]
    stand: dict = {}
    found: dict = {}
    with mp.get_context("spawn").Pool(a.workers) as pool:
        for kind, label, t, what, seed, value in pool.imap(job, jobs):
            if kind == "stand":
                stand.setdefault(label, {})[str(t)] = value
            else:
                found.setdefault(label, {}).setdefault(f"{what}, {t} ticks", {})[str(seed)] = value
                print(f"{label:34s} {what:12s} {t} ticks seed {seed}: {value} N", flush=True)
    doc = {"command": "python experiments/coupling_latency.py" + "".join(f" --row {r}" for r in a.row)
           + f" --ticks {a.ticks} --latency {a.latency} --pushes {a.pushes} --seeds {a.seeds}",
           "couplings": {label: coupling_record(p) for label, p in rows.items()},
           "teleop": asdict(TELEOP), "standing_moment_rms_Nm": stand, "thresholds_N": found}
    print(markdown_table(doc))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
