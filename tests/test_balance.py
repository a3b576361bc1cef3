"""Balance-loss criteria on hand-made readings."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_a_reading_exactly_at_a_threshold_is_not_yet_the_event():
    """The criteria say *more than* 5 mm, 20 degrees (0.349 rad) and 2 mm, and *under* 0.5 N; a DCM exactly over a
    foot is still over the support. Feet start at x = -0.09 / 0.09 and z = 0 with no roll, so each reading below
    equals its threshold in floating point exactly; the next float beyond it is the event."""
    at_rest = np.array([[-0.09, 0.0, 0.0], [0.09, 0.0, 0.0]])

    def one_tick(lz=0.0, rz=0.0, lx=-0.09, rx=0.09, dcm=0.0, angle=0.0, load=29.0):
        m = BalanceMonitor(at_rest, (0.0, 0.0))
        m.update(0.1, (lx, lz, rx, rz), (0.0, 0.0), dcm, angle, (29.0, load))
        m.update(0.2, (lx, lz, rx, rz), (0.0, 0.0), dcm, angle, (29.0, 29.0))
        return m.summary()

    up = np.nextafter
    for kw in ({"lz": 0.005}, {"rz": 0.005}, {"lz": -0.005}):
        assert one_tick(**kw)["loss_reason"] is None
        assert one_tick(**{k: up(v, np.copysign(1.0, v)) for k, v in kw.items()})["loss_reason"] == "contact_loss"
    for sign in (1.0, -1.0):
        assert one_tick(angle=sign * 0.349)["loss_reason"] is None
        assert one_tick(angle=up(sign * 0.349, sign))["loss_reason"] == "trunk_tilt"
        assert one_tick(dcm=sign * 0.09)["loss_reason"] is None
        assert one_tick(dcm=up(sign * 0.09, sign))["loss_reason"] == "dcm_outside_support"
    for rx, slipped in ((0.002, False), (up(0.002, 1.0), True)):  # a right foot that started at x = 0
        m = BalanceMonitor(np.array([[-0.09, 0.0, 0.0], [0.0, 0.0, 0.0]]), (0.0, 0.0))
        m.update(0.1, (-0.09, 0.0, rx, 0.0), (0.0, 0.0), -0.01, 0.0, (29.0, 29.0))
        assert m.summary()["foot_slip"] is slipped
    assert one_tick(load=0.5)["unloaded_intervals"] == []
    assert one_tick(load=up(0.5, 0.0))["unloaded_intervals"] == [{"foot": "right", "start_s": 0.1,
                                                                  "duration_s": 0.2 - 0.1}]


def test_a_foot_under_half_a_newton_is_unloaded_and_above_it_is_not():
    """0.5 N (restated) is the unloaded threshold: 0.49 N opens an interval, 0.51 N does not."""
    for load, intervals in ((0.49, 1), (0.51, 0)):
        m = BalanceMonitor(FEET, (0.0, 0.0))
        for k in range(5):
            m.update(k * 0.01, feet(), (0.0, 0.0), 0.0, 0.0, (29.0, load if 1 <= k < 3 else 29.0))
        assert len(m.summary()["unloaded_intervals"]) == intervals


def _random_readings(rng, n_robots: int, n_ticks: int):
    """Drifting feet, roll, DCM, tilt and loads of several robots: each crosses some thresholds at its own time."""
    feet0 = np.tile(FEET, (n_robots, 1, 1)) + rng.normal(0, 0.002, (n_robots, 2, 3))
    roll0 = rng.normal(0, 0.05, (n_robots, 2))
    drift = rng.normal(0, 1, (n_robots, 8)) * [0.0004, 0.0003, 0.0004, 0.0003, 0.01, 0.01, 0.004, 0.012]
    ticks = []
    for k in range(n_ticks):
        d = drift * k
        lx, lz, rx, rz = (feet0[:, 0, 0] + d[:, 0], feet0[:, 0, 2] + d[:, 1], feet0[:, 1, 0] + d[:, 2],
                          feet0[:, 1, 2] + d[:, 3])
        roll = roll0 + d[:, 4:6]
        dcm = d[:, 6] + rng.normal(0, 0.001, n_robots)
        angle = d[:, 7]
        load = np.where(rng.random((n_robots, 2)) < 0.3, 0.2, 25.0)
        ticks.append((0.0018 * (k + 1), np.stack((lx, lz, rx, rz), axis=1), roll, dcm, angle, load))
    return feet0, roll0, ticks


@pytest.mark.parametrize("n", [6, 10])
def test_batched_monitors_equal_each_robots_own_monitor_and_the_criteria_restated(n):
    """B robots in one BalanceMonitors give each robot's own BalanceMonitor summary, also after robots leave the
    batch (``keep``); and each robot's first event times and maxima equal the criteria restated here: lift over
    5 mm, slip (centre motion less r x roll, r = 15 mm) over 2 mm, tilt over 20 deg, DCM outside the feet. Six
    robots go robot by robot (ROW_BY_ROW_MAX) throughout; ten go on arrays until two leave, then robot by robot."""
    from bipedbc.control.base import ROW_BY_ROW_MAX
    from bipedbc.rollout.balance import BalanceMonitors

    assert 6 <= ROW_BY_ROW_MAX < 10 and 10 - 2 <= ROW_BY_ROW_MAX
    rng = np.random.default_rng(7)
    n_ticks = 40
    feet0, roll0, ticks = _random_readings(rng, n, n_ticks)
    batch = BalanceMonitors(feet0, roll0)
    alone = [BalanceMonitor(feet0[i], tuple(roll0[i])) for i in range(n)]
    live = np.arange(n)
    for k, (t, f, roll, dcm, angle, load) in enumerate(ticks):
        if k == 25:  # robots 1 and 4 finish early: the batch keeps the others
            t_last = ticks[k - 1][0]  # their episodes ended at the last tick they ran
            for i in (1, 4):
                alone[i].close(t_last)
                batch.close(t_last, int(np.flatnonzero(live == i)[0]))
            keep = np.array([j for j, i in enumerate(live) if i not in (1, 4)])
            done = {i: batch.summary(j) for j, i in enumerate(live) if i in (1, 4)}
            batch.keep(keep)
            live = live[keep]
        for i in range(n):
            if k < 25 or i not in (1, 4):
                alone[i].update(t, f[i], roll[i], dcm[i], angle[i], load[i])
        batch.update(t, f[live], roll[live], dcm[live], angle[live], load[live])
    t_end = ticks[-1][0]
    for j, i in enumerate(live):
        alone[i].close(t_end)
        batch.close(t_end, j)
        done[i] = batch.summary(j)
    events = 0
    for i in range(n):
        assert done[i] == alone[i].summary()
        last = n_ticks if i not in (1, 4) else 25
        lift = [max(abs(f[i, 1] - feet0[i, 0, 2]), abs(f[i, 3] - feet0[i, 1, 2])) for _, f, *_ in ticks[:last]]
        slip = [max(abs(f[i, 0] - feet0[i, 0, 0] - 0.015 * (r[i, 0] - roll0[i, 0])),
                    abs(f[i, 2] - feet0[i, 1, 0] - 0.015 * (r[i, 1] - roll0[i, 1]))) for _, f, r, *_ in ticks[:last]]
        tilt = [abs(a[i]) for *_, a, _ in ticks[:last]]
        out = [not min(f[i, 0], f[i, 2]) <= d[i] <= max(f[i, 0], f[i, 2]) for _, f, _, d, _, _ in ticks[:last]]
        times = [t for t, *_ in ticks[:last]]

        def first(flags, times=times):
            return next((t for t, x in zip(times, flags, strict=True) if x), None)
        s = done[i]
        assert s["contact_loss_time_s"] == first([x > 0.005 for x in lift])
        assert s["slip_time_s"] == first([x > 0.002 for x in slip])
        assert s["trunk_tilt_time_s"] == first([x > np.radians(20) for x in tilt])
        assert s["dcm_outside_support_time_s"] == first(out)
        assert s["max_foot_lift_m"] == max(lift) and s["max_foot_slip_m"] == max(slip)
        assert s["max_trunk_angle_deg"] == np.degrees(max(tilt))
        events += sum(v is not None for k, v in s.items() if k.endswith("_time_s"))
        want = []  # under 0.5 N from the tick it falls below to the tick it is back (or the episode's end)
        for side, foot in enumerate(("left", "right")):
            since = None
            for t, *_, load in ticks[:last]:
                if load[i, side] < 0.5 and since is None:
                    since = t
                elif load[i, side] >= 0.5 and since is not None:
                    want.append({"foot": foot, "start_s": since, "duration_s": t - since})
                    since = None
            if since is not None:
                want.append({"foot": foot, "start_s": since, "duration_s": times[-1] - since})
        key = lambda iv: (iv["start_s"], iv["foot"])  # noqa: E731
        assert sorted(s["unloaded_intervals"], key=key) == sorted(want, key=key) and want
    assert events >= 2 * n  # the readings did cross thresholds: the comparison checked the criteria


def test_a_monitor_judges_by_the_thresholds_it_is_given():
    """A looser contact-loss height (10 mm) does not call a 7 mm lift a loss; the default (5 mm) does."""
    from bipedbc.core.params import BalanceThresholds

    for th, reason in ((BalanceThresholds(contact_loss_height=0.010), None), (None, "contact_loss")):
        m = BalanceMonitor(FEET, (0.0, 0.0), **({"thresholds": th} if th else {}))
        m.update(0.1, feet(lz=0.015 + 0.007), (0.0, 0.0), 0.0, 0.0, (29.0, 29.0))
        assert m.summary()["loss_reason"] == reason
