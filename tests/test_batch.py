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


def test_math_and_numpy_agree_bit_for_bit():
    """The premise of core.ops: one robot's floats and a batch's arrays go through the same IEEE operations."""
    x = np.random.default_rng(0).normal(0.0, 2.0, 20000)
    assert np.array_equal(np.cos(x), [math.cos(v) for v in x])
    assert np.array_equal(np.sin(x), [math.sin(v) for v in x])
    assert np.array_equal(np.arctan2(x, x[::-1]), [math.atan2(a, b) for a, b in zip(x, x[::-1], strict=True)])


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
