"""Types that cross the boundary between the simulator and the robot-side code."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Measurement:
    """What the robot's computer receives each tick (from the simulated sensors or a real robot's)."""
    imu_angle: float
    """Trunk tilt about y from the IMU's orientation estimate (rad)."""
    gyro: float
    """Angular rate about y (rad/s)."""
    q: np.ndarray
    """Six joint angles (rad), JOINT_NAMES order."""
    qd: np.ndarray
    """Six joint velocities (rad/s)."""

    def robots(self) -> list[Measurement]:
        """A batch's measurement ((B,) angles and rates, (B, 6) joints) as one measurement per robot."""
        return [Measurement(a, g, q, qd) for a, g, q, qd in
                zip(self.imu_angle.tolist(), self.gyro.tolist(), self.q, self.qd, strict=True)]
