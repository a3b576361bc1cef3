"""Calmness of a controller: how much its joint torques jitter while the robot stands still under
sensor noise. The FRC baselines are tuned under a bound on this (``tune_frc.JITTER_BOUND``), and every
other controller is reported against the same bound."""

from __future__ import annotations

import numpy as np

from bipedbc.control.base import BalanceController
from bipedbc.core.params import SIM
from bipedbc.robot.mjcf import JOINT_NAMES
from bipedbc.rollout.episode import run_episode

STANDING_TIME = 3.0
SETTLE_TIME = 1.0


def standing_torque_jitter(controller: str | BalanceController, seed: int = 1, sensing: str = "realistic",
                          mismatch: str | None = None) -> float:
    """Max over joints of the joint-torque standard deviation while standing 3 s (the last 2 s), N·m;
    infinite if the robot does not even stand (on the robot ``mismatch`` describes, if given)."""
    ep = run_episode(controller, [], duration=STANDING_TIME, seed=seed, sensing=sensing, stop_after_loss=0.0,
                     mismatch=mismatch)
    if ep.summary["balance_lost"]:
        return float("inf")
    k0 = int(round(SETTLE_TIME / SIM.control_period))
    return float(max(np.std(ep.log[f"tau_{n}"][k0:]) for n in JOINT_NAMES))
