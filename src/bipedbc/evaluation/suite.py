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

import hashlib
import json
import multiprocessing as mp
import os
import signal
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from bipedbc.control.registry import resolve_model  # noqa: F401 (re-exported for the CLI)
from bipedbc.evaluation.jerk import WINDOW as JERK_WINDOW
from bipedbc.evaluation.jerk import jerk_costs
from bipedbc.evaluation.limit import reference_limit
from bipedbc.evaluation.threshold import FAILURE_EVENTS, RECOVERY_TIME, drive, failed, threshold_search
from bipedbc.params import ROBOT
from bipedbc.sim.pushes import Push, format_push, irregular_push, parse_push

PUSH_START = 1.0
"""When every evaluation push begins (s): the robot has stood still and BC's window is full."""
SERIES_COUNT = 3
"""Pulses in a series (the paper does not give its count)."""
SERIES_GAP = 0.4
"""Time from the end of one pulse of a series to the start of the next (s), the paper's 400 ms."""
IMPULSE_GRID = 0.1
"""Grid of the impulse search (N·s)."""
PAPER_JERK_AMPLITUDES = (21, 22, 23, 24, 25, 26, 27)
JERK_FRACTIONS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""Jerk amplitudes beyond the paper's: these fractions of the 100 ms pulse's reference limit."""
FRONT_FRACTION = 0.7
"""Common amplitude of the resistance-smoothness front: this fraction of the 100 ms reference limit."""
IMPULSE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0)
"""Impulse ranges (N·s) over which figure 15's jerk costs are averaged."""


@dataclass
class SuiteConfig:
    controllers: tuple[str, ...] = ("frc", "frc_i", "bc", "teleop")
    model: str | None = None
    sensing: str = "realistic"
    seed: int = 0
    widths_ms: tuple[int, ...] = (180, 150, 100, 50, 10, 300, 500)
    series_widths_ms: tuple[int, ...] = (180, 150, 100, 50, 10, 300, 500)
    jerk_amplitudes: tuple[int, ...] = PAPER_JERK_AMPLITUDES
    jerk_fractions: tuple[float, ...] = JERK_FRACTIONS
    ramp_rises_s: tuple[float, ...] = (0.5, 1.0, 2.0)
    ramp_hold_s: float = 2.0
    family_size: int = 30
    impulse_sets: int = 10
    impulse_cases: int = 5
    parts: tuple[str, ...] = ("pulses", "jerk", "ramps", "front", "impulse")

    @staticmethod
    def quick(**kw) -> SuiteConfig:
        """The reduced suite: fewer widths, amplitudes, family members and impulse cases; same code."""
        return SuiteConfig(widths_ms=(100, 500), series_widths_ms=(100,), jerk_amplitudes=(21, 24, 27),
                           jerk_fractions=(0.6, 0.8), ramp_rises_s=(1.0,), family_size=4, impulse_sets=2,
                           impulse_cases=3, **kw)


    @staticmethod
    def tiny(**kw) -> SuiteConfig:
        """Every part with one or two cases each: the end-to-end test of ``bipedbc reproduce --tiny``."""
        return SuiteConfig(widths_ms=(100,), series_widths_ms=(100,), jerk_amplitudes=(24,), jerk_fractions=(),
                           ramp_rises_s=(1.0,), family_size=2, impulse_sets=2, impulse_cases=1, **kw)


# ---------------------------------------------------------------- controllers in worker processes

def controller_spec(name: str, model: str | None = None) -> dict:
    spec = {"name": name, "label": name}
    if name == "bc":
        from bipedbc.control.bc import WRENCH_BOUNDS, XI_REF_BOUNDS

        spec["model"] = str(model)
        spec["model_id"] = model_id(model)
        # part of the cache key, like the model: what the guard checks and its bounds
        spec["guard"] = ["predictions"] + [round(b, 6) for b in WRENCH_BOUNDS + XI_REF_BOUNDS]
    return spec


