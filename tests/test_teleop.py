"""The Balance Feedback Interface: equations 2 and 4, the synthetic human, the replay operator and
the teleoperated robot in the simulator."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bipedbc.control.scaling import ScaleFactors, moment_at_com, robot_inertia
from bipedbc.core.params import HUMAN, SIM
from bipedbc.robot.model import load_model
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push
from bipedbc.teleop.bfi import TeleopController
from bipedbc.teleop.human import SyntheticHuman
from bipedbc.teleop.operator import REPLAY_COLUMNS, BFIFeedback, ReplayOperator


def test_scale_factors_follow_equation_4():
    sf = ScaleFactors.from_bodies(m_h=80.0, d_h=0.4, h_h=0.9, i_h=10.0, m_r=5.0, d_r=0.2, h_r=0.5, i_r=0.1)
    np.testing.assert_allclose(sf.alpha, [5 * 0.2 * 0.9 / (80 * 0.4 * 0.5), 5 / 80, 5 * 0.2 / (80 * 0.4)])
    np.testing.assert_allclose(sf.beta, [1 / 0.4, 1 / 0.9, 10.0 / (80 * 0.4 * 0.9)])
    np.testing.assert_allclose(sf.gamma, [1 / 0.2, 1 / 0.5, 0.1 / (5 * 0.2 * 0.5)])


def test_equation_2_hand_computed():
    # F_z = 800 N at a CoP 0.05 m right of a CoM 0.8 m high, F_x = 20 N:
    # M = -800 * (0.05 - 0) - 20 * 0.8 = -56 N·m
    assert moment_at_com(20.0, 800.0, 0.05, 0.0, 0.8) == pytest.approx(-56.0)
    # a GRF through the CoM has no moment about it
    assert moment_at_com(800.0 * 0.1 / 1.0, 800.0, -0.1, 0.0, 1.0) == pytest.approx(0.0)


def test_robot_inertia_matches_mujoco():
    robot = load_model("planar", with_scene=False)
    m = robot.model
    d = mujoco.MjData(m)
    robot.reset(d)
    c = d.subtree_com[robot.trunk_body]
    inertia = 0.0
    for b in range(1, m.nbody):
        R = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - c
        inertia += (R @ np.diag(m.body_inertia[b]) @ R.T)[1, 1] + m.body_mass[b] * (r[0] ** 2 + r[2] ** 2)
    assert robot_inertia() == pytest.approx(inertia, rel=1e-6)


def _run_human(force, seconds, seed=0, params=HUMAN):
    h = SyntheticHuman(params, seed=seed)
    h.reset()
    xs, cops = [], []
    for k in range(int(seconds / SIM.control_period)):
        h.step(BFIFeedback(force_x=force(k * SIM.control_period)))
        xs.append(h.x)
        cops.append(h.cop)
    return h, np.array(xs), np.array(cops)


def test_human_stands_quietly_and_varies_by_seed():
    a, xa, _ = _run_human(lambda t: 0.0, 5.0, seed=1)
    b, xb, _ = _run_human(lambda t: 0.0, 5.0, seed=1)
    c, xc, _ = _run_human(lambda t: 0.0, 5.0, seed=2)
    np.testing.assert_array_equal(xa, xb)
    assert not np.array_equal(xa, xc) and a.delay != c.delay
    assert 0.0005 < np.std(xa) < 0.01  # quiet standing sways millimetres, not centimetres


def test_operator_without_variability_is_the_same_person_for_every_seed():
    quiet = HUMAN.without_variability()
    push = lambda t: 60.0 * (0.5 < t < 1.0)  # noqa: E731
    a, xa, ca = _run_human(push, 3.0, seed=1, params=quiet)
    b, xb, cb = _run_human(push, 3.0, seed=2, params=quiet)
    np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(ca, cb)
    assert a.delay == HUMAN.delay and a.lean_gain == HUMAN.lean_gain
    assert np.max(np.abs(xa)) > 0.005  # it still answers the push


def test_human_leans_into_a_sustained_push_and_keeps_the_cop_on_its_feet():
    def ramp(t):
        return 100.0 * min(max(t - 0.5, 0.0), 1.0)

    h, x, cop = _run_human(ramp, 4.0)
    lean_max = HUMAN.foot_distance / 2 - HUMAN.lean_margin
    assert x[-1] < -0.5 * lean_max  # leaned against the push, not back to upright
    assert np.all(np.abs(cop) <= HUMAN.foot_distance / 2 + 1e-12)
    assert abs(h.fx + 100.0) < 10.0  # its feet resist the felt force


def test_human_stops_leaning_soon_after_a_held_force_gives_way():
    """Unloading: the lean builds up over the lean time constant but is given up within the reflex delay and a
    few release time constants, well before the neural loop alone would (its delay plus two 0.3 s low-passes)."""
    def held(t):
        return 100.0 * min(max(t - 0.5, 0.0), 1.0) if t < 3.0 else 0.0

    dt = SIM.control_period
    lean_max = HUMAN.foot_distance / 2 - HUMAN.lean_margin
    h = SyntheticHuman(HUMAN, seed=0)
    refs = []
    for k in range(int(4.0 / dt)):
        h.step(BFIFeedback(force_x=held(k * dt)))
        refs.append(h.x_ref)
    refs = np.array(refs)
    assert refs[int(2.9 / dt)] < -0.9 * lean_max  # leaned into the held force
    settle = HUMAN.reflex_delay + 4 * HUMAN.lean_release_time_constant
    assert HUMAN.lean_release_time_constant < HUMAN.lean_time_constant
    assert np.all(np.abs(refs[int((3.0 + settle) / dt):]) < 0.25 * lean_max)  # let go of it


def test_symmetric_lean_filter_is_the_plain_low_pass():
    """With equal time constants the lean is the plain twice low-passed delayed force (no release path)."""
    from dataclasses import replace

    def held(t):
        return 60.0 if 0.5 < t < 1.5 else 0.0

    same = replace(HUMAN, lean_release_time_constant=HUMAN.lean_time_constant, lean_anticipation=0.0,
                   sway_noise=0.0, cop_noise=0.0, lean_gain_spread=0.0, delay_spread=0.0)
    h = SyntheticHuman(same, seed=0)
    dt, g = SIM.control_period, SIM.control_period / same.lean_time_constant
    n = int(round(same.delay / dt))
    lp = lp2 = 0.0
    felt = []
    for k in range(int(2.5 / dt)):
        f = held(k * dt)
        h.step(BFIFeedback(force_x=f))
        d = felt[k - n] if k >= n else 0.0
        felt.append(f)
        lp += g * (d - lp)
        lp2 += g * (lp - lp2)
        want = -same.lean_gain * lp * same.com_height / (same.mass * 9.81)
        lean_max = same.foot_distance / 2 - same.lean_margin
        assert h.x_ref == pytest.approx(min(max(want, -lean_max), lean_max), abs=1e-9)


def test_replay_operator_round_trip(tmp_path):
    h = SyntheticHuman(seed=3)
    rows = []
    out = h.reset()
    for k in range(200):
        rows.append([k * SIM.control_period, *out.wrench, *out.dcm])
        out = h.step(BFIFeedback(force_x=30.0 if k > 50 else 0.0))
    path = tmp_path / "op.csv"
    np.savetxt(path, np.array(rows), delimiter=",", header=",".join(REPLAY_COLUMNS), comments="")
    rep = ReplayOperator(path)
    first = rep.reset()
    np.testing.assert_allclose(first.wrench, rows[0][1:4])
    for k in range(1, 200):
        o = rep.step(BFIFeedback())
        np.testing.assert_allclose(o.wrench, rows[k][1:4], rtol=1e-6)
        np.testing.assert_allclose(o.dcm, rows[k][4:7], rtol=1e-6, atol=1e-12)


def test_replay_operator_rejects_bad_recordings(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,W_H_x\n0,1\n0.0018,2\n")
    with pytest.raises(ValueError, match="lacks column"):
        ReplayOperator(bad)
    rows = np.zeros((5, 7))
    rows[:, 0] = np.arange(5) * 0.01
    wrong = tmp_path / "wrong.csv"
    np.savetxt(wrong, rows, delimiter=",", header=",".join(REPLAY_COLUMNS), comments="")
    with pytest.raises(ValueError, match="ms apart"):
        ReplayOperator(wrong)
    with pytest.raises(ValueError, match="does not exist"):
        ReplayOperator(tmp_path / "none.csv")


def test_teleoperated_robot_stands_and_survives_a_moderate_push():
    ep = run_episode("teleop", [parse_push("square:amp=15,width=0.1,start=1.0")], duration=3.0, seed=0)
    s = ep.summary
    assert not s["balance_lost"] and s["max_trunk_angle_deg"] < 10
    assert "W_H_x" in ep.log and "human_com_x" in ep.log and "xi_ref_x" in ep.log
    # equation 4: W_D = W_ref + K (xi_ref - gamma xi_R), checked on the logged signals
    ctl = TeleopController(SyntheticHuman())
    k = 1000
    xi_r = np.array([ep.log[f"xi_R_used_{a}"][k] for a in "xzy"])  # the estimated DCM, low-passed at 40 Hz
    xi_est = np.array([ep.log["est_dcm_x"][k], ep.log["est_dcm_z"][k], ep.log["est_dcm_y"][k]])
    np.testing.assert_allclose(xi_r, xi_est, atol=0.01)
    w_ref = np.array([ep.log[f"W_ref_{a}"][k] for a in "xzy"])
    xi_ref = np.array([ep.log[f"xi_ref_{a}"][k] for a in "xzy"])
    w_d = np.array([ep.log["wrench_fx"][k], ep.log["wrench_fz"][k], ep.log["wrench_my"][k]])
    np.testing.assert_allclose(w_d, w_ref + ctl.K * (xi_ref - ctl.gamma * xi_r), rtol=1e-5, atol=1e-6)


def test_teleop_leans_into_a_ramp_where_frc_gives_way():
    push = [parse_push("ramp:peak=10,rise=1.0,hold=1.5,start=0.5")]
    tele = run_episode("teleop", push, duration=3.0, seed=0)
    frc = run_episode("frc", push, duration=3.0, seed=0)
    k = int(2.8 / SIM.control_period)
    assert not tele.summary["balance_lost"]
    assert tele.log["true_com_x"][k] < -0.02  # leaned against the push
    assert frc.log["true_com_x"][k] > 0.0  # a fixed reference gives way to it


def test_teleop_survives_the_release_of_a_held_force_that_outlasts_frc_i():
    """16 N held for 2 s after a 1 s rise: frc_i loses a foot's contact; the teleoperated robot leans into it and
    catches the lean when the force is let go (the unloading response of the operator)."""
    push = [parse_push("ramp:peak=16,rise=1,hold=2,start=1")]
    tele = run_episode("teleop", push, duration=5.5, seed=0, record=False)
    frc_i = run_episode("frc_i", push, duration=5.5, seed=0, record=False)
    assert not tele.summary["balance_lost"] and tele.summary["contact_loss_time_s"] is None
    assert frc_i.summary["contact_loss_time_s"] is not None


def test_replay_operator_reads_hdf5(tmp_path):
    import h5py

    h = SyntheticHuman(seed=4)
    out = h.reset()
    rows = []
    for k in range(50):
        rows.append([k * SIM.control_period, *out.wrench, *out.dcm])
        out = h.step(BFIFeedback(force_x=10.0))
    rows = np.array(rows)
    path = tmp_path / "op.h5"
    with h5py.File(path, "w") as f:
        for i, c in enumerate(REPLAY_COLUMNS):
            f[c] = rows[:, i]
    rep = ReplayOperator(path)
    rep.reset()
    for k in range(1, 50):
        np.testing.assert_allclose(rep.step(BFIFeedback()).wrench, rows[k, 1:4])


def test_the_momentum_observer_finds_a_constant_external_force_and_moment_at_4_hz():
    """A rigid body of the robot's mass and inertia, already moving, under a constant external force and moment
    plus what its feet produce: the observer's estimate starts at 0, reaches 1 - 1/e of the truth after one time
    constant 1 / (2 pi 4 Hz) and the truth after five; B robots at once give each one's own estimate, and a
    reset starts over from the current velocity."""
    from bipedbc.control.coupling import ExternalWrenchEstimator

    m = 6.0
    inertia = robot_inertia()
    dt = 0.0018
    tau = 1 / (2 * np.pi * 4.0)
    f_ext, m_ext = np.array([7.0, -3.0]), np.array([0.4, 0.9])
    produced = np.array([[-2.0, m * 9.81, 0.1], [1.0, m * 9.81, -0.3]])  # F_x, F_z, M_y the feet make
    v, w = np.array([0.2, -0.1]), np.array([0.5, -1.0])
    serial = [ExternalWrenchEstimator() for _ in range(2)]
    batch = ExternalWrenchEstimator()
    out = []
    for k in range(int(round(5 * tau / dt)) + 1):
        est = [serial[i].update(v[i], w[i], produced[i]) for i in range(2)]
        fb, mb = batch.update(v.copy(), w.copy(), produced)
        np.testing.assert_array_equal(fb, [e[0] for e in est])  # one robot's floats: the batch's arithmetic
        np.testing.assert_array_equal(mb, [e[1] for e in est])
        out.append(np.array(est))
        if k == 0:  # no motion seen yet: r = L (0 - produced dt), the first step of the discrete observer
            L = 2 * np.pi * 4.0
            np.testing.assert_allclose(out[0], -L * dt * produced[:, [0, 2]], atol=1e-12)
        v = v + dt * (f_ext + produced[:, 0]) / m
        w = w + dt * (m_ext + produced[:, 2]) / inertia
    one = out[int(round(tau / dt))]
    np.testing.assert_allclose(one[:, 0], (1 - np.exp(-1)) * f_ext, rtol=0.04)
    np.testing.assert_allclose(one[:, 1], (1 - np.exp(-1)) * m_ext, rtol=0.04)
    np.testing.assert_allclose(out[-1][:, 0], (1 - np.exp(-5)) * f_ext, rtol=0.02)
    np.testing.assert_allclose(out[-1][:, 1], (1 - np.exp(-5)) * m_ext, rtol=0.02)
    serial[0].reset()
    np.testing.assert_allclose(serial[0].update(v[0], w[0], produced[0]), -L * dt * produced[0, [0, 2]], atol=1e-12)


@pytest.mark.parametrize("axes", ["xz", "xzy"])
def test_equation_4_for_one_robot_in_floats_equals_the_batch_formula_bit_for_bit(axes):
    """W_D = W_ref + K (xi_ref - gamma LowPass(xi_R)): one robot's float path and a batch's arrays give equal
    numbers (float32 network answers included) tick after tick, the 40 Hz filter starting from its first sample on
    the filtered axes (today's loop: x and z; the loop of models that record none: all three); the filter's state
    equals the batch row's, and a reset starts it over."""
    import dataclasses

    from bipedbc.control.coupling import DCMCoupling
    from bipedbc.core.filters import lowpass_gain
    from bipedbc.core.params import TELEOP

    params = dataclasses.replace(TELEOP, dcm_filter_axes=axes)
    rng = np.random.default_rng(4)
    ones = [DCMCoupling(params) for _ in range(3)]
    batch = DCMCoupling(params)
    g = np.array([lowpass_gain(40.0, 0.0018) if a in axes else 1.0 for a in "xzy"])
    y = None
    for _ in range(50):
        w_ref = rng.normal([0, 60, 0], [5, 5, 0.5], (3, 3)).astype(np.float32)
        xi_ref = rng.normal([0, 0.4, 0], 0.05, (3, 3)).astype(np.float32)
        xi_r = rng.normal([0, 0.4, 0], 0.05, (3, 3))
        got = np.array([c(w_ref[i], xi_ref[i], xi_r[i]) for i, c in enumerate(ones)])
        np.testing.assert_array_equal(got, batch(w_ref, xi_ref, xi_r))
        np.testing.assert_array_equal([c.xi_used for c in ones], batch.xi_used)
        y = xi_r if y is None else y + g * (xi_r - y)  # the filter restated
        np.testing.assert_allclose(batch.xi_used, y, rtol=1e-13)
        want = w_ref.astype(float) + batch.K * (xi_ref.astype(float) - batch.gamma * y)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    ones[0].reset()
    ones[0](w_ref[0], xi_ref[0], xi_r[0] + 1.0)
    np.testing.assert_array_equal(ones[0].xi_used, xi_r[0] + 1.0)


def test_an_operator_that_answers_the_moment_leans_further_against_a_force_above_its_com_and_less_below():
    """A held force F applied d above the operator's CoM tips it by F (h + d) about its feet: the operator that also
    answers the sustained felt moment (``moment_lean`` 1) ends the hold leaned further against the force than the
    force-only one; d below, less far. Without a moment both are the same operator, draw for draw."""
    from dataclasses import replace

    from bipedbc.teleop.human import SyntheticHumans

    dt, h = SIM.control_period, HUMAN.com_height

    def hold(gain: float, d: float) -> tuple[np.ndarray, np.ndarray]:
        ops = SyntheticHumans(replace(HUMAN, moment_lean=gain), (3,))
        xs, refs = [], []
        for k in range(int(4.0 / dt)):
            f = 40.0 * min(max(k * dt - 0.5, 0.0), 1.0)
            ops.step(np.array([f]), np.array([d * f]))
            xs.append(ops.x[0])
            refs.append(ops.cop[0])
        return np.array(xs), np.array(refs)

    plain, aware = hold(0.0, 0.0), hold(1.0, 0.0)
    assert np.array_equal(plain[0], aware[0]) and np.array_equal(plain[1], aware[1])
    last = slice(-int(1.0 / dt), None)
    for d in (0.4 * h, -0.4 * h):
        x_plain, x_aware = hold(0.0, d)[0][last].mean(), hold(1.0, d)[0][last].mean()
        assert x_plain < 0.0 and x_aware < 0.0  # both lean against the push
        assert (x_aware < x_plain - 0.005) if d > 0 else (x_aware > x_plain + 0.005), (d, x_plain, x_aware)


def test_the_operator_that_leans_against_the_moment_holds_a_force_below_the_com_that_the_force_only_one_cannot():
    """An 18 N ramp-and-hold 8 cm below the CoM (docs/bc.md, "The operator against moments"): the force-only
    operator over-leans (it answers the force as if it acted at the CoM) and loses a foot; the one that also answers
    the moment, which here opposes the force's tipping, holds it."""
    from dataclasses import replace

    from bipedbc.teleop.bfi import make_operator

    push = [parse_push("ramp:peak=18,rise=2,hold=2,start=1,point=0:-0.08")]
    lost = {}
    for gain in (0.0, 1.0):
        ctl = TeleopController(make_operator(None, 0, replace(HUMAN, moment_lean=gain)))
        lost[gain] = run_episode(ctl, push, duration=6.5, seed=0, record=False).summary["balance_lost"]
    assert lost == {0.0: True, 1.0: False}


def test_the_latency_robust_coupling_keeps_the_operators_trunk_calm_under_three_ticks_of_actuation_latency():
    """Equation 4's trunk term is a stiffness and a damping (K_y gamma_y and K_y gamma_y T) on the robot's smallest
    inertia. With 5.4 ms of actuation latency (``latency_ticks=3``, the robustness grid's high value) the
    latency-robust coupling (K_y 225, xi_R's trunk axis unfiltered) stands with a calm trunk moment and holds a 28 N,
    100 ms pulse; today's (K_y 300, twice FRC's trunk damping, filtered on every axis) rings while standing (several
    N·m rms against tenths) and loses that pulse."""
    from bipedbc.core.params import TELEOP, TELEOP_LATENCY_ROBUST

    def ring_and_pulse(params):
        stand = run_episode(TeleopController(SyntheticHuman(HUMAN, seed=0), params), [], duration=2.5, seed=0,
                            mismatch="latency_ticks=3")
        moment = stand.log["wrench_my"][stand.log["t"] > 1.5]
        pulse = run_episode(TeleopController(SyntheticHuman(HUMAN, seed=0), params),
                            [parse_push("square:amp=28,width=0.1,start=1.0")], duration=2.5, seed=0, record=False,
                            mismatch="latency_ticks=3")
        return float(moment.std()), pulse.summary["balance_lost"]

    rms, lost = ring_and_pulse(TELEOP_LATENCY_ROBUST)
    assert rms < 0.5 and not lost
    rms_today, lost_today = ring_and_pulse(TELEOP)
    assert rms_today > 5.0 and lost_today
