"""``bipedbc evaluate``: the paper's evaluation (section 3) and ours, for any set of controllers.

Five parts (docs/evaluation.md has the schema of ``results.json``):

1. ``pulses`` (figure 13): square pulses at the CoM of widths 180, 150, 100, 50, 10, 300 and 500 ms,
   single, and as a series of ``SERIES_COUNT`` pulses 400 ms apart (end of one to start of the next);
   the first amplitude (1 N grid) with foot slip and with loss of foot contact (or a fall), each as a
   fraction of the push's reference limit (``bipedbc limit``).
2. ``jerk`` (table 4, eq. 6-7): one 100 ms pulse at the paper's amplitudes (21-27 N) and at fractions of
   our 100 ms reference limit (a range set by physics, not by any controller); J_L and J_A.
3. ``ramps``: ramp-and-hold forces (rise 0.5, 1, 2 s, hold 2 s), peak on a 1 N grid, as a fraction of
   the reference limit and of the static bound with lean.
4. ``front``: the FRC family (the best gain vectors of its tuning search, ``frc_family.json``), each a
   point (100 ms contact-loss threshold, J_A at a common amplitude); their Pareto front, with the
   other controllers on the same axes.
5. ``impulse`` (figures 14-15): irregular hand-like pushes at random trunk points; impulse raised on a
   0.1 N·s grid until loss of foot contact; sets of cases, the minimum per set is the set's threshold;
   mean, standard deviation and Welch's t-test between controllers; jerk costs of the survived pushes
   averaged per impulse range.

Every episode starts its push at ``PUSH_START`` and runs until ``RECOVERY_TIME`` after the push ends
(at least until the jerk window is over). Episode outcomes are cached on disk (``OUT/episodes``), so an
interrupted evaluation resumes from the episodes it finished, and a rerun with the same arguments is
instant; the searches are deterministic, so the cache never changes an answer.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from bipedbc.control.bc.controller import BCController
from bipedbc.core.errors import BipedbcError
from bipedbc.evaluation.aggregate import assemble
from bipedbc.evaluation.protocol import (
    FRONT_FRACTION,
    IMPULSE_GRID,
    PUSH_START,
    SERIES_COUNT,
    SERIES_GAP,
    Case,
    SuiteConfig,
    build_cases,
    model_id,
    spec_key,
)
from bipedbc.evaluation.provenance import provenance
from bipedbc.evaluation.report import write_report
from bipedbc.evaluation.searches import run_case, run_group
from bipedbc.evaluation.threshold import RECOVERY_TIME, SUITE_SEARCH_WIDTH
from bipedbc.rollout.cache import code_key, read_json, write_json
from bipedbc.rollout.pool import CtrlC, run_jobs


def _run_job(job) -> list[tuple[str, dict]]:
    return run_group(job[1]) if job[0] == "group" else [run_case(job[1])]


def _run_job_detached(job) -> tuple[list[tuple[str, dict]], dict[str, dict]]:
    """A job on a cluster node: run in a scratch directory of its own (no shared disk), return the case results
    and the episodes it ran (file name -> outcome) for the driver to write."""
    kind, args = job
    with tempfile.TemporaryDirectory(prefix="bipedbc-job-") as tmp:
        results = _run_job((kind, (*args[:2], tmp, *args[3:])))
        episodes = {f.name: read_json(f) for f in (Path(tmp) / "episodes").glob("*.json")}
    return results, episodes


DEFAULT_BATCH = 128
"""Episodes advanced together per worker (the batched engine, rollout.batch). A round of the full suite's searches of
one controller and seed (78 cases) fits one batch: measured on 2 workers, the single-seed full suite took 109 s with
128 (one group per controller) against 119 s with 64 (two groups each, twice the per-tick cost), the same results."""


def run_cases(cases: list[Case], cfg: SuiteConfig, out: Path, workers: int = 2, progress: bool = True,
              batch: int = DEFAULT_BATCH, cluster: str | None = None) -> dict:
    """Run every case; returns key -> result. With ``batch`` > 1 the cases of one controller run in lockstep
    groups: each search's next episode joins the group's running batch as soon as its last outcome is in
    (:func:`~bipedbc.evaluation.searches.run_group`, a stream), or, for a controller that cannot stream, each round
    every search asks for its next amplitudes (SUITE_SEARCH_WIDTH each) and the round's episodes run as batches of
    up to ``batch``; the process pool spreads the groups over ``workers``.
    With ``batch`` 1 every case runs alone, episode by episode: the same answers. With ``cluster`` the jobs are
    Ray tasks that write nothing; the driver writes their cases and episodes. Ctrl-C stops cleanly: finished
    episodes and cases stay on disk for the rerun (on a cluster, finished cases)."""
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    jobs: list[tuple] = []
    if batch <= 1:
        jobs = [("case", (c, cfg.sensing, str(out))) for c in cases]
    else:
        groups: dict[str, list[Case]] = {}
        for c in sorted(cases, key=lambda c: c.key):
            groups.setdefault(_group_key(c.spec), []).append(c)
        per_group = max(1, batch // SUITE_SEARCH_WIDTH)
        for members in groups.values():
            # as few groups as fill a batch each (a round's fixed cost per tick is shared by more episodes), split
            # evenly; a controller's cases are split over the workers only when there are fewer groups than workers
            parts = max(-(-len(members) // per_group), 1 if len(groups) >= workers else workers)
            n = -(-len(members) // parts)
            jobs += [("group", (members[i:i + n], cfg.sensing, str(out), batch))
                     for i in range(0, len(members), n)]
        jobs.sort(key=lambda j: -len(j[1][0]))  # big groups first, so the pool's tail is short
    results: dict[str, dict] = {}
    if cluster is not None:  # what is already on disk is not sent out again
        for c in cases:
            done = read_json(out / "cases" / f"{c.key}.json")
            if done is not None:
                results[c.key] = done
        jobs = _unfinished(jobs, results)
    bar = tqdm(total=len(cases), initial=len(results), unit="case", desc="evaluate", disable=not progress)
    expected = {c.key for c in cases}
    try:
        if cluster is None:
            for done in run_jobs(_run_job, jobs, workers):
                _check_keys(done, expected)
                for key, r in done:
                    results[key] = r
                bar.update(len(done))
        else:
            ctrl_c = CtrlC()
            for done, episodes in run_jobs(_run_job_detached, jobs, workers, ctrl_c=ctrl_c, cluster=cluster):
                _check_keys(done, expected)
                with ctrl_c.deferred():
                    for name, outcome in episodes.items():
                        if outcome is not None:
                            write_json(out / "episodes" / name, outcome)
                    for key, r in done:
                        write_json(out / "cases" / f"{key}.json", r)
                        results[key] = r
                bar.update(len(done))
    finally:
        bar.close()
    return results


def _check_keys(done: list[tuple[str, dict]], expected: set[str]) -> None:
    """A case key names what a case measures and the code that measures it (:func:`~bipedbc.rollout.cache.digest`),
    so a worker returns the driver's keys unless it runs other code: bipedbc's source changed while the command
    ran (a worker process started after an edit). Its results are cached under its own code; the driver's are
    not there."""
    if any(key not in expected for key, _ in done):
        raise BipedbcError("the worker processes run other code than this command: bipedbc's source changed while it "
                           "ran; rerun the command")


def _group_key(spec: dict) -> str:
    """The cases that run in lockstep groups together: one controller's; the FRC family's members together (PD
    controllers that differ only in their gains batch as one), on one robot with the same faults."""
    if spec.get("family"):
        return json.dumps({"family": True, "mismatch": spec.get("mismatch", ""), "faults": spec.get("faults", "")})
    return json.dumps(spec_key(spec), sort_keys=True)


def _unfinished(jobs: list[tuple], results: dict) -> list[tuple]:
    """The jobs with the cases not in ``results``."""
    out = []
    for kind, args in jobs:
        if kind == "group":
            members = [c for c in args[0] if c.key not in results]
            if members:
                out.append((kind, (members, *args[1:])))
        elif args[0].key not in results:
            out.append((kind, args))
    return out


def config_dict(cfg: SuiteConfig) -> dict:
    return asdict(cfg)


def evaluate(cfg: SuiteConfig, out: Path, workers: int = 2, command: str = "", progress: bool = True,
             batch: int = DEFAULT_BATCH, cluster: str | None = None, store: Path | None = None) -> dict:
    """Run the suite and write OUT/results.json, OUT/report.md and the figures. ``store`` (default OUT) holds the
    cached episodes and cases: evaluations that share one (the models of a multi-seed study) run each
    baseline's cases once."""
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    if "bc" in cfg.controllers:
        BCController(cfg.model)  # a missing or mismatched model fails here, before any episode runs
    cases = build_cases(cfg)
    store = out if store is None else store
    results = run_cases(cases, cfg, store, workers, progress, batch, cluster)
    meta = {"command": command, "seed": cfg.seed, "evaluation_seeds": list(cfg.seeds), "push_set_seed": cfg.seed,
            "sensing": cfg.sensing, "controllers": list(cfg.controllers),
            "model": cfg.model, "model_id": model_id(cfg.model) if cfg.model else None, "workers": workers,
            "batch": batch, "cluster": cluster,
            **provenance(), "code_key": code_key(),
            "config": {**config_dict(cfg), "series_count": SERIES_COUNT, "series_gap_s": SERIES_GAP,
                       "push_start_s": PUSH_START, "recovery_time_s": RECOVERY_TIME,
                       "impulse_grid_Ns": IMPULSE_GRID, "front_fraction_of_100ms_limit": FRONT_FRACTION},
            "timings": {"total_s": time.perf_counter() - t0, "cases": len(cases),
                        "episodes_on_disk": len(list((store / "episodes").glob("*.json"))),
                        "case_wall_s_by_part": _time_by_part(cases, results)}}
    res = assemble(cases, results, cfg, meta)
    write_report(res, out)
    return res


def _time_by_part(cases: list[Case], results: dict) -> dict:
    t: dict[str, float] = {}
    for c in cases:
        if c.key in results:
            t[c.part] = t.get(c.part, 0.0) + results[c.key].get("wall_s", 0.0)
    return t
