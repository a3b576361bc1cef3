"""The robot model in the spirit of MuJoCo Menagerie: it loads, settles, steps without warnings, and
the committed MJCF is exactly what core/params.py generates."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bipedbc.core.params import ROBOT, SIM
from bipedbc.robot.mjcf import MODEL_DIR, expected_model_files
from bipedbc.robot.model import load_model


def test_committed_xml_matches_params():
    for name, text in expected_model_files().items():
        assert (MODEL_DIR / name).read_text() == text, f"{name} is stale: run `bipedbc build-model`"


@pytest.mark.parametrize("base", ["planar", "free"])
def test_model_loads_settles_and_steps_without_warnings(base):
    robot = load_model(base)
    m = robot.model
    d = mujoco.MjData(m)
    robot.reset(d)
    assert m.opt.timestep == pytest.approx(SIM.physics_dt)
    assert robot.total_mass == pytest.approx(ROBOT.total_mass)
    com = d.subtree_com[robot.trunk_body]
    assert com[2] == pytest.approx(ROBOT.com_height, abs=1e-6)
    feet = np.array([d.site_xpos[s] for s in robot.foot_sites])
    assert feet[1, 0] - feet[0, 0] == pytest.approx(ROBOT.stance_width, abs=1e-6)
    np.testing.assert_allclose(feet[:, 2], ROBOT.foot_radius, atol=1e-6)
    q0 = robot.stance_qpos[robot.joint_qpos]
    rng = np.random.default_rng(0)
    steps = int(3.0 / m.opt.timestep)
    for _k in range(steps):
        # joint PD to the stance plus small random torques: the model must stay well behaved
        q = d.qpos[robot.joint_qpos]
        qd = d.qvel[robot.joint_dofs]
        d.ctrl[robot.actuators] = 60.0 * (q0 - q) - 2.0 * qd + rng.normal(0.0, 0.3, 6)
        if base == "free":
            # point feet cannot hold the sagittal plane: a soft gantry (damping on the floating base)
            # keeps the test about the joints and contacts rather than a fall
            d.qfrc_applied[robot.base_dofs] = -40.0 * d.qvel[robot.base_dofs]
        mujoco.mj_step(m, d)
    assert not np.any(d.warning.number), [w for w in d.warning.number]
    assert np.isfinite(d.qpos).all()
    # ctrl saturates at the actuator's peak torque
    np.testing.assert_allclose(m.actuator_ctrlrange[robot.actuators], [[-17, 17]] * 6)


def test_actuator_and_joint_properties_come_from_params():
    robot = load_model("planar")
    m = robot.model
    a = ROBOT.actuator
    np.testing.assert_allclose(m.dof_armature[robot.joint_dofs], a.armature)
    np.testing.assert_allclose(m.dof_damping[robot.joint_dofs], a.damping)
    assert np.all(m.jnt_limited[[m.dof_jntid[i] for i in robot.joint_dofs]])


def test_jerk_samples_are_the_true_com_velocity_and_trunk_rate():
    """What the jerk cost differentiates (Simulator.jerk_sample) is the ground truth of true_features, and that
    velocity is the CoM's: its positions one tick apart, differenced, agree with it during a push."""
    from bipedbc.sim.pushes import parse_push
    from bipedbc.sim.simulator import Simulator

    sim = Simulator([parse_push("square:amp=25,width=0.1,start=0.02")], 0.3)
    x_prev, peak = None, 0.0
    for _ in range(100):
        sim.step([0.0] * 6)
        f = sim.true_features()
        vx, vz, rate = sim.jerk_sample()
        assert (vx, vz, rate) == (f[2], f[3], f[5])
        if x_prev is not None and sim.time > 0.03:
            assert abs((f[0] - x_prev) / sim.dt - vx) < 0.02 + 0.05 * abs(vx)
        x_prev, peak = f[0], max(peak, abs(vx))
    assert peak > 0.01  # the push moved the CoM: the comparison above was not of a robot at rest
