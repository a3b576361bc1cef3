"""Continuous batching (rollout/stream.py): episodes that join a running batch from a snapshot of their shared start,
at ticks of their own, compute for every controller what each computes alone."""

import numpy as np
import pytest
from conftest import SUMMARY_TIMING as TIMING
from conftest import same_summary as _same

from bipedbc.control.bc.model_dir import PRETRAINED
from bipedbc.evaluation.protocol import build_controller, controller_spec, family_members
from bipedbc.evaluation.threshold import FAILURE_EVENTS
from bipedbc.rollout.controllers import make_controller
from bipedbc.rollout.episode import run_episode
from bipedbc.rollout.jerk import jerk_costs
from bipedbc.rollout.stream import Stream, streamable
from bipedbc.sim.pushes import parse_push
from bipedbc.sim.simulator import Simulator

SPECS = ["square:amp=12,width=0.1,start=0.5", "square:amp=40,width=0.1,start=0.5",
         "ramp:peak=9,rise=0.3,hold=0.4,start=0.5", "square:amp=14,width=0.1,start=0.5,point=0.02:0.05",
         "square:amp=16,width=0.05,start=0.55,count=2,interval=0.45", "square:amp=30,width=0.1,start=0.6",
         "square:amp=26,width=0.1,start=0.5", "ramp:peak=6,rise=0.2,hold=0.3,start=0.7"]
"""Pushes of every kind, survived and lost, so that episodes end at different ticks and the later ones join a batch
whose rows are mid-episode."""


@pytest.fixture(autouse=True, params=["own data", "scratch data"])
def physics_data(request, monkeypatch):
    """Every test twice: each simulator on its own MjData, and the batch stepping through sim.scratch from its
    first robot on (the stream starts its scratch when its batch grows to MIN_BATCH)."""
    from bipedbc.sim import scratch

    if request.param == "scratch data":
        monkeypatch.setattr(scratch, "MIN_BATCH", 1)
    return request.param


def _factory(controller: str, seed: int, i: int):
    if controller == "family":  # the FRC family's members and frc: PD controllers with gains of their own
        specs = family_members(2) + [controller_spec("frc")]
        return lambda: build_controller(specs[i % 3], seed)
    return lambda: make_controller(controller, model_dir=PRETRAINED, seed=seed)


