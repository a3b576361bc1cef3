"""The batched engine's physics through one scratch MjData (sim/scratch.py) against each episode's own MjData: the
same batch of the bench's throughput episodes (2.6 s, a 100 ms pulse each), run both ways in alternating order,
wall time per run, one process, one thread (docs/scaling.md, "Stepping through one scratch MjData").

    python experiments/scratch_speedup.py --controller frc --batches 32,64,128,256 --repeats 6

Prints each pair's episodes/s and speed-up and the median speed-up per batch size; ``--out FILE`` writes them as
JSON. A shared machine drifts by tens of percent within minutes: a pair runs seconds apart, and the median of the
pairs is what counts.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from bipedbc.rollout.batch import run_batch
from bipedbc.sim import scratch
from bipedbc.sim.pushes import parse_push
from bipedbc.studies.bench import THROUGHPUT_EPISODE_S, _one_thread

NEVER = 10**9


def timed(controller: str, model: str | None, n: int, min_batch: int) -> float:
    pushes = [[parse_push(f"square:amp={15 + (i % 10)},width=0.1,start=1.0")] for i in range(n)]
    scratch.MIN_BATCH = min_batch
    t0 = time.perf_counter()
    run_batch(controller, pushes, THROUGHPUT_EPISODE_S, seeds=list(range(n)), model_dir=model, batch=n)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="frc")
    ap.add_argument("--model", default=None)
    ap.add_argument("--batches", default="32,64,128,256")
    ap.add_argument("--repeats", type=int, default=6)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    _one_thread()
    timed(args.controller, args.model, 8, NEVER)  # warm-up: imports, caches
    result = {"controller": args.controller, "repeats": args.repeats, "batches": {}}
    for n in [int(b) for b in args.batches.split(",")]:
        pairs = []
        for rep in range(args.repeats):
            order = (1, NEVER) if rep % 2 == 0 else (NEVER, 1)  # alternate which runs first
            eps = {mb: timed(args.controller, args.model, n, mb) for mb in order}
            pairs.append({"own": eps[NEVER], "scratch": eps[1], "speed_up": eps[1] / eps[NEVER]})
            print(f"batch {n}: own {eps[NEVER]:.2f} episodes/s, scratch {eps[1]:.2f}, speed-up "
                  f"{pairs[-1]['speed_up']:.3f}", flush=True)
        median = statistics.median(p["speed_up"] for p in pairs)
        result["batches"][n] = {"pairs": pairs, "median_speed_up": median}
        print(f"batch {n}: median speed-up {median:.3f}", flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
