"""The one worker pool of the project: jobs spread over processes (spawned, so MuJoCo and ONNX Runtime
start clean in each), results handed back as they finish, and a Ctrl-C that stops cleanly.

Ctrl-C is never lost. Python raises KeyboardInterrupt wherever the main thread happens to be, and where
that is a finaliser (``__del__``, a weakref callback) the exception is printed as "ignored" and the run
goes on. :class:`CtrlC` also remembers the signal and raises it again after the next finished job. Workers
ignore SIGINT: the parent decides, terminates the pool, and whatever the jobs wrote to disk stays."""

from __future__ import annotations

import multiprocessing as mp
import signal
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager


def ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class CtrlC:
    """Context manager: remember a Ctrl-C; :meth:`check` raises it from a safe place. Inside
    :meth:`deferred` (writing a finished result) a Ctrl-C only marks itself, and the next check raises it."""

    def __init__(self) -> None:
        self.pressed = False
        self._deferring = 0

    @contextmanager
    def deferred(self):
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1

    def __enter__(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread: leave signals alone
            self._previous = None
        return self

    def _handler(self, signum, frame) -> None:
        self.pressed = True
        if not self._deferring:
            raise KeyboardInterrupt

    def check(self) -> None:
        if self.pressed:
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


class WorkerPool:
    """A pool kept open across many calls (each :meth:`map` pays no process start-up), or none for one
    worker. Leaving the ``with`` block stops it, whatever happened inside (:meth:`close`)."""

    def __init__(self, workers: int):
        self.pool = mp.get_context("spawn").Pool(workers, initializer=ignore_sigint) if workers > 1 else None

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(graceful=exc_type is None)

    def close(self, graceful: bool = False) -> None:
        """Stop the workers: after the last job (``graceful``) let them exit on their own, otherwise (an error, a
        Ctrl-C, a consumer that stopped early) terminate them. Terminating idle workers leaves the semaphores of
        the pool's queues to the resource tracker, which warns about them when the program ends."""
        if self.pool is not None:
            if graceful:
                self.pool.close()
            else:
                self.pool.terminate()
            self.pool.join()
            self.pool = None

    def imap(self, fn: Callable, jobs: Iterable, ordered: bool = True) -> Iterator:
        if self.pool is None:
            return map(fn, jobs)
        return self.pool.imap(fn, jobs) if ordered else self.pool.imap_unordered(fn, jobs)

    def map(self, fn: Callable, jobs: Iterable) -> list:
        return list(self.imap(fn, jobs))


_KEPT: WorkerPool | None = None
_KEPT_WORKERS = 0


@contextmanager
def kept_workers(workers: int):
    """Inside the block, every :func:`run_jobs` call of this process with ``workers`` workers uses one pool, started
    once: a pipeline of many steps (collection, training, DAgger rounds, selection, evaluation) would otherwise start
    a pool, and import PyTorch, MuJoCo and ONNX Runtime in each worker, a dozen times, about 2 s of both cores each.
    A job is a function of its arguments alone (seeds, files), so it computes the same in a fresh worker or in one
    that ran others before (tests/test_pool.py). The pool stops when the block ends;
    an error or a Ctrl-C inside terminates it."""
    global _KEPT, _KEPT_WORKERS
    if workers <= 1 or _KEPT is not None:  # nothing to keep, or an enclosing block keeps one already
        yield
        return
    pool = WorkerPool(workers)
    _KEPT, _KEPT_WORKERS = pool, workers
    ok = False
    try:
        yield
        ok = True
    finally:
        _KEPT, _KEPT_WORKERS = None, 0
        pool.close(graceful=ok)


def run_jobs(fn: Callable, jobs: Iterable, workers: int, ordered: bool = False,
             ctrl_c: CtrlC | None = None, cluster: str | None = None) -> Iterator:
    """``fn(job)`` for every job, on ``workers`` processes (1: in this process) or, with ``cluster``, as tasks
    of a Ray cluster (:mod:`bipedbc.rollout.cluster`), yielding results as they finish (``ordered``: in the
    jobs' order). ``fn`` must be a module-level function (it is pickled). Pass ``ctrl_c`` to write results
    inside its :meth:`CtrlC.deferred`."""
    jobs = list(jobs)
    if cluster is not None:
        from bipedbc.rollout.cluster import run_on_ray  # Ray is optional and slow to import

        with ctrl_c or CtrlC() as ctrl_c:
            for r in run_on_ray(fn, jobs, cluster, ordered):
                yield r
                ctrl_c.check()
        return
    if _KEPT is not None and workers == _KEPT_WORKERS and len(jobs) > 1:
        with ctrl_c or CtrlC() as ctrl_c:
            for r in _KEPT.imap(fn, jobs, ordered):
                yield r
                ctrl_c.check()
        return
    with WorkerPool(workers if len(jobs) > 1 else 1) as pool, ctrl_c or CtrlC() as ctrl_c:
        for r in pool.imap(fn, jobs, ordered):
            yield r
            ctrl_c.check()
