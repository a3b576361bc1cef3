"""The conventional controller in the simulator: standing, contact forces, moderate and huge pushes,
and integral action against a sustained force."""

from __future__ import annotations

import numpy as np
import pytest

from bipedbc.core.params import ROBOT
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push


def test_standing_10s_without_push(standing_frc_ideal):
    ep = standing_frc_ideal
    s = ep.summary
    assert not s["balance_lost"] and not s["foot_slip"]
    x = ep.log["true_com_x"]
    assert np.max(np.abs(x - x[0])) < 0.001
    assert s["max_trunk_angle_deg"] < 0.5


def test_standing_10s_realistic_sensing():
    ep = run_episode("frc", [], duration=10.0, sensing="realistic", seed=0, record=True)
    s = ep.summary
    assert not s["balance_lost"] and not s["foot_slip"]
    x = ep.log["true_com_x"]
    k = int(1.0 / 0.0018)
    # drift after the first second (sensor biases put the robot off centre by a fixed amount)
    assert np.max(np.abs(x[k:] - np.mean(x[k:k + 100]))) < 0.001
    assert s["max_trunk_angle_deg"] < 0.5


def test_measured_contact_forces_match_commanded_standing(standing_frc_ideal):
    log = standing_frc_ideal.log
    k = slice(int(2.0 / 0.0018), None)
    for side in ("left", "right"):
        cmd = log[f"grf_cmd_{side}_z"][k]
        meas = log[f"grf_{side}_z"][k]
        assert np.max(np.abs(meas - cmd)) < 0.03 * np.mean(cmd)
    total = log["grf_left_z"][k] + log["grf_right_z"][k]
    assert np.mean(total) == pytest.approx(ROBOT.total_mass * 9.81, rel=0.01)


def test_moderate_push_is_survived():
    ep = run_episode("frc", [parse_push("square:amp=10,width=0.1,start=1.0")], duration=3.0)
    assert not ep.summary["balance_lost"] and not ep.summary["foot_slip"]
    assert ep.summary["max_foot_lift_m"] < 0.001


def test_huge_push_is_reported_as_loss_with_reason_and_time():
    ep = run_episode("frc", [parse_push("square:amp=300,width=0.18,start=1.0")], duration=3.0)
    s = ep.summary
    assert s["balance_lost"]
    assert s["loss_reason"] in ("contact_loss", "dcm_outside_support", "trunk_tilt")
    assert 1.0 < s["loss_time"] < 1.3
    assert s["contact_loss_time"] is not None


def test_push_at_a_trunk_point_adds_its_moment():
    at_com = run_episode("frc", [parse_push("square:amp=15,width=0.1,start=0.5")], duration=1.2, sensing="ideal")
    high = run_episode("frc", [parse_push("square:amp=15,width=0.1,start=0.5,point=0:0.1")], duration=1.2,
                       sensing="ideal")
    # a push above the CoM also rotates the trunk (M_y = r_z F_x > 0)
    assert np.max(high.log["true_trunk_angle"]) > np.max(at_com.log["true_trunk_angle"]) + 1e-3


def test_integral_action_returns_the_com_under_a_sustained_force():
    push = [parse_push("ramp:peak=8,rise=0.5,hold=3.0,start=0.5")]
    pd = run_episode("frc", push, duration=4.0, sensing="ideal")
    pi = run_episode("frc_i", push, duration=4.0, sensing="ideal")
    assert not pd.summary["balance_lost"] and not pi.summary["balance_lost"]
    k = int(3.8 / 0.0018)
    x_pd, x_pi = pd.log["true_com_x"][k], pi.log["true_com_x"][k]
    assert x_pd > 0.003  # a PD gives way to the force
    assert abs(x_pi) < 0.3 * x_pd  # integral action brings the CoM back over the middle


@pytest.mark.parametrize("name", ["frc", "frc_i", "teleop", "bc"])
def test_the_controllers_act_on_the_sensor_readings_only(name):
    """Two identical episodes (same seed, realistic sensing) until 0.5 s; then, after the sensors have been
    read, one simulator's truth is moved (the trunk 1 cm sideways and 3 cm down, tilted 2 degrees, moving at
    0.2 m/s): a controller that reads only its measurement commands the same torques in both, bit for bit.
    A path to the simulator's true state (the CoM, the tilt) would change them by newtons."""
    import mujoco

    from bipedbc.rollout.controllers import make_controller
    from bipedbc.rollout.episode import STOP_AFTER_LOSS, STOP_ON, EpisodeRun

    runs = [EpisodeRun(make_controller(name, model_dir="pretrained", seed=4), [], 1.0, 4, "realistic",
                       STOP_AFTER_LOSS, STOP_ON) for _ in range(2)]
    for _ in range(int(0.5 / 0.0018)):
        taus = [r.ctl.step(r.measure()) for r in runs]
        np.testing.assert_array_equal(taus[0], taus[1])
        for r, tau in zip(runs, taus, strict=True):
            r.advance(tau)
    meas = [r.measure() for r in runs]
    sim = runs[1].sim
    x, z, pitch = sim.robot.base_dofs[:3] if sim.robot.base == "planar" else (0, 2, 4)
    sim.data.qpos[x] += 0.01
    sim.data.qpos[z] -= 0.03
    sim.data.qpos[pitch] += np.radians(2.0)
    sim.data.qvel[x] += 0.2
    mujoco.mj_forward(sim.model, sim.data)
    before = runs[0].sim.true_features()
    assert abs(sim.true_features()[0] - before[0]) > 0.005  # the truth did move
    taus = [r.ctl.step(m) for r, m in zip(runs, meas, strict=True)]
    np.testing.assert_array_equal(taus[0], taus[1])
    np.testing.assert_array_equal(runs[0].ctl.last_wrench, runs[1].ctl.last_wrench)
    # and the estimate is the sensors' (noise, bias), not the truth
    est = runs[0].ctl.last_estimate.features
    assert 1e-6 < abs(est[4] - before[4]) < 0.02  # tilt: off by sensor noise and bias, not by nothing


