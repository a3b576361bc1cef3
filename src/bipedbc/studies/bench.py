"""``bipedbc bench``: how fast the controllers and the evaluation run (a benchmark, not a test).

- Controller tick, in the closed loop (weights, physics and solver compete for the cache, as on the
  robot): the time of ``controller.step(measurement)`` - state estimate, both networks, equation 4,
  GRF QP, Jacobians, torques - and the safety guard around it, over a 4 s episode with two pushes, one thread,
  median and p99.
- Real-time factor of one closed-loop episode per controller (sensors + controller + physics).
- Evaluation throughput: threshold-style episodes per second for batch sizes 1, 8, 64 and 256 (the batched
  runner, :mod:`bipedbc.rollout.batch`) and for 1 and 2 worker processes, for every controller.
- The physics-only rate: an frc episode of the throughput kind, its recorded actuator inputs and push
  forces replayed through ``mj_step`` alone (no sensors, no controller, no balance checks), measured in
  the same run; every controller's one-worker rate as a fraction of it (``ratio_to_physics``): what the
  Python around the physics costs. Each ratio is the median of PAIRS runs at the controller's best batch, each
  against the physics measured seconds before it (the machine's drift cancels in a pair).

The machine's speed varies (a shared VM: about 40 % between runs): a benchmark's numbers hold for the run
that printed them, with its date and machine.
"""

from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from bipedbc.control.safety import SafetyGuard
from bipedbc.core.timing import latency_stats
from bipedbc.evaluation.results_table import throughput_table
from bipedbc.rollout.batch import run_batch
from bipedbc.rollout.controllers import make_controller
from bipedbc.rollout.pool import run_jobs
from bipedbc.sim.pushes import parse_push
from bipedbc.sim.sensing import SensorModel
from bipedbc.sim.simulator import Simulator

PUSHES = ("square:amp=20,width=0.1,start=1.0", "ramp:peak=6,rise=1.0,hold=1.0,start=2.0")
DURATION = 4.0
THROUGHPUT_EPISODE_S = 2.6
"""Length of a throughput episode (s): a 100 ms pulse at 1 s and the recovery after it."""
CONTROLLERS = ("frc", "frc_i", "teleop", "bc")


def physics_only(seed: int = 0, repeats: int = 3) -> dict:
    """Episodes per second of the physics alone, on one core: an frc throughput episode is run once with
    its actuator inputs and push wrench recorded per tick, then replayed ``repeats`` times from the same
    initial state through ``mj_step`` (the simulator's substeps per tick) and timed; the best replay counts."""
    # a 99 ms pulse whose edges fall between a tick's last physics step and the next tick: its force is constant
    # over every tick, so the per-tick record replays the episode exactly (final_qpos_error 0)
    sim = Simulator([parse_push("square:amp=20,width=0.099,start=0.9986")], THROUGHPUT_EPISODE_S)
    sensors = SensorModel("realistic", seed=seed)
    ctl = make_controller("frc")
    ctl.reset()
    m, d, trunk = sim.model, sim.data, sim.robot.trunk_body
    qpos0, qvel0 = d.qpos.copy(), d.qvel.copy()
    ctrl = np.empty((sim.n_ticks, m.nu))
    xfrc = np.empty((sim.n_ticks, 6))
    for k in range(sim.n_ticks):
        q, qd = sim.joint_state()
        angle, rate = sim.imu_truth()
        sim.step(ctl.step(sensors.measure(angle, rate, q, qd)))
        ctrl[k], xfrc[k] = d.ctrl, d.xfrc_applied[trunk]
    replay = mujoco.MjData(m)
    best, total = np.inf, 0.0
    for _ in range(repeats):
        mujoco.mj_resetData(m, replay)
        replay.qpos[:], replay.qvel[:] = qpos0, qvel0
        mujoco.mj_forward(m, replay)
        t0 = time.perf_counter()
        for k in range(sim.n_ticks):
            replay.ctrl[:] = ctrl[k]
            replay.xfrc_applied[trunk] = xfrc[k]
            mujoco.mj_step(m, replay, sim.substeps)
        took = time.perf_counter() - t0
        total += took
        best = min(best, took)
    return {"tick_us": 1e6 * best / sim.n_ticks, "episodes_per_s": 1.0 / best, "mean_episodes_per_s": repeats / total,
            "final_qpos_error": float(np.max(np.abs(replay.qpos - d.qpos)))}


PAIRS = 3
"""Paired measurements behind each controller's ``ratio_to_physics``."""


def paired_ratios(controller: str, model: str | None, batch: int, episodes: int, pairs: int = PAIRS) -> list[float]:
    """The controller's one-worker episodes/s at ``batch`` over the physics-only rate (the mean over as many replays)
    measured just before it, ``pairs`` times. A shared machine drifts by tens of percent within minutes; two
    measurements seconds apart drift together, so their ratio is steadier than that of two taken minutes apart."""
    out = []
    for _ in range(pairs):
        phys = physics_only(repeats=episodes)["mean_episodes_per_s"]
        out.append(throughput(controller, model, batch, 1, episodes) / phys)
    return out


