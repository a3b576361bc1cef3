"""Balance-loss criteria on hand-made readings."""

from __future__ import annotations

import numpy as np

from bipedbc.rollout.balance import BalanceMonitor

FEET = np.array([[-0.09, 0.0, 0.015], [0.09, 0.0, 0.015]])


def feet(lz=0.015, rz=0.015, lx=-0.09, rx=0.09):
    return (lx, lz, rx, rz)


def test_no_loss_when_still():
    m = BalanceMonitor(FEET, (0.0, 0.0))
    for k in range(10):
        m.update(k * 0.01, feet(), (0.0, 0.0), 0.0, 0.0, (29.0, 29.0))
    assert m.summary()["balance_lost"] is False


def test_contact_loss_slip_tilt_and_dcm():
    m = BalanceMonitor(FEET, (0.0, 0.0))
    m.update(0.1, feet(lz=0.019), (0.0, 0.0), 0.0, 0.0, (0.0, 58.0))
    m.update(0.2, feet(lz=0.021), (0.0, 0.0), 0.0, 0.0, (0.0, 58.0))
    s = m.summary()
    assert s["loss_reason"] == "contact_loss" and s["loss_time"] == 0.2
    m2 = BalanceMonitor(FEET, (0.0, 0.0))
    m2.update(0.1, feet(rx=0.093), (0.0, 0.0), 0.0, 0.0, (29.0, 29.0))
    assert m2.summary()["foot_slip"] and not m2.summary()["balance_lost"]
    m3 = BalanceMonitor(FEET, (0.0, 0.0))
    m3.update(0.1, feet(), (0.0, 0.0), 0.095, 0.0, (29.0, 29.0))
    assert m3.summary()["loss_reason"] == "dcm_outside_support"
    m4 = BalanceMonitor(FEET, (0.0, 0.0))
    m4.update(0.1, feet(), (0.0, 0.0), 0.0, np.radians(21), (29.0, 29.0))
    assert m4.summary()["loss_reason"] == "trunk_tilt"


def test_rolling_ball_is_not_slip():
    m = BalanceMonitor(FEET, (0.0, 0.0))
    # centre moved 3 mm by rolling 0.2 rad: r * roll = 0.015 * 0.2 = 3 mm
    m.update(0.1, feet(rx=0.093), (0.0, 0.2), 0.0, 0.0, (29.0, 29.0))
    assert not m.summary()["foot_slip"]


def test_unloaded_foot_is_reported_not_lost():
    m = BalanceMonitor(FEET, (0.0, 0.0))
    for k in range(20):
        load = 0.1 if 5 <= k < 12 else 20.0
        m.update(k * 0.01, feet(), (0.0, 0.0), 0.0, 0.0, (load, 40.0))
    s = m.summary()
    assert not s["balance_lost"]
    assert len(s["unloaded_intervals"]) == 1
    iv = s["unloaded_intervals"][0]
    assert iv["foot"] == "left" and abs(iv["duration_s"] - 0.07) < 1e-9


def _first_reason(**reading) -> str | None:
    """The loss reason of one tick's reading (feet, tilt, DCM) after a still start."""
    m = BalanceMonitor(FEET, (0.0, 0.0))
    r = {"feet": feet(), "roll": (0.0, 0.0), "dcm": 0.0, "angle": 0.0, **reading}
    m.update(0.1, r["feet"], r["roll"], r["dcm"], r["angle"], (29.0, 29.0))
    return m.summary()["loss_reason"]


def test_each_loss_criterion_is_pinned_on_both_sides_of_its_threshold():
    """The paper's criteria restated by hand: a foot lifted by 5 mm (either foot, up or down), the trunk
    tilted by 20 degrees (0.349 rad, either way), the DCM on either side outside the feet; slip over 2 mm is
    reported, not lost. Just inside each threshold is no loss, just outside is."""
    for side in ("lz", "rz"):
        assert _first_reason(feet=feet(**{side: 0.015 + 0.00499})) is None
        assert _first_reason(feet=feet(**{side: 0.015 + 0.00501})) == "contact_loss"
        assert _first_reason(feet=feet(**{side: 0.015 - 0.00501})) == "contact_loss"
    for sign in (1, -1):
        assert _first_reason(angle=sign * 0.3489) is None
        assert _first_reason(angle=sign * 0.3491) == "trunk_tilt"
        assert _first_reason(dcm=sign * 0.0899) is None
        assert _first_reason(dcm=sign * 0.0901) == "dcm_outside_support"
    for rx, slipped in ((0.09 + 0.00199, False), (0.09 + 0.00201, True), (0.09 - 0.00201, True)):
        m = BalanceMonitor(FEET, (0.0, 0.0))
        m.update(0.1, feet(rx=rx), (0.0, 0.0), 0.0, 0.0, (29.0, 29.0))
        assert m.summary()["foot_slip"] is slipped and not m.summary()["balance_lost"]
    m = BalanceMonitor(FEET, (0.0, 0.0))
    m.update(0.1, feet(lx=-0.09 - 0.00201), (0.0, 0.0), 0.0, 0.0, (29.0, 29.0))
    assert m.summary()["foot_slip"]


def test_a_foot_under_half_a_newton_is_unloaded_and_above_it_is_not():
    """0.5 N (restated) is the unloaded threshold: 0.49 N opens an interval, 0.51 N does not."""
    for load, intervals in ((0.49, 1), (0.51, 0)):
        m = BalanceMonitor(FEET, (0.0, 0.0))
        for k in range(5):
            m.update(k * 0.01, feet(), (0.0, 0.0), 0.0, 0.0, (29.0, load if 1 <= k < 3 else 29.0))
        assert len(m.summary()["unloaded_intervals"]) == intervals
