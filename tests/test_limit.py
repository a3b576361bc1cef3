"""The reference limit: closed form for square pulses, the static lean bound for slow forces."""

from __future__ import annotations

import pytest

from bipedbc.sim.limit import reference_limit
from bipedbc.sim.pushes import parse_push


@pytest.mark.parametrize("width", [0.01, 0.1, 0.18, 0.5])
def test_square_pulse_matches_closed_form(width):
    r = reference_limit(parse_push(f"square:amp=1,width={width},start=1"))
    assert r["reference_limit_N"] == pytest.approx(r["closed_form_square_N"], abs=0.05)


def test_limit_is_independent_of_amplitude_and_sign_and_start():
    a = reference_limit(parse_push("square:amp=1,width=0.1,start=1"))["reference_limit_N"]
    b = reference_limit(parse_push("square:amp=-40,width=0.1,start=0.2"))["reference_limit_N"]
    assert a == pytest.approx(b, abs=0.02)


def test_slow_ramp_reaches_the_static_bound_with_lean():
    r = reference_limit(parse_push("ramp:peak=1,rise=2,hold=2,start=1"))
    assert r["reference_limit_N"] == pytest.approx(r["static_lean_N"], rel=0.01)
    assert r["static_lean_N"] > 1.5 * r["static_no_lean_N"]


def test_series_is_harder_than_one_pulse():
    one = reference_limit(parse_push("square:amp=1,width=0.1"))["reference_limit_N"]
    series = reference_limit(parse_push("square:amp=1,width=0.1,count=5,interval=0.4"))["reference_limit_N"]
    assert series < one


def test_the_static_bounds_and_the_lean_are_pinned_by_hand():
    """The planted-feet bounds from the robot's figures restated here: m = 6.0 kg, h = 0.40 m, stance
    d = 0.18 m, a lean of d/2 - 0.02 m = 0.07 m. Without lean m g (d/2) / h = 6.0 x 9.81 x 0.09 / 0.40 =
    13.2435 N; leaned m g (d/2 + lean) / h = 6.0 x 9.81 x 0.16 / 0.40 = 23.544 N, which a slow ramp-and-hold
    reaches; a 100 ms square pulse's closed form is 13.2435 / (1 - exp(-sqrt(9.81 / 0.40) x 0.1)) = 33.908 N."""
    import math

    r = reference_limit(parse_push("ramp:peak=1,rise=2,hold=2,start=1"))
    assert r["lean_m"] == pytest.approx(0.07, abs=1e-12)
    assert r["static_no_lean_N"] == pytest.approx(13.2435, abs=1e-9)
    assert r["static_lean_N"] == pytest.approx(23.544, abs=1e-9)
    assert r["reference_limit_N"] == pytest.approx(23.544, abs=0.02)
    square = reference_limit(parse_push("square:amp=1,width=0.1,start=1"))
    assert square["reference_limit_N"] == pytest.approx(13.2435 / (1 - math.exp(-math.sqrt(9.81 / 0.40) * 0.1)),
                                                        abs=0.02)


def test_a_brute_force_pendulum_agrees_with_the_reference_policy_on_a_square_pulse():
    """An independent integration (explicit Euler at 10 us, the CoP at the far foot from the onset, the
    same survival rule) finds the same 100 ms limit within 0.3 N."""
    import math

    m, g, h, b = 6.0, 9.81, 0.40, 0.09
    w = math.sqrt(g / h)

    def survives(f: float, width: float = 0.1, dt: float = 1e-5) -> bool:
        xi, t = 0.0, 0.0
        while t < width + 2.0:
            force = f if t < width else 0.0
            # under the force the CoP sits on the foot the push drives the DCM towards; after it, just beyond
            # the DCM (within the support), which brings the pendulum back upright
            p = b if force > 0 else max(-b, min(b, 2.0 * xi))
            xi += dt * (w * (xi - p) + force / (m * w))
            if abs(xi) > b:
                return False
            t += dt
        return True

    lo, hi = 20.0, 50.0
    while hi - lo > 0.05:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survives(mid) else (lo, mid)
    r = reference_limit(parse_push("square:amp=1,width=0.1,start=1"))
    assert r["reference_limit_N"] == pytest.approx(lo, abs=0.3)


@pytest.mark.parametrize("spec", ["square:amp=1,width=0.1,start=1,count=3,interval=0.3",
                                  "square:amp=1,width=0.01,start=1,count=5,interval=0.4",
                                  "ramp:peak=1,rise=1,hold=1,start=0.5",
                                  "irregular:impulse=1,duration=0.3,start=0.5,seed=2"])
