"""Faults (issue 17): every kind injected into every controller on short episodes, the safety guard's rules, and a
diverging simulation as an outcome instead of a crash."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from bipedbc.control.safety import SafetyGuard
from bipedbc.core.types import Measurement
from bipedbc.rollout.batch import run_batch
from bipedbc.rollout.controllers import make_controller
from bipedbc.rollout.episode import STOP_AFTER_LOSS, STOP_ON, EpisodeRun, run_episode
from bipedbc.sim.faults import FaultError, FaultInjector, parse_faults
from bipedbc.sim.pushes import parse_push

PEAK_TORQUE = 17.0  # N·m, the actuator module's peak (params.py, restated)
GRID = ("freeze:20@0.4", "spike:left_knee@0.4", "imu_bias:0.05@0.4", "motor_half:right_hip_abad@0.4", "nan@0.4",
        "nan:gyro@0.4", "nan:left_hip_flex@0.4", "late:5@0.4", "skip:3@0.4", "low_friction:left@0.4")


def _drive(controller: str, faults: str, duration: float = 0.9, pushes=()) -> tuple[dict, np.ndarray]:
    """One episode tick by tick through EpisodeRun (the runner run_episode uses); the commands it sent."""
    ctl = make_controller(controller, model_dir="pretrained" if controller == "bc" else None, seed=0)
    run = EpisodeRun(ctl, list(pushes), duration, 0, "realistic", STOP_AFTER_LOSS, STOP_ON, faults=faults)
    sent = []
    while run.running:
        tau = run.control()
        sent.append(np.array(tau, dtype=float))
        run.advance(tau)
    return run.summary(0.0), np.array(sent)


@pytest.mark.parametrize("controller", ["frc", "frc_i", "teleop", "bc"])
def test_every_fault_leaves_every_controller_with_finite_torques_within_the_motors_peak(controller):
    for spec in GRID:
        s, sent = _drive(controller, spec)
        assert np.isfinite(sent).all(), (controller, spec)
        assert np.abs(sent).max() <= PEAK_TORQUE, (controller, spec)
        assert s["faults"]["injected"] == [spec.replace("nan@", "nan:imu@")]
        assert s["loss_reason"] in (None, "contact_loss", "dcm_outside_support", "trunk_tilt")
        kind = spec.split("@")[0]
        f = s["faults"]
        assert f["measurement_holds"] == (1 if kind.startswith("nan") else 0), (controller, spec, f)
        assert f["encoder_jumps_rejected"] == (1 if kind.startswith("spike") else 0), (controller, spec, f)
        assert f["ticks_missed"] == {"late:5": 5, "skip:3": 3}.get(kind, 0), (controller, spec, f)
        assert f["torque_holds"] == 0
        if kind in ("spike:left_knee", "nan", "nan:gyro", "nan:left_hip_flex", "skip:3"):
            assert not s["balance_lost"], (controller, spec)  # one tick the guard absorbs does not topple a robot


def test_faults_parse_to_a_canonical_time_ordered_list_and_bad_ones_are_refused():
    fs = parse_faults(" freeze:20@1.5 , nan@1.2,skip@2")
    assert [(f.kind, f.arg, f.time) for f in fs] == [("nan", "imu", 1.2), ("freeze", 20, 1.5), ("skip", 1, 2.0)]
    assert parse_faults("") == () and parse_faults(None) == ()
    for spec, message in (("bogus@1", "unknown kind 'bogus'"), ("freeze@1", "needs its ticks"),
                          ("freeze:0@1", "whole number in 1..5000"), ("freeze:2.5@1", "whole number"),
                          ("nan:elbow@1", "must be one of imu, gyro"), ("motor_half@1", "needs its joint"),
                          ("late:3", "is not KIND"), ("late:3@-1", "finite and >= 0"), ("late:3@soon", "a number"),
                          ("imu_bias:2@1", "within [-1, 1]"), ("low_friction:middle@1", "left, right")):
        with pytest.raises(FaultError, match=message.replace("[", r"\[").replace("]", r"\]")):
            parse_faults(spec)


def _meas(i: float) -> Measurement:
    return Measurement(0.01 * i, 0.1 * i, np.full(6, 0.001 * i), np.full(6, 0.01 * i))


def test_the_injector_freezes_spikes_biases_and_blanks_the_measurements_it_passes_on():
    inj = FaultInjector(parse_faults("freeze:3@0.0036,spike:right_knee@0.0108,imu_bias:0.05@0.0126,"
                                     "nan:left_knee@0.0144"), dt=0.0018)
    got = [inj.measurement(k, _meas(k)) for k in range(10)]
    assert [g.imu_angle for g in got[:6]] == pytest.approx([0.0, 0.01, 0.02, 0.02, 0.02, 0.05])  # ticks 2-4 frozen
    assert got[6].q[5] == pytest.approx(0.006 + 0.5) and got[6].q[2] == pytest.approx(0.006)  # one encoder, once
    assert got[7].q[5] == pytest.approx(0.007)
    assert got[7].imu_angle == pytest.approx(0.07 + 0.05) and got[9].imu_angle == pytest.approx(0.09 + 0.05)
    assert np.isnan(got[8].q[2]) and np.isfinite(got[8].q[[0, 1, 3, 4, 5]]).all() and np.isfinite(got[9].q).all()


def test_a_late_tick_holds_the_previous_command_then_delivers_its_own_and_a_skipped_one_only_holds():
    inj = FaultInjector(parse_faults("late:2@0.0036,skip:2@0.0108"), dt=0.0018)
    sent, held, ran = [], np.zeros(6), []
    for k in range(9):
        runs = inj.controller_runs(k)
        ran.append(runs)
        held = inj.command(k, np.full(6, float(k)) if runs else None, held)
        sent.append(held[0])
    # tick 2 computes late: 1 is held over ticks 2 and 3, 2 acts at tick 4; ticks 6 and 7 never arrive
    assert ran == [True, True, True, False, False, True, False, False, True]
    assert sent == [0, 1, 1, 1, 2, 5, 5, 5, 8]


def test_the_guard_passes_clean_readings_untouched_and_holds_what_it_cannot_use():
    g = SafetyGuard()
    m0 = Measurement(0.01, 0.2, np.full(6, 0.3), np.zeros(6))
    assert g.measurement(m0) is m0  # clean: the very object
    nan = Measurement(float("nan"), 0.25, np.full(6, 0.31), np.zeros(6))
    held = g.measurement(nan)
    assert held.imu_angle == 0.01 and held.gyro == 0.25 and held.q[0] == pytest.approx(0.31)
    q = np.full(6, 0.31)
    q[4] = 0.31 + 0.3  # an encoder jump of 0.3 rad in one tick (the guard believes 0.2 at most)
    outs = [g.measurement(Measurement(0.01, 0.25, q.copy(), np.zeros(6))).q[4] for _ in range(5)]
    assert outs == pytest.approx([0.31, 0.31, 0.31, 0.61, 0.61])  # held three ticks, then taken as real
    assert g.stats() == {"measurement_holds": 1, "encoder_jumps_rejected": 3, "torque_holds": 0}
    np.testing.assert_allclose(g.torques(np.array([1.0, -30.0, 2.0, 3.0, 40.0, 0.0])), [1, -17, 2, 3, 17, 0])
    np.testing.assert_allclose(g.torques(np.array([np.nan, 1, 1, 1, 1, 1])), [1, -17, 2, 3, 17, 0])
    assert g.stats()["torque_holds"] == 1


def test_the_batched_guard_treats_each_robot_as_the_single_guard_does():
    rng = np.random.default_rng(3)
    rows = [[Measurement(*rng.normal(0, 0.01, 2), rng.normal(0.3, 0.01, 6), rng.normal(0, 0.1, 6))
             for _ in range(3)] for _ in range(6)]
    rows[2][1] = Measurement(np.nan, 0.0, rows[2][1].q, rows[2][1].qd)
    rows[3][2].q[1] += 1.0
    single, batch = [SafetyGuard() for _ in range(3)], SafetyGuard(batch=3)
    for tick in rows:
        b = batch.measurement(Measurement(np.array([m.imu_angle for m in tick]), np.array([m.gyro for m in tick]),
                                          np.stack([m.q for m in tick]), np.stack([m.qd for m in tick])))
        for i, m in enumerate(tick):
            one = single[i].measurement(m)
            assert (one.imu_angle, one.gyro) == (b.imu_angle[i], b.gyro[i])
            np.testing.assert_array_equal(one.q, b.q[i])
    assert [batch.stats(i) for i in range(3)] == [g.stats() for g in single]


def test_a_weak_motor_delivers_half_and_a_slippery_patch_changes_only_its_own_episode():
    run = EpisodeRun(make_controller("frc"), [], 0.2, 0, "ideal", None, STOP_ON,
                     faults="motor_half:left_knee@0.1,low_friction:right@0.1")
    shared = run.sim.robot.model
    while run.running:
        tau = run.control()
        k = run.k
        run.advance(tau)
        applied = run.sim.applied_torque
        assert applied[2] == pytest.approx(tau[2] * (0.5 if k >= 56 else 1.0))  # 0.1 s = tick 56 (1.8 ms)
        assert applied[5] == pytest.approx(tau[5])
    assert run.sim.model is not shared and shared.geom_friction[run.sim._foot_geoms[1]][0] == 0.8
    assert run.sim.model.geom_friction[run.sim._foot_geoms[1]][0] == 0.15
    assert run.sim.model.geom_friction[run.sim._foot_geoms[0]][0] == 0.8  # the nominal 0.8


def test_faults_run_alone_in_a_batch_and_give_the_episode_run_episode_gives():
    push = [parse_push("square:amp=15,width=0.1,start=0.3")]
    batched = run_batch("frc", [push, push], 0.8, [0, 1], faults="freeze:10@0.35")
    for s, seed in zip(batched, (0, 1), strict=True):
        alone = run_episode("frc", push, 0.8, seed=seed, record=False, faults="freeze:10@0.35").summary
        assert {k: v for k, v in s.items() if "wall" not in k and "real_time" not in k} == \
               {k: v for k, v in alone.items() if "wall" not in k and "real_time" not in k}


HUGE = "square:amp=1e6,width=0.05,start=0.2"


def test_a_diverging_simulation_is_a_loss_with_its_reason_serial_and_batched_alike():
    s = run_episode("frc", [parse_push(HUGE)], 1.0, record=False, stop_after_loss=None).summary
    assert s["balance_lost"] and s["sim_unstable_time_s"] is not None and "unstable" in s["sim_warning"]
    assert 0.2 < s["sim_unstable_time_s"] <= s["simulated_s"] < 1.0  # it ended there
    fine = [parse_push("square:amp=10,width=0.1,start=0.2")]
    batched = run_batch("frc", [[parse_push(HUGE)], fine], 1.0, [0, 0], stop_after_loss=None)
    assert batched[0]["sim_unstable_time_s"] == s["sim_unstable_time_s"]
    assert batched[0]["loss_reason"] == s["loss_reason"] and batched[0]["simulated_s"] == s["simulated_s"]
    assert not batched[1]["balance_lost"] and batched[1]["sim_unstable_time_s"] is None


def test_simulate_reports_a_divergence_and_refuses_a_malformed_fault_in_one_line(tmp_path):
    cmd = [sys.executable, "-m", "bipedbc.cli", "simulate", "--duration", "1", "--no-figure"]
    r = subprocess.run(cmd + ["--push", HUGE, "--out", str(tmp_path / "a")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "diverged" in r.stdout and "Traceback" not in r.stderr
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["sim_unstable_time_s"] is not None
    r = subprocess.run(cmd + ["--fault", "nan@0.5,freeze:10@0.6", "--out", str(tmp_path / "b")], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s["faults"]["injected"] == ["nan:imu@0.5", "freeze:10@0.6"] and s["faults"]["measurement_holds"] == 1
    r = subprocess.run(cmd + ["--fault", "freeze@0.5", "--out", str(tmp_path / "c")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "needs its ticks" in r.stderr
