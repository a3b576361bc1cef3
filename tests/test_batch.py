"""The batched rollout engine: B episodes in lockstep compute, for every controller, what each computes alone."""

import math

import numpy as np
import pytest
from conftest import SUMMARY_TIMING as TIMING
from conftest import same_summary as _same

from bipedbc.control.bc.model_dir import PRETRAINED
from bipedbc.evaluation.threshold import FAILURE_EVENTS
from bipedbc.rollout.batch import run_batch
from bipedbc.rollout.episode import run_episode
from bipedbc.rollout.jerk import jerk_costs
from bipedbc.sim.pushes import parse_push

CONTROLLERS = ("frc", "frc_i", "teleop", "bc")


@pytest.fixture(autouse=True, params=["own data", "scratch data"])
def physics_data(request, monkeypatch):
    """Every test twice: each episode stepping its own MjData (small batches), and every batch stepping through
    the scratch MjData of sim.scratch (large batches; here from 1 robot on)."""
    from bipedbc.sim import scratch

    if request.param == "scratch data":
        monkeypatch.setattr(scratch, "MIN_BATCH", 1)
    return request.param


def test_math_and_numpy_agree_bit_for_bit():
    """The premise of core.ops: one robot's floats and a batch's arrays go through the same IEEE operations."""
    x = np.random.default_rng(0).normal(0.0, 2.0, 20000)
    assert np.array_equal(np.cos(x), [math.cos(v) for v in x])
    assert np.array_equal(np.sin(x), [math.sin(v) for v in x])
    # (not for every argument: for small angles, atan2(s, c) with c near 1, NumPy's vectorised arctan2 differs in
    # the last bit; the batched balance readings take math.atan2 robot by robot, and the ramp episodes of
    # test_frc_controllers_with_their_own_gains_batch_as_one... check the result)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_batched_episodes_equal_one_at_a_time(controller):
    """Batched and serial with the same seeds and the same (default) stop rule: the same summaries, every
    number of them (the pushes: survived easily, survived near the limit, lost beyond the 33.9 N limit)."""
    pushes = [[parse_push(f"square:amp={a},width=0.1,start=0.6")] for a in (12, 30, 45)]
    seeds = [3, 4, 5]
    batch = run_batch(controller, pushes, 1.8, seeds=seeds, model_dir=PRETRAINED, batch=3)
    for p, seed, b in zip(pushes, seeds, batch, strict=True):
        one = run_episode(controller, p, 1.8, seed=seed, record=False, model_dir=PRETRAINED).summary
        assert _same(b, one), (controller, {k: (b[k], one[k]) for k in one if k not in TIMING and b[k] != one[k]})
    assert [b["balance_lost"] for b in batch] == [False, False, True]


