"""The simulated sensors against their data-sheet model, with the values restated here (never read back from
the object under test): one tick of latency, quantisation steps, and ``ideal`` passing the truth through."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bipedbc.core.params import SENSING
from bipedbc.sim.sensing import SensorArray, SensorModel

SILENT = dataclasses.replace(SENSING, encoder_offset_std=0.0, encoder_noise_std=0.0, imu_angle_noise_std=0.0,
                             imu_angle_bias_std=0.0, gyro_noise_std=0.0, gyro_bias_std=0.0)
"""The realistic sensors with every noise and bias at zero: what is left is latency and quantisation."""


def _ramp(k: int):
    """Tick k's true state: a slow tilt (rad), its rate, and joint angles that differ per joint."""
    angle = 0.001 * k
    return angle, 0.05 + 0.01 * k, np.full(6, 0.1) + 0.002 * k * np.arange(1, 7), np.zeros(6)


def test_realistic_sensing_delivers_the_sample_of_the_tick_before():
    """One tick of latency (params: samples taken at the end of tick k-1 drive tick k): with the noise off, the
    tilt the controller gets at tick k is the true tilt of tick k-1 exactly; at start-up the first sample
    repeats. ``ideal`` has no latency."""
    assert SENSING.latency_ticks == 1
    sensors = SensorModel("realistic", seed=3, params=SILENT)
    got = [sensors.measure(*_ramp(k)).imu_angle for k in range(6)]
    assert got == pytest.approx([0.0, 0.0, 0.001, 0.002, 0.003, 0.004], abs=1e-15)
    ideal = SensorModel("ideal", seed=3)
    assert [ideal.measure(*_ramp(k)).imu_angle for k in range(3)] == pytest.approx([0.0, 0.001, 0.002], abs=1e-15)


def test_quantisation_steps_restate_the_data_sheets():
    """A 14-bit encoder behind a 6:1 gear reads in steps of 2 pi / (16384 x 6) = 6.39e-5 rad; the gyro (16 bit
    over +-2000 deg/s) in steps of 0.00107 rad/s; joint velocity is the filtered difference of readings."""
    sensors = SensorArray("realistic", seeds=(0,), params=SILENT)
    quantum = 2 * np.pi / (16384 * 6)
    for k in range(4):
        angle, rate, q, qd = _ramp(k)
        m = sensors.measure(np.array([angle]), np.array([rate]), q[None], qd[None])
    q_meas = m.q[0]  # the sample of tick 2 (one tick late)
    np.testing.assert_allclose(q_meas / quantum, np.round(q_meas / quantum), atol=1e-9)
    assert np.abs(q_meas - _ramp(2)[2]).max() <= quantum / 2 + 1e-12
    assert m.gyro[0] / 0.00107 == pytest.approx(round(m.gyro[0] / 0.00107), abs=1e-9)
    assert abs(m.gyro[0] - _ramp(2)[1]) <= 0.00107 / 2 + 1e-12
    assert (m.qd[0] > 0).all()  # the joints turn at 0.002 k rad/tick per joint index: positive velocities


def test_realistic_sensing_is_noisy_with_the_stated_spread_and_ideal_is_exact():
    """Over 4000 samples of a still robot, the tilt noise has the data sheet's 0.0009 rad standard deviation
    (within 10 %) about a per-episode bias; ``ideal`` returns the truth unchanged."""
    sensors = SensorModel("realistic", seed=11)
    tilt = np.array([sensors.measure(0.0, 0.0, np.zeros(6), np.zeros(6)).imu_angle for _ in range(4000)])
    assert np.std(tilt) == pytest.approx(0.0009, rel=0.1)
    assert abs(np.mean(tilt)) < 4 * 0.0017  # a bias of 0.0017 rad (1 sigma)
    m = SensorModel("ideal", seed=11).measure(0.01, 0.2, np.arange(6) * 0.1, np.arange(6) * 0.5)
    assert m.imu_angle == 0.01 and m.gyro == 0.2
    np.testing.assert_array_equal(m.q, np.arange(6) * 0.1)
    np.testing.assert_array_equal(m.qd, np.arange(6) * 0.5)


