"""The fast threshold search returns the linear scan's 1 N-grid answer."""

from __future__ import annotations

import pytest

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
