"""The fast threshold search returns the linear scan's 1 N-grid answer."""

from __future__ import annotations

import pytest
from conftest import same_summary

from bipedbc.evaluation.threshold import failed, first_failing_amplitude, linear_scan, push_outcome
from bipedbc.sim.pushes import parse_push


@pytest.mark.parametrize("threshold", [1, 2, 7, 8, 9, 31, 266, 1999, None])
def test_bisection_equals_linear_scan_on_monotone_outcomes(threshold):
    fails = (lambda a: a >= threshold) if threshold else (lambda a: False)
    assert first_failing_amplitude(fails, start=8, max_amp=2000) == linear_scan(fails, 2000) == threshold


def test_bisection_equals_linear_scan_in_the_simulator():
    push = parse_push("ramp:peak=1,rise=0.5,hold=0.5,start=0.3")
    calls = []

    def fails(a: int) -> bool:
        calls.append(a)
        return failed(push_outcome("frc", push.scaled(float(a)), "ideal", 0))

    fast = first_failing_amplitude(fails, start=8, max_amp=60)
    n_fast = len(calls)
    slow = linear_scan(fails, 60)
    assert fast == slow and fast is not None
    assert n_fast < slow


def test_search_bounds_restated_start_at_six_tenths_of_the_limit_and_give_up_at_four_times_plus_twenty():
    from bipedbc.evaluation.threshold import search_bounds

    assert search_bounds(33.9) == (20, 155)  # int(0.6 x 33.9), int(4 x 33.9) + 20
    assert search_bounds(235.4) == (141, 961)
    assert search_bounds(1.0) == (2, 24)  # never below 2 grid steps


def test_push_outcome_is_one_episode_of_the_push_stopped_at_the_first_failure():
    """A 40 N, 100 ms pulse (beyond FRC's ~34 N limit): the outcome is the summary of one episode of that push
    with the requested sensing, seed and model, simulated until 1.5 s after the push unless a foot lifts or the
    trunk topples first, where it stops at once; a controller may be given by name or built by a callable."""
    from bipedbc.control.bc.model_dir import PRETRAINED
    from bipedbc.evaluation.threshold import FAILURE_EVENTS
    from bipedbc.rollout.controllers import make_controller
    from bipedbc.rollout.episode import run_episode

    push = parse_push("square:amp=40,width=0.1,start=0.3")
    lost = push_outcome("frc", push, sensing="ideal", seed=3)
    assert failed(lost) and lost["pushes"] == ["square:amp=40,width=0.1,start=0.3"] and lost["sensing"] == "ideal"
    first = min(lost[f"{e}_time_s"] for e in FAILURE_EVENTS if lost[f"{e}_time_s"] is not None)
    assert lost["simulated_s"] == pytest.approx(first, abs=1e-9)  # stopped at the failure
    assert same_summary(lost, run_episode("frc", [push], 0.4 + 1.5, seed=3, sensing="ideal", record=False,
                                  stop_after_loss=0.0, stop_on=FAILURE_EVENTS).summary)
    held = parse_push("square:amp=15,width=0.1,start=0.3")
    kept = push_outcome(lambda: make_controller("frc_i"), held, seed=5)
    assert not failed(kept) and kept["simulated_s"] == pytest.approx(0.4 + 1.5, abs=0.002)
    assert kept["sensing"] == "realistic" and kept["seed"] == 5 and kept["controller"] == "frc_i"
    assert same_summary(kept, push_outcome("frc_i", held, seed=5))
    default = run_episode("frc", [held], 1.9, seed=0, sensing="realistic", record=False, stop_after_loss=0.0,
                          stop_on=FAILURE_EVENTS).summary
    assert same_summary(push_outcome("frc", held), default)
    bc = push_outcome("bc", held, seed=2, model_dir=PRETRAINED)
    assert same_summary(bc, run_episode("bc", [held], 1.9, seed=2, record=False, stop_after_loss=0.0,
                                stop_on=FAILURE_EVENTS, model_dir=PRETRAINED).summary)


