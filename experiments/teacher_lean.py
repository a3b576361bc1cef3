"""How the synthetic operator's parameters set the teacher's resistance: the first failing amplitude (1 N grid) of
the suite's pushes at the CoM (by default the 1 s and 2 s ramp-and-hold forces) for teleop with HumanParams fields
changed at a time, on a few evaluation seeds (docs/bc.md, "The teacher's ramp resistance").

    python experiments/teacher_lean.py --vary lean_margin=0.05,0.07,0.09,0.11 --vary lean_gain=1.0 \
        [--with lean_release_time_constant=0.05] [--row lean_margin=0.09,lean_release_time_constant=0.3] \
        [--pushes ramp_1s,ramp_2s,pulse_100ms,pulse_500ms,ramp_1s@0:0.1,impulse] [--seeds 0,1] [--out FILE]

A push name with ``@X:Z`` applies it at that trunk point (the ``points`` part's pushes). ``--table FILE`` prints a
results file as a markdown table (a row per push, a column per operator, the seeds' values in each cell).

Every threshold is the suite's search (``contact_and_slip_thresholds``) on the nominal robot with realistic
sensing; the row ``default`` is today's HUMAN. Prints one line per variant; ``--out`` writes the rows as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
from dataclasses import fields, replace
from pathlib import Path

from bipedbc.core.params import HUMAN
from bipedbc.evaluation.protocol import IMPULSE_GRID, impulse_push
from bipedbc.evaluation.threshold import (
    contact_and_slip_thresholds,
    failed,
    first_failing_amplitude,
    push_outcome,
    search_bounds,
)
from bipedbc.sim.limit import reference_limit
from bipedbc.sim.pushes import irregular_push, parse_push
from bipedbc.teleop.bfi import TeleopController, make_operator

PUSHES = {"ramp_1s": "ramp:peak=1,rise=1,hold=2,start=1", "ramp_2s": "ramp:peak=1,rise=2,hold=2,start=1",
          "pulse_100ms": "square:amp=1,width=0.1,start=1", "pulse_500ms": "square:amp=1,width=0.5,start=1"}
RAMPS = ("ramp_1s", "ramp_2s")


IMPULSE_SETS, IMPULSE_CASES = 2, 5
"""``impulse``: the quick suite's irregular pushes (push set seed 0), in N·s; each set's threshold is the minimum
over its cases, and the row shows the mean over sets and seeds beside frc's from the same search."""


def _impulse(controller, seed: int) -> float:
    """The suite's impulse thresholds of ``controller`` on one evaluation seed: the mean over sets of the set
    minimum, each case the first failing impulse on the 0.1 N·s grid."""
    sets = []
    for i in range(IMPULSE_SETS):
        firsts = []
        for j in range(IMPULSE_CASES):
            unit, sign = impulse_push(0, i, j)
            u = parse_push(unit)
            g = int(round(reference_limit(u)["reference_limit_impulse_Ns"] / IMPULSE_GRID))

            def fails(a, u=u, sign=sign):
                push = irregular_push(sign * a * IMPULSE_GRID, u.width, u.start, u.seed, u.point)
                return failed(push_outcome(controller, push, seed=seed))
            first = first_failing_amplitude(fails, *search_bounds(g))
            firsts.append(math.inf if first is None else first * IMPULSE_GRID)
        sets.append(min(firsts))
    return round(sum(sets) / len(sets), 3)


def threshold(job: tuple) -> tuple:
    change, ramp, seed = job
    if isinstance(change, str):  # a baseline controller on the same push and seed
        return change, ramp, seed, contact_and_slip_thresholds(change, parse_push(push_spec(ramp)), seed=seed,
                                                               start=8)["contact_loss_N"]
    human = replace(HUMAN, **change)
    if ramp == "impulse":
        return json.dumps(change), ramp, seed, _impulse(lambda: TeleopController(make_operator(None, seed, human)),
                                                        seed)
    if ramp == "impulse_frc":
        return json.dumps(change), ramp, seed, _impulse("frc", seed)
    r = contact_and_slip_thresholds(lambda: TeleopController(make_operator(None, seed, human)),
                                    parse_push(push_spec(ramp)), seed=seed, start=8)
    return json.dumps(change), ramp, seed, r["contact_loss_N"]


def push_spec(name: str) -> str:
    """A push of PUSHES by name, at the CoM, or at trunk point X:Z as ``name@X:Z``."""
    shape, _, point = name.partition("@")
    if shape not in PUSHES:
        raise SystemExit(f"--pushes: expected some of {', '.join(PUSHES)} (optionally @X:Z), or impulse; got {name!r}")
    return PUSHES[shape] + (f",point={point}" if point else "")


def _field(spec: str, option: str) -> tuple[str, str]:
    name, _, values = spec.partition("=")
    if name not in {f.name for f in fields(HUMAN)} or not values:
        raise SystemExit(f"{option}: expected a HumanParams field=V1,V2,..., got {spec!r}")
    return name, values


