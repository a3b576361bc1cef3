"""``bipedbc collect``: teleoperated demonstrations with the synthetic operator, into the dataset.

Episode i (seed s) is fully determined by ``s * 1000003 + i``: its push schedule, the operator's
trial-to-trial variation and the sensor noise. Data acquisition halts at balance loss (the three
conditions of section 2.3.1) and only the successful part is kept: the samples before the start of
the push that led to the loss. Episodes run in lockstep batches (the batched engine), the batches in a
process pool or on a Ray cluster, and are written in index order.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bipedbc.control.bc.guard import labels_are_physical
from bipedbc.control.coupling import named_coupling
from bipedbc.control.scaling import scale_factors
from bipedbc.core.errors import ConfigError
from bipedbc.core.features import FEATURE_NAMES
from bipedbc.core.params import ROBOT, SIM, human_params
from bipedbc.data.dagger import DAggerController
from bipedbc.data.dataset import DatasetWriter, encode_arrays
from bipedbc.data.push_limits import PUSH_LIMITS, check_push_limits
from bipedbc.data.schedule import episode_schedule
from bipedbc.rollout.batch import run_batch
from bipedbc.rollout.controllers import make_controller
from bipedbc.rollout.pool import CtrlC, run_jobs
from bipedbc.sim.limit import pendulum_of
from bipedbc.sim.mismatch import Mismatch, draw_mismatch, parse_mismatch
from bipedbc.sim.pushes import format_push

BATCH = 50
"""Demonstration episodes advanced together in one job, at most. A batch's tick has a fixed cost (about 0.9 ms for
the teleoperated loop on arrays) and about 30 us more per robot, and a batch runs as long as its longest episode, so
fewer, fuller batches win: 100 demonstrations on 2 workers took 45.3 and 41.9 s as two jobs of 50 against 50.6 and
50.3 s as four of 25 (``BATCH = 32``), alternated, the same dataset byte for byte (docs/results/collect_batch.json;
docs/scaling.md, "Collection").
Kept below the scratch's ``MIN_BATCH`` (64; sim/scratch.py), which was slower on that machine."""


def episode_seed(seed: int, index: int) -> int:
    return seed * 1_000_003 + index


LOG = ("t", "push_fx", *(f"est_{f}" for f in FEATURE_NAMES), "wrench_fx", "wrench_fz", "wrench_my",
       "xi_H_x", "xi_H_z", "xi_H_y", "W_H_x", "W_H_z", "W_H_y", "xi_ref_x", "xi_ref_z", "xi_ref_y",
       "W_ref_x", "W_ref_z", "W_ref_y", "F_ext_est", "M_ext_est")
"""The per-tick columns a demonstration keeps (run_batch's ``log``)."""


def _episode_controller(s: int, dagger_model, beta: float, human, coupling: str):
    if dagger_model is None:
        return make_controller("teleop", seed=s, human=human, coupling=coupling)
    return DAggerController(dagger_model, beta, seed=s, human=human)


def collect_episodes(job: tuple) -> list[tuple[int, dict, dict]]:
    """Run demonstration episodes in lockstep (the batched engine); return (index, arrays, attrs) for each.

    ``job`` = (indices, seed, pushes_kind, sensing, dagger_model or None, beta, operator_noise, mismatch,
    randomise[, coupling]). A teleoperated episode keeps the samples before the push that led to a loss; a DAgger
    episode (BC in the loop, the operator as shadow labeller, :mod:`bipedbc.data.dagger`) keeps every sample up to
    the loss, since the states on the way to a loss are the ones the networks must learn to answer. Every episode
    runs on the robot ``mismatch`` describes or, with ``randomise``, on a robot of its own drawn from the mismatch
    grid's ranges (:func:`~bipedbc.sim.mismatch.draw_mismatch` of the episode's seed), all in one batch.
    The robot is recorded in each episode's ``mismatch`` attribute. ``coupling`` (a name of
    :data:`~bipedbc.control.coupling.COUPLINGS`, default "default") is the teleoperated loop's; a DAgger episode's
    operator runs its model's."""
    indices, seed, pushes_kind, sensing, dagger_model, beta, operator_noise, mismatch, randomise, *rest = job
    coupling = rest[0] if rest else "default"
    push_limits = rest[1] if len(rest) > 1 else "nominal"
    human = human_params(operator_noise)
    seeds = [episode_seed(seed, i) for i in indices]
    robots = [draw_mismatch(s) if randomise else parse_mismatch(mismatch) for s in seeds]
    schedules = [episode_schedule(s, pushes_kind, **schedule_limits(push_limits, r))
                 for s, r in zip(seeds, robots, strict=True)]
    ctls = [_episode_controller(s, dagger_model, beta, human, coupling) for s in seeds]
    robots = [r.spec() for r in robots]
    summaries = run_batch(ctls, [p for p, _ in schedules], [d for _, d in schedules], seeds, sensing=sensing,
                          batch=len(indices), stop_after_loss=0.0, log=LOG, mismatch=robots)
    return [demonstration(i, s, pushes, summary, dagger_model, beta, r)
            for i, s, (pushes, _), summary, r in zip(indices, seeds, schedules, summaries, robots, strict=True)]


