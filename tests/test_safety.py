"""The safety guard between the robot and any controller, on hand-made readings and commands: what passes
untouched, what is held and what is clipped, tick by tick, for one robot and for a batch, and what it counts."""

from __future__ import annotations

import numpy as np
import pytest

from bipedbc.control.safety import SafetyGuard
from bipedbc.core.params import ROBOT
from bipedbc.core.types import Measurement
from bipedbc.robot.mjcf import nominal_stance

PEAK = 17.0
"""The motors' peak torque (N·m), restated."""


def test_the_peak_torque_is_17_newton_metres():
    assert ROBOT.actuator.peak_torque == PEAK


def test_commands_within_the_peak_pass_beyond_it_are_clipped_and_non_finite_ones_repeat_the_last_good():
    g = SafetyGuard()
    ok = np.array([1.0, -2.0, 3.0, PEAK, -PEAK, 0.0])  # the peak itself is within
    assert g.torques(ok) is ok
    np.testing.assert_array_equal(g.torques(np.array([20.0, 1.0, 2.0, 3.0, 4.0, 5.0])),
                                  [PEAK, 1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(g.torques(np.array([-1.0, -2.0, -30.0, 0.0, 0.0, 0.0])),
                                  [-1.0, -2.0, -PEAK, 0.0, 0.0, 0.0])
    last = np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.5])
    g.torques(last)
    for _ in range(2):  # two bad ticks in a row: both repeat the last good command
        np.testing.assert_array_equal(g.torques(np.array([np.nan, 1.0, 1.0, 1.0, np.inf, 1.0])), last)
    assert g.stats()["torque_holds"] == 2
    fresh = SafetyGuard()  # a bad first command: nothing to repeat, the motors get zero
    np.testing.assert_array_equal(fresh.torques(np.full(6, np.nan)), np.zeros(6))
    assert fresh.stats() == {"measurement_holds": 0, "encoder_jumps_rejected": 0, "torque_holds": 1}


def test_a_batch_holds_and_clips_each_robot_apart():
    g = SafetyGuard(batch=3)
    first = np.array([[1.0] * 6, [2.0] * 6, [3.0] * 6])
    np.testing.assert_array_equal(g.torques(first), first)
    second = np.array([[np.nan] * 6, [25.0] + [2.0] * 5, [-4.0] * 6])
    np.testing.assert_array_equal(g.torques(second), [[1.0] * 6, [PEAK] + [2.0] * 5, [-4.0] * 6])
    np.testing.assert_array_equal(g.torques(second), [[1.0] * 6, [PEAK] + [2.0] * 5, [-4.0] * 6])
    assert [g.stats(i)["torque_holds"] for i in range(3)] == [2, 0, 0]
    g.keep(np.array([0, 2]))
    np.testing.assert_array_equal(g.torques(np.array([[np.nan] * 6, [np.nan] * 6])), [[1.0] * 6, [-4.0] * 6])
    assert [g.stats(i)["torque_holds"] for i in range(2)] == [3, 1]


def _reading(q=None, imu=0.01, gyro=0.0, qd=None) -> Measurement:
    q0 = np.asarray(nominal_stance(ROBOT).joints, dtype=float)
    return Measurement(imu, gyro, q0.copy() if q is None else np.asarray(q, dtype=float),
                       np.zeros(6) if qd is None else np.asarray(qd, dtype=float))


def test_a_bad_first_reading_falls_back_on_the_nominal_stance_and_later_ones_on_the_last_good():
    q0 = np.asarray(nominal_stance(ROBOT).joints, dtype=float)
    g = SafetyGuard()
    q = q0.copy()
    q[2] = np.nan
    out = g.measurement(_reading(q=q, imu=np.nan))
    np.testing.assert_array_equal(out.q, q0)
    assert out.imu_angle == 0.0 and g.stats()["measurement_holds"] == 1
    good = _reading(q=q0 + 0.01, imu=0.02, gyro=0.1, qd=np.full(6, 0.3))
    assert g.measurement(good) is good  # clean: passed as it came
    bad = _reading(q=q0 + 0.01, imu=0.02, gyro=np.nan, qd=[0.3, 0.3, np.inf, 0.3, 0.3, 0.3])
    out = g.measurement(bad)
    assert out.gyro == 0.1 and out.qd[2] == 0.3 and g.stats()["measurement_holds"] == 2