def test_batch_size_does_not_change_any_episode():
    """Episodes of different lengths and stop rules (threshold episodes end at the first failure): run in
    batches of 1, 3 and 8, the same summaries and jerk costs; the jerk costs equal those of the recorded
    serial episode."""
    pushes = [[parse_push(f"square:amp={a},width={w},start=0.5")] for a, w in
              ((14, 0.1), (36, 0.1), (9, 0.5), (16, 0.5), (28, 0.05), (5, 0.5), (22, 0.1))]
    durations = [p[0].end + 1.0 for p in pushes]
    seeds = list(range(len(pushes)))
    runs = [run_batch("frc_i", pushes, durations, seeds, batch=b, stop_after_loss=0.0, stop_on=FAILURE_EVENTS,
                      record_jerk=True) for b in (1, 3, 8)]
    for other in runs[1:]:
        assert all(_same(a, b) for a, b in zip(runs[0], other, strict=True))
    assert any(s["balance_lost"] for s in runs[0]) and not all(s["balance_lost"] for s in runs[0])
    for p, d, seed, s in zip(pushes, durations, seeds, runs[0], strict=True):
        ep = run_episode("frc_i", p, d, seed=seed, record=True, stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
        assert s["jerk"] == jerk_costs(ep.log, p[0].start)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_shared_start_runs_once_and_changes_no_episode(controller):
    """Episodes that share a seed are the same until their pushes begin: with ``shared_start`` only one of each
    seed is simulated until then and the others continue from its state. Every summary, jerk cost and logged
    column equals the run without it, and each episode equals its serial run: pushes of every kind (at the CoM,
    at a trunk point, a series, a ramp, survived and lost), two seeds, and an episode that ends before any push
    begins (its copies start when it stops)."""
    specs = ["square:amp=12,width=0.1,start=0.5", "square:amp=40,width=0.1,start=0.5",
             "square:amp=14,width=0.1,start=0.5,point=0.02:0.05", "ramp:peak=9,rise=0.3,hold=0.4,start=0.6",
             "square:amp=16,width=0.05,start=0.55,count=2,interval=0.45", "square:amp=30,width=0.1,start=0.5"]
    pushes = [[parse_push(s)] for s in specs] + [[]]
    durations = [p[0].end + 0.5 for p in pushes[:-1]] + [0.3]
    seeds = [3, 3, 4, 3, 4, 4, 3]
    kw = dict(model_dir=PRETRAINED, batch=8, stop_after_loss=0.0, stop_on=FAILURE_EVENTS, record_jerk=True,
              log=("t", "true_com_x", "est_com_x", "wrench_fx"))
    plain = run_batch(controller, pushes, durations, seeds, **kw)
    shared = run_batch(controller, pushes, durations, seeds, shared_start=seeds, **kw)
    for a, b in zip(plain, shared, strict=True):
        log_a, log_b = a.pop("log"), b.pop("log")
        assert _same(a, b), (controller, {k: (a[k], b[k]) for k in a if k not in TIMING and a[k] != b[k]})
        for c in kw["log"]:
            np.testing.assert_array_equal(log_a[c], log_b[c])
    assert any(s["balance_lost"] for s in shared) and not all(s["balance_lost"] for s in shared)
    for i in (1, 2, 6):
        one = run_episode(controller, pushes[i], durations[i], seed=seeds[i], record=False, model_dir=PRETRAINED,
                          stop_after_loss=0.0, stop_on=FAILURE_EVENTS).summary
        s = {k: v for k, v in shared[i].items() if k != "jerk"}
        assert _same(s, one), (controller, i, {k: (s[k], one[k]) for k in one if k not in TIMING and s[k] != one[k]})


def test_a_shared_start_on_a_mismatched_robot_changes_no_episode():
    """The same with each simulator's own motors (latency, scaled torque, ripple) and a changed body: the copies
    take the leader's motor state too."""
    pushes = [[parse_push(f"square:amp={a},width=0.1,start=0.4")] for a in (10, 18, 26, 34)]
    seeds = [1, 1, 1, 2]
    kw = dict(batch=4, stop_after_loss=0.0, stop_on=FAILURE_EVENTS, mismatch="latency_ticks=2,torque_ripple=0.05,"
              "trunk_mass=1.1")
    plain = run_batch("frc", pushes, 1.2, seeds, **kw)
    shared = run_batch("frc", pushes, 1.2, seeds, shared_start=seeds, **kw)
    assert all(_same(a, b) for a, b in zip(plain, shared, strict=True))
    assert len({s["balance_lost"] for s in shared}) == 2


@pytest.mark.parametrize("shapes", [1, 3])
def test_pd_controllers_with_their_own_gains_batch_as_one_and_each_computes_its_own_episode(shapes):
    """frc and the FRC family's members (PD gains of the tuning search) run in one batch: each robot with its own
    gains computes the episode it computes alone (and is named as itself), under pulses and ramp-and-hold forces;
    a controller with integral action does not join them. Four robots run their estimate robot by robot
    (ROW_BY_ROW_MAX), twelve on arrays."""
    from bipedbc.control.base import ROW_BY_ROW_MAX
    from bipedbc.control.frc import FRCController
    from bipedbc.evaluation.protocol import build_controller, controller_spec, family_members

    specs = family_members(3) + [controller_spec("frc")]
    kinds = ["square:amp={a},width=0.1,start=0.4", "ramp:peak={a},rise=0.5,hold=0.5,start=0.4",
             "square:amp={a},width=0.05,start=0.4,count=2,interval=0.3"][:shapes]
    runs = [(s, parse_push(k.format(a=a))) for k in kinds for s, a in zip(specs, (14, 22, 30, 12), strict=True)]
    ctls = [build_controller(s, 0) for s, _ in runs]
    assert type(ctls[0].batch_of(ctls)) is FRCController
    assert (len(runs) <= ROW_BY_ROW_MAX) == (shapes == 1)
    batch = run_batch(ctls, [[p] for _, p in runs], 1.8, [0] * len(runs), batch=len(runs), stop_after_loss=0.0,
                      stop_on=FAILURE_EVENTS, shared_start=[s["label"] for s, _ in runs])
    for (s, p), b in zip(runs, batch, strict=True):
        one = run_episode(build_controller(s, 0), [p], 1.8, seed=0, record=False, stop_after_loss=0.0,
                          stop_on=FAILURE_EVENTS).summary
        assert b["controller"] == s["label"] and _same(b, one), (s["label"], p)
    assert len({b["max_trunk_angle_deg"] for b in batch}) == len(runs)
    assert ctls[0].batch_of(ctls + [build_controller(controller_spec("frc_i"), 0)]) is None


def test_jerk_samples_recorded_for_some_episodes_of_a_batch_are_those_of_a_batch_that_records_all():
    """One batch where only some episodes record the motion their jerk cost needs (the suite's threshold and
    impulse searches share a round's batch): those get the jerk costs of a batch recording all, the others none,
    every summary is otherwise the same; with a shared start whose first episode records none, a recording one
    leads."""
    pushes = [[parse_push(f"square:amp={a},width=0.1,start=0.4")] for a in (12, 20, 28, 16)]
    seeds = [2, 2, 2, 5]
    wants = [False, True, False, True]
    kw = dict(batch=4, stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
    every = run_batch("frc", pushes, 1.4, seeds, record_jerk=True, **kw)
    some = run_batch("frc", pushes, 1.4, seeds, record_jerk=wants, shared_start=seeds, **kw)
    for a, b, w in zip(every, some, wants, strict=True):
        assert ("jerk" in b) == w
        assert (a.pop("jerk") == b.pop("jerk")) if w else a.pop("jerk")
        assert _same(a, b)


def test_a_diverging_episode_ends_alone_and_the_episodes_stepped_after_it_are_untouched():
    """A 1e6 N pulse makes MuJoCo diverge (and reset that robot's state): that episode is lost and ends there, and
    the episodes stepped after it in the same tick (through the same scratch data, when there is one) compute what
    they compute alone, with no warning carried over."""
    specs = ["square:amp=10,width=0.1,start=0.2", "square:amp=1e6,width=0.05,start=0.2",
             "square:amp=25,width=0.1,start=0.2", "ramp:peak=8,rise=0.3,hold=0.2,start=0.2"]
    pushes = [[parse_push(s)] for s in specs]
    batch = run_batch("frc", pushes, 1.0, [0, 1, 2, 3], batch=4, stop_after_loss=None)
    assert batch[1]["balance_lost"] and "unstable" in batch[1]["sim_warning"]
    for p, seed, b in zip(pushes, [0, 1, 2, 3], batch, strict=True):
        one = run_episode("frc", p, 1.0, seed=seed, record=False, stop_after_loss=None).summary
        assert _same(b, one), {k: (b[k], one[k]) for k in one if k not in TIMING and b[k] != one[k]}
    assert [b["sim_unstable_time_s"] is None for b in batch] == [True, False, True, True]
