"""The statistics of thresholds over evaluation seeds: intervals, verdicts and the pooled 50 % amplitude."""

import numpy as np

from bipedbc.evaluation.seeds import combine, combine_verdicts, interval, p50, verdict


def test_the_interval_covers_the_mean_and_shrinks_with_more_seeds():
    rng = np.random.default_rng(1)
    few, many = rng.normal(2.0, 1.0, 5), rng.normal(2.0, 1.0, 80)
    lo5, hi5 = interval(few)
    lo80, hi80 = interval(many)
    assert lo5 <= few.mean() <= hi5 and lo80 <= many.mean() <= hi80
    assert hi80 - lo80 < hi5 - lo5
    assert interval(few) == (lo5, hi5)  # seeded: a function of the data alone
    assert interval([3.0]) is None and interval([2.0, 2.0, 2.0]) == (2.0, 2.0)


def test_verdicts_are_met_only_when_the_whole_interval_clears_the_bar():
    assert verdict((1.31, 1.5), 1.3) == "met"
    assert verdict((1.2, 1.5), 1.3) == "not shown"
    assert verdict((1.0, 1.29), 1.3) == "missed"
    assert verdict(None, 1.3) == "not shown"  # one seed: no interval
    assert verdict((0.2, 0.9), 1.0, at_least=False) == "met"
    assert verdict((1.1, 1.4), 1.0, at_least=False) == "missed"
    assert combine_verdicts(["met", "met"]) == "met"
    assert combine_verdicts(["met", "not shown"]) == "not shown"
    assert combine_verdicts(["met", "missed", "not shown"]) == "missed"


def test_the_pooled_50_percent_amplitude_of_a_known_logistic_curve():
    """Outcomes drawn from P(fail | a) = 1 / (1 + exp(-(a - 30) / 1.5)): the fit finds 30 N within 0.5 N;
    separated outcomes give the midpoint of the gap; nothing failed gives None."""
    rng = np.random.default_rng(0)
    a = rng.uniform(20, 40, 600)
    failed = rng.random(600) < 1 / (1 + np.exp(-(a - 30) / 1.5))
    assert abs(p50(list(zip(a, failed, strict=True))) - 30.0) < 0.5
    assert p50([(28, False), (29, False), (31, True)]) == 30.0
    assert p50([(28, False), (29, False)]) is None


def test_combining_seeds_takes_the_median_and_counts_no_failure_as_above_every_number():
    r = {s: {"reference_limit_N": 34.0, "static_lean_N": 25.0, "contact_loss_N": v, "foot_slip_N": None,
             "episodes": 6, "bc_fallbacks": 0, "bc_fallbacks_survived": 0,
             "outcomes": [[v - 1, False], [v, True]] if v else [[40, False]]} for s, v in ((0, 30), (1, 32), (2, None))}
    c = combine(r, "threshold")
    assert c["contact_loss_N"] == 32.0 and c["contact_loss_per_seed_N"] == [30, 32, None]
    assert c["contact_loss_fraction"] == 32.0 / 34.0 and c["episodes"] == 18
    assert c["foot_slip_N"] is None


def test_the_quick_suite_has_ten_impulse_sets_of_five_over_its_default_seeds():
    """Welch's test on irregular pushes needs sets: the quick suite's default evaluation seeds give 10 of 5."""
    from bipedbc.evaluation.protocol import QUICK_SEEDS, SuiteConfig, build_cases

    cfg = SuiteConfig.quick(controllers=("frc",), evaluation_seeds=tuple(range(QUICK_SEEDS)), parts=("impulse",))
    sets: dict = {}
    for c in build_cases(cfg):
        sets.setdefault((c.seed, c.meta["set"]), []).append(c)
    assert len(sets) >= 10 and all(len(v) >= 5 for v in sets.values())