def test_an_encoder_jump_is_held_three_ticks_then_believed():
    """More than 0.2 rad in one tick is a glitch: the last accepted value is held, at most 3 ticks in a row; the
    fourth tick at the new value takes it as real. 0.2 rad exactly is motion."""
    q0 = np.asarray(nominal_stance(ROBOT).joints, dtype=float)
    g = SafetyGuard()
    g.measurement(_reading(q=q0))
    moved = q0.copy()
    moved[1] += 0.2
    assert g.measurement(_reading(q=moved)).q[1] == moved[1]  # exactly the bound: believed
    jumped = moved.copy()
    jumped[1] += 0.5
    for _ in range(3):
        assert g.measurement(_reading(q=jumped)).q[1] == moved[1]
    assert g.measurement(_reading(q=jumped)).q[1] == jumped[1]
    assert g.stats()["encoder_jumps_rejected"] == 3
    batch = SafetyGuard(batch=2)
    two = Measurement(np.zeros(2), np.zeros(2), np.stack([q0, q0]), np.zeros((2, 6)))
    batch.measurement(two)
    glitch = np.stack([q0, q0])
    glitch[0, 4] += 1.0
    out = batch.measurement(Measurement(np.zeros(2), np.zeros(2), glitch, np.zeros((2, 6))))
    np.testing.assert_array_equal(out.q, np.stack([q0, q0]))
    assert [batch.stats(i)["encoder_jumps_rejected"] for i in range(2)] == [1, 0]


@pytest.mark.parametrize("batch", [None, 2])
def test_a_clean_run_of_readings_passes_untouched_and_counts_nothing(batch):
    rng = np.random.default_rng(2)
    q0 = np.asarray(nominal_stance(ROBOT).joints, dtype=float)
    g = SafetyGuard(batch=batch)
    for _ in range(50):
        if batch is None:
            m = _reading(q=q0 + rng.normal(0, 0.01, 6), imu=rng.normal(0, 0.01), qd=rng.normal(0, 0.2, 6))
        else:
            m = Measurement(rng.normal(0, 0.01, 2), rng.normal(0, 0.1, 2), q0 + rng.normal(0, 0.01, (2, 6)),
                            rng.normal(0, 0.2, (2, 6)))
        assert g.measurement(m) is m
    assert g.stats() == {"measurement_holds": 0, "encoder_jumps_rejected": 0, "torque_holds": 0}


def test_a_jump_across_zero_is_a_jump_and_every_new_glitch_is_held_three_ticks_again():
    """A glitch to the mirror value across zero (-0.3 -> +0.3 rad) is a jump;
    after a glitch is over (one tick), a later one on the same joint, and one on another joint, are each held
    for their own three ticks."""
    g = SafetyGuard()
    base = np.full(6, -0.05)  # a crouch near zero, so that no sum of two readings looks like motion either
    base[0] = -0.3
    g.measurement(_reading(q=base))
    g.measurement(_reading(q=base))
    mirror = base.copy()
    mirror[0] = 0.3
    assert g.measurement(_reading(q=mirror)).q[0] == -0.3
    assert g.measurement(_reading(q=base)).q[0] == -0.3  # the glitch is over
    for joint in (0, 3):
        glitch = base.copy()
        glitch[joint] += 0.9
        for _ in range(3):
            assert g.measurement(_reading(q=glitch)).q[joint] == base[joint], joint
        assert g.measurement(_reading(q=glitch)).q[joint] == glitch[joint]  # a fourth tick: believed
        # straight back: believed at once (the jump's run is still counting), then settled
        assert g.measurement(_reading(q=base)).q[joint] == base[joint]
        g.measurement(_reading(q=base))
    assert g.stats()["encoder_jumps_rejected"] == 1 + 3 + 3


def test_a_batch_takes_a_change_of_exactly_the_bound_as_motion():
    """0.2 rad exactly (0 -> 0.2, exact in floating point) is motion; the next float beyond is a jump."""
    q0 = np.zeros((2, 6))
    g = SafetyGuard(batch=2)
    g.measurement(Measurement(np.zeros(2), np.zeros(2), q0.copy(), np.zeros((2, 6))))
    step = q0.copy()
    step[0, 2], step[1, 2] = 0.2, np.nextafter(0.2, 1.0)
    out = g.measurement(Measurement(np.zeros(2), np.zeros(2), step, np.zeros((2, 6))))
    assert out.q[0, 2] == 0.2 and out.q[1, 2] == 0.0
