"""The worker pool a pipeline keeps for all its steps (rollout.pool.kept_workers)."""

from __future__ import annotations

from bipedbc.evaluation.protocol import SuiteConfig, build_cases
from bipedbc.evaluation.suite import _run_job
from bipedbc.rollout import pool
from bipedbc.rollout.pool import kept_workers, run_jobs


def _cases():
    cfg = SuiteConfig.tiny(controllers=("frc",), parts=("pulses", "jerk"))
    return build_cases(cfg)


def test_a_kept_pool_serves_every_call_with_the_same_workers_and_the_same_answers(tmp_path):
    """Two calls inside one block run on the same two processes, and a threshold search or a jerk episode gives
    there what it gives in a pool of its own (a job depends on its arguments alone); the pool ends with the
    block."""
    cases = _cases()
    jobs = [("case", (c, "realistic", str(tmp_path / "fresh"))) for c in cases]
    fresh = dict(r for done in run_jobs(_run_job, jobs, 2) for r in done)
    kept_jobs = [("case", (c, "realistic", str(tmp_path / "kept"))) for c in cases]
    with kept_workers(2):
        workers = [p.pid for p in pool._KEPT.pool._pool]
        first = dict(r for done in run_jobs(_run_job, kept_jobs[:2], 2) for r in done)
        second = dict(r for done in run_jobs(_run_job, kept_jobs[2:], 2, ordered=True) for r in done)
        assert [p.pid for p in pool._KEPT.pool._pool] == workers
        with kept_workers(2):  # an inner block uses the outer one's pool
            assert [p.pid for p in pool._KEPT.pool._pool] == workers
    assert pool._KEPT is None
    def physics(results):  # the outcomes, without the wall time each took
        return {k: {f: v for f, v in r.items() if f != "wall_s"} for k, r in results.items()}

    assert physics({**first, **second}) == physics(fresh)
    survived = [r for r in fresh.values() if "contact_loss_N" in r]
    assert survived and all(r["contact_loss_N"] and r["contact_loss_N"] > 10 for r in survived)


def test_a_kept_pool_is_stopped_by_an_error_inside_its_block():
    """An error (or a Ctrl-C) inside the block terminates the pool's processes, as a pool of one call does."""
    try:
        with kept_workers(2):
            procs = list(pool._KEPT.pool._pool)
            raise RuntimeError("a failing step")
    except RuntimeError:
        pass
    assert pool._KEPT is None and not any(p.is_alive() for p in procs)