@pytest.mark.parametrize("controller", ["frc", "frc_i", "teleop", "bc", "family"])
def test_episodes_that_join_a_running_batch_equal_the_episodes_run_alone(controller):
    """Three episodes start; each time one ends the next is submitted, so it joins a batch whose rows are at other
    ticks (sensor noise, the operator's perception history and the cloned controller's window realigned). Two seeds
    (two leaders), jerk samples and a logged CoM for some: every summary, jerk cost and logged column equals the
    episode run alone."""
    seeds = [3, 4, 3, 3, 4, 3, 4, 3]
    key = (lambda i: (i % 3, seeds[i])) if controller == "family" else (lambda i: seeds[i])
    stream = Stream("realistic", batch=3, stop_after_loss=0.0, stop_on=FAILURE_EVENTS)

    def submit(i: int) -> None:
        p = parse_push(SPECS[i])
        stream.submit(i, _factory(controller, seeds[i], i), key(i), [p], p.end + 0.5, seeds[i], jerk=i % 2 == 0,
                      log=i in (2, 5))

    for i in range(3):
        submit(i)
    got, nxt, joined_mid_episode = {}, 3, False
    for i, s in stream.results():
        got[i] = s
        if nxt < len(SPECS):
            joined_mid_episode |= len(stream.run.sims) > 0 and not stream.run.aligned
            submit(nxt)
            nxt += 1
    assert sorted(got) == list(range(len(SPECS)))
    for i, s in got.items():
        p = parse_push(SPECS[i])
        ep = run_episode(_factory(controller, seeds[i], i)(), [p], p.end + 0.5, seed=seeds[i], record=True,
                         stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
        one = ep.summary
        if i % 2 == 0:
            assert s.pop("jerk") == jerk_costs(ep.log, p.start), (controller, i)
        if i in (2, 5):
            log = s.pop("log")
            for c in ("t", "true_com_x"):
                np.testing.assert_array_equal(log[c], ep.log[c])
        assert _same(s, one), (controller, i, {k: (s[k], one[k]) for k in one if k not in TIMING and s[k] != one[k]})
    assert any(s["balance_lost"] for s in got.values()) and not all(s["balance_lost"] for s in got.values())
    assert joined_mid_episode  # some episode joined a batch whose rows were at other ticks


@pytest.mark.parametrize("batch", [1, 4])
def test_an_episode_pushed_before_its_keys_snapshot_streams_from_an_earlier_one(batch):
    """An episode whose push acts before the tick its key's snapshot was taken at (the key's first episode pushes
    later) streams from a snapshot of its own, taken earlier: with batch 1 it is admitted after the first one ended,
    with batch 4 beside it. Both end as they do alone, and none runs alone."""
    stream = Stream("realistic", batch=batch, stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
    late, early = parse_push("square:amp=10,width=0.1,start=0.6"), parse_push("square:amp=10,width=0.1,start=0.3")
    stream.submit("late", lambda: make_controller("frc", seed=1), 1, [late], 1.2, 1)
    stream.submit("early", lambda: make_controller("frc", seed=1), 1, [early], 1.2, 1)
    got = dict(stream.results())
    for tag, p in (("late", late), ("early", early)):
        one = run_episode("frc", [p], 1.2, seed=1, record=False, stop_after_loss=0.0, stop_on=FAILURE_EVENTS).summary
        assert _same(got[tag], one), (tag, {k: (got[tag][k], one[k]) for k in one if k not in TIMING
                                            and got[tag][k] != one[k]})
    assert stream.finished == 2 and stream.ran_alone == 0
    first = [Simulator([p], 1.2).first_push_tick() for p in (early, late)]
    assert sorted(s.tick for s in stream.snapshots[1]) == (first if batch == 1 else first[:1])


def test_a_controller_without_a_batched_form_that_takes_rows_does_not_stream():
    """The DAgger blend's batch has no ``join``: its episodes run in rounds (searches.run_group) or alone."""
    from bipedbc.data.dagger import DAggerController

    assert all(streamable(make_controller(c, model_dir=PRETRAINED)) for c in ("frc", "frc_i", "teleop", "bc"))
    assert not streamable(DAggerController(PRETRAINED, beta=0.5))


def test_a_leader_that_falls_while_standing_leaves_its_episodes_to_run_alone():
    """The shipped cloned controller topples standing on a 20 % heavier trunk (1.42 s): a snapshot before a push at
    2 s cannot serve its key, whose episodes run alone and end as they do alone; another key's episodes stream."""
    stream = Stream("realistic", batch=4, stop_after_loss=0.0, stop_on=FAILURE_EVENTS)
    p = parse_push("square:amp=5,width=0.1,start=2.0")
    for i, m in enumerate(["trunk_mass=1.2", "trunk_mass=1.2", None]):
        stream.submit(i, lambda: make_controller("bc", model_dir=PRETRAINED, seed=0), m, [p], 3.0, 0, mismatch=m)
    got = dict(stream.results())
    dead = {k for snaps in stream.snapshots.values() for snap in snaps for k in snap.dead}
    assert dead == {"trunk_mass=1.2"}
    for i, m in enumerate(["trunk_mass=1.2", "trunk_mass=1.2", None]):
        one = run_episode("bc", [p], 3.0, seed=0, record=False, model_dir=PRETRAINED, mismatch=m, stop_after_loss=0.0,
                          stop_on=FAILURE_EVENTS).summary
        assert _same(got[i], one), (i, {k: (got[i][k], one[k]) for k in one if k not in TIMING and got[i][k] != one[k]})
    assert got[0]["trunk_tilt_time_s"] is not None and got[2]["trunk_tilt_time_s"] is None