def collect_encoded(job: tuple) -> list[tuple[int, dict, dict]]:
    """:func:`collect_episodes`, each episode's arrays already compressed for the file
    (:func:`~bipedbc.data.dataset.encode_arrays`): the work a collection job does in its own process, so the driver
    that writes every episode only copies bytes."""
    return [(i, encode_arrays(arrays), attrs) for i, arrays, attrs in collect_episodes(job)]


def collect_episode(job: tuple) -> tuple[int, dict, dict]:
    """One demonstration episode (``job`` with one index instead of a list): :func:`collect_episodes` of one."""
    index, *rest = job
    return collect_episodes(([index], *rest))[0]


def demonstration(index: int, s: int, pushes, summary: dict, dagger_model, beta: float,
                   mismatch: str = "") -> tuple[int, dict, dict]:
    log = summary["log"]
    t = log["t"]
    kept_until = float(t[-1]) + SIM.control_period
    if summary["balance_lost"]:
        t_loss = summary["loss_time_s"]
        kept_until = (t_loss if dagger_model is not None
                      else max([p.start for p in pushes if p.start <= t_loss] or [0.0]))
    n = int(np.searchsorted(t, kept_until - 1e-9))
    labels_cut = None
    if dagger_model is not None:
        # the shadow operator is not in the loop: if what the robot does makes it feel absurd wrenches,
        # its state can run away (seen once in 80 pure-BC episodes: xi_ref_y 2e5 rad) while the robot
        # stands. Labels beyond physical bounds end the kept part, or one episode ruins the normaliser.
        bad = ~labels_are_physical(np.column_stack([log[f"xi_ref_{a}"] for a in "xzy"]),
                                 np.column_stack([log[f"W_ref_{a}"] for a in "xzy"]))
        if bad[:n].any():
            n = int(np.argmax(bad[:n]))
            labels_cut = float(t[n])

    def cols(names):
        return np.column_stack([log[c][:n] for c in names])

    arrays = {
        "t": t[:n],
        "robot_features": cols([f"est_{f}" for f in FEATURE_NAMES]),
        "xi_R": cols(["est_dcm_x", "est_dcm_z", "est_dcm_y"]),
        "xi_H": cols(["xi_H_x", "xi_H_z", "xi_H_y"]),
        "W_H": cols(["W_H_x", "W_H_z", "W_H_y"]),
        "xi_ref": cols(["xi_ref_x", "xi_ref_z", "xi_ref_y"]),
        "W_ref": cols(["W_ref_x", "W_ref_z", "W_ref_y"]),
        "W_D": cols(["wrench_fx", "wrench_fz", "wrench_my"]),
        "F_ext": log["push_fx"][:n],
        "felt_wrench": cols(["F_ext_est", "M_ext_est"]),
    }
    attrs = {
        "seed": s, "pushes": [format_push(p) for p in pushes], "balance_lost": bool(summary["balance_lost"]),
        "loss_reason": summary["loss_reason"], "loss_time_s": summary["loss_time_s"],
        "kept_until_s": kept_until, "num_samples": n,
        "executor": "teleop" if dagger_model is None else f"dagger beta={beta} model={dagger_model}",
        "labels_cut_at_s": labels_cut,
    }
    if mismatch:
        attrs["mismatch"] = mismatch
    return index, arrays, attrs


def schedule_limits(push_limits: str, robot: Mismatch) -> dict:
    """:func:`~bipedbc.data.schedule.episode_schedule`'s limit arguments for an episode on ``robot`` under the rule
    ``push_limits``."""
    nominal_kinds = PUSH_LIMITS[push_limits]
    if nominal_kinds == PUSH_LIMITS["nominal"]:  # every kind against the nominal limits: the schedule's default
        return {}
    return {"robot": pendulum_of(robot), "nominal_kinds": nominal_kinds}