def test_a_brute_force_pendulum_with_the_documented_policy_agrees_on_series_ramps_and_irregular_pushes(spec):
    """The reference policy restated from the module's docstring and integrated by explicit Euler at 20 us:
    under the force the CoP is placed at xi + u + 30 (xi - target) (u = F / (m w^2), target = the lean 0.07 m
    against the force), clipped to the support; without force it brings the DCM back with the same gain
    (target 0). Lost when the DCM leaves the support line. Same limit within 0.3 N."""
    import math

    import numpy as np

    m, g, h, b, lean, gain = 6.0, 9.81, 0.40, 0.09, 0.07, 30.0
    w = math.sqrt(g / h)
    push = parse_push(spec)
    dt = 2e-5
    t = np.arange(push.start, push.end + 1e-9, dt)
    shape = push.shape(t)

    def survives(amp: float) -> bool:
        xi = 0.0
        for s in shape:
            f = amp * s
            u = f / (m * w * w)
            target = -lean if f > 0 else 0.0
            p = min(b, max(-b, xi + u + gain * (xi - target)))
            xi += dt * w * (xi - p + u)
            if abs(xi) > b:
                return False
        return True

    lo, hi = 5.0, 400.0
    while hi - lo > 0.05:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survives(mid) else (lo, mid)
    r = reference_limit(push)
    assert r["reference_limit_N"] == pytest.approx(lo, abs=max(0.3, 0.002 * lo))


def test_the_limit_reports_its_push_impulse_geometry_and_closed_form_only_for_one_square_pulse():
    r = reference_limit(parse_push("square:amp=30,width=0.1,start=1"))
    assert r["reference_limit_impulse_Ns"] == pytest.approx(r["reference_limit_N"] * 0.1, rel=1e-3)
    assert r["support_width_m"] == pytest.approx(0.18, abs=1e-12)
    assert (r["mass_kg"], r["height_m"]) == (pytest.approx(6.0, abs=1e-12), pytest.approx(0.40, abs=1e-12))
    assert r["push"] == "square:amp=30,width=0.1,start=1" and r["kind"] == "square"
    ramp = reference_limit(parse_push("ramp:peak=12,rise=1,hold=1,start=1"))
    assert ramp["reference_limit_impulse_Ns"] == pytest.approx(ramp["reference_limit_N"] * 1.5, rel=1e-3)
    assert "closed_form_square_N" not in ramp
    assert "closed_form_square_N" not in reference_limit(parse_push("square:amp=1,width=0.1,count=2,interval=0.3"))


def test_a_push_that_never_pushes_has_no_limit():
    """A ramp with no rise and no hold applies no force (a spec refuses it; built directly it can exist): there is
    no amplitude at which it is lost."""
    from bipedbc.sim.pushes import Push

    r = reference_limit(Push("ramp", 5.0, start=1.0, width=0.0, hold=0.0))
    assert r["reference_limit_N"] is None and r["reference_limit_impulse_Ns"] is None


def test_a_push_above_the_com_acts_as_its_force_times_one_plus_its_height_over_h():
    """The factor from MuJoCo's own stance: the trunk origin's height above the whole-body CoM (subtree_com)."""
    from bipedbc.sim.simulator import Simulator

    sim = Simulator([], 0.01)
    trunk = sim.robot.trunk_body
    above = float(sim.data.xpos[trunk][2] - sim.data.subtree_com[trunk][2])  # 32 mm: the legs lower the CoM
    assert 0.025 < above < 0.04
    h = 0.40
    at_com = reference_limit(parse_push("square:amp=1,width=0.1"))["reference_limit_N"]
    for z in (-above, 0.0, 0.05, 0.1):
        r = reference_limit(parse_push(f"square:amp=1,width=0.1,point=0.07:{z:.6f}"))
        factor = 1 + (above + z) / h
        assert r["moment_arm_factor"] == pytest.approx(factor, abs=1e-4)
        assert r["reference_limit_N"] == pytest.approx(at_com / factor, abs=0.03), z
        assert r["static_lean_N"] == pytest.approx(6.0 * 9.81 * (0.09 + 0.07) / h / factor, rel=1e-3)
    sideways = reference_limit(parse_push("square:amp=1,width=0.1,point=-0.1:0.1"))["reference_limit_N"]
    assert sideways == reference_limit(parse_push("square:amp=1,width=0.1,point=0.1:0.1"))["reference_limit_N"]


@pytest.mark.parametrize("spec", ["square:amp=1,width=0.1,start=0.5,point=0:0.1",
                                  "ramp:peak=1,rise=1,hold=2,start=0.5,point=0:0.08"])
def test_a_brute_force_pendulum_that_balances_the_moment_itself_agrees_off_the_com(spec):
    """CoM x with the ground's horizontal force from the moment balance about the CoM (angular momentum held):
    0 = m g (p - x) + h f_x - dz F; m x'' = f_x + F; CoP by the documented policy on the DCM, against the force
    the CoM feels (its u = (f_x + F - m g (x - p) / h) / (m w^2), read off the dynamics, not from the module).
    Explicit Euler at 20 us; the same limit within 0.3 N."""
    import math

    import numpy as np

    from bipedbc.sim.simulator import Simulator

    m, g, h, b, lean, gain = 6.0, 9.81, 0.40, 0.09, 0.07, 30.0
    sim = Simulator([], 0.01)
    trunk = sim.robot.trunk_body
    push = parse_push(spec)
    dz = float(sim.data.xpos[trunk][2] - sim.data.subtree_com[trunk][2]) + push.point[1]
    w = math.sqrt(g / h)
    dt = 2e-5
    shape = push.shape(np.arange(push.start, push.end + 1e-9, dt))

    def survives(amp: float) -> bool:
        x = v = 0.0
        for s in shape:
            f = amp * s
            u = (f + dz * f / h) / (m * w * w)  # what the force does to the CoM beyond the CoP's pull
            xi = x + v / w
            target = -lean if f > 0 else 0.0
            p = min(b, max(-b, xi + u + gain * (xi - target)))
            fx = (m * g * (x - p) + dz * f) / h
            v += dt * (fx + f) / m
            x += dt * v
            if abs(x + v / w) > b:
                return False
        return True

    lo, hi = 3.0, 60.0
    while hi - lo > 0.05:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survives(mid) else (lo, mid)
    assert reference_limit(push)["reference_limit_N"] == pytest.approx(lo, abs=0.3)


