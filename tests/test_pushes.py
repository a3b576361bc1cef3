"""Push specs: parsing, profiles, impulses, and one-line errors that name the bad field."""

from __future__ import annotations

import numpy as np
import pytest

from bipedbc.sim.pushes import Push, PushSpecError, format_push, irregular_lobes, irregular_push, parse_push


def test_square_single_and_series():
    p = parse_push("square:amp=25,width=0.1,start=1.0")
    t = np.array([0.99, 1.0, 1.05, 1.0999, 1.1, 2.0])
    np.testing.assert_allclose(p.force(t), [0, 25, 25, 25, 0, 0])
    assert p.impulse == pytest.approx(2.5, rel=1e-3)
    s = parse_push("square:amp=25,width=0.1,start=1.0,count=5,interval=0.4")
    assert s.impulse == pytest.approx(12.5, rel=1e-3)
    assert s.force(1.0 + 4 * 0.4 + 0.05) == 25 and s.force(1.0 + 5 * 0.4 + 0.05) == 0
    assert s.force(1.25) == 0


def test_ramp_and_hold():
    p = parse_push("ramp:peak=12,rise=1.0,hold=2.0,start=1.0")
    np.testing.assert_allclose(p.force(np.array([0.5, 1.5, 2.0, 3.9, 4.01])), [0, 6, 12, 12, 0], atol=1e-9)
    assert p.impulse == pytest.approx(12 * 0.5 + 12 * 2.0, rel=1e-3)


def test_irregular_has_the_requested_impulse_and_is_smooth_and_seeded():
    p = parse_push("irregular:impulse=2.5,duration=0.3,start=1.0,seed=3")
    assert p.impulse == pytest.approx(2.5, rel=1e-4)
    t = np.linspace(0.9, 1.4, 5001)
    f = p.force(t)
    assert f.min() >= 0 and f[0] == 0 and f[-1] == 0
    assert np.max(np.abs(np.diff(f))) < 0.02 * f.max()  # no jumps: a hand, not a hammer
    q = parse_push("irregular:impulse=2.5,duration=0.3,start=1.0,seed=3")
    np.testing.assert_array_equal(p.force(t), q.force(t))
    r = parse_push("irregular:impulse=2.5,duration=0.3,start=1.0,seed=4")
    assert not np.allclose(p.force(t), r.force(t))
    assert irregular_push(2.5, 0.3, 1.0, 3).impulse == pytest.approx(2.5, rel=1e-4)


def test_point_and_round_trip():
    for spec in ["square:amp=25,width=0.1,start=1,point=0.05:0.1",
                 "square:amp=-7,width=0.05,start=0.5,count=3,interval=0.4",
                 "ramp:peak=12,rise=1,hold=2,start=1"]:
        p = parse_push(spec)
        assert parse_push(format_push(p)) == p
    assert parse_push("square:amp=1,width=0.1,point=0.05:-0.02").point == (0.05, -0.02)


def test_unknown_kind():
    with pytest.raises(PushSpecError, match="unknown kind"):
        parse_push("kick:amp=3")


@pytest.mark.parametrize("spec, message", [
    ("square:amp=abc,width=0.1", "'amp'"),
    ("square:width=0.1", "'amp'"),
    ("square:amp=5,width=-0.1", "'width'"),
    ("square:amp=5,width=0.1,colour=3", "'colour'"),
    ("ramp:peak=5,rise=1,hold=x", "'hold'"),
    ("irregular:impulse=2,duration=0.3,seed=1.5", "'seed'"),
    ("square:amp=5,width=0.1,point=1", "'point'"),
    ("square:amp=5,width=0.1,count=2.5", "'count'"),
    ("square:amp=nan,width=0.1", "'amp'"),
    ("square", "expected 'square:key=value,...'"),
    ("square:  ", "expected 'square:key=value,...'"),
    ("square:amp=5,width", "field 'width' is not key=value"),
    ("square:=5,width=0.1", "field '=5' is not key=value"),
    ("square:amp=5,width=0.1,amp=6", "field 'amp' given twice"),
    ("ramp:peak=5", "missing field 'rise'"),
    ("square:amp=5,width=0", "field 'width' must be > 0, got 0"),
    ("square:amp=5,width=0.1,count=0", "field 'count' must be > 0"),
    ("square:amp=5,width=0.1,count=2,interval=0", "field 'interval' must be > 0"),
    ("square:amp=5,width=0.1,count=2,interval=0.05", "field 'interval' must be >= width for a series"),
    ("square:amp=5,width=0.1,start=-0.1", "field 'start' must be >= 0, got -0.1"),
    ("ramp:peak=5,rise=-1", "field 'rise' must be >= 0"),
    ("ramp:peak=5,rise=1,hold=-1", "field 'hold' must be >= 0"),
    ("ramp:peak=5,rise=0,hold=0", "fields 'rise' and 'hold' are both 0"),
    ("irregular:impulse=2,duration=0", "field 'duration' must be > 0"),
    ("irregular:impulse=2,duration=0.3,seed=-1", "field 'seed' must be >= 0"),
    ("square:amp=5,width=0.1,point=0.1:0.2:0.3", "field 'point' must be X:Z in m"),
    ("square:amp=5,width=0.1,point=x:0.1", "field 'point' must be a number, got 'x'"),
    ("square:amp=5,width=0.1,point=0.1:inf", "field 'point' must be finite, got 'inf'"),
    ("square:amp=5,width=0.1,point=0.6:0", "field 'point' lies outside the trunk"),
    ("square:amp=5,width=0.1,point=0:-0.51", "field 'point' lies outside the trunk"),
])
def test_each_malformed_spec_is_refused_with_its_own_reason(spec, message):
    with pytest.raises(PushSpecError) as e:
        parse_push(spec)
    assert message in str(e.value) and f"push spec {spec!r}" in str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("spec", [
    "square:amp=5,width=0.1,start=0",                       # start may be 0
    "square:amp=5,width=0.1,count=2,interval=0.1",          # back to back: interval == width
    "square:amp=5,width=0.5,interval=0.1",                  # one pulse: the interval does not matter
    "ramp:peak=5,rise=0,hold=0.5",                          # a step
    "square:amp=5,width=0.1,point=0.5:-0.5",                # the edge of the allowed box
    " square: amp = 5 , width = 0.1 ",                      # spaces around fields
    "irregular:impulse=2,duration=0.3,seed=0",
])
def test_boundary_values_are_accepted(spec):
    parse_push(spec)


