"""The evaluation suite with its searches streamed (rollout/stream.py) against the same suite in rounds, in one
process each (docs/scaling.md, "Continuous batching"): wall time per mode and repeat, alternating the modes so that a
noisy machine affects both alike, and whether every case's result is the same.

    python experiments/stream_speedup.py --out docs/results/stream_speedup.json [--controllers frc,frc_i,bc,teleop]
        [--repeats 1] [--workers 1]

Each run evaluates into a fresh directory (nothing cached). Writes OUT (JSON) and prints one line per run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import bipedbc.evaluation.searches as searches
from bipedbc.evaluation.protocol import SuiteConfig
from bipedbc.evaluation.provenance import provenance
from bipedbc.evaluation.suite import evaluate


def _cases(out: Path) -> dict:
    """Every case's result without its wall time."""
    return {f.stem: {k: v for k, v in json.loads(f.read_text()).items() if k != "wall_s"}
            for f in sorted((out / "cases").glob("*.json"))}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--controllers", default="frc,frc_i,bc,teleop")
    ap.add_argument("--model", default="pretrained")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--small", action="store_true", help="a suite of small groups: 100 and 500 ms pulses, the 100 ms "
                    "series, the ramps and one impulse set of three pushes (9 searches per controller)")
    ap.add_argument("--stream-batch", type=int, default=None, help="searches.STREAM_BATCH (default the code's)")
    args = ap.parse_args(argv)
    small = dict(widths_ms=(100, 500), series_widths_ms=(100,), parts=("pulses", "ramps", "impulse"),
                 impulse_sets=1, impulse_cases=3) if args.small else {}
    cfg = SuiteConfig(controllers=tuple(args.controllers.split(",")), model=args.model, **small)
    if args.stream_batch is not None:
        searches.STREAM_BATCH = args.stream_batch
    runs, results = [], {}
    for r in range(args.repeats):
        for mode in ((True, False) if r % 2 == 0 else (False, True)):
            searches.STREAM = mode
            with tempfile.TemporaryDirectory(prefix="bipedbc-stream-") as tmp:
                t0 = time.perf_counter()
                evaluate(cfg, Path(tmp), workers=args.workers, progress=False)
                wall = time.perf_counter() - t0
                results.setdefault(mode, _cases(Path(tmp)))
            name = "stream" if mode else "rounds"
            runs.append({"mode": name, "repeat": r, "wall_s": wall})
            print(f"{name:7} repeat {r}: {wall:.1f} s", flush=True)
    med = {m: statistics.median(x["wall_s"] for x in runs if x["mode"] == m) for m in ("stream", "rounds")}
    same = results[True] == results[False]
    doc = {"command": "python experiments/stream_speedup.py " + " ".join(argv), **provenance(),
           "controllers": cfg.controllers, "parts": cfg.parts, "stream_batch": searches.STREAM_BATCH,
           "workers": args.workers, "runs": runs, "median_wall_s": med,
           "speedup": med["rounds"] / med["stream"], "cases": len(results[True]), "same_results": same}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"median: stream {med['stream']:.1f} s, rounds {med['rounds']:.1f} s, {doc['speedup']:.2f}x; "
          f"{doc['cases']} cases, same results: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
