"""The suite's searches over cached episodes: one case run episode by episode (:func:`run_case`), or the
searches of one controller in lockstep with their episodes batched (:func:`run_group`: streamed, or in rounds). All
give the same answers: the same searches over the same episodes."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bipedbc.evaluation.protocol import IMPULSE_GRID, Case, build_controller, episode_duration, spec_key
from bipedbc.evaluation.threshold import (
    FAILURE_EVENTS,
    SUITE_SEARCH_WIDTH,
    drive,
    failed,
    search_bounds,
    threshold_search,
)
from bipedbc.rollout.batch import per_episode, run_batch
from bipedbc.rollout.cache import EpisodeCache, read_json, write_json
from bipedbc.rollout.episode import run_episode
from bipedbc.rollout.jerk import jerk_costs
from bipedbc.rollout.stream import Stream, streamable
from bipedbc.sim.limit import reference_limit
from bipedbc.sim.pushes import Push, format_push, irregular_push, parse_push

STREAM = True
""":func:`run_group` runs a group's searches as one stream (:mod:`bipedbc.rollout.stream`) where its controller allows;
False: in rounds, every search's next episodes in one batch. The same answers either way
(``experiments/stream_speedup.py`` compares the two)."""

STREAM_BATCH = 48
"""Robots a stream advances at once at most; the searches beyond wait their turn. A robot-tick costs more the larger
the batch (each robot's MjData and arrays through the caches), and a full stream has no tail of nearly empty ticks
to amortise, so a stream is faster held at a few dozen robots than at a round's 78-128 (docs/scaling.md, "Continuous
batching")."""

SWAY_WINDOW = 1.0
"""The last this many seconds of a ramp's hold, over which the CoM's peak-to-peak sway is measured (s)."""


def hold_window(push: Push, t: np.ndarray) -> np.ndarray:
    """The ticks of the last SWAY_WINDOW s of a ramp's hold (a mask over ``t``)."""
    end = push.start + push.width + push.hold
    return (t >= end - SWAY_WINDOW) & (t < end)


def hold_sway(push: Push, t: np.ndarray, com_x: np.ndarray) -> float:
    """Peak-to-peak of the true CoM x over the last SWAY_WINDOW s of a ramp's hold (m): a robot leaning steadily
    into a held force has none; one that rocks back and forth has its amplitude twice."""
    sel = hold_window(push, t)
    return float(np.ptp(com_x[sel])) if sel.any() else 0.0


def _outcome(push: Push, s: dict, jerk: dict | None, log: dict | None = None) -> dict:
    out = {"push": format_push(push), "failed": failed(s), "foot_slip": bool(s["foot_slip"]),
           "contact_loss": s["contact_loss_time_s"] is not None, "max_trunk_angle_deg": s["max_trunk_angle_deg"],
           "bc_fallbacks": s.get("bc_fallbacks", 0)}
    if jerk is not None and not out["failed"]:
        out.update({k: jerk[k] for k in ("J_L", "J_A")})
    if log is not None:
        out["hold_sway_m"] = None if out["failed"] else hold_sway(push, log["t"], log["true_com_x"])
    return out


def _episode_key(spec: dict, push: Push, sensing: str, seed: int, jerk: bool, sway: bool = False) -> tuple:
    key = spec_key(spec), format_push(push), sensing, seed, jerk
    return (*key, "sway") if sway else key


def run_push(cache: Path, spec: dict, push: Push, sensing: str, seed: int, jerk: bool = False,
             sway: bool = False) -> dict:
    """Outcome of one push episode (and its jerk costs if ``jerk``, a ramp's hold sway if ``sway``, when survived),
    cached in ``cache``."""
    store, key = EpisodeCache(cache), _episode_key(spec, push, sensing, seed, jerk, sway)
    hit = store.get(*key)
    if hit is not None:
        return hit
    ctl = build_controller(spec, seed)
    ep = run_episode(ctl, [push], duration=episode_duration(push), seed=seed, sensing=sensing, record=jerk or sway,
                     stop_after_loss=0.0, stop_on=FAILURE_EVENTS, mismatch=spec.get("mismatch"),
                     faults=spec.get("faults", ""))
    out = _outcome(push, ep.summary, jerk_costs(ep.log, push.start) if jerk else None, ep.log if sway else None)
    store.put(out, *key)
    return out


def run_pushes_batched(cache: Path, spec: dict | list[dict], pushes: list[Push], sensing: str, seeds: list[int],
                       jerk: bool | list[bool], batch: int, sway: bool = False) -> list[dict]:
    """Outcomes of many push episodes (episode i with evaluation seed ``seeds[i]``) of one controller, or of one
    controller each (``spec`` a list: controllers that batch together, the FRC family, on one robot), the
    uncached ones advanced together (:func:`bipedbc.rollout.batch.run_batch`, the episodes of one controller and
    seed sharing their start; ``jerk`` for all, or per episode); same cache and same outcomes as :func:`run_push`."""
    specs, jerks = per_episode(spec, len(pushes)), per_episode(jerk, len(pushes))
    store = EpisodeCache(cache)
    keys = [_episode_key(c, p, sensing, s, j, sway) for c, p, s, j in zip(specs, pushes, seeds, jerks, strict=True)]
    out = [store.get(*k) for k in keys]
    todo = [i for i, o in enumerate(out) if o is None]
    if todo:
        robot = specs[todo[0]]
        summaries = run_batch([build_controller(specs[i], seeds[i]) for i in todo], [[pushes[i]] for i in todo],
                              [episode_duration(pushes[i]) for i in todo], [seeds[i] for i in todo], sensing=sensing,
                              batch=batch, stop_after_loss=0.0, stop_on=FAILURE_EVENTS,
                              record_jerk=[jerks[i] for i in todo],
                              mismatch=robot.get("mismatch"), faults=robot.get("faults", ""),
                              log=("t", "true_com_x") if sway else (),
                              shared_start=[(json.dumps(keys[i][0], sort_keys=True), seeds[i]) for i in todo])
        for i, s in zip(todo, summaries, strict=True):
            out[i] = _outcome(pushes[i], s, s.get("jerk"), s.get("log") if sway else None)
            store.put(out[i], *keys[i])
    return out



@dataclass
class _Plan:
    """One case as a search: the generator, the amplitude -> push map, and what the result says."""

    search: object
    push_at: object
    jerk: bool
    finish: object
    sway: bool = False


def _plan(case: Case) -> _Plan:
    if case.kind == "threshold":
        push = parse_push(case.push)
        lim = reference_limit(push)
        limit = lim["reference_limit_N"]
        sway = bool(case.meta.get("sway"))

        def finish(r: dict, runs: dict) -> dict:
            c, sl = r["contact_loss"], r["foot_slip"]
            extra = {}
            if sway:  # the sway at the largest amplitude the search saw survived
                held = [a for a, x in runs.items() if not x["failed"]]
                extra = {"hold_sway_amplitude_N": max(held) if held else None,
                         "hold_sway_m": runs[max(held)]["hold_sway_m"] if held else None}
            return {**extra, "reference_limit_N": limit, "static_lean_N": lim["static_lean_N"],
                    "contact_loss_N": c, "foot_slip_N": sl,
                    "contact_loss_fraction": None if c is None else c / limit,
                    "foot_slip_fraction": None if sl is None else sl / limit,
                    "contact_loss_static_lean_fraction": None if c is None else c / lim["static_lean_N"],
                    "episodes": len(runs), "outcomes": [[a, bool(x["failed"])] for a, x in sorted(runs.items())],
                    "bc_fallbacks": int(sum(x["bc_fallbacks"] for x in runs.values())),
                    "bc_fallbacks_survived": int(sum(x["bc_fallbacks"] for x in runs.values() if not x["failed"]))}

        return _Plan(threshold_search(*search_bounds(limit), width=SUITE_SEARCH_WIDTH),
                     lambda a: push.scaled(float(a)), False, finish, sway)
    if case.kind == "impulse":
        unit = parse_push(case.push)
        sign = case.meta["sign"]
        limit_ns = reference_limit(unit)["reference_limit_impulse_Ns"]
        g = int(round(limit_ns / IMPULSE_GRID))

        def finish(r: dict, runs: dict) -> dict:
            first = r["contact_loss"]
            return {"reference_limit_Ns": limit_ns,
                    "contact_loss_Ns": None if first is None else first * IMPULSE_GRID,
                    "contact_loss_fraction": None if first is None else first * IMPULSE_GRID / limit_ns,
                    "jerk_samples": [{"impulse_Ns": a * IMPULSE_GRID, "J_L": x["J_L"], "J_A": x["J_A"]}
                                     for a, x in sorted(runs.items()) if not x["failed"] and "J_A" in x],
                    "episodes": len(runs)}

        return _Plan(threshold_search(*search_bounds(g), slip=False, width=SUITE_SEARCH_WIDTH),
                     lambda a: irregular_push(sign * a * IMPULSE_GRID, unit.width, unit.start, unit.seed, unit.point),
                     True, finish)
    if case.kind == "jerk":  # one episode at the case's own amplitude
        push = parse_push(case.push)

        def one_round():
            (r,) = yield [push.amplitude]
            return r

        def finish(r: dict, runs: dict) -> dict:
            return {"amplitude_N": push.amplitude, "lost": r["failed"], "J_L": r.get("J_L"), "J_A": r.get("J_A"),
                    "max_trunk_angle_deg": r["max_trunk_angle_deg"]}

        return _Plan(one_round(), lambda a: push, True, finish)
    raise ValueError(case.kind)


def _case_done(out: Path, case: Case) -> dict | None:
    return read_json(out / "cases" / f"{case.key}.json")


def _save_case(out: Path, case: Case, result: dict) -> None:
    write_json(out / "cases" / f"{case.key}.json", result)


def run_case(job: tuple[Case, str, str]) -> tuple[str, dict]:
    """One case, episode by episode, with its evaluation seed."""
    case, sensing, out_dir = job
    seed = case.seed
    out = Path(out_dir)
    done = _case_done(out, case)
    if done is not None:
        return case.key, done
    cache = out / "episodes"
    t0 = time.perf_counter()
    plan = _plan(case)
    runs: dict = {}

    def run(a) -> dict:
        if a not in runs:
            runs[a] = run_push(cache, case.spec, plan.push_at(a), sensing, seed, jerk=plan.jerk, sway=plan.sway)
        return runs[a]

    result = plan.finish(drive(plan.search, run), runs)
    result["wall_s"] = time.perf_counter() - t0
    _save_case(out, case, result)
    return case.key, result


def run_group(job: tuple[list[Case], str, str, int]) -> list[tuple[str, dict]]:
    """Searches of one controller (or of controllers that batch together, on one robot) in lockstep (any evaluation
    seeds): each round, every unfinished search asks for its next amplitudes and the round's uncached episodes run
    as one batch (one network call per tick for all of them). The same answers as :func:`run_case`: the same
    searches over the same episodes."""
    cases, sensing, out_dir, batch = job
    out = Path(out_dir)
    cache = out / "episodes"
    results: list[tuple[str, dict]] = []
    live = []
    t0 = time.perf_counter()
    for c in cases:
        done = _case_done(out, c)
        if done is not None:
            results.append((c.key, done))
            continue
        plan = _plan(c)
        live.append([c, plan, {}, next(plan.search)])  # case, plan, runs so far, amplitudes asked for
    if STREAM and live and _can_stream(live[0][0].spec, live[0][0].seed):
        return results + _stream_group(live, sensing, out, batch, t0, len(cases))
    while live:
        answers: dict[tuple[int, int], dict] = {}
        # one batch for the round (the episodes that record their jerk samples among the others), one for the
        # episodes that log their hold sway
        for sway in (False, True):
            asks = [(id(it), a) for it in live if it[1].sway == sway for a in it[3]]
            if asks:
                by_id = {id(it): it for it in live}
                pushes = [by_id[i][1].push_at(a) for i, a in asks]
                seeds = [by_id[i][0].seed for i, _ in asks]
                specs = [by_id[i][0].spec for i, _ in asks]
                jerks = [by_id[i][1].jerk for i, _ in asks]
                answers.update(zip(asks, run_pushes_batched(cache, specs, pushes, sensing, seeds, jerks, batch, sway),
                                   strict=True))
        still = []
        for it in live:
            c, plan, runs, asked = it
            got = [answers[(id(it), a)] for a in asked]
            runs.update(zip(asked, got, strict=True))
            try:
                it[3] = plan.search.send(got)
                still.append(it)
            except StopIteration as stop:
                result = plan.finish(stop.value, runs)
                result["wall_s"] = (time.perf_counter() - t0) / max(1, len(cases))
                _save_case(out, c, result)
                results.append((c.key, result))
        live = still
    return results


def _can_stream(spec: dict, seed: int) -> bool:
    """Whether a group's episodes can run as one stream (:mod:`bipedbc.rollout.stream`): its controller has a batched
    form that takes rows of others, and no fault makes each episode a robot's own event."""
    return not spec.get("faults") and streamable(build_controller(spec, seed))


def _stream_group(live: list, sensing: str, out: Path, batch: int, t0: float, n_cases: int) -> list[tuple[str, dict]]:
    """:func:`run_group`'s searches with their episodes in one stream: each search's next episode joins the running
    batch as soon as its last outcome is in, instead of waiting for the round's longest episode. The same searches
    over the same episodes (each computes what it computes alone), so the same answers."""
    store = EpisodeCache(out / "episodes")
    stream = Stream(sensing, min(batch, STREAM_BATCH), stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
    waiting: dict[int, tuple[list, dict]] = {}  # a search with episodes under way -> (search, outcomes so far)
    results: list[tuple[str, dict]] = []

    def key_of(it: list, a) -> tuple:
        c, plan = it[0], it[1]
        return _episode_key(c.spec, plan.push_at(a), sensing, c.seed, plan.jerk, plan.sway)

    def ask(it: list) -> None:
        """Submit the episodes of the search's round that are not cached; advance it while all are."""
        while True:
            c, plan = it[0], it[1]
            got = {}
            for a in it[3]:
                key = key_of(it, a)
                hit = store.get(*key)
                if hit is not None:
                    got[a] = hit
                    continue
                push = plan.push_at(a)
                stream.submit((id(it), a), lambda c=c: build_controller(c.spec, c.seed),
                              (json.dumps(key[0], sort_keys=True), c.seed), [push], episode_duration(push), c.seed,
                              jerk=plan.jerk, log=plan.sway, mismatch=c.spec.get("mismatch"))
            if len(got) < len(it[3]):
                waiting[id(it)] = (it, got)
                return
            if not advance(it, [got[a] for a in it[3]]):
                return

    def advance(it: list, got: list) -> bool:
        """Send the round's outcomes; False when the search has finished (its case is saved)."""
        c, plan, runs, asked = it
        runs.update(zip(asked, got, strict=True))
        try:
            it[3] = plan.search.send(got)
            return True
        except StopIteration as stop:
            result = plan.finish(stop.value, runs)
            result["wall_s"] = (time.perf_counter() - t0) / max(1, n_cases)
            _save_case(out, c, result)
            results.append((c.key, result))
            return False

    for it in live:
        ask(it)
    for (search, a), summary in stream.results():
        it, got = waiting[search]
        plan = it[1]
        outcome = _outcome(plan.push_at(a), summary, summary.get("jerk"), summary.get("log") if plan.sway else None)
        store.put(outcome, *key_of(it, a))
        got[a] = outcome
        if len(got) == len(it[3]):
            del waiting[search]
            if advance(it, [got[x] for x in it[3]]):
                ask(it)
    return results
