"""The suite's goals judged over several models evaluated one by one (one ``bipedbc evaluate`` results.json per
training seed, the same suite and evaluation seeds), as ``bipedbc reproduce --seeds`` judges its own.

    python experiments/goals_over_models.py --results S0=R0/results.json,S1=R1/results.json --out goals.json

For models whose pipelines ran elsewhere or stopped before their study's evaluation (docs/bc.md, "Paper-scale
demonstrations at the points"). Writes the goals (the study's nested-bootstrap intervals) to ``--out`` and prints
them as a table; a file of another suite or other evaluation seeds is refused in one line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from bipedbc.cli.parser import labelled_paths
from bipedbc.core.errors import BipedbcError, ConfigError
from bipedbc.evaluation.goals import goals_over_models
from bipedbc.evaluation.results_table import (
    STUDY_GOALS_NOTE,
    estimate_cell,
    load_evaluation,
    verdict_cell,
)


def _results(text: str) -> dict[str, dict]:
    out = {label: load_evaluation(path) for label, path in labelled_paths(text, "--results").items()}
    first_label, first = next(iter(out.items()))
    for label, res in out.items():
        for key in ("config", "evaluation_seeds"):
            a, b = res.get(key), first.get(key)
            if key == "config" and a is not None and b is not None:
                a, b = ({k: v for k, v in c.items() if k != "model"} for c in (a, b))
            if a != b:
                raise ConfigError(f"--results: {label}'s {key} differs from {first_label}'s (another suite)")
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", required=True, help="LABEL=FILE,... one evaluate results.json per model")
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = ap.parse_args(argv)
    try:
        results = _results(args.results)
    except BipedbcError as e:
        print(f"goals_over_models: {e}", file=sys.stderr)
        return 2
    goals = goals_over_models(list(results.values()))
    doc = {"schema": "bipedbc.goals_over_models/1", "command": "python experiments/goals_over_models.py " +
           " ".join(argv), "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "models": {k: r.get("config", {}).get("model") for k, r in results.items()},
           "evaluation_seeds": next(iter(results.values())).get("evaluation_seeds"), "goals": goals}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print("| goal | verdict | estimate [95 % interval] |\n|---|---|---|")
    for g in goals:
        print(f"| {g['goal']} | {verdict_cell(g)} | {estimate_cell(g)} |")
    print(f"\n{STUDY_GOALS_NOTE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