def test_the_default_search_doubles_from_8_then_bisects_and_gives_up_at_2000():
    """Defaults restated: the probes for a threshold at 37 are 8, 16, 32, 64 (doubling), then bisection of
    (32, 64): 48, 40, 36, 38, 37; a push that never fails is given up at 2000 (None); with slip searched too,
    the slip search reuses every episode already run and asks only for new amplitudes."""
    from bipedbc.evaluation.threshold import search_thresholds

    probes = []

    def fails(a):
        probes.append(a)
        return a >= 37

    assert first_failing_amplitude(fails) == 37
    assert probes == [8, 16, 32, 64, 48, 40, 36, 38, 37]
    probes.clear()
    assert first_failing_amplitude(lambda a: probes.append(a) or False) is None
    assert probes[-1] == 2000 and probes[:3] == [8, 16, 32] and len(probes) == len(set(probes))
    asked = []

    def run(a):
        asked.append(a)
        return {"failed": a >= 37, "foot_slip": a >= 20}

    assert search_thresholds(run) == {"contact_loss": 37, "foot_slip": 20}
    assert len(asked) == len(set(asked)) and asked[:9] == [8, 16, 32, 64, 48, 40, 36, 38, 37]
    asked.clear()
    assert search_thresholds(run, slip=False) == {"contact_loss": 37, "foot_slip": None}
    assert asked == [8, 16, 32, 64, 48, 40, 36, 38, 37]


def test_linear_scan_starts_at_1_and_stops_at_its_cap():
    assert linear_scan(lambda a: True, 10) == 1  # amplitude 0 is never run
    assert linear_scan(lambda a: a >= 10, 10) == 10
    assert linear_scan(lambda a: a >= 11, 10) is None


def _rounds(start: int, threshold: int, width: int, top: int = 300) -> tuple[int | None, list[list[int]]]:
    """Run one bracket search against a step outcome; its answer and its rounds."""
    from bipedbc.evaluation.threshold import _bracket

    rounds = []
    search = _bracket(bool, start, top, {}, width)
    try:
        rnd = next(search)
        while True:
            rounds.append(rnd)
            rnd = search.send([a >= threshold for a in rnd])
    except StopIteration as stop:
        return stop.value, rounds


@pytest.mark.parametrize("width", [2, 3, 4, 7])
def test_a_k_ary_search_asks_k_new_amplitudes_a_round_and_finds_the_linear_scan_answer(width):
    """Rounds of at most ``width`` amplitudes, none asked twice, the answer the linear scan's for every threshold
    in 1..300 and several starts, in fewer rounds than bisection (width 1) in all; bisection doubles from the
    start (start, 2 start, 4 start, ...) one amplitude a round."""
    from bipedbc.evaluation.threshold import drive, threshold_search

    rounds_k = rounds_1 = 0
    for start in (1, 5, 8, 40):
        for threshold in list(range(1, 120)) + [150, 299, 300, 301]:
            answer, rounds = _rounds(start, threshold, width)
            asked = [a for r in rounds for a in r]
            assert all(1 <= len(r) <= width for r in rounds) and len(asked) == len(set(asked))
            assert answer == linear_scan(lambda a, t=threshold: a >= t, 300), (start, threshold, width)
            answer_1, rounds_one = _rounds(start, threshold, 1)
            assert answer_1 == answer and all(len(r) == 1 for r in rounds_one)
            if threshold > 4 * start:
                assert [r[0] for r in rounds_one[:3]] == [start, 2 * start, 4 * start]
            rounds_k += len(rounds)
            rounds_1 += len(rounds_one)
    assert rounds_k < 0.8 * rounds_1
    assert drive(threshold_search(8, 2000, width=width), lambda a: {"failed": a >= 37, "foot_slip": a >= 20}) == \
        {"contact_loss": 37, "foot_slip": 20}  # slip searched unless told not to
    never = drive(threshold_search(8, 2000, width=width), lambda a: {"failed": False, "foot_slip": a >= 1500})
    assert never == {"contact_loss": None, "foot_slip": 1500}  # no contact loss: slip searched up to the cap
    # a round climbs by doubling: the first round from 8 is 8, 16, 32, ... (width of them)
    assert _rounds(8, 10**6, width, top=10**6)[1][0] == [8 * 2 ** i for i in range(width)]


def test_a_4_ary_search_asks_the_rounds_restated_and_slip_is_searched_only_below_the_contact_loss():
    """Rounds restated by hand for a contact loss at 37 N and slip at 20 N, 4 amplitudes a round: the climb 8,
    16, 32, 64, then the four points splitting (32, 64) into five parts, (32, 38) likewise, then 37; the slip
    search reuses those episodes and splits (16, 32), then (19, 22)."""
    from bipedbc.evaluation.threshold import search_thresholds

    asked = []

    def run(a):
        asked.append(a)
        return {"failed": a >= 37, "foot_slip": a >= 20}

    assert search_thresholds(run, width=4) == {"contact_loss": 37, "foot_slip": 20}
    assert asked == [8, 16, 32, 64, 38, 44, 51, 57, 33, 34, 35, 36, 37, 19, 22, 25, 28, 20, 21]
    # slip only above the contact loss is no slip threshold: the slip search stops at the contact loss
    assert search_thresholds(lambda a: {"failed": a >= 37, "foot_slip": a >= 50}) == \
        {"contact_loss": 37, "foot_slip": None}
    asked.clear()
    assert search_thresholds(lambda a: asked.append(a) or {"failed": False, "foot_slip": False}) == \
        {"contact_loss": None, "foot_slip": None}
    assert max(asked) == 2000 and len(asked) == len(set(asked))  # the default cap


