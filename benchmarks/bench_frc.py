"""Closed-loop speed of the conventional controller (a benchmark, not a test).

Prints, for ``frc`` under ``realistic`` sensing on one core:
- the real-time factor of the closed loop (sensors + controller + physics) and of a full evaluation
  episode (also the balance monitor), over a 10 s episode with pushes;
- the time of one controller tick (state estimate -> wrench -> GRF QP -> torques), median and p99,
  measured inside the closed loop.

Run: .venv/bin/python benchmarks/bench_frc.py [--json]
"""

from __future__ import annotations

import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from bipedbc.control.registry import make_controller  # noqa: E402
from bipedbc.evaluation.episode import run_episode  # noqa: E402
from bipedbc.sim.pushes import parse_push  # noqa: E402
from bipedbc.sim.sensing import SensorModel  # noqa: E402
from bipedbc.sim.simulator import Simulator  # noqa: E402

PUSHES = [parse_push("square:amp=20,width=0.1,start=2.0"), parse_push("ramp:peak=6,rise=1.0,hold=2.0,start=5.0")]
DURATION = 10.0


def closed_loop(controller: str = "frc") -> dict:
    sim = Simulator(PUSHES, DURATION)
    sensors = SensorModel("realistic", seed=0)
    ctl = make_controller(controller)
    ticks = np.empty(sim.n_ticks)
    clock = time.perf_counter
    t0 = clock()
    for k in range(sim.n_ticks):
        q, qd = sim.joint_state()
        angle, rate = sim.imu_truth()
        meas = sensors.measure(angle, rate, q, qd)
        a = clock()
        tau = ctl.step(meas)
        ticks[k] = clock() - a
        sim.step(tau)
    wall = clock() - t0
    return {"real_time_factor": DURATION / wall, "tick_ms": {"median": 1e3 * float(np.median(ticks)),
                                                           "p99": 1e3 * float(np.percentile(ticks, 99))}}


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    closed_loop()  # warm-up
    loop = closed_loop()
    ep = run_episode("frc", PUSHES, DURATION, seed=0, sensing="realistic", record=False)
    result = {
        "controller": "frc",
        "sensing": "realistic",
        "closed_loop_real_time_factor": loop["real_time_factor"],
        "evaluation_episode_real_time_factor": ep.summary["real_time_factor"],
        "tick_ms": loop["tick_ms"],
        "control_period_ms": 1.8,
    }
    if "--json" in sys.argv:
        print(json.dumps(result, indent=2))
        return
    print(f"FRC closed loop (sensors + controller + physics), one core: {result['closed_loop_real_time_factor']:.1f}x "
          "real time")
    print(f"FRC evaluation episode (+ balance monitor): {result['evaluation_episode_real_time_factor']:.1f}x real time")
    print(f"FRC controller tick: median {loop['tick_ms']['median']:.4f} ms, p99 {loop['tick_ms']['p99']:.4f} ms "
          "(control period 1.8 ms)")


if __name__ == "__main__":
    main()
