"""Simulated sensors: trunk IMU (tilt estimate and gyro) and six joint encoders.

Two named conditions:

- ``realistic`` (default): the noise, bias, quantisation and latency of :class:`bipedbc.core.params.SensingParams`;
- ``ideal``: exact readings, exact joint velocities, no latency.

Joint velocity under ``realistic`` is what a motor driver reports: the finite difference of successive
quantised encoder readings, low-pass filtered. All randomness comes from one seeded generator.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.core.filters import lowpass_gain
from bipedbc.core.ops import SlotBlocks, join, joined, rows_of, take
from bipedbc.core.params import ROBOT, SENSING, SIM, SensingParams
from bipedbc.core.types import Measurement

SENSING_CONDITIONS = ("realistic", "ideal")


class SensorArray:
    """The sensors of B robots, one seeded generator each, sampled together: angle and rate (B,), joint angles
    and velocities (B, 6) in, a :class:`Measurement` of (B,) and (B, 6) arrays out. Robot i's readings are
    those of a :class:`SensorModel` with ``seeds[i]`` (the same draws, the same arithmetic)."""

    _CHUNK = 4096

    def __init__(self, condition: str = "realistic", seeds=(0,), params: SensingParams = SENSING):
        if condition not in SENSING_CONDITIONS:
            raise ConfigError(f"sensing must be one of {SENSING_CONDITIONS}, not {condition!r}")
        self.p = p = params
        realistic = condition == "realistic"
        self.realistic = realistic
        self.rngs = [np.random.default_rng(s) for s in seeds]
        n = len(self.rngs)
        self.encoder_quantum = 2 * np.pi / (p.encoder_counts_per_rev * ROBOT.actuator.gear_ratio)
        if realistic:  # per robot, in this order: encoder offsets (6), IMU angle bias, gyro bias
            bias = [(r.normal(0.0, p.encoder_offset_std, 6), float(r.normal(0.0, p.imu_angle_bias_std)),
                     float(r.normal(0.0, p.gyro_bias_std))) for r in self.rngs]
            self.encoder_offset = np.array([b[0] for b in bias])
            self.angle_bias = np.array([b[1] for b in bias])
            self.gyro_bias = np.array([b[2] for b in bias])
        else:
            self.encoder_offset, self.angle_bias, self.gyro_bias = np.zeros((n, 6)), np.zeros(n), np.zeros(n)
        self.alpha = lowpass_gain(p.velocity_filter_hz, SIM.control_period)
        self._q_prev: np.ndarray | None = None
        self._qd_filt = np.zeros((n, 6))
        self._queue: deque[tuple] = deque()
        self.latency = p.latency_ticks if realistic else 0
        self._i = np.full(n, self._CHUNK)  # each robot's next sample in its chunk (robots join at ticks of their own)
        self._fresh = 0  # ticks until some robot's chunk runs out
        # per robot: the encoders', gyro's and angle's noise of its chunk
        c = self._CHUNK
        self._noise = SlotBlocks([np.zeros((n, c, 6)), np.zeros((n, c)), np.zeros((n, c))])

    def _draw(self) -> None:
        """The white noise of the next _CHUNK samples of each robot whose chunk is used up (per robot: encoders,
        gyro, angle)."""
        p, c = self.p, self._CHUNK
        for i in np.flatnonzero(self._i >= c):
            r, k = self.rngs[i], self._noise.slot[i]
            offset, gyro, angle = self._noise.blocks
            offset[k] = r.normal(0.0, p.encoder_noise_std, (c, 6)) + self.encoder_offset[i]
            gyro[k] = r.normal(0.0, p.gyro_noise_std, c)
            angle[k] = r.normal(0.0, p.imu_angle_noise_std, c) + self.angle_bias[i]
            self._i[i] = 0
        self._fresh = int(c - self._i.max(initial=0))

    def keep(self, idx: np.ndarray) -> None:
        """Keep robots ``idx`` (the episodes still running)."""
        self.rngs = rows_of(self.rngs, idx)
        take(self, idx, self._ROW_STATE)
        self._noise.keep(idx)
        self._queue = deque(tuple(a[idx] for a in m) for m in self._queue)

    _ROW_STATE = ("encoder_offset", "angle_bias", "gyro_bias", "_q_prev", "_qd_filt", "_i")

    def join(self, other: SensorArray, idx: np.ndarray) -> None:
        """Append copies of robots ``idx`` of ``other`` (sampled under the same condition, at ticks of their own)."""
        if (self.realistic, self.latency, len(self._queue)) != (other.realistic, other.latency, len(other._queue)):
            raise ValueError("cannot join sensors of another condition, or one that has not started")
        self.rngs = joined(self.rngs, other.rngs, idx)
        join(self, other, idx, self._ROW_STATE)
        self._noise.join(other._noise, idx)
        self._queue = deque(tuple(np.concatenate([a, b[idx]]) for a, b in zip(m, o, strict=True))
                            for m, o in zip(self._queue, other._queue, strict=True))
        self._fresh = int(self._CHUNK - self._i.max(initial=0))

    def _sample(self, angle, rate, q, qd) -> tuple:
        if not self.realistic:
            return np.array(angle, dtype=float), np.array(rate, dtype=float), np.array(q, dtype=float), \
                np.array(qd, dtype=float)
        if self._fresh <= 0:
            self._draw()
        i, slots = self._i, self._noise.slot
        offset, gyro_noise, angle_noise = self._noise.blocks
        self._i = i + 1
        self._fresh -= 1
        dq = self.encoder_quantum
        inv = 1.0 / dq
        q_meas = np.round((q + offset[slots, i]) * inv) * dq
        prev = self._q_prev
        if prev is not None:
            k, al = 1.0 / SIM.control_period, self.alpha
            f = self._qd_filt
            self._qd_filt = f + al * ((q_meas - prev) * k - f)
        self._q_prev = q_meas
        gq = self.p.gyro_quantum
        gyro = np.round((rate + self.gyro_bias + gyro_noise[slots, i]) / gq) * gq
        return angle + angle_noise[slots, i], gyro, q_meas, self._qd_filt

    def measure(self, angle, rate, q, qd) -> Measurement:
        """Sample the sensors now; the measurement the controllers get this tick is the one sampled ``latency``
        ticks ago (at start-up the first sample is repeated)."""
        m = self._sample(angle, rate, q, qd)
        if self.latency:
            if not self._queue:
                self._queue.extend([m] * self.latency)
            self._queue.append(m)
            m = self._queue.popleft()
        return Measurement(*m)


class SensorModel:
    """One robot's sensors (a :class:`SensorArray` of one): floats and (6,) arrays in and out."""

    def __init__(self, condition: str = "realistic", seed: int = 0, params: SensingParams = SENSING):
        self.array = SensorArray(condition, (seed,), params)

    def measure(self, angle: float, rate: float, q: np.ndarray, qd: np.ndarray) -> Measurement:
        m = self.array.measure(np.array([angle]), np.array([rate]), q[None], qd[None])
        return Measurement(float(m.imu_angle[0]), float(m.gyro[0]), m.q[0].copy(), m.qd[0].copy())