def test_joint_velocity_is_the_low_passed_difference_of_the_readings_at_150_hz():
    """Noise off: a joint turning at a constant rate reads that rate once the filter has settled, and the
    filter's response to the first difference is a = 1 - exp(-2 pi 150 Hz x 1.8 ms) of it (first-order low-pass,
    restated); the difference is divided by the 1.8 ms tick."""
    rate = 3.0
    dt = 0.0018
    a = 1 - np.exp(-2 * np.pi * 150.0 * dt)
    sensors = SensorArray("realistic", seeds=(0,), params=SILENT)
    readings = []
    for k in range(60):
        q = np.full(6, 0.2) + rate * dt * k * np.array([1, -1, 0.5, 2, -2, 0])
        readings.append(sensors.measure(np.array([0.0]), np.array([0.0]), q[None], np.zeros((1, 6))).qd[0])
    want = rate * np.array([1, -1, 0.5, 2, -2, 0])
    quantum = 2 * np.pi / (16384 * 6)
    np.testing.assert_allclose(readings[-1], want, atol=2 * quantum / dt)  # settled, within the quantisation
    first = readings[2]  # tick 1's sample (one tick late): one difference through the filter
    np.testing.assert_allclose(first, a * want, atol=2 * quantum / dt)


def test_each_bias_and_noise_has_its_data_sheet_spread_and_the_draws_are_independent():
    """Over 400 seeds, with the IMU still and level and the joints at rest: the tilt error's constant part (the
    bias) has the spread 0.0017 rad and its tick-to-tick part 0.0009 rad; the gyro's bias 0.0017 rad/s and its
    noise 0.004 rad/s; the encoders' offsets 0.002 rad. Each bias is its own draw (uncorrelated with the
    others), constant over the episode."""
    seeds = tuple(range(400))
    sensors = SensorArray("realistic", seeds=seeds)
    n = len(seeds)
    angle, gyro, q = [], [], []
    for _ in range(40):
        m = sensors.measure(np.zeros(n), np.zeros(n), np.full((n, 6), 0.3), np.zeros((n, 6)))
        angle.append(m.imu_angle)
        gyro.append(m.gyro)
        q.append(m.q - 0.3)
    angle, gyro, q = np.array(angle[1:]), np.array(gyro[1:]), np.array(q[1:])  # (ticks, seeds)
    angle_bias, gyro_bias, enc = angle.mean(axis=0), gyro.mean(axis=0), q.mean(axis=0)
    assert np.std(angle_bias) == pytest.approx(0.0017, rel=0.12)
    assert np.std(angle - angle_bias) == pytest.approx(0.0009, rel=0.1)
    assert np.std(gyro_bias) == pytest.approx(0.0017, rel=0.15)
    assert np.std(gyro - gyro_bias) == pytest.approx(0.004, rel=0.1)
    assert np.std(enc) == pytest.approx(0.002, rel=0.1)
    assert np.std(q - enc, axis=0).max() < 2e-4  # the offsets are constant; what varies is noise and steps
    for x, y in ((angle_bias, gyro_bias), (angle_bias, enc[:, 0]), (gyro_bias, enc[:, 0]), (enc[:, 0], enc[:, 1])):
        assert abs(np.corrcoef(x, y)[0, 1]) < 0.2


def test_an_unknown_sensing_condition_is_refused_by_name():
    from bipedbc.core.errors import ConfigError

    with pytest.raises(ConfigError, match="sensing must be one of .*'realistic'.*not 'perfect'"):
        SensorArray("perfect")
    a, b = SensorModel("realistic"), SensorModel("realistic", seed=0)  # the default seed is 0
    assert a.measure(*_ramp(3)).imu_angle == b.measure(*_ramp(3)).imu_angle