@pytest.mark.parametrize("name", ["frc", "frc_i"])
def test_the_logged_wrench_is_the_gains_applied_to_the_logged_estimate(name):
    """In the episode loop, the commanded wrench of every tick is FRC's law (restated here: PD, the integral
    for frc_i, gravity compensation) on that tick's estimate, and the estimate is not the truth (realistic
    sensing: encoder offsets and IMU bias move it by a fraction of a millimetre or degree)."""
    from bipedbc.core.params import FRC_GAINS, FRC_I_GAINS, GRAVITY
    from bipedbc.rollout.episode import COLUMNS

    gains = FRC_I_GAINS if name == "frc_i" else FRC_GAINS
    push = parse_push("square:amp=12,width=0.1,start=0.3")
    ep = run_episode(name, [push], duration=0.8, sensing="realistic", seed=2, record=True)
    est = np.column_stack([ep.log[c] for c in COLUMNS if c.startswith("est_")])
    true = np.column_stack([ep.log[c] for c in COLUMNS if c.startswith("true_")])
    kp, kd = gains.kp, gains.kd
    integral = np.cumsum(est[:, 0]) * 0.0018
    if gains.ki_x > 0:
        lim = gains.integral_limit / gains.ki_x
        assert np.abs(integral).max() < lim  # the clip does not act in this short episode
    fx = -kp[0] * est[:, 0] - kd[0] * est[:, 2] - gains.ki_x * integral
    fz = ROBOT.total_mass * GRAVITY - kp[1] * (est[:, 1] - ROBOT.com_height) - kd[1] * est[:, 3]
    my = -kp[2] * est[:, 4] - kd[2] * est[:, 5]
    np.testing.assert_allclose(ep.log["wrench_fx"], fx, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ep.log["wrench_fz"], fz, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ep.log["wrench_my"], my, rtol=1e-9, atol=1e-9)
    assert np.median(np.abs(est[:, 0] - true[:, 0])) > 1e-5
    assert np.median(np.abs(est[:, 4] - true[:, 4])) > 1e-5


def test_frc_controllers_batch_together_with_their_own_gains_and_names_but_one_integral_term():
    """The same gains: one batch of them. PD controllers that differ in gains or name: one batch with each robot's
    gains (kp[i] a column per robot) and name. A different integral term (frc with frc_i): no batch."""
    from bipedbc.control.frc import FRCController, make_frc
    from bipedbc.core.params import FRC_GAINS, FRCGains

    a, b = make_frc("frc"), make_frc("frc")
    together = a.batch_of([a, b])
    assert isinstance(together, FRCController) and together.batch == 2 and together.gains == FRC_GAINS
    assert together.name == "frc" and np.shape(together.integral) == (2,) and together.names is None
    assert a.batch_of([a, make_frc("frc_i")]) is None
    softer = FRCGains(kp=tuple(0.5 * k for k in FRC_GAINS.kp), kd=FRC_GAINS.kd)
    mixed = a.batch_of([a, FRCController(softer, "soft"), FRCController(FRC_GAINS, "other")])
    assert [mixed.row_name(i) for i in range(3)] == ["frc", "soft", "other"]
    np.testing.assert_array_equal(mixed.kp, np.array([FRC_GAINS.kp, softer.kp, FRC_GAINS.kp]).T)
    mixed.keep(np.array([2, 1]))
    assert [mixed.row_name(i) for i in range(2)] == ["other", "soft"] and mixed.kp.shape == (3, 2)
    np.testing.assert_array_equal(mixed.kp[:, 1], softer.kp)


