"""The front goal's margin and its interval: positive exactly when no family member is at least as good on both
axes; met, missed or not shown from a nested bootstrap over training and evaluation seeds."""

import numpy as np

from bipedbc.evaluation.front import FrontCells, front_cells, margin

SEEDS = [0, 1, 2, 3, 4]
FAMILY = {"frc#1": ([31, 31, 30, 31, 31], [3.1e6, 3.0e6, 3.3e6, 3.2e6, 3.1e6]),
          "frc#2": ([32, 31, 32, 32, 31], [5.0e6, 5.2e6, 4.9e6, 5.1e6, 5.0e6])}


def test_the_margin_is_positive_exactly_when_no_member_weakly_dominates_the_point():
    rng = np.random.default_rng(3)
    for _ in range(300):
        m = int(rng.integers(1, 6))
        ft, fj = rng.integers(28, 33, m).astype(float), rng.uniform(1, 5, m)
        t, j = float(rng.integers(28, 33)), float(rng.uniform(1, 5))
        dominated = any(ft[q] >= t and fj[q] <= j for q in range(m))
        got = margin(np.array([t]), np.array([j]), ft[None], fj[None])[0]
        assert (got > 0) == (not dominated)


def test_a_search_without_failure_and_a_lost_jerk_episode_count_as_best_and_worst():
    inf = np.inf
    fam_t, fam_j = np.array([[31.0]]), np.array([[3.0]])
    assert margin(np.array([inf]), np.array([9.0]), fam_t, fam_j)[0] == 1.0  # it never fell: beyond on T
    assert margin(np.array([30.0]), np.array([inf]), fam_t, fam_j)[0] < 0  # lower T and lost at the amplitude
    # a member that never fell leads on T by the whole scale; the point still leads it on J by a third
    assert np.isclose(margin(np.array([31.0]), np.array([2.0]), np.array([[inf]]), fam_j)[0], 1 / 3)


def test_a_smooth_controller_with_the_familys_threshold_is_met_and_a_dominated_one_missed():
    smooth = FrontCells(SEEDS, [31, 30, 31, 31, 30], [0.5e6, 0.7e6, 0.6e6, 0.5e6, 0.8e6], FAMILY).summary()
    assert smooth["verdict"] == "met" and smooth["ci"][0] > 0
    assert 0.7 < smooth["estimate"] < 0.9  # (3.1e6 - 0.6e6) / 3.1e6 against frc#1, the closest member
    rough = FrontCells(SEEDS, [30, 30, 29, 30, 30], [4.0e6, 4.1e6, 3.9e6, 4.2e6, 4.0e6], FAMILY).summary()
    assert rough["verdict"] == "missed" and rough["ci"][1] <= 0


def test_a_controller_that_is_beyond_on_some_seeds_only_is_not_shown():
    mixed = FrontCells(SEEDS, [31, 29, 31, 29, 30], [3.0e6, 3.4e6, 3.05e6, 3.3e6, 3.15e6], FAMILY).summary()
    assert mixed["verdict"] == "not shown"
    lo, hi = mixed["ci"]
    assert lo <= 0 < hi or lo < 0 <= hi


def test_several_training_seeds_merge_into_one_nested_interval():
    a = FrontCells(SEEDS, [31, 30, 31, 31, 30], [0.5e6, 0.7e6, 0.6e6, 0.5e6, 0.8e6], FAMILY)
    b = FrontCells(SEEDS, [30, 31, 30, 30, 31], [0.9e6, 0.8e6, 0.7e6, 0.9e6, 0.6e6], FAMILY)
    both = a.merge([b])
    assert both["verdict"] == "met"
    assert a.merge([b]) == both  # seeded: the same inputs give the same interval
    assert a.merge([FrontCells(SEEDS[:3], [31] * 3, [0.5e6] * 3, FAMILY)])["verdict"] == "not shown"  # other seeds


def test_the_cells_are_read_from_a_results_front_and_absent_in_documents_without_per_seed_values():
    def point(label, t, j, family):
        return {"label": label, "family": family, "evaluation_seeds": SEEDS, "contact_loss_N": float(np.median(t)),
                "contact_loss_per_seed_N": t, "J_A": float(np.median(j)), "J_A_per_seed": j,
                "lost_per_seed": [False] * len(SEEDS)}

    front = {"amplitude_N": 24.0, "family_front": ["frc#1"],
             "points": [point(q, t, j, True) for q, (t, j) in FAMILY.items()]
             + [point("bc", [31, 30, 31, 31, 30], [0.5e6, 0.7e6, 0.6e6, 0.5e6, 0.8e6], False)]}
    cells = front_cells(front)
    assert sorted(cells.family) == sorted(FAMILY) and cells.summary()["verdict"] == "met"
    lost = dict(front["points"][-1], lost_per_seed=[True] * 5)
    assert front_cells({**front, "points": front["points"][:-1] + [lost]}).summary()["verdict"] == "missed"
    old = {**front, "points": [{k: v for k, v in p.items() if not k.endswith("_per_seed") and
                                not k.endswith("per_seed_N")} for p in front["points"]]}
    assert front_cells(old) is None
