"""Jobs on a Ray cluster: the same jobs as the local process pool, as Ray tasks.

``--cluster`` (or the ``RAY_ADDRESS`` environment variable) chooses where a study runs:

- not given: the local process pool (:mod:`bipedbc.rollout.pool`), no server;
- ``ray``: ``ray.init()`` - a Ray started for this run on this machine, or the cluster ``RAY_ADDRESS`` names;
- ``auto``: the Ray cluster already running on this machine (``ray start --head``);
- ``ray://HOST:PORT`` (Ray Client) or ``HOST:PORT`` (the head's GCS address): a running cluster.

A job is a module-level function of one picklable argument that returns its results and writes nothing:
on a cluster the nodes share no disk, so the driver alone writes datasets and results. For the same reason a
learned controller's model directory named in the jobs travels with them: the driver packs its files once (one
object in Ray's store), and each node writes them into a directory of its own (``BIPEDBC_MODEL_CACHE``, default
the system's temporary directory, one folder per content digest) that the job then reads instead. A task whose worker
process dies is run again (``max_retries``); its result is taken once, whichever attempt delivered it.
Ray is an optional dependency (``pip install bipedbc[cluster]``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from bipedbc.control.bc.model_dir import ModelDir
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


MODEL_CACHE_ENV = "BIPEDBC_MODEL_CACHE"


def _strings(obj) -> Iterator[str]:
    """Every string inside a job (tuples, lists, dicts, dataclasses)."""
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, (tuple, list)):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _strings(k)
            yield from _strings(v)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from _strings(getattr(obj, f.name))


def _replace(obj, paths: dict[str, str]):
    """The job with every string that names a shipped model replaced by its local copy."""
    if isinstance(obj, str):
        return paths.get(obj, obj)
    if isinstance(obj, tuple):
        return tuple(_replace(v, paths) for v in obj)
    if isinstance(obj, list):
        return [_replace(v, paths) for v in obj]
    if isinstance(obj, dict):
        return {_replace(k, paths): _replace(v, paths) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.replace(obj, **{f.name: _replace(getattr(obj, f.name), paths)
                                           for f in dataclasses.fields(obj) if f.init})
    return obj


def pack_model(path: str) -> tuple[str, dict[str, tuple[bytes, int]]]:
    """(content digest, relative file name -> (bytes, mtime_ns)) of a model directory's files."""
    model = ModelDir(path)
    files = {f.relative_to(model.path).as_posix(): (f.read_bytes(), f.stat().st_mtime_ns) for f in model.files()}
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name][0])
    return h.hexdigest()[:20], files


def model_bundles(jobs: list) -> dict[str, tuple]:
    """Every complete bc model directory the jobs name, packed (:func:`pack_model`), by the name the jobs use."""
    out: dict[str, tuple] = {}
    for s in _strings(jobs):
        if s not in out and 0 < len(s) < 4096 and "\0" not in s and ModelDir(s).is_complete:
            out[s] = pack_model(s)
    return out


def materialise(bundles: dict[str, tuple]) -> dict[str, str]:
    """Write each packed model into this node's model cache (once per digest; a half-written copy is never
    used: it is written aside and renamed into place) and return name -> local directory. The files keep their
    modification times (a fused graph exported before graphs recorded their weights' digest is refused when older
    than the weights)."""
    root = Path(os.environ.get(MODEL_CACHE_ENV) or tempfile.gettempdir()) / "bipedbc-models"
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{MODEL_CACHE_ENV}: cannot make the model cache {root} ({e.strerror})") from None
    out = {}
    for name, (digest, files) in bundles.items():
        local = root / digest
        if not local.is_dir():
            tmp = Path(tempfile.mkdtemp(prefix=f".{digest}-", dir=root))
            for rel, (data, mtime) in files.items():
                f = tmp / rel
                f.parent.mkdir(parents=True, exist_ok=True)
                f.write_bytes(data)
                os.utime(f, ns=(mtime, mtime))
            try:
                tmp.rename(local)
            except OSError:  # another job on this node put the same model there first
                shutil.rmtree(tmp, ignore_errors=True)
        out[name] = str(local)
    return out


def _run_shipped(fn: Callable, job, bundles: dict[str, tuple]):
    """A task with models: ``fn`` on the job whose model names point at this node's copies."""
    return fn(_replace(job, materialise(bundles)))


def run_on_ray(fn: Callable, jobs: Iterable, cluster: str, ordered: bool = False) -> Iterator:
    """``fn(job)`` for every job as Ray tasks, yielding results as they finish (``ordered``: in the jobs' order),
    with the model directories the jobs name shipped to the nodes. Leaving early (Ctrl-C, an error) disconnects from
    the cluster, which stops the tasks not yet finished."""
    ray = connect(cluster)
    jobs = list(jobs)
    bundles = model_bundles(jobs)
    options = dict(max_retries=RETRIES, retry_exceptions=False, num_cpus=1)
    if bundles:
        shared = ray.put(bundles)
        remote = ray.remote(**options)(_run_shipped)
        refs = [remote.remote(fn, j, shared) for j in jobs]
    else:
        remote = ray.remote(**options)(fn)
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
        if pending:
            # Leaving early: disconnect, and the cluster stops the tasks of a driver that left. Cancelling them one
            # by one (ray.cancel) races with their replies in Ray's core worker, which then aborts the driver
            # (a failed RAY_CHECK, "Tried to complete task that was not pending") and loses the exit status.
            ray.shutdown()


def _get(ray, ref):
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as e:
        # the job's own exception, raised again here as itself with its own message (the node's traceback, which
        # Ray folds into the message, only with BIPEDBC_DEBUG)
        if os.environ.get("BIPEDBC_DEBUG") or not isinstance(e.cause, Exception):
            raise e.as_instanceof_cause() from None
        raise e.cause from None