def physics_parallel(episodes: int = 64, threads: int = 2, repeats: int = 2) -> dict:
    """Per-episode tick time (us) of the physics alone for ``episodes`` episodes stepped together, three ways:
    one thread (``serial``), a persistent pool of ``threads`` threads around ``mj_step`` (``thread_pool``, the
    engine's BIPEDBC_PHYSICS_THREADS), and ``mujoco.rollout`` with ``threads`` native threads, called once per
    control tick as a closed loop must (``rollout``). The same recorded frc inputs drive every episode."""
    from concurrent.futures import ThreadPoolExecutor

    from mujoco import rollout as mj_rollout

    sim = Simulator([], THROUGHPUT_EPISODE_S)
    sensors = SensorModel("realistic", seed=0)
    ctl = make_controller("frc")
    ctl.reset()
    m = sim.model
    ticks = sim.n_ticks
    ctrl = np.empty((ticks, m.nu))
    for k in range(ticks):
        q, qd = sim.joint_state()
        angle, rate = sim.imu_truth()
        sim.step(ctl.step(sensors.measure(angle, rate, q, qd)))
        ctrl[k] = sim.data.ctrl
    datas = [mujoco.MjData(m) for _ in range(episodes)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def fresh():
        for d in datas:
            sim.robot.reset(d)

    def serial():
        for k in range(ticks):
            for d in datas:
                d.ctrl[:] = ctrl[k]
                mujoco.mj_step(m, d, sim.substeps)

    chunks = [datas[i::threads] for i in range(threads)]

    def step_chunk(ds, k):
        for d in ds:
            d.ctrl[:] = ctrl[k]
            mujoco.mj_step(m, d, sim.substeps)

    def pooled(pool):
        for k in range(ticks):
            for f in [pool.submit(step_chunk, c, k) for c in chunks]:
                f.result()

    def rolled(runner):
        state = np.empty((episodes, mujoco.mj_stateSize(m, spec)))
        for i, d in enumerate(datas):
            mujoco.mj_getState(m, d, state[i], spec)
        scratch = [mujoco.MjData(m) for _ in range(threads)]
        for k in range(ticks):
            out, _ = runner.rollout([m] * episodes, scratch, state, np.tile(ctrl[k], (episodes, sim.substeps, 1)))
            state = out[:, -1]

    def best(run) -> float:
        t = np.inf
        for _ in range(repeats):
            fresh()
            t0 = time.perf_counter()
            run()
            t = min(t, time.perf_counter() - t0)
        return 1e6 * t / (ticks * episodes)

    with ThreadPoolExecutor(threads) as pool, mj_rollout.Rollout(nthread=threads) as runner:
        out = {"episodes": episodes, "threads": threads, "serial": best(serial),
               "thread_pool": best(lambda: pooled(pool)), "rollout": best(lambda: rolled(runner))}
    return out


def _one_thread() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # the ONNX path needs no torch
        pass


def closed_loop(controller: str, model: str | None = None, seed: int = 0) -> dict:
    """Tick times and real-time factor of one episode (the controller's own clock around ``step``, with the safety
    guard that every episode runs around it)."""
    pushes = [parse_push(p) for p in PUSHES]
    sim = Simulator(pushes, DURATION)
    sensors = SensorModel("realistic", seed=seed)
    ctl = make_controller(controller, model_dir=model, seed=seed)
    ctl.reset()
    guard = SafetyGuard()
    ticks = np.empty(sim.n_ticks)
    clock = time.perf_counter
    t0 = clock()
    for k in range(sim.n_ticks):
        q, qd = sim.joint_state()
        angle, rate = sim.imu_truth()
        meas = sensors.measure(angle, rate, q, qd)
        a = clock()
        tau = guard.torques(ctl.step(guard.measurement(meas)))
        ticks[k] = clock() - a
        sim.step(tau)
    wall = clock() - t0
    return {**latency_stats(ticks), "real_time_factor": DURATION / wall,
            "fallbacks": ctl.episode_stats().get("bc_fallbacks", 0)}


def _throughput_job(job) -> int:
    controller, model, batch, n, seed = job

    pushes = [[parse_push(f"square:amp={15 + (i % 10)},width=0.1,start=1.0")] for i in range(n)]
    run_batch(controller, pushes, duration=THROUGHPUT_EPISODE_S, seeds=[seed + i for i in range(n)], model_dir=model,
              batch=batch)
    return n


def throughput(controller: str, model: str | None, batch: int, workers: int, episodes: int) -> float:
    """Episodes per second (2.6 s episodes, a 100 ms pulse each), for ``batch`` and ``workers``."""
    per = episodes // workers
    jobs = [(controller, model, batch, per, 1000 * w) for w in range(workers)]
    t0 = time.perf_counter()
    done = sum(run_jobs(_throughput_job, jobs, workers))
    return done / (time.perf_counter() - t0)


def studies(model: str, workers: int = 2) -> dict:
    """Wall time (s) of the full evaluation suite of every controller on ``model`` and of collecting 100
    demonstrations, each from scratch (a fresh temporary directory: no cached episode), on ``workers``."""
    import tempfile
    from pathlib import Path

    from bipedbc.data.collect import collect
    from bipedbc.evaluation.protocol import SuiteConfig
    from bipedbc.evaluation.suite import evaluate

    with tempfile.TemporaryDirectory(prefix="bipedbc-bench-") as tmp:
        t0 = time.perf_counter()
        collect(Path(tmp) / "demos.h5", 100, seed=0, workers=workers, progress=False)
        t1 = time.perf_counter()
        res = evaluate(SuiteConfig(controllers=CONTROLLERS, model=model), Path(tmp) / "eval", workers,
                       command="bipedbc bench --studies", progress=False)
        t2 = time.perf_counter()
    return {"collect_100_demonstrations_s": t1 - t0, "evaluation_suite_s": t2 - t1,
            "evaluation_episodes": res["timings"]["episodes_on_disk"], "workers": workers}


def run_bench(model: str, episodes: int = 64, batches=(1, 8, 64, 256), workers=(1, 2), throughput_runs: bool = True,
              with_studies: bool = False) -> dict:
    _one_thread()
    result: dict = {"control_period_ms": 1.8, "episode_s": DURATION, "pushes": list(PUSHES), "sensing": "realistic",
                    "model": model, "cpu_count": os.cpu_count(), "tick_ms": {}, "real_time_factor": {}}
    for c in CONTROLLERS:
        closed_loop(c, model)  # warm-up: caches, lazy imports, ONNX session
        r = closed_loop(c, model)
        result["tick_ms"][c] = {"median": r["median"], "p99": r["p99"], "max": r["max"]}
        result["real_time_factor"][c] = r["real_time_factor"]
    phys = physics_only()
    result["physics_only"] = phys
    if throughput_runs:
        result["physics_parallel_tick_us"] = physics_parallel()
    result["physics_only_episodes_per_s"] = phys["episodes_per_s"]
    one_worker: dict[str, float] = {}
    if throughput_runs:
        eps = {}
        for c in CONTROLLERS:
            for b in batches:
                for w in workers:
                    n = max(episodes, b * w)
                    eps[f"{c}/batch{b}/workers{w}"] = throughput(c, model, b, w, n)
            one_worker[c] = max(batches, key=lambda b: eps[f"{c}/batch{b}/workers{min(workers)}"])
        result["episodes_per_s"] = eps
        # each ratio from paired runs at the controller's best batch (one worker), the median of PAIRS
        runs = {c: paired_ratios(c, model, b, max(episodes, b)) for c, b in one_worker.items()}
        result["ratio_batch"] = one_worker
        result["ratio_to_physics_runs"] = runs
        result["ratio_to_physics"] = {c: float(np.median(r)) for c, r in runs.items()}
    else:  # one timed episode of the throughput kind per controller, one at a time
        rates = {c: throughput(c, model, 1, 1, max(2, min(episodes, 8))) for c in CONTROLLERS}
        result["ratio_to_physics"] = {c: v / phys["episodes_per_s"] for c, v in rates.items()}
    if with_studies:
        result["studies"] = studies(model)
    return result


def format_table(r: dict) -> str:
    lines = ["| controller | tick median (ms) | tick p99 (ms) | real-time factor |", "|---|---|---|---|"]
    for c, t in r["tick_ms"].items():
        lines.append(f"| {c} | {t['median']:.4f} | {t['p99']:.4f} | {r['real_time_factor'][c]:.1f}x |")
    par = r.get("physics_parallel_tick_us")
    if par:
        lines += ["", f"physics of {par['episodes']} episodes stepped together, us per episode-tick: one thread "
                      f"{par['serial']:.1f}, {par['threads']}-thread pool around mj_step {par['thread_pool']:.1f}, "
                      f"mujoco.rollout ({par['threads']} threads, one call per tick) {par['rollout']:.1f}"]
    lines += ["", f"physics only (mj_step on recorded inputs): {r['physics_only']['tick_us']:.1f} us per tick, "
                  f"{r['physics_only_episodes_per_s']:.1f} episodes/s on one core",
              ("ratio to it on one worker (median of paired runs at each one's best batch): " if "ratio_batch" in r
               else "ratio to it, one episode at a time: ")
              + ", ".join(f"{c} {v:.2f}" for c, v in r["ratio_to_physics"].items())]
    if "studies" in r:
        st = r["studies"]
        lines += ["", f"from scratch on {st['workers']} workers: 100 demonstrations collected in "
                      f"{st['collect_100_demonstrations_s']:.1f} s; the full evaluation suite of "
                      f"{', '.join(CONTROLLERS)} ({st['evaluation_episodes']} episodes) in "
                      f"{st['evaluation_suite_s']:.1f} s"]
    if "episodes_per_s" in r:
        lines += ["", *throughput_table(r["episodes_per_s"])]
    return "\n".join(lines)
