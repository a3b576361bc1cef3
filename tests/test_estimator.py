"""The state estimate (sensors + leg kinematics, no simulator state) against ground truth."""

from __future__ import annotations

import numpy as np

from bipedbc.rollout.episode import run_episode


def _errors(ep):
    log = ep.log
    k0 = 5
    com = max(np.max(np.abs(log["true_com_x"][k0:] - log["est_com_x"][k0:])),
              np.max(np.abs(log["true_com_z"][k0:] - log["est_com_z"][k0:])))
    angle = np.degrees(np.max(np.abs(log["true_trunk_angle"][k0:] - log["est_trunk_angle"][k0:])))
    vel = np.max(np.abs(log["true_com_vx"][k0:] - log["est_com_vx"][k0:]))
    return com, angle, vel


def test_ideal_estimate_standing(standing_frc_ideal):
    com, angle, vel = _errors(standing_frc_ideal)
    assert com < 0.002 and angle < 0.2 and vel < 0.01


def test_ideal_estimate_during_push(pushed_frc_ideal):
    log = pushed_frc_ideal.log
    assert np.max(np.abs(log["true_com_x"])) > 0.005  # the push really moved the robot
    com, angle, vel = _errors(pushed_frc_ideal)
    assert com < 0.002 and angle < 0.2 and vel < 0.02


def test_realistic_sensing_is_noisy_but_close_and_seeded():
    a = run_episode("frc", [], duration=1.0, sensing="realistic", seed=3)
    b = run_episode("frc", [], duration=1.0, sensing="realistic", seed=3)
    c = run_episode("frc", [], duration=1.0, sensing="realistic", seed=4)
    np.testing.assert_array_equal(a.log["est_com_x"], b.log["est_com_x"])
    assert not np.array_equal(a.log["est_com_x"], c.log["est_com_x"])
    com, angle, _ = _errors(a)
    noise = np.std(a.log["est_trunk_angle"] - a.log["true_trunk_angle"])
    assert noise > 1e-4  # IMU noise is there
    assert com < 0.01 and angle < 1.0  # but bounded by the documented sensor figures


def test_the_estimate_is_exact_when_the_feet_roll_without_slipping():
    """The estimator's assumption made true in MuJoCo, then every feature compared with MuJoCo's own truth at
    1e-6: for random joint angles, tilt and rates, the trunk is placed so that the feet's centres lie, on
    average, where rolling from the nominal stance puts them (anchor + r x change of roll), and moves so that
    the feet's contact points have zero mean velocity. DCM = CoM + T x velocity with T = sqrt(0.40 / 9.81)."""
    import mujoco

    from bipedbc.control.estimator import StateEstimator
    from bipedbc.core.types import Measurement
    from bipedbc.robot.model import load_model

    robot = load_model("planar", with_scene=False)
    m = robot.model
    d = mujoco.MjData(m)
    feet = robot.foot_bodies
    radius = m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_foot")][0]

    def roll(b):
        return np.arctan2(d.xmat[b][2], d.xmat[b][8])

    robot.reset(d)
    anchors = [d.xpos[b][[0, 2]].copy() for b in feet]
    roll0 = [roll(b) for b in feet]
    T = np.sqrt(0.40 / 9.81)
    rng = np.random.default_rng(11)
    measurements, estimates = [], []
    for _ in range(8):
        q = robot.stance_qpos.copy()
        q[2] = rng.normal(0.0, 0.1)
        q[3:] += rng.normal(0.0, 0.15, 6)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        # trunk position: mean foot centre = mean of (anchor + r * change of roll) in x, = mean anchor in z
        want_x = np.mean([anchors[i][0] + radius * (roll(b) - roll0[i]) for i, b in enumerate(feet)])
        want_z = np.mean([anchors[i][1] for i in range(2)])
        d.qpos[0] += want_x - np.mean([d.xpos[b][0] for b in feet])
        d.qpos[1] += want_z - np.mean([d.xpos[b][2] for b in feet])
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        # rates: random tilt and joint rates; trunk velocity so that the contact points' mean velocity is zero
        qvel = np.zeros(m.nv)
        qvel[2] = rng.normal(0.0, 1.0)
        qvel[3:] = rng.normal(0.0, 1.0, 6)
        jacs = []
        for b in feet:
            jac = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jac, None, d.xpos[b] - [0.0, 0.0, radius], b)
            jacs.append(jac)
        mean_v = np.mean([j @ qvel for j in jacs], axis=0)
        qvel[0], qvel[1] = -mean_v[0], -mean_v[2]
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        com, vel = d.subtree_com[robot.trunk_body], d.subtree_linvel[robot.trunk_body]
        est = StateEstimator().update(Measurement(float(d.qpos[2]), float(qvel[2]), d.qpos[3:].copy(),
                                                  qvel[3:].copy()))
        truth = [com[0], com[2], vel[0], vel[2], d.qpos[2], qvel[2], com[0] + T * vel[0], com[2] + T * vel[2],
                 d.qpos[2] + T * qvel[2]]
        # (1e-6 m: the MJCF's stance keyframe is written to six digits, the estimator's anchors are exact)
        np.testing.assert_allclose(est.features, truth, atol=1e-6)
        np.testing.assert_allclose(est.com3, com, atol=1e-6)
        for i, b in enumerate(feet):
            np.testing.assert_allclose(est.contact_points[i], d.xpos[b] - [0.0, 0.0, radius], atol=1e-6)
        # the posture term's sagittal velocities: each contact point's y velocity less their mean (the trunk
        # is taken to move so that the mean is zero)
        vy = [float(j[1] @ qvel) for j in jacs]
        np.testing.assert_allclose(est.foot_vel_y, np.array(vy) - np.mean(vy), atol=1e-9)
        measurements.append((float(d.qpos[2]), float(qvel[2]), d.qpos[3:].copy(), qvel[3:].copy()))
        estimates.append(est)
    # the batched estimator (one update for all eight robots) gives each robot's own estimate
    from bipedbc.core.ops import ARRAY

    angle, rate, q, qd = (np.array([m_[k] for m_ in measurements]) for k in range(4))
    batch = StateEstimator(ops=ARRAY).update(Measurement(angle, rate, q, qd))
    np.testing.assert_allclose(np.asarray(batch.features), np.array([e.features for e in estimates]), atol=1e-12)
    np.testing.assert_allclose(np.array(batch.foot_vel_y).T, [e.foot_vel_y for e in estimates], atol=1e-12)