def model_id(model: str | Path) -> str:
    """Content hash of a bc model directory (so a cached episode never outlives its model)."""
    from bipedbc.control.bc import CONTROLLER_FILE

    h = hashlib.sha256()
    files = [Path(model) / "bc.onnx", Path(model) / CONTROLLER_FILE] + [
        Path(model) / net / name for net in ("dcm", "w") for name in ("model.json", "weights.pt", "model.onnx")]
    for f in files:  # bc.onnx is what runs when present (the shipped model has nothing else but model.json)
        if f.exists():
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def build_controller(spec: dict, seed: int):
    from bipedbc.control.registry import make_controller

    if spec["name"] == "frc_gains":
        from bipedbc.control.frc import FRCController
        from bipedbc.params import FRCGains

        g = spec["gains"]
        return FRCController(FRCGains(kp=tuple(g["kp"]), kd=tuple(g["kd"]), ki_x=g.get("ki_x", 0.0)), spec["label"])
    return make_controller(spec["name"], model_dir=spec.get("model"), seed=seed)


def _spec_key(spec: dict) -> dict:
    return {k: v for k, v in spec.items() if k != "model"}


# ---------------------------------------------------------------- one episode, cached

def episode_duration(push: Push) -> float:
    return max(push.end + RECOVERY_TIME, push.start + JERK_WINDOW + 0.05)


def _episode_path(cache: Path, spec: dict, push: Push, sensing: str, seed: int, jerk: bool) -> Path:
    key_src = json.dumps([_spec_key(spec), format_push(push), sensing, seed, jerk], sort_keys=True)
    return cache / (hashlib.sha256(key_src.encode()).hexdigest()[:24] + ".json")


def _read(path: Path) -> dict | None:
    if path.exists():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            pass  # a file cut by an interruption: run it again
    return None


def _write(path: Path, obj: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj))
    tmp.replace(path)


def _outcome(push: Push, s: dict, jerk: dict | None) -> dict:
    out = {"push": format_push(push), "failed": failed(s), "foot_slip": bool(s["foot_slip"]),
           "contact_loss": s["contact_loss_time"] is not None, "max_trunk_angle_deg": s["max_trunk_angle_deg"],
           "bc_fallbacks": s.get("bc_fallbacks", 0)}
    if jerk is not None and not out["failed"]:
        out.update({k: jerk[k] for k in ("J_L", "J_A")})
    return out


