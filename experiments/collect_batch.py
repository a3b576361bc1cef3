"""How many demonstrations a collection job should advance together: ``collect`` of the same episodes with each
``--batch``, the sizes alternated (the machine's speed drifts), and whether the datasets are the same byte for byte.

    python experiments/collect_batch.py --batches 25,50 --repeats 2 --out docs/results/collect_batch.json

With 100 episodes on 2 workers, ``--batch 25`` runs four jobs of 25 and ``--batch 50`` two of 50 (data/collect.py).
Writes one JSON file with every run's wall time and the datasets' digests.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from bipedbc.data.collect import collect


def dataset_digest(path: Path) -> str:
    """SHA-256 of every episode's arrays, in name order."""
    h = hashlib.sha256()
    with h5py.File(path, "r") as f:
        data = f["data"]
        for ep in sorted(data):
            for name in sorted(data[ep]):
                h.update(np.ascontiguousarray(data[ep][name][()]).tobytes())
    return h.hexdigest()


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batches", default="25,50")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    batches = [int(b) for b in args.batches.split(",")]
    runs: list[dict] = []
    for r in range(args.repeats):
        for b in batches if r % 2 == 0 else batches[::-1]:
            with tempfile.TemporaryDirectory(prefix="bipedbc-collect-batch-") as tmp:
                t0 = time.perf_counter()
                collect(Path(tmp) / "demos.h5", args.episodes, seed=0, workers=args.workers, progress=False, batch=b)
                wall = time.perf_counter() - t0
                runs.append({"batch": b, "repeat": r, "wall_s": round(wall, 2),
                             "dataset_sha256": dataset_digest(Path(tmp) / "demos.h5")})
            print(f"batch {b:4d}  {wall:6.1f} s", flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    doc = {"command": "python experiments/collect_batch.py " + " ".join(argv), "commit": commit,
           "episodes": args.episodes, "workers": args.workers, "runs": runs,
           "same_dataset": len({r["dataset_sha256"] for r in runs}) == 1,
           "wall_s": {str(b): [r["wall_s"] for r in runs if r["batch"] == b] for b in batches}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(doc["wall_s"]), "same dataset:", doc["same_dataset"])
    return 0 if doc["same_dataset"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