def variants(specs: list[str], common: list[str] = ()) -> list[dict]:
    """The default row, then one row per value of every ``--vary``, each with the ``--with`` fields too."""
    fixed = {}
    for spec in common:
        name, value = _field(spec, "--with")
        fixed[name] = float(value)
    out = [{}] + ([dict(fixed)] if fixed else [])
    for spec in specs:
        name, values = _field(spec, "--vary")
        out += [{**fixed, name: float(v)} for v in values.split(",")]
    return out


def rows_of(specs: list[str]) -> list[dict]:
    """One row per ``--row FIELD=V,FIELD=V``: several fields changed together."""
    out = []
    for spec in specs:
        row = {}
        for part in spec.split(","):
            name, value = _field(part, "--row")
            row[name] = float(value)
        out.append(row)
    return out


def seed_table(corner: str, labels: list[str], cols: list[dict]) -> list[str]:
    """A markdown table with a row per key of the columns (in first-seen order) and a column per label, each cell
    the per-seed values of ``cols[i][key]`` ({seed: value}); also coupling_latency.py's thresholds table."""
    keys = list(dict.fromkeys(k for c in cols for k in c))
    lines = [f"| {corner} | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for key in keys:
        cells = [", ".join(str(v) for v in c.get(key, {}).values()) for c in cols]
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def markdown_table(doc: dict) -> str:
    """A results file of this script as a markdown table: one row per push, one column per operator, each cell the
    first failing amplitudes of the seeds."""
    rows = doc["rows"]
    ml = doc.get("human", {}).get("moment_lean")
    default = "teleop" + ("" if ml is None else f" (`moment_lean` {ml:g})")
    labels = [default if not r["change"] else "teleop, " + ", ".join(f"`{k}` {v:g}" for k, v in r["change"].items())
              for r in rows]
    base = doc.get("baselines", {})
    cols = [r["first_failing_peak_N"] for r in rows] + list(base.values())
    labels += list(base)
    return "\n".join(seed_table("push", labels, cols))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", type=Path, metavar="FILE", help="print the markdown table of a results file and stop")
    ap.add_argument("--vary", action="append", default=[], metavar="FIELD=V1,V2")
    ap.add_argument("--row", action="append", default=[], metavar="FIELD=V,FIELD=V",
                    help="one more row with these fields changed together")
    ap.add_argument("--with", dest="common", action="append", default=[], metavar="FIELD=V",
                    help="a change made in every row but the default one")
    ap.add_argument("--pushes", default=",".join(RAMPS), help=f"of {', '.join(PUSHES)}, impulse")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--baselines", default="", help="controllers measured on the same pushes and seeds (frc,frc_i)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    if a.table:
        print(markdown_table(json.loads(a.table.read_text())))
        return
    seeds = [int(s) for s in a.seeds.split(",")]
    pushes = a.pushes.split(",")
    for p in pushes:
        if p != "impulse":
            parse_push(push_spec(p))
    jobs = [(v, r, s) for v in variants(a.vary, a.common) + rows_of(a.row) for r in pushes for s in seeds]
    baselines = [b for b in a.baselines.split(",") if b]
    jobs += [(b, r, s) for b in baselines for r in pushes if r != "impulse" for s in seeds]
    if "impulse" in pushes:  # frc's on the same pushes and seeds, once
        jobs = [({}, "impulse_frc", s) for s in seeds] + jobs
    rows: dict[str, dict] = {}
    base: dict[str, dict] = {}
    with mp.get_context("spawn").Pool(a.workers) as pool:
        for change, ramp, seed, first in pool.imap(threshold, jobs):
            (base if change in baselines else rows).setdefault(change, {}).setdefault(ramp, {})[seed] = first
    for change, by_ramp in rows.items():
        label = "default" if change == "{}" else change
        print(f"{label:34s} " + "  ".join(f"{r}: {' '.join(str(by_ramp[r][s]) for s in seeds)}"
                                          for r in (["impulse_frc"] if "impulse_frc" in by_ramp else []) + pushes))
    for name, by_ramp in base.items():
        print(f"{name:34s} " + "  ".join(f"{r}: {' '.join(str(by_ramp[r][s]) for s in seeds)}" for r in by_ramp))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        command = ("python experiments/teacher_lean.py" + "".join(f" --vary {v}" for v in a.vary)
                   + "".join(f" --with {c}" for c in a.common) + "".join(f" --row {r}" for r in a.row)
                   + f" --pushes {a.pushes} --seeds {a.seeds}" + (f" --baselines {a.baselines}" if baselines else ""))
        human = {f.name: getattr(HUMAN, f.name) for f in fields(HUMAN)}
        table = [{"change": json.loads(c), "first_failing_peak_N": r} for c, r in rows.items()]
        a.out.write_text(json.dumps({"command": command, "human": human, "rows": table, "baselines": base}, indent=1)
                         + "\n")


if __name__ == "__main__":
    main()
