"""Laws that hold for every input, checked with Hypothesis on generated cases: push specs round-trip, the
GRF QP's answer is feasible and reproduces every wrench the feet can make, the batched paths equal the
one-robot paths, and the dataset writer and reader round-trip any episode."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bipedbc.control.joint_torque import GRFQP
from bipedbc.core.params import GRAVITY, JOINT_TORQUE, ROBOT
from bipedbc.sim.pushes import format_push, parse_push
from bipedbc.sim.sensing import SensorArray, SensorModel

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
"""Derandomised (the examples follow from the test's source): the same cases on every run and machine."""


def _num(lo: float, hi: float) -> st.SearchStrategy[float]:
    """A number as a person would type it: up to 4 significant digits."""
    return st.floats(lo, hi, allow_nan=False).map(lambda x: float(f"{x:.4g}"))


POINT = st.one_of(st.just(""), st.tuples(_num(-0.2, 0.2), _num(-0.2, 0.3)).map(lambda p: f",point={p[0]:g}:{p[1]:g}"))
SQUARE = st.builds(lambda a, w, s, n, gap, pt: (f"square:amp={a:g},width={w:g},start={s:g}"
                                                 + (f",count={n},interval={w + gap:g}" if n > 1 else "") + pt),
                   _num(-300, 300), _num(0.001, 1.0), _num(0, 5), st.integers(1, 6), _num(0, 1), POINT)
RAMP = st.builds(lambda a, r, h, s, pt: f"ramp:peak={a:g},rise={r:g},hold={h:g},start={s:g}{pt}",
                 _num(-60, 60), _num(0, 3), _num(0.001, 3), _num(0, 5), POINT)  # a ramp with no rise holds
IRREGULAR = st.builds(lambda i, d, s, seed, pt: f"irregular:impulse={i:g},duration={d:g},start={s:g},seed={seed}{pt}",
                      _num(-8, 8), _num(0.05, 1.0), _num(0, 5), st.integers(0, 10_000), POINT)


@SETTINGS
@given(st.one_of(SQUARE, RAMP, IRREGULAR))
def test_every_push_spec_round_trips_through_its_formatted_string(spec):
    """parse -> format -> parse gives the same push (the same force at every sample, the same point and
    timing), and the formatted string is a fixed point of format(parse(.))."""
    p = parse_push(spec)
    text = format_push(p)
    q = parse_push(text)
    assert format_push(q) == text
    assert (q.kind, q.count, q.point, q.seed) == (p.kind, p.count, p.point, p.seed)
    for a, b in ((q.start, p.start), (q.width, p.width), (q.hold, p.hold), (q.interval if p.count > 1 else 0,
                                                                            p.interval if p.count > 1 else 0)):
        assert a == pytest.approx(b, rel=1e-5, abs=1e-9)
    t = np.linspace(p.start, p.end, 257)[1:-1]  # inside the push (edges are where rounding may shift a step)
    np.testing.assert_allclose(q.force(t), p.force(t), rtol=1e-5, atol=1e-6 * max(1.0, abs(p.amplitude)))
    assert q.impulse == pytest.approx(p.impulse, rel=1e-4, abs=1e-6)


STANCE = st.tuples(_num(-0.12, -0.06), _num(0.06, 0.12), _num(-0.04, 0.04), _num(0.34, 0.44))


def _rows(stance):
    lx, rx, cx, cz = stance
    return np.array([-cz, cx - lx, -cz, cx - rx])


@SETTINGS
@given(STANCE, arrays(float, (4,), elements=st.floats(0, 1)))
def test_the_qp_reproduces_every_wrench_the_feet_can_make(stance, u):
    """Any foot forces within the QP's own limits, restated here (friction at 75 % of mu = 0.8, normal force
    in [3, 150] N): their CoM wrench is reproduced by the QP to 1e-5 N, within the same limits."""
    lx, rx, cx, cz = stance
    mu = 0.75 * 0.8
    fz = 3.0 + u[[1, 3]] * 147.0
    fx = (2 * u[[0, 2]] - 1) * mu * fz
    f = np.array([fx[0], fz[0], fx[1], fz[1]])
    rows = _rows(stance)
    wrench = np.array([f[0] + f[2], f[1] + f[3], rows @ f])
    qp = GRFQP()
    sol = qp.solve(rows, wrench)
    np.testing.assert_allclose([sol[0] + sol[2], sol[1] + sol[3], rows @ sol], wrench, atol=1e-5)
    _assert_feasible(sol)


def _assert_feasible(f, tol=1e-6):
    """Within the limits to ``tol`` N: DAQP's tolerance where two limits meet (a corner of the friction cone at
    the normal-force cap) is a few 1e-7 N, 1e-9 of the force scale."""
    mu = 0.75 * 0.8
    for fx, fz in ((f[0], f[1]), (f[2], f[3])):
        assert 3.0 - tol <= fz <= 150.0 + tol
        assert abs(fx) <= mu * fz + tol


@SETTINGS
@given(STANCE, _num(-400, 400), _num(-100, 600), _num(-80, 80))
def test_the_qp_answer_is_feasible_for_any_wrench_and_batched_equals_one_at_a_time(stance, fx, fz, my):
    """Any wrench, possible or not: the forces satisfy every constraint; the batched solver gives the one-
    problem answer bit for bit; and where the wrench is the standing one, it is met exactly."""
    qp = GRFQP()
    rows = _rows(stance)
    w = np.array([fx, fz, my])
    one = qp.solve(rows, w)
    _assert_feasible(one)
    batch = qp.solve_batch(np.stack([rows, rows]), np.stack([w, [0.0, ROBOT.total_mass * GRAVITY, 0.0]]))
    np.testing.assert_array_equal(batch[0], one)
    _assert_feasible(batch[1])
    assert batch[1][1] + batch[1][3] == pytest.approx(ROBOT.total_mass * GRAVITY, abs=1e-6)
    assert JOINT_TORQUE.fz_max == 150.0


@SETTINGS
@given(st.integers(0, 2**31), st.sampled_from(["realistic", "ideal"]),
       arrays(float, (12, 14), elements=st.floats(-1, 1)))
def test_batched_sensors_equal_each_robots_own_sensors(seed, condition, states):
    """Three robots' sensors sampled together give, for every robot, what its own one-robot sensor model
    with the same seed gives on the same states, bit for bit, tick after tick."""
    seeds = (seed, seed + 1, seed + 7)
    together = SensorArray(condition, seeds)
    alone = [SensorModel(condition, seed=s) for s in seeds]
    for k in range(len(states) - 2):
        rows = states[k:k + 3]  # robot i's state at tick k
        m = together.measure(rows[:, 0], rows[:, 1], rows[:, 2:8], rows[:, 8:14])
        for i, model in enumerate(alone):
            mi = model.measure(rows[i, 0], rows[i, 1], rows[i, 2:8], rows[i, 8:14])
            assert m.imu_angle[i] == mi.imu_angle and m.gyro[i] == mi.gyro
            np.testing.assert_array_equal(m.q[i], mi.q)
            np.testing.assert_array_equal(m.qd[i], mi.qd)


EPISODE = st.integers(1, 40).flatmap(lambda n: st.fixed_dictionaries({
    key: arrays(float, (n,) if width == 1 else (n, width), elements=st.floats(-50, 50, allow_nan=False))
    for key, width in (("robot_features", 9), ("xi_R", 3), ("xi_H", 3), ("W_H", 3), ("W_D", 3), ("F_ext", 1),
                       ("felt_wrench", 2))
}).map(lambda d: {**d, "t": np.arange(n) * 0.0018}))


@settings(max_examples=25, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(EPISODE, st.integers(0, 999), st.integers(0, 50))
def test_the_dataset_writer_and_reader_round_trip_any_episode(tmp_path, arrays_, index, seed):
    """An episode of any length and content (labels within the physical bounds) is read back exactly as
    written: every array, its attributes, its split (the same as the file's mask) and a valid file."""
    import h5py

    from bipedbc.data.dataset import ARRAYS, DatasetWriter, open_dataset, split_of, validate
    from bipedbc.learning.windows import load_split

    n = len(arrays_["t"])
    rng = np.random.default_rng(index)
    labels = {"xi_ref": ((-1, 1), (0.5, 1.5), (-0.1, 0.1)), "W_ref": ((-50, 50), (10, 100), (-5, 5))}
    ep = {**arrays_, **{k: np.column_stack([rng.uniform(lo, hi, n) for lo, hi in r]) for k, r in labels.items()}}
    path = tmp_path / f"rt_{index}_{seed}_{n}.h5"
    path.unlink(missing_ok=True)
    w = DatasetWriter(path, {"seed": seed, "sample_period_s": 0.0018, "feature_names": [f"f{i}" for i in range(9)]})
    w.write_episode(index, ep, {"seed": seed + index, "pushes": ["square:amp=1,width=0.1,start=1"],
                                "balance_lost": False, "loss_reason": None})
    w.close()
    assert validate(path) == []
    with open_dataset(path) as f:
        g = f["data"][f"ep_{index:06d}"]
        for key in ARRAYS:
            np.testing.assert_array_equal(g[key][()], np.asarray(ep[key], dtype=np.float64))
        assert g.attrs["seed"] == seed + index and g.attrs["loss_reason"] == "null"
        split = split_of(seed, index)
        assert g.attrs["split"] == split
        assert [x.decode() for x in f["mask"][split][()]] == [f"ep_{index:06d}"]
    if split == "train":
        s = load_split(path, "train", "w")
        np.testing.assert_array_equal(s.features[0], ep["robot_features"].astype(np.float32))
        np.testing.assert_array_equal(s.targets[0], ep["W_ref"].astype(np.float32))
    with h5py.File(path, "r") as f:
        assert sorted(f["mask"]) == ["test", "train", "valid"]