def test_the_produced_wrench_is_the_wrench_of_the_last_foot_forces_about_the_estimated_com():
    """What the observers take as produced (the QP's achievement, not the request), restated: F = sum f,
    M_y = sum (z_i - c_z) f_x,i - (x_i - c_x) f_z,i with the estimate's contact points and CoM; for a wrench the
    feet can make, the request itself. Batched FRC gives each robot's own."""
    from bipedbc.control.frc import FRCController
    from bipedbc.core.types import Measurement
    from bipedbc.robot.mjcf import nominal_stance

    q = np.array(nominal_stance().joints)
    rng = np.random.default_rng(2)
    meas = [Measurement(float(rng.normal(0, 0.003)), float(rng.normal(0, 0.02)), q + rng.normal(0, 0.003, 6),
                        rng.normal(0, 0.02, 6)) for _ in range(3)]
    produced = []
    for m in meas:
        ctl = FRCController()
        ctl.reset()
        ctl.step(m)
        f, est = ctl.last_grf, ctl.last_estimate
        (xl, _, zl), (xr, _, zr) = est.contact_points
        cx, _, cz = est.com3
        want = (f[0] + f[2], f[1] + f[3], (zl - cz) * f[0] - (xl - cx) * f[1] + (zr - cz) * f[2] - (xr - cx) * f[3])
        np.testing.assert_allclose(ctl.produced_wrench(), want, atol=1e-12)
        np.testing.assert_allclose(want, ctl.last_wrench, atol=1e-6)  # a standing robot's wrench is feasible
        produced.append(want)
    batch = FRCController().batch_of([FRCController() for _ in meas])
    batch.reset()
    batch.step(Measurement(np.array([m.imu_angle for m in meas]), np.array([m.gyro for m in meas]),
                           np.array([m.q for m in meas]), np.array([m.qd for m in meas])))
    np.testing.assert_allclose(batch.produced_wrench(), produced, atol=1e-9)
    assert batch.name == "frc"
    from bipedbc.rollout.controllers import make_controller

    integral = [make_controller("frc_i") for _ in range(2)]
    assert integral[0].batch_of(integral).name == "frc_i"  # a batch keeps its controller's name and gains


def test_the_integral_term_sums_the_com_offset_and_is_capped_at_its_20_n_limit():
    """frc_i's law restated by hand: F_x = -kp x - kd v - ki I, with I the sum of x times the 1.8 ms period, and
    ki I held within +-20 N. A small gain (0.5) still integrates; the shipped gain (4187) reaches the cap after
    about 265 ticks of a 1 cm offset, after which F_x = -kp x - 20 N exactly; batched robots integrate apart."""
    from bipedbc.control.estimator import StateEstimate
    from bipedbc.control.frc import FRCController
    from bipedbc.core.params import FRCGains

    def estimate(x):
        f = np.zeros(9) if np.ndim(x) == 0 else np.zeros((len(x), 9))
        f[..., 0], f[..., 1] = x, ROBOT.com_height
        return StateEstimate(f, None, None, None, None, None)

    small = FRCController(FRCGains(kp=(100.0, 0.0, 0.0), kd=(0.0, 0.0, 0.0), ki_x=0.5))
    for _ in range(10):
        fx = small.wrench(estimate(0.01))[0]
    assert fx == pytest.approx(-100.0 * 0.01 - 0.5 * 10 * 0.01 * 0.0018, rel=1e-12)
    capped = FRCController(FRCGains(kp=(100.0, 0.0, 0.0), kd=(0.0, 0.0, 0.0), ki_x=4187.0))
    for _ in range(200):
        fx = capped.wrench(estimate(0.01))[0]
    assert fx == pytest.approx(-1.0 - 4187.0 * 200 * 0.01 * 0.0018, rel=1e-9)  # not yet capped
    for _ in range(200):
        fx = capped.wrench(estimate(0.01))[0]
    assert fx == pytest.approx(-1.0 - 20.0, rel=1e-12)
    for _ in range(10 ** 4):
        fx = capped.wrench(estimate(-0.01))[0]
    assert fx == pytest.approx(1.0 + 20.0, rel=1e-12)  # and on the other side
    batch = FRCController(FRCGains(kp=(100.0, 0.0, 0.0), kd=(0.0, 0.0, 0.0), ki_x=4187.0), batch=2)
    for _ in range(400):
        fx = batch.wrench(estimate(np.array([0.01, 0.0])))[:, 0]
    np.testing.assert_allclose(fx, [-21.0, 0.0], rtol=1e-12)


def test_make_frc_builds_the_named_controller_for_one_robot_or_a_batch_and_refuses_another_name():
    from bipedbc.control.estimator import StateEstimator
    from bipedbc.control.frc import FRCController, make_frc
    from bipedbc.core.errors import ConfigError
    from bipedbc.core.params import FRC_GAINS, FRC_I_GAINS

    for name, gains in (("frc", FRC_GAINS), ("frc_i", FRC_I_GAINS)):
        one, batch = make_frc(name), make_frc(name, batch=3)
        assert (one.name, one.gains, one.batch) == (name, gains, None)
        assert (batch.name, batch.gains, batch.batch) == (name, gains, 3) and np.shape(batch.integral) == (3,)
    with pytest.raises(ConfigError) as e:
        make_frc("pid")
    assert str(e.value) == "unknown FRC controller 'pid' (frc, frc_i)"
    own = StateEstimator()
    assert FRCController(estimator=own).estimator is own