def test_a_driver_that_returns_the_wrong_number_of_outcomes_is_an_error():
    """The batched evaluation sends one outcome per amplitude asked: a driver that loses one must fail loudly,
    not pair the outcomes with the wrong amplitudes."""
    from bipedbc.evaluation.threshold import threshold_search

    search = threshold_search(8, 2000, width=3)
    first = next(search)
    assert first == [8, 16, 32]
    with pytest.raises(ValueError):
        search.send([{"failed": False, "foot_slip": False}] * 2)


def test_contact_and_slip_thresholds_are_the_first_failing_amplitudes_of_the_push():
    """``bipedbc threshold``'s search in-process: at the contact-loss threshold the push is lost and 1 N below it
    is not; the same for foot slip (which comes no later than the loss); every amplitude ran once."""
    from bipedbc.evaluation.threshold import contact_and_slip_thresholds

    push = parse_push("square:amp=1,width=0.1,start=0.3")
    r = contact_and_slip_thresholds("frc", push, "ideal", 0, start=8, max_amp=120)
    contact, slip = r["contact_loss_N"], r["foot_slip_N"]
    assert contact is not None and 20 < contact < 120
    assert failed(push_outcome("frc", push.scaled(float(contact)), "ideal", 0))
    assert not failed(push_outcome("frc", push.scaled(float(contact - 1)), "ideal", 0))
    assert slip is not None and slip <= contact
    assert push_outcome("frc", push.scaled(float(slip)), "ideal", 0)["foot_slip"]
    assert not push_outcome("frc", push.scaled(float(slip - 1)), "ideal", 0)["foot_slip"]
    assert 6 <= r["episodes"] <= 20


def test_a_push_outcome_runs_with_the_faults_and_the_robot_it_is_given():
    """The faults reach the episode (the guard held the NaN reading for one tick) and so does the mismatch."""
    from bipedbc.evaluation.threshold import push_outcome

    push = parse_push("square:amp=5,width=0.1,start=0.2")
    faulted = push_outcome("frc", push, faults="nan@0.3")
    assert faulted["faults"]["injected"] == ["nan:imu@0.3"] and faulted["faults"]["measurement_holds"] == 1
    assert push_outcome("frc", push)["faults"]["injected"] == []
    assert push_outcome("frc", push, mismatch="trunk_mass=1.1")["mismatch"] == {"trunk_mass": 1.1}


def test_the_threshold_search_runs_every_episode_with_the_seed_robot_faults_and_range_it_is_given():
    """The defaults are the documented ones (seed 0, no mismatch, no faults); with a seed, a mismatch and a fault the
    answer is the first failing amplitude of push_outcome given the same; a range that ends below the threshold
    finds none."""
    from bipedbc.evaluation.threshold import contact_and_slip_thresholds

    push = parse_push("square:amp=1,width=0.1,start=0.3")
    assert contact_and_slip_thresholds("frc", push) == contact_and_slip_thresholds("frc", push, seed=0, mismatch=None,
                                                                                   faults=())
    kw = {"seed": 1, "mismatch": "trunk_mass=1.3", "faults": "freeze:30@0.3"}
    a = contact_and_slip_thresholds("frc", push, **kw)["contact_loss_N"]
    assert failed(push_outcome("frc", push.scaled(a), **kw))
    assert not failed(push_outcome("frc", push.scaled(a - 1), **kw))
    capped = contact_and_slip_thresholds("frc", push, start=4, max_amp=20)
    assert capped["contact_loss_N"] is None and capped["episodes"] == 4  # 4, 8, 16, 20
    cloned = contact_and_slip_thresholds("bc", push, start=4, max_amp=8, model_dir="pretrained")  # the model reaches
    assert cloned["contact_loss_N"] is None and cloned["episodes"] == 2  # every episode: 4 and 8 N, both survived


def test_a_diverged_simulation_is_a_failure_whatever_else_the_summary_says():
    from bipedbc.evaluation.threshold import FAILURE_EVENTS

    calm = {f"{e}_time_s": None for e in FAILURE_EVENTS}
    assert not failed({**calm, "sim_unstable_time_s": None})
    assert failed({**calm, "sim_unstable_time_s": 1.2})
    assert failed({"failed": True}) and not failed({"failed": False, "sim_unstable_time_s": 1.0})
