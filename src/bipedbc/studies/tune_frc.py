"""Honest tuning of the conventional controllers (``bipedbc tune-frc``).

The FRC baseline is only as fair as its gains, so they are searched, not guessed:

- objective: the mean, over a *tuning* push set disjoint from the evaluation set, of the largest
  amplitude survived without loss of foot contact (1 N grid) as a fraction of that push's reference
  limit (``bipedbc limit``); ``realistic`` sensing;
- constraint (calmness a real robot imposes): standing still for 3 s under sensor noise, the
  standard deviation of every joint torque stays below ``JITTER_BOUND`` (N·m);
- search: Optuna's TPE sampler (seeded) over log-uniform gain ranges, a documented hand-chosen start
  (``START_GAINS``) enqueued as the first trial, so the same command reproduces the same gains;
  SQLite storage, so an interrupted search resumes where it stopped and several workers can share one
  study.

The best feasible gains are written to ``OUT/<controller>_best.json`` together with a snippet for
``core/params.py`` (the one place the gains live).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import optuna

from bipedbc.control.frc import FRCController
from bipedbc.core.params import FRC_GAINS, FRC_I_GAINS, FRCGains
from bipedbc.evaluation.calmness import standing_torque_jitter
from bipedbc.evaluation.threshold import failed, first_failing_amplitude, push_outcome, search_bounds
from bipedbc.rollout.pool import WorkerPool, run_jobs
from bipedbc.sim.limit import reference_limit
from bipedbc.sim.pushes import parse_push

TUNING_PUSHES = (
    "square:amp=1,width=0.03,start=0.5",
    "square:amp=1,width=0.07,start=0.5",
    "square:amp=1,width=0.12,start=0.5",
    "square:amp=1,width=0.25,start=0.5",
    "square:amp=1,width=0.07,start=0.5,count=3,interval=0.4",
    "ramp:peak=1,rise=0.75,hold=1.5,start=0.5",
)
"""Pushes used for tuning: widths and a rise time that the evaluation suite (10, 50, 100, 150, 180,
300, 500 ms pulses; 0.5, 1, 2 s rises) does not use."""

JITTER_BOUND = 0.25
"""Calmness constraint: max over joints of the torque standard deviation while standing still under
``realistic`` sensing (N·m): 1.5 % of peak and 3.6 % of continuous torque. Estimate of what a small
robot tolerates without audible chatter and needless heating."""

START_GAINS = FRCGains(kp=(900.0, 2500.0, 120.0), kd=(90.0, 120.0, 8.0), ki_x=4000.0)
"""First trial of every search: hand-chosen gains (CoM x at about 2 Hz, critically damped; stiff height;
trunk at about 9 Hz). Fixed here, not read from core/params.py, so a rerun reproduces the study."""

SPACE = {
    "kp_x": (100.0, 5000.0), "kd_x": (5.0, 300.0),
    "kp_z": (500.0, 10000.0), "kd_z": (10.0, 500.0),
    "kp_y": (10.0, 500.0), "kd_y": (0.5, 40.0),
}
SPACE_I = {"ki_x": (200.0, 20000.0)}


def gains_from(params: dict, base: FRCGains) -> FRCGains:
    return FRCGains(kp=(params["kp_x"], params["kp_z"], params["kp_y"]),
                    kd=(params["kd_x"], params["kd_z"], params["kd_y"]),
                    ki_x=params.get("ki_x", 0.0), integral_limit=base.integral_limit)


def params_from(g: FRCGains, integral: bool) -> dict:
    out = {"kp_x": g.kp[0], "kd_x": g.kd[0], "kp_z": g.kp[1], "kd_z": g.kd[1], "kp_y": g.kp[2], "kd_y": g.kd[2]}
    if integral:
        out["ki_x"] = g.ki_x
    return out


def torque_jitter(gains: FRCGains, name: str, seed: int = 1) -> float:
    """Standing joint-torque jitter of FRC with ``gains`` (N·m), see :mod:`calmness`."""
    return standing_torque_jitter(FRCController(gains, name), seed=seed)


def _threshold_job(job: tuple) -> float:
    """Fraction of the reference limit survived for one tuning push (run in a worker process)."""
    gains, name, spec, sensing, seed = job
    push = parse_push(spec)
    limit = reference_limit(push)["reference_limit_N"]
    start, cap = search_bounds(limit)
    first = first_failing_amplitude(
        lambda a: failed(push_outcome(lambda: FRCController(gains, name), push.scaled(float(a)), sensing, seed)),
        start=start, max_amp=cap)
    survived = (first - 1) if first is not None else cap
    return survived / limit


class _RayPool:
    """The tuning pushes of a trial as Ray tasks (``--cluster``): the interface of WorkerPool that score uses."""

    def __init__(self, cluster: str):
        self.cluster = cluster

    def map(self, fn, jobs) -> list:
        return list(run_jobs(fn, jobs, 1, ordered=True, cluster=self.cluster))

    def close(self) -> None:
        pass


def score(gains: FRCGains, name: str, pool=None, sensing: str = "realistic", seed: int = 0) -> dict:
    jobs = [(gains, name, spec, sensing, seed) for spec in TUNING_PUSHES]
    fractions = (pool or WorkerPool(1)).map(_threshold_job, jobs)
    return {"objective": float(np.mean(fractions)), "fractions": dict(zip(TUNING_PUSHES, fractions, strict=False))}


FAMILY_SIZE = 30


def family_from_study(feasible: list, base: FRCGains, size: int = FAMILY_SIZE) -> dict:
    """The best ``size`` feasible gain vectors of a tuning study: the FRC family whose
    resistance-smoothness front the evaluation suite draws (``bipedbc evaluate``, part 4)."""
    best = sorted(feasible, key=lambda t: -t.value)[:size]
    return {"description": f"best {len(best)} trials (by mean fraction of the limit on TUNING_PUSHES) that met "
                           f"the {JITTER_BOUND} N·m jitter bound, from bipedbc tune-frc",
            "tuning_pushes": list(TUNING_PUSHES),
            "members": [{"trial": t.number, "objective": t.value, "jitter_Nm": t.user_attrs["jitter"],
                         "kp": list(gains_from(t.params, base).kp), "kd": list(gains_from(t.params, base).kd),
                         "ki_x": gains_from(t.params, base).ki_x} for t in best]}


def run_tune_frc(controller: str = "frc", trials: int = 120, out: Path = Path("runs/tune_frc"),
               storage: str | None = None, study_name: str | None = None, seed: int = 0, workers: int = 2,
               cluster: str | None = None) -> dict:
    """The gain search of ``bipedbc tune-frc``: ``trials`` in all (a rerun resumes the study in ``storage``,
    default ``sqlite:///OUT/<controller>.db``); writes OUT/<controller>_best.json and _family.json."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    name = controller
    integral = name == "frc_i"
    base = FRC_I_GAINS if integral else FRC_GAINS
    space = {**SPACE, **(SPACE_I if integral else {})}
    out.mkdir(parents=True, exist_ok=True)
    storage = storage or f"sqlite:///{out / (name + '.db')}"
    study = optuna.create_study(
        study_name=study_name or f"tune_{name}", storage=storage, direction="maximize", load_if_exists=True,
        sampler=optuna.samplers.TPESampler(seed=seed),
    )
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        study.enqueue_trial(params_from(START_GAINS, integral))
    remaining = max(0, trials - len(done))
    print(f"study {study.study_name} in {storage}: {len(done)} trials done, {remaining} to go "
          f"({len(TUNING_PUSHES)} tuning pushes each, jitter bound {JITTER_BOUND} N·m)")
    pool = WorkerPool(workers) if cluster is None else _RayPool(cluster)

    def objective(trial) -> float:
        t0 = time.perf_counter()
        params = {k: trial.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}
        gains = gains_from(params, base)
        jitter = torque_jitter(gains, name)
        trial.set_user_attr("jitter", jitter if np.isfinite(jitter) else 1e9)
        trial.set_user_attr("jitter_excess", (jitter if np.isfinite(jitter) else 1e9) - JITTER_BOUND)
        trial.set_constraint("jitter", trial.user_attrs["jitter_excess"])
        if jitter > JITTER_BOUND:
            trial.set_user_attr("fractions", {})
            value = 0.0
        else:
            s = score(gains, name, pool, seed=seed)
            trial.set_user_attr("fractions", s["fractions"])
            value = s["objective"]
        print(f"trial {trial.number:3d}: objective {value:.3f}  jitter {jitter:.3f} N·m  "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        return value

    try:
        if remaining:
            study.optimize(objective, n_trials=remaining, show_progress_bar=False)
    except KeyboardInterrupt:
        print("interrupted: finished trials are kept in the study; rerun the same command to resume")
    finally:
        pool.close()
    feasible = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE
                and t.user_attrs.get("jitter_excess", 1.0) <= 0.0]
    if not feasible:
        raise RuntimeError("no trial met the calmness constraint")
    best = max(feasible, key=lambda t: t.value)
    gains = gains_from(best.params, base)
    result = {
        "controller": name, "trial": best.number, "objective_mean_fraction_of_limit": best.value,
        "jitter_Nm": best.user_attrs["jitter"], "jitter_bound_Nm": JITTER_BOUND,
        "fractions_by_push": best.user_attrs["fractions"], "params": best.params,
        "gains": {"kp": list(gains.kp), "kd": list(gains.kd), "ki_x": gains.ki_x},
        "tuning_pushes": list(TUNING_PUSHES), "trials_complete": len(study.trials), "storage": storage,
    }
    (out / f"{name}_best.json").write_text(json.dumps(result, indent=2) + "\n")
    family = family_from_study(feasible, base)
    (out / f"{name}_family.json").write_text(json.dumps(family, indent=2) + "\n")
    var = "FRC_I_GAINS" if integral else "FRC_GAINS"
    kp = ", ".join(f"{v:.4g}" for v in gains.kp)
    kd = ", ".join(f"{v:.4g}" for v in gains.kd)
    ki = f", ki_x={gains.ki_x:.4g}" if integral else ""
    print(f"best trial {best.number}: mean fraction of limit {best.value:.3f}, jitter {result['jitter_Nm']:.3f} N·m")
    print(f"core/params.py: {var} = FRCGains(kp=({kp}), kd=({kd}){ki})")
    print(f"wrote {out / (name + '_best.json')}")
    return result
