"""Shared fixtures: small helpers that run the real simulator, never a stand-in."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push

# A shell runs a background job ("make test &" in a script) with SIGINT ignored, and its children inherit that: the
# tests that stop a command with SIGINT (its Ctrl-C) would wait for it in vain. A handler is not inherited across
# exec, so with one here every command the tests start gets the default again.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

_STARTED: list[subprocess.Popen] = []


def stopped_after_the_test(proc: subprocess.Popen) -> subprocess.Popen:
    """``proc``, killed after the test that started it if it still runs then: a test that fails before it stops its
    command (a console server, say) would otherwise leave it running, and busy, for good."""
    _STARTED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_command_outlives_its_test():
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)


SUMMARY_TIMING = ("wall_time_s", "real_time_factor")
"""Episode-summary keys that measure the machine, not the episode."""


def same_summary(a: dict, b: dict) -> bool:
    """Two episode summaries agree in everything but wall-clock timing."""
    return ({k: v for k, v in a.items() if k not in SUMMARY_TIMING}
            == {k: v for k, v in b.items() if k not in SUMMARY_TIMING})


def saved_net(out: Path, net: str, arch, norm, window: int = 100, seed: int = 0) -> Path:
    """A net saved as training saves one (model.json and weights.pt) with its initial weights (torch seed ``seed``)
    and the normaliser ``norm``: what the load, export and controller paths need, without a training run."""
    import torch

    from bipedbc.core.features import FEATURE_UNITS, FELT_UNITS, INPUT_SETS
    from bipedbc.learning.artifact import write_meta
    from bipedbc.learning.config import TrainConfig
    from bipedbc.learning.models import build

    out.mkdir(parents=True)
    units = list(FEATURE_UNITS) + (list(FELT_UNITS) if arch.inputs != "robot" else [])
    write_meta(out, net, arch, TrainConfig(), norm, {"feature_names": list(INPUT_SETS[arch.inputs]),
                                                     "feature_units": units, "sample_period_s": 0.0018}, "fp",
               window, {"residual_gamma": None})
    torch.manual_seed(seed)
    torch.save(build(arch, window).state_dict(), out / "weights.pt")
    return out


def _built_once(name: str, build: Callable[[Path], None], tmp_path_factory) -> Path:
    """A fixture's files (a demonstration dataset, a tiny trained model), built by ``build(dir)`` into a fresh
    temporary directory. Only under ``make mutation`` (tools/mutation.py sets BIPEDBC_FIXTURE_CACHE) are they
    built once, before any mutant runs, and copied for each mutant: a mutant of the code that builds them is
    caught by the tests that collect and train inside the test itself, and rebuilding a dataset for each of
    thousands of mutants would take hours."""
    dest = tmp_path_factory.mktemp(name)
    root = os.environ.get("BIPEDBC_FIXTURE_CACHE")
    if not root:
        if os.environ.get("PYTEST_XDIST_WORKER"):
            return _shared_between_workers(name, build, dest, tmp_path_factory)
        build(dest)
        return dest
    cache = Path(root) / name
    if (cache / ".complete").exists():
        shutil.copytree(cache, dest, dirs_exist_ok=True)
        return dest
    build(dest)
    if "__mutmut_" not in os.environ.get("MUTANT_UNDER_TEST", ""):  # never keep what a mutant built
        shutil.rmtree(cache, ignore_errors=True)
        shutil.copytree(dest, cache)
        (cache / ".complete").touch()
    return dest


def _shared_between_workers(name: str, build: Callable[[Path], None], dest: Path, tmp_path_factory) -> Path:
    """Under pytest-xdist: the first worker to need ``name`` builds it (holding a file lock) into the session's
    directory shared by the workers; the others wait for it and copy. One build per session, not per worker."""
    import fcntl

    shared = tmp_path_factory.getbasetemp().parent / f"built-{name}"
    with open(shared.parent / f"built-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (shared / ".complete").exists():
            build(dest)
            shutil.rmtree(shared, ignore_errors=True)
            shutil.copytree(dest, shared)
            (shared / ".complete").touch()
            return dest
    shutil.copytree(shared, dest, dirs_exist_ok=True)
    return dest


@pytest.fixture(scope="session")
def demos_seed1(built_once) -> Path:
    """Four teleoperated demonstrations with dataset seed 1 (its episodes fall in train, valid, test, train)."""
    from bipedbc.data.collect import collect

    return built_once("demos_seed1", lambda d: collect(d / "demos.h5", 4, seed=1, workers=1, progress=False)) \
        / "demos.h5"


@pytest.fixture(scope="session")
def built_once(tmp_path_factory) -> Callable[[str, Callable[[Path], None]], Path]:
    """``built_once(name, build)``: the directory of files ``build(dir)`` wrote (see :func:`_built_once`)."""
    return lambda name, build: _built_once(name, build, tmp_path_factory)


@pytest.fixture(scope="session")
def standing_frc_ideal():
    """FRC standing 10 s under ideal sensing (shared by several tests)."""
    return run_episode("frc", [], duration=10.0, sensing="ideal")


@pytest.fixture(scope="session")
def pushed_frc_ideal():
    """FRC with a 20 N, 100 ms push at the CoM under ideal sensing."""
    return run_episode("frc", [parse_push("square:amp=20,width=0.1,start=0.5")], duration=2.5, sensing="ideal")


def wait_for_progress(proc, done: int, timeout: float = 180.0) -> str:
    """Block until the process's progress bar (tqdm on stderr) reports ``done`` finished items, reading the
    bar as it is written: the event the test waits for, not a guess of how long it takes. Returns what was
    read; the rest of stderr is left for ``communicate()``."""
    import os
    import re
    import selectors
    import time

    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    buf, end = b"", time.monotonic() + timeout
    while time.monotonic() < end:
        if not sel.select(timeout=max(0.0, end - time.monotonic())):
            continue
        chunk = os.read(proc.stderr.fileno(), 65536)
        if not chunk:
            raise AssertionError(f"the process ended before {done} items: {buf[-1000:].decode(errors='replace')}")
        buf += chunk
        counts = re.findall(rb"(\d+)/\d+ \[", buf)
        if counts and int(counts[-1]) >= done:
            return buf.decode(errors="replace")
    raise AssertionError(f"no progress to {done} within {timeout} s: {buf[-1000:].decode(errors='replace')}")


@pytest.fixture(scope="session")
def postgres_url():
    """A real PostgreSQL server for the test session: ``initdb`` into a fresh directory, run as an unprivileged
    user (``postgres`` when the tests run as root), listening on 127.0.0.1 only; stopped at the end. Skips,
    saying why, where PostgreSQL is not installed (``.ci/run`` installs Debian's ``postgresql``)."""
    import glob
    import os
    import shutil
    import socket
    import subprocess
    import tempfile
    import time

    bindirs = sorted(glob.glob("/usr/lib/postgresql/*/bin"))
    initdb = shutil.which("initdb") or (os.path.join(bindirs[-1], "initdb") if bindirs else None)
    if initdb is None or not os.path.exists(initdb):
        pytest.skip("PostgreSQL is not installed (apt-get install postgresql)")
    bindir = os.path.dirname(os.path.realpath(initdb))
    try:
        import psycopg
    except ImportError:
        pytest.skip("psycopg is not installed (pip install 'bipedbc[cluster]')")
    as_user: list[str] = []
    root = tempfile.mkdtemp(prefix="bipedbc-pg-", dir="/tmp")
    if os.geteuid() == 0:  # PostgreSQL refuses to run as root
        import pwd

        try:
            pw = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user to run PostgreSQL as")
        os.chown(root, pw.pw_uid, pw.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    data = os.path.join(root, "data")
    subprocess.run([*as_user, os.path.join(bindir, "initdb"), "-D", data, "-U", "bipedbc", "--auth=trust",
                    "-E", "UTF8", "--no-instructions"], check=True, capture_output=True, timeout=120)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([*as_user, os.path.join(bindir, "postgres"), "-D", data, "-p", str(port),
                               "-h", "127.0.0.1", "-k", root], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with psycopg.connect(f"host=127.0.0.1 port={port} user=bipedbc dbname=postgres",
                                     autocommit=True) as conn:
                    conn.execute("CREATE DATABASE tune")
                break
            except psycopg.OperationalError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise
                time.sleep(0.2)
        yield f"postgresql+psycopg://bipedbc@127.0.0.1:{port}/tune"
    finally:
        server.terminate()
        server.wait(timeout=60)
        shutil.rmtree(root, ignore_errors=True)