def dataset_header(seed: int, pushes_kind: str, sensing: str, operator_noise: str = "literature", mismatch: str = "",
                   randomise: bool = False, coupling: str = "default", push_limits: str = "nominal") -> dict:
    sf = scale_factors()
    human = human_params(operator_noise)
    teleop = named_coupling(coupling)
    header = {
        "seed": seed, "pushes": pushes_kind, "sensing": sensing, "operator": "synthetic human",
        "sample_period_s": SIM.control_period, "feature_names": list(FEATURE_NAMES),
        "robot": dataclasses.asdict(ROBOT), "human": dataclasses.asdict(human), "teleop": dataclasses.asdict(teleop),
        "alpha": sf.alpha.tolist(), "beta": sf.beta.tolist(), "gamma": sf.gamma.tolist(), "K": list(teleop.K),
        "operator_noise": operator_noise,
    }
    if coupling != "default":
        header["coupling"] = coupling
    if mismatch:  # only where not nominal: files of the nominal robot keep the header they always had
        header["mismatch"] = mismatch
    if randomise:
        header["randomise"] = True
    if push_limits != "nominal":  # push amplitudes as fractions of each episode's robot's own reference limits
        header["push_limits"] = push_limits
    return header


def collect(out: Path, episodes: int, seed: int = 0, pushes_kind: str = "mixed", sensing: str = "realistic",
            workers: int = 2, resume: bool = False, progress: bool = True, dagger_model: str | None = None,
            beta: float = 0.5, operator_noise: str = "literature", cluster: str | None = None, mismatch: str = "",
            randomise: bool = False, batch: int | None = None, coupling: str = "default",
            push_limits: str = "nominal") -> dict:
    """Collect ``episodes`` demonstrations into ``out`` (see :func:`collect_episodes`); ``mismatch`` (a canonical
    spec) or ``randomise`` set the robot the demonstrations are collected on; ``batch``: episodes advanced together
    in one job (progress and the file advance a job at a time; None: BATCH); ``coupling``: the teleoperated loop's
    equation-4 coupling (a name of :data:`~bipedbc.control.coupling.COUPLINGS`), recorded in the header;
    ``push_limits``: one of :data:`PUSH_LIMITS`."""
    check_push_limits(push_limits)
    if mismatch and randomise:
        raise ConfigError("collect: give --mismatch or --randomise, not both")
    writer = DatasetWriter(out, dataset_header(seed, pushes_kind, sensing, operator_noise, mismatch, randomise,
                                               coupling, push_limits), resume=resume)
    done = writer.done()
    todo = [i for i in range(episodes) if i not in done]
    # batches of up to BATCH episodes, as many per worker (written in index order as they arrive): with 100 episodes on
    # 2 workers, 2 jobs of 50; with 150, 4 of 38 rather than 50, 50, 50 (one worker would run 100, the other 50)
    per = max(1, workers)
    n_jobs = max(1, math.ceil(math.ceil(len(todo) / (batch or BATCH)) / per) * per)
    size = max(1, math.ceil(len(todo) / n_jobs))
    jobs = [(todo[i:i + size], seed, pushes_kind, sensing, None if dagger_model is None else str(dagger_model), beta,
             operator_noise, mismatch, randomise, coupling, push_limits) for i in range(0, len(todo), size)]
    stats = {"episodes": len(done), "samples": 0, "losses": 0}
    bar = tqdm(total=episodes, initial=len(done), unit="ep", disable=not progress, desc="collect")
    interrupted = False
    ctrl_c = CtrlC()  # a Ctrl-C while an episode is being written waits for the write: the file stays valid
    try:
        for episodes_done in run_jobs(collect_encoded, jobs, workers, ordered=True, ctrl_c=ctrl_c, cluster=cluster):
            for index, arrays, attrs in episodes_done:
                with ctrl_c.deferred():
                    writer.write_episode(index, arrays, attrs)
                stats["episodes"] += 1
                stats["samples"] += attrs["num_samples"]
                stats["losses"] += int(attrs["balance_lost"])
                bar.update(1)
                bar.set_postfix(samples=stats["samples"], losses=stats["losses"])
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        writer.close()
    stats["interrupted"] = interrupted
    return stats