def run_push(cache: Path, spec: dict, push: Push, sensing: str, seed: int, jerk: bool = False) -> dict:
    """Outcome of one push episode (and its jerk costs if ``jerk`` and survived), cached in ``cache``."""
    from bipedbc.evaluation.episode import run_episode

    path = _episode_path(cache, spec, push, sensing, seed, jerk)
    hit = _read(path)
    if hit is not None:
        return hit
    ctl = build_controller(spec, seed)
    ep = run_episode(ctl, [push], duration=episode_duration(push), seed=seed, sensing=sensing, record=jerk,
                     stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
    out = _outcome(push, ep.summary, jerk_costs(ep.log, push.start) if jerk else None)
    _write(path, out)
    return out


def run_pushes_batched(cache: Path, spec: dict, pushes: list[Push], sensing: str, seed: int, jerk: bool,
                       batch: int) -> list[dict]:
    """Outcomes of many push episodes of one controller, the uncached ones advanced together
    (:func:`bipedbc.evaluation.batch.run_batch`); same cache and same outcomes as :func:`run_push`."""
    from bipedbc.evaluation.batch import run_batch

    paths = [_episode_path(cache, spec, p, sensing, seed, jerk) for p in pushes]
    out = [_read(p) for p in paths]
    todo = [i for i, o in enumerate(out) if o is None]
    if todo:
        summaries = run_batch(lambda: build_controller(spec, seed), [[pushes[i]] for i in todo],
                              [episode_duration(pushes[i]) for i in todo], [seed] * len(todo), sensing=sensing,
                              batch=batch, stop_after_loss=0.0, stop_on=FAILURE_EVENTS, record_jerk=jerk)
        for i, s in zip(todo, summaries, strict=True):
            out[i] = _outcome(pushes[i], s, s.get("jerk"))
            _write(paths[i], out[i])
    return out


# ---------------------------------------------------------------- cases (one per search or episode)

@dataclass
class Case:
    part: str
    kind: str  # "threshold" (1 N grid), "impulse" (0.1 N·s grid) or "jerk" (one episode)
    spec: dict
    push: str  # spec string (unit amplitude for searches, the amplitude itself for jerk)
    meta: dict = field(default_factory=dict)

    @property
    def key(self) -> str:
        src = json.dumps([self.part, self.kind, _spec_key(self.spec), self.push, self.meta], sort_keys=True)
        return hashlib.sha256(src.encode()).hexdigest()[:24]


@dataclass
class _Plan:
    """One case as a search: the generator, the amplitude -> push map, and what the result says."""

    search: object
    push_at: object
    jerk: bool
    finish: object


def _plan(case: Case) -> _Plan:
    if case.kind == "threshold":
        push = parse_push(case.push)
        lim = reference_limit(push)
        limit = lim["reference_limit_N"]

        def finish(r: dict, runs: dict) -> dict:
            c, sl = r["contact_loss"], r["foot_slip"]
            return {"reference_limit_N": limit, "static_lean_N": lim["static_lean_N"],
                    "contact_loss_N": c, "foot_slip_N": sl,
                    "contact_loss_fraction": None if c is None else c / limit,
                    "foot_slip_fraction": None if sl is None else sl / limit,
                    "contact_loss_static_lean_fraction": None if c is None else c / lim["static_lean_N"],
                    "episodes": len(runs), "bc_fallbacks": int(sum(x["bc_fallbacks"] for x in runs.values())),
                    "bc_fallbacks_survived": int(sum(x["bc_fallbacks"] for x in runs.values() if not x["failed"]))}

        return _Plan(threshold_search(max(2, int(0.6 * limit)), int(4 * limit) + 20),
                     lambda a: push.scaled(float(a)), False, finish)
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

        return _Plan(threshold_search(max(2, int(0.6 * g)), 4 * g + 20, slip=False),
                     lambda a: irregular_push(sign * a * IMPULSE_GRID, unit.width, unit.start, unit.seed, unit.point),
                     True, finish)
    raise ValueError(case.kind)


def _case_done(out: Path, case: Case) -> dict | None:
    return _read(out / "cases" / f"{case.key}.json")


def _save_case(out: Path, case: Case, result: dict) -> None:
    _write(out / "cases" / f"{case.key}.json", result)


def _run_case(job: tuple[Case, str, int, str]) -> tuple[str, dict]:
    """One case, episode by episode."""
    case, sensing, seed, out_dir = job
    out = Path(out_dir)
    done = _case_done(out, case)
    if done is not None:
        return case.key, done
    cache = out / "episodes"
    t0 = time.perf_counter()
    if case.kind == "jerk":
        push = parse_push(case.push)
        r = run_push(cache, case.spec, push, sensing, seed, jerk=True)
        result = {"amplitude_N": push.amplitude, "lost": r["failed"], "J_L": r.get("J_L"), "J_A": r.get("J_A"),
                  "max_trunk_angle_deg": r["max_trunk_angle_deg"]}
    else:
        plan = _plan(case)
        runs: dict[int, dict] = {}

        def run(a: int) -> dict:
            if a not in runs:
                runs[a] = run_push(cache, case.spec, plan.push_at(a), sensing, seed, jerk=plan.jerk)
            return runs[a]

        result = plan.finish(drive(plan.search, run), runs)
    result["wall_s"] = time.perf_counter() - t0
    _save_case(out, case, result)
    return case.key, result


def _run_group(job: tuple[list[Case], str, int, str, int]) -> list[tuple[str, dict]]:
    """Searches of one controller in lockstep: each round, every unfinished search asks for its next
    amplitude and the round's uncached episodes run as one batch (one network call per tick for all
    of them). The same answers as :func:`_run_case`: the same searches over the same episodes."""
    cases, sensing, seed, out_dir, batch = job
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
        live.append([c, plan, {}, next(plan.search)])  # case, plan, runs so far, amplitude asked for
    while live:
        spec = live[0][0].spec
        answers: dict[int, dict] = {}
        for jerk in (False, True):
            items = [it for it in live if it[1].jerk == jerk]
            if items:
                pushes = [it[1].push_at(it[3]) for it in items]
                for it, o in zip(items, run_pushes_batched(cache, spec, pushes, sensing, seed, jerk, batch),
                                 strict=True):
                    answers[id(it)] = o
        still = []
        for it in live:
            c, plan, runs, a = it
            runs[a] = answers[id(it)]
            try:
                it[3] = plan.search.send(runs[a])
                still.append(it)
            except StopIteration as stop:
                result = plan.finish(stop.value, runs)
                result["wall_s"] = (time.perf_counter() - t0) / max(1, len(cases))
                _save_case(out, c, result)
                results.append((c.key, result))
        live = still
    return results


# ---------------------------------------------------------------- building the cases

def square(width_ms: int, series: bool) -> str:
    w = width_ms / 1000
    s = f"square:amp=1,width={w:g},start={PUSH_START:g}"
    return s + (f",count={SERIES_COUNT},interval={w + SERIES_GAP:g}" if series else "")


def impulse_push(seed: int, set_index: int, case_index: int) -> tuple[str, int]:
    """The unit irregular push of one impulse case (random duration, trunk point, shape, direction)."""
    rng = np.random.default_rng([seed, 14, set_index, case_index])
    hx, _, hz = ROBOT.trunk_half_size
    point = (round(float(rng.uniform(-hx, hx)), 3), round(float(rng.uniform(-hz, hz)), 3))
    duration = round(float(rng.uniform(0.1, 0.5)), 3)
    p = irregular_push(1.0, duration, PUSH_START, int(rng.integers(0, 2**31 - 1)), point=point)
    return format_push(p), 1 if rng.random() < 0.5 else -1


def family_members(size: int) -> list[dict]:
    path = Path(__file__).with_name("frc_family.json")
    members = json.loads(path.read_text())["members"][:size]
    return [{"name": "frc_gains", "label": f"frc#{m['trial']}", "gains": {"kp": m["kp"], "kd": m["kd"]},
             "trial": m["trial"]} for m in members]


def build_cases(cfg: SuiteConfig) -> list[Case]:
    specs = [controller_spec(c, cfg.model) for c in cfg.controllers]
    cases: list[Case] = []
    if "pulses" in cfg.parts:
        for series, widths in ((False, cfg.widths_ms), (True, cfg.series_widths_ms)):
            for w in widths:
                cases += [Case("pulses", "threshold", s, square(w, series), {"width_ms": w, "series": series})
                          for s in specs]
    lim100 = reference_limit(parse_push(square(100, False)))["reference_limit_N"]
    if "jerk" in cfg.parts:
        amps = sorted(set(cfg.jerk_amplitudes) | {int(round(f * lim100)) for f in cfg.jerk_fractions})
        for a in amps:
            cases += [Case("jerk", "jerk", s, f"square:amp={a},width=0.1,start={PUSH_START:g}") for s in specs]
    if "ramps" in cfg.parts:
        for rise in cfg.ramp_rises_s:
            push = f"ramp:peak=1,rise={rise:g},hold={cfg.ramp_hold_s:g},start={PUSH_START:g}"
            cases += [Case("ramps", "threshold", s, push, {"rise_s": rise}) for s in specs]
    if "front" in cfg.parts:
        amp = int(round(FRONT_FRACTION * lim100))
        for s in family_members(cfg.family_size) + specs:
            cases.append(Case("front", "threshold", s, square(100, False)))
            cases.append(Case("front", "jerk", s, f"square:amp={amp},width=0.1,start={PUSH_START:g}"))
    if "impulse" in cfg.parts:
        for i in range(cfg.impulse_sets):
            for j in range(cfg.impulse_cases):
                push, sign = impulse_push(cfg.seed, i, j)
                cases += [Case("impulse", "impulse", s, push, {"set": i, "case": j, "sign": sign}) for s in specs]
    return cases


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _CtrlC:
    """Ctrl-C that is never lost. Python raises KeyboardInterrupt wherever the main thread happens to be,
    and where that is a finaliser (``__del__``, a weakref callback) the exception is printed as "ignored"
    and the run goes on. This handler also remembers the signal, and :meth:`check` (called after each
    finished job) raises it again from a safe place."""

    def __init__(self) -> None:
        self.pressed = False

    def __enter__(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread: leave signals alone
            self._previous = None
        return self

    def _handler(self, signum, frame) -> None:
        self.pressed = True
        raise KeyboardInterrupt

    def check(self) -> None:
        if self.pressed:
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _run_job(job) -> list[tuple[str, dict]]:
    return _run_group(job[1]) if job[0] == "group" else [_run_case(job[1])]


def run_cases(cases: list[Case], cfg: SuiteConfig, out: Path, workers: int = 2, progress: bool = True,
              batch: int = 8) -> dict:
    """Run every case; returns key -> result. With ``batch`` > 1 the searches of a learned controller run in
    lockstep groups of up to ``batch`` (one batched episode round at a time); the process pool spreads
    groups and single cases over ``workers``. Ctrl-C stops cleanly: finished episodes and cases stay on
    disk for the rerun."""
    from tqdm import tqdm

    (out / "episodes").mkdir(parents=True, exist_ok=True)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    jobs: list[tuple] = []
    # lockstep groups only pay for a learned controller (one network call per tick for the group); for
    # FRC and teleop, many simulations at once only thrash the cache (bipedbc bench: 6.6 -> 3.8 episodes/s)
    singles = [c for c in cases if c.kind == "jerk" or batch <= 1 or c.spec["name"] != "bc"]
    searches = [c for c in cases if c not in singles]
    groups: dict[str, list[Case]] = {}
    for c in sorted(searches, key=lambda c: c.key):
        groups.setdefault(json.dumps(_spec_key(c.spec), sort_keys=True), []).append(c)
    for members in groups.values():
        # split a controller's searches so that both workers get some, each group at most ``batch``
        n = max(1, min(batch, -(-len(members) // max(1, workers))))
        jobs += [("group", (members[i:i + n], cfg.sensing, cfg.seed, str(out), batch))
                 for i in range(0, len(members), n)]
    jobs.sort(key=lambda j: -len(j[1][0]))  # big groups first, so the pool's tail is short
    jobs += [("case", (c, cfg.sensing, cfg.seed, str(out))) for c in singles]
    results: dict[str, dict] = {}
    bar = tqdm(total=len(cases), unit="case", desc="evaluate", disable=not progress)
    pool = mp.get_context("spawn").Pool(workers, initializer=_ignore_sigint) if workers > 1 else None
    try:
        with _CtrlC() as ctrl_c:
            it = pool.imap_unordered(_run_job, jobs) if pool else map(_run_job, jobs)
            for done in it:
                for key, r in done:
                    results[key] = r
                bar.update(len(done))
                ctrl_c.check()
    finally:
        if pool is not None:
            pool.terminate()
        bar.close()
    return results


def config_dict(cfg: SuiteConfig) -> dict:
    return asdict(cfg)


def evaluate(cfg: SuiteConfig, out: Path, workers: int = 2, command: str = "", progress: bool = True,
             batch: int = 8) -> dict:
    """Run the suite and write OUT/results.json, OUT/report.md and the figures."""
    from bipedbc import __version__
    from bipedbc.evaluation.suite_report import assemble, write_report

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    if "bc" in cfg.controllers:
        from bipedbc.control.bc import BCController

        BCController(cfg.model)  # a missing or mismatched model fails here, before any episode runs
    cases = build_cases(cfg)
    results = run_cases(cases, cfg, out, workers, progress, batch)
    meta = {"command": command, "seed": cfg.seed, "sensing": cfg.sensing, "controllers": list(cfg.controllers),
            "model": cfg.model, "model_id": model_id(cfg.model) if cfg.model else None, "workers": workers,
            "batch": batch,
            "bipedbc_version": __version__,
            "config": {**config_dict(cfg), "series_count": SERIES_COUNT, "series_gap_s": SERIES_GAP,
                       "push_start_s": PUSH_START, "recovery_time_s": RECOVERY_TIME,
                       "impulse_grid_Ns": IMPULSE_GRID, "front_fraction_of_100ms_limit": FRONT_FRACTION},
            "timings": {"total_s": time.perf_counter() - t0, "cases": len(cases),
                        "episodes_on_disk": len(list((out / "episodes").glob("*.json"))),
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
