"""Push specs: parsing, profiles, impulses, and one-line errors that name the bad field."""

from __future__ import annotations

import numpy as np
import pytest

from bipedbc.sim.pushes import PushSpecError, format_push, irregular_push, parse_push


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


@pytest.mark.parametrize("spec, field", [
    ("square:amp=abc,width=0.1", "amp"),
    ("square:width=0.1", "amp"),
    ("square:amp=5,width=-0.1", "width"),
    ("square:amp=5,width=0.1,colour=3", "colour"),
    ("ramp:peak=5,rise=1,hold=x", "hold"),
    ("irregular:impulse=2,duration=0.3,seed=1.5", "seed"),
    ("square:amp=5,width=0.1,point=1", "point"),
    ("square:amp=5,width=0.1,count=2.5", "count"),
    ("square:amp=nan,width=0.1", "amp"),
])
def test_malformed_spec_names_the_bad_field(spec, field):
    with pytest.raises(PushSpecError) as e:
        parse_push(spec)
    assert f"'{field}'" in str(e.value)
    assert "\n" not in str(e.value)


def test_unknown_kind():
    with pytest.raises(PushSpecError, match="unknown kind"):
        parse_push("kick:amp=3")
