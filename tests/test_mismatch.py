"""Model mismatch: the simulated robot differs from the controllers' model (issue 17), each key checked against
what it must change in MuJoCo or at the joints, with the values restated here."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from bipedbc.rollout.episode import run_episode
from bipedbc.sim.mismatch import KEYS, MismatchError, parse_mismatch, robot_for
from bipedbc.sim.pushes import parse_push
from bipedbc.sim.simulator import Simulator


def test_a_spec_is_parsed_into_its_canonical_form_and_bad_ones_are_refused_by_key():
    m = parse_mismatch(" friction=0.5 , trunk_mass=1.1,latency_ticks=2,torque_scale=1")
    assert m.spec() == "trunk_mass=1.1,friction=0.5,latency_ticks=2"  # KEYS order; nominal values dropped
    assert m.as_dict() == {"trunk_mass": 1.1, "friction": 0.5, "latency_ticks": 2}
    assert parse_mismatch("").nominal and parse_mismatch(None).nominal and parse_mismatch(m.spec()) == m
    for spec, message in (("trunk_mas=1.1", "unknown key 'trunk_mas'"), ("friction=slippery", "must be a number"),
                          ("friction", "is not key=value"), ("friction=nan", "must be finite"),
                          ("latency_ticks=1.5", "whole number"), ("trunk_mass=0.1", "outside [0.5, 2]"),
                          ("friction=0.5,friction=0.6", "given twice"), ("ground_tilt=0.5", "outside [-0.1, 0.1]")):
        with pytest.raises(MismatchError, match=message.replace("[", r"\[").replace("]", r"\]")):
            parse_mismatch(spec)
    assert {"trunk_mass", "friction", "latency_ticks", "torque_scale"} <= set(KEYS)


def test_each_model_key_changes_what_mujoco_simulates():
    nominal = robot_for(parse_mismatch("")).model
    m = robot_for(parse_mismatch("trunk_mass=1.2,trunk_com_x=0.01,friction=0.3,contact_stiffness=2,"
                                 "contact_damping=0.5,joint_friction=0.1,ground_tilt=0.05")).model
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    assert m.body_mass[trunk] == pytest.approx(5.10 * 1.2)  # the trunk's 5.1 kg, 20 % heavier
    assert m.body_subtreemass[trunk] == pytest.approx(6.0 + 5.10 * 0.2)
    np.testing.assert_allclose(m.body_inertia[trunk], 1.2 * nominal.body_inertia[trunk])
    assert m.body_ipos[trunk][0] == pytest.approx(0.01)
    for side in ("left", "right"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        assert m.geom_friction[g][0] == pytest.approx(0.3)
        np.testing.assert_allclose(m.geom_solref[g], [-60000.0 * 2, -500.0 * 0.5])
    leg_dofs = [m.jnt_dofadr[j] for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) != "trunk_rot_y"]
    np.testing.assert_allclose(m.dof_frictionloss[leg_dofs], 0.1)
    np.testing.assert_allclose(m.opt.gravity, [9.81 * np.sin(0.05), 0.0, -9.81 * np.cos(0.05)])
    assert nominal.body_mass[trunk] == pytest.approx(5.10)  # the nominal robot is untouched


def test_longer_legs_stand_on_the_ground_and_raise_the_com():
    sim = Simulator([], 0.1, mismatch="thigh_length=1.1,shank_length=1.05")
    radius = 0.015
    np.testing.assert_allclose([sim.data.xpos[b][2] for b in sim.robot.foot_bodies], radius, atol=1e-9)
    nominal = Simulator([], 0.1)
    rise = sim.data.subtree_com[sim.robot.trunk_body][2] - nominal.data.subtree_com[nominal.robot.trunk_body][2]
    assert 0.02 < rise < 0.04  # 0.2 m x 0.1 + 0.2 m x 0.05, times the legs' cos of their angles, minus the legs' share


def test_the_motors_deliver_the_command_late_scaled_and_within_their_speed_line():
    """latency_ticks=2: tick k gets the command of tick k - 2 (nothing before the start); torque_scale=0.5:
    half of it; speed_scale=0.5: a joint moving at 10 rad/s the way it is driven gets at most
    17 - 10 x 17 / 20 = 8.5 N·m before the scale."""
    sim = Simulator([], 0.2, mismatch="latency_ticks=2,torque_scale=0.5")
    commands = [np.full(6, 0.1 * (k + 1)) for k in range(5)]
    applied = []
    for c in commands:
        sim.step(c)
        applied.append(np.array(sim.applied_torque))
    np.testing.assert_allclose(applied[0], 0.0)
    np.testing.assert_allclose(applied[1], 0.0)
    for k in range(2, 5):
        np.testing.assert_allclose(applied[k], 0.5 * commands[k - 2], atol=1e-12)
    slow = Simulator([], 0.2, mismatch="speed_scale=0.5")
    slow.data.qvel[slow.robot.joint_dofs] = [10.0, 10.0, -10.0, 10.0, 10.0, -10.0]
    np.testing.assert_allclose(slow.saturate([17.0, -17.0, 17.0, 5.0, 0.0, -17.0]), [8.5, -17.0, 17.0, 5.0, 0.0, -8.5])


def test_the_imu_reads_its_mounting_offset_and_the_ground_tilt():
    sim = Simulator([], 0.1, mismatch="imu_offset=0.02,ground_tilt=-0.03")
    angle, rate = sim.imu_truth()
    assert sim.imu_reading() == (pytest.approx(angle + 0.02 - 0.03), rate)
    ep = run_episode("frc", [], duration=0.02, sensing="ideal", mismatch="imu_offset=0.02")
    log = ep.log
    np.testing.assert_allclose(log["est_trunk_angle"], log["true_trunk_angle"] + 0.02, atol=1e-12)


@pytest.mark.parametrize("spec", ["trunk_mass=1.15", "trunk_com_z=0.02", "friction=0.4", "contact_stiffness=0.3",
                                  "torque_scale=0.85", "speed_scale=0.7", "joint_friction=0.05", "latency_ticks=1",
                                  "imu_offset=0.01", "ground_tilt=0.02", "shank_length=0.9"])
def test_frc_stands_and_takes_a_moderate_push_on_each_moderately_mismatched_robot(spec):
    ep = run_episode("frc", [parse_push("square:amp=10,width=0.1,start=0.3")], duration=1.2, sensing="realistic",
                     record=False, mismatch=spec)
    s = ep.summary
    assert s["mismatch"] == parse_mismatch(spec).as_dict() and s["mismatch"]
    assert not s["balance_lost"], s["loss_reason"]


def test_a_malformed_mismatch_option_is_a_one_line_error_with_exit_2(tmp_path):
    for cmd in (["simulate", "--out", str(tmp_path / "x")], ["threshold", "--push", "square:amp=1,width=0.1"]):
        r = subprocess.run([sys.executable, "-m", "bipedbc.cli", *cmd, "--mismatch", "friction=9"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
        assert "friction=9 is outside [0.05, 2]" in r.stderr


def test_the_docs_list_every_key_with_its_unit_and_range():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "robustness.md").read_text()
    for k, v in KEYS.items():
        assert f"| `{k}` | {v.what} | {v.unit} | {v.nominal:g} | {v.low:g} .. {v.high:g} |" in text, k
