"""Jobs on a Ray cluster: the same jobs as the local process pool, as Ray tasks.

``--cluster`` (or the ``RAY_ADDRESS`` environment variable) chooses where a study runs:

- not given: the local process pool (:mod:`bipedbc.rollout.pool`), no server;
- ``ray``: ``ray.init()`` - a Ray started for this run on this machine, or the cluster ``RAY_ADDRESS`` names;
- ``auto``: the Ray cluster already running on this machine (``ray start --head``);
- ``ray://HOST:PORT`` (Ray Client) or ``HOST:PORT`` (the head's GCS address): a running cluster.

A job is a module-level function of one picklable argument that returns its results and writes nothing:
on a cluster the nodes share no disk, so the driver alone writes datasets and results. A task whose worker
process dies is run again (``max_retries``); its result is taken once, whichever attempt delivered it.
Ray is an optional dependency (``pip install bipedbc[cluster]``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator

from bipedbc.core.errors import ConfigError

RETRIES = 4
"""Attempts after the first for a task whose worker process dies (a killed node, a crashed process)."""


def cluster_from(option: str | None) -> str | None:
    """The cluster to use: ``option`` (``--cluster``), else ``ray`` if ``RAY_ADDRESS`` is set, else None (local)."""
    if option:
        if option != "ray" and option != "auto" and not option.startswith("ray://") and ":" not in option:
            raise ConfigError(f"--cluster must be ray, auto, ray://HOST:PORT or HOST:PORT, not {option!r}")
        return option
    return "ray" if os.environ.get("RAY_ADDRESS") else None


def _ray():
    try:
        import ray  # optional: only a study run on a cluster needs it
    except ImportError:
        raise ConfigError("--cluster needs Ray: pip install 'bipedbc[cluster]'") from None
    return ray


def connect(cluster: str):
    """Initialise Ray for ``cluster`` (once per process); returns the ``ray`` module."""
    ray = _ray()
    if not ray.is_initialized():
        address = None if cluster == "ray" else cluster
        try:
            ray.init(address=address, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ConfigError(f"cannot reach the Ray cluster {cluster!r}: {str(e).splitlines()[0]}") from None
    return ray


def run_on_ray(fn: Callable, jobs: Iterable, cluster: str, ordered: bool = False) -> Iterator:
    """``fn(job)`` for every job as Ray tasks, yielding results as they finish (``ordered``: in the jobs' order).
    Leaving early (Ctrl-C, an error) cancels the tasks not yet finished."""
    ray = connect(cluster)
    remote = ray.remote(max_retries=RETRIES, retry_exceptions=False, num_cpus=1)(fn)
    refs = [remote.remote(j) for j in jobs]
    pending = list(refs)
    try:
        if ordered:
            for r in refs:
                yield _get(ray, r)
                pending.remove(r)
        else:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield _get(ray, done[0])
    finally:
        for r in pending:
            ray.cancel(r, force=True)


def _get(ray, ref):
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as e:  # the job's own exception, raised again here as itself
        raise e.as_instanceof_cause() from None