def test_every_limit_scales_with_the_mass_down_to_a_fraction_of_a_newton():
    """Forces enter only as F / (m w^2): a robot of a hundredth of the mass has a hundredth of every limit, the
    static bounds too (m g (d/2 + lean) / h), and the search finds it to its 0.01 N resolution even below 1 N."""
    from dataclasses import replace

    from bipedbc.sim.limit import PendulumModel

    heavy = PendulumModel()
    light = replace(heavy, mass=heavy.mass / 100)
    for spec in ("square:amp=1,width=0.5,start=1", "ramp:peak=1,rise=1,hold=1,start=0.5"):
        a, b = reference_limit(parse_push(spec), heavy), reference_limit(parse_push(spec), light)
        assert b["reference_limit_N"] < 1.0
        assert b["reference_limit_N"] == pytest.approx(a["reference_limit_N"] / 100, abs=0.011)
        assert b["static_lean_N"] == pytest.approx(a["static_lean_N"] / 100, rel=1e-12)
        assert b["static_lean_N"] == pytest.approx(heavy.mass / 100 * 9.81 * (0.09 + 0.07) / 0.40, rel=1e-3)


def test_at_a_point_every_bound_divides_by_the_arm_factor_and_at_the_ground_there_is_none():
    """Restated: a point dz above the CoM multiplies the force's moment by 1 + dz/h, so the no-lean and lean static
    bounds and the closed form of a square pulse divide by it, and the point's height above the CoM is reported;
    a point at the ground (factor exactly 0 here: the trunk origin put at the CoM, z = -h) or below it has no
    limit and no bound: the feet take the push (friction, idealised away, would decide)."""
    import math
    from dataclasses import replace

    from bipedbc.sim.limit import PendulumModel

    model = replace(PendulumModel(), trunk_above_com=0.0)
    m, g, h, b = model.mass, 9.81, 0.40, 0.09
    at_com = reference_limit(parse_push("square:amp=1,width=0.1"), model)
    assert at_com["point_above_com_m"] is None and at_com["moment_arm_factor"] == 1.0
    for z in (0.2, -0.1):
        r = reference_limit(parse_push(f"square:amp=1,width=0.1,point=0:{z}"), model)
        factor = 1 + z / h
        assert r["moment_arm_factor"] == pytest.approx(factor, rel=1e-12)
        assert r["point_above_com_m"] == pytest.approx(z, abs=1e-12)
        assert r["static_no_lean_N"] == pytest.approx(m * g * b / h / factor, rel=1e-3)
        w = math.sqrt(g / h)
        assert r["closed_form_square_N"] == pytest.approx(m * g * b / h / factor / (1 - math.exp(-w * 0.1)), rel=1e-3)
    for z in (-0.4, -0.45):  # at the ground, and below it
        r = reference_limit(parse_push(f"square:amp=1,width=0.1,point=0:{z}"), model)
        assert r["moment_arm_factor"] <= 0.0
        assert (r["reference_limit_N"], r["static_no_lean_N"], r["static_lean_N"], r["closed_form_square_N"]) == \
            (None, None, None, None)
    assert reference_limit(parse_push("square:amp=1,width=0.1,point=0:-0.4"), model)["moment_arm_factor"] == 0.0


def test_the_regime_by_regime_integration_decides_as_the_step_loop_on_the_demonstrations_pushes():
    """Every survive-or-fall decision the reference limits of 12 episodes' pushes (squares, series, ramps,
    irregular pushes, at the CoM and at trunk points) ask for, taken by both integrations: the same answers, and
    so the same limits."""
    import bipedbc.sim.limit as limit
    from bipedbc.data.schedule import _LIMITS, episode_schedule

    asked = []

    def both(model, force, gain=30.0):
        fast = limit_fast(model, force, gain)
        asked.append(fast == limit.survives_stepwise(model, force, gain))
        return fast

    limit_fast = limit._survives
    _LIMITS.clear()
    limit._survives = both
    try:
        for i in range(12):
            episode_schedule(7_000_000 + i, "mixed")
    finally:
        limit._survives = limit_fast
        _LIMITS.clear()
    assert len(asked) > 500 and all(asked)