def test_the_noise_keeps_its_spread_beyond_the_first_block_of_draws():
    """Draws come in blocks of 4096 ticks: 10 000 ticks (18 s) of one robot's tilt noise keep the 0.0009 rad
    spread in every block and never repeat a block."""
    sensors = SensorArray("realistic", seeds=(5,))
    errors = np.array([sensors.measure(np.zeros(1), np.zeros(1), np.zeros((1, 6)), np.zeros((1, 6))).imu_angle[0]
                       for _ in range(10_000)])
    blocks = [errors[1:4096], errors[4096:8192], errors[8192:]]
    for b in blocks:
        assert np.std(b) == pytest.approx(0.0009, rel=0.1)
    assert not np.allclose(blocks[0][:1000], blocks[1][:1000])


def test_robots_leaving_a_sensor_array_leave_the_others_noise_as_it_was_past_the_next_block():
    """Three robots' sensors in one array; robot 1 leaves at tick 10; robots 0 and 2 read exactly what their own
    sensors read alone, through the next block of draws (4096 ticks)."""
    from bipedbc.sim.sensing import SensorArray, SensorModel

    q = np.linspace(-0.3, 0.3, 6)
    alone = [SensorModel("realistic", seed=s) for s in (1, 2, 3)]
    array = SensorArray("realistic", seeds=(1, 2, 3))
    rows = [0, 1, 2]
    for k in range(4200):
        if k == 10:
            rows = [0, 2]
            array.keep(np.array(rows))
        angle, rate = 0.01 * np.sin(0.002 * k), 0.02 * np.cos(0.002 * k)
        m = array.measure(np.full(len(rows), angle), np.full(len(rows), rate), np.tile(q, (len(rows), 1)),
                          np.zeros((len(rows), 6)))
        for j, r in enumerate(rows):
            own = alone[r].measure(angle, rate, q, np.zeros(6))
            assert (m.imu_angle[j], m.gyro[j]) == (own.imu_angle, own.gyro)
            np.testing.assert_array_equal(m.q[j], own.q)
            np.testing.assert_array_equal(m.qd[j], own.qd)


def test_robots_kept_twice_and_joined_mid_block_read_as_their_own_sensors():
    """Robots are copied (kept twice, the copy of a shared start) and join from another array at a tick of their
    own, so their blocks of draws live where the batch has room: every row still reads exactly what its own
    sensors read alone, through the next blocks of draws of both."""
    q = np.linspace(-0.3, 0.3, 6)

    def inputs(k, n):
        return (np.full(n, 0.01 * np.sin(0.002 * k)), np.full(n, 0.02 * np.cos(0.002 * k)), np.tile(q, (n, 1)),
                np.zeros((n, 6)))

    def alone(seed, ticks):
        """A robot's sensors alone, advanced ``ticks`` ticks on the same inputs."""
        s = SensorModel("realistic", seed=seed)
        for k in range(ticks):
            s.measure(*(v[0] for v in inputs(k, 1)))
        return s

    array, other = SensorArray("realistic", seeds=(1, 2)), SensorArray("realistic", seeds=(7, 8, 9))
    for k in range(3000):
        other.measure(*inputs(k, 3))
    for k in range(20):
        array.measure(*inputs(k, 2))
    array.keep(np.array([1, 0, 1]))  # robot 2 twice: the copy draws from its own block from here on
    array.join(other, np.array([2, 0]))  # robots 9 and 7, 2980 ticks further on: their blocks end soon
    rows = [alone(2, 20), alone(1, 20), alone(2, 20), alone(9, 3000), alone(7, 3000)]
    for t in range(4200):
        m = array.measure(*inputs(0, 5))
        for j, own in enumerate(rows):
            o = own.measure(*(v[0] for v in inputs(0, 1)))
            assert (m.imu_angle[j], m.gyro[j]) == (o.imu_angle, o.gyro), (t, j)
            np.testing.assert_array_equal(m.q[j], o.q)