def test_fields_land_in_the_push_with_their_documented_defaults():
    assert parse_push("square:amp=5,width=0.2") == Push("square", 5.0, start=1.0, width=0.2, count=1, interval=0.4)
    assert parse_push("square:amp=-5,width=0.2,start=0.5,count=3,interval=0.6,point=0.1:0.2") == Push(
        "square", -5.0, start=0.5, width=0.2, count=3, interval=0.6, point=(0.1, 0.2))
    assert parse_push("ramp:peak=12,rise=0.5") == Push("ramp", 12.0, start=1.0, width=0.5, hold=2.0)
    assert parse_push("ramp:peak=12,rise=0.5,hold=1.5,start=2,point=0:0.3") == Push(
        "ramp", 12.0, start=2.0, width=0.5, hold=1.5, point=(0.0, 0.3))
    p = parse_push("irregular:impulse=2,duration=0.3")
    assert (p.kind, p.start, p.width, p.seed, p.point) == ("irregular", 1.0, 0.3, 0, None)
    q = parse_push("irregular:impulse=2,duration=0.3,start=0.5,seed=7,point=-0.1:0.2")
    assert (q.start, q.seed, q.point) == (0.5, 7, (-0.1, 0.2))
    assert irregular_push(2.0, 0.3, 0.5, 7, point=(-0.1, 0.2)) == q


def test_square_pulses_act_on_the_half_open_interval_of_their_width():
    # binary-exact times: start 1, width 0.5, pulses every 1 s
    p = Push("square", 3.0, start=1.0, width=0.5, count=2, interval=1.0)
    np.testing.assert_array_equal(p.force([0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75]),
                                  [0, 3, 3, 0, 0, 3, 3, 0, 0])
    assert p.end == 2.5


def test_a_ramp_rises_linearly_holds_and_is_released_at_its_end():
    p = Push("ramp", 8.0, start=1.0, width=0.5, hold=0.5)
    np.testing.assert_allclose(p.force([0.5, 1.0, 1.125, 1.25, 1.5, 1.75, 2.0, 2.5]),
                               [0, 0, 2, 4, 8, 8, 0, 0])
    step = Push("ramp", 8.0, start=1.0, width=0.0, hold=0.5)  # rise 0: a step to the peak at the start
    np.testing.assert_array_equal(step.force([0.75, 1.0, 1.25, 1.5]), [0, 8, 8, 0])


def _raised_cosine_sum(lobes, u):
    """The irregular profile restated: sum of w * (1 + cos(pi (u - c) / hw)) / 2 over |u - c| < hw."""
    out = np.zeros_like(u)
    for c, hw, w in lobes:
        x = (u - c) / hw
        out += np.where(np.abs(x) < 1, w * (1 + np.cos(np.pi * x)) / 2, 0)
    return out


def test_irregular_lobes_are_drawn_as_documented_and_peak_at_one():
    """The push set is a contract (results depend on it): the same seed gives the same lobes, drawn in this
    order: the count n in {1, 2, 3}, then per lobe a centre (i + 0.5 + U(-0.25, 0.25)) / n, a half-width
    min(c, 1 - c, U(0.6, 1) / n + 0.1) (at least 0.05) and a weight U(0.4, 1); weights scaled so that the
    profile peaks at 1."""
    counts = set()
    u = np.linspace(0, 1, 40001)
    for seed in range(16):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(1, 4))
        raw = []
        for i in range(n):
            c = (i + 0.5 + rng.uniform(-0.25, 0.25)) / n
            hw = max(min(c, 1 - c, rng.uniform(0.6, 1.0) / n + 0.1), 0.05)
            raw.append((c, hw, rng.uniform(0.4, 1.0)))
        lobes = irregular_lobes(seed)
        counts.add(len(lobes))
        assert len(lobes) == n
        peak = _raised_cosine_sum(raw, u).max()
        np.testing.assert_allclose(lobes, [(c, hw, w / peak) for c, hw, w in raw], rtol=1e-5)
        assert _raised_cosine_sum(lobes, u).max() == pytest.approx(1.0, abs=1e-5)
        unit = Push("irregular", 1.0, start=2.0, width=0.5, lobes=lobes)
        t = 2.0 + 0.5 * u
        np.testing.assert_allclose(unit.shape(t), _raised_cosine_sum(lobes, u), atol=1e-12)
    assert counts == {1, 2, 3}


def test_the_canonical_spec_names_a_series_only_for_more_than_one_pulse():
    assert format_push(parse_push("square:amp=25,width=0.1,start=1")) == "square:amp=25,width=0.1,start=1"
    assert format_push(parse_push("square:amp=25,width=0.1,start=1,count=1,interval=0.9")) == \
        "square:amp=25,width=0.1,start=1"
    assert format_push(parse_push("square:amp=25,width=0.1,start=1,count=2,interval=0.5")) == \
        "square:amp=25,width=0.1,start=1,count=2,interval=0.5"
