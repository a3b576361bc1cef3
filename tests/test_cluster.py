"""Studies on a real Ray cluster on loopback (a head and a second node, started with ``ray start``): the same
results as the local pool, a killed worker's tasks retried with nothing lost or counted twice, an
interrupted driver resumed."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

# one worker holds the Ray cluster (module fixture) under pytest-xdist: make test runs -n 2 --dist loadgroup
pytestmark = [pytest.mark.slow, pytest.mark.cluster, pytest.mark.xdist_group("ray")]

BIN = Path(sys.executable).parent
RAY = BIN / "ray"
ENV = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
"""The environment of the cluster's nodes and of every bipedbc run (the cluster fixture sets HOME)."""
EVAL = ["evaluate", "--quick", "--controllers", "frc,frc_i", "--parts", "pulses", "--widths", "100,300",
        "--eval-seeds", "0"]
"""The suite's pulse searches of the FRC family: six cases, which batch together as one group."""
ONE_CASE_PER_TASK = ["--workers", "6"]
"""For the interrupt test: the six cases as six Ray tasks on the two one-CPU nodes, so that when the first finishes
at least two more have not started. Split in two (the default two workers), both halves could finish within
the driver's poll and SIGINT, and every case was on disk before the interrupt."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_start(argv: list[str], env: dict, attempts: int = 3) -> None:
    """``ray start``, tried up to ``attempts`` times: on a loaded 2-core machine a node joining a head that has
    just started can fail to reach it (a port it picked still in use, the GCS slow to answer). The last
    failure's own output is the error."""
    for attempt in range(attempts):
        r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=180)
        if r.returncode == 0:
            return
        time.sleep(2.0 * (attempt + 1))
    raise RuntimeError(f"{' '.join(argv[1:3])} failed {attempts} times: {(r.stderr or r.stdout)[-1500:]}")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    if not RAY.exists():
        pytest.skip("Ray is not installed (pip install 'bipedbc[cluster]'; make .venv installs it)")
    port = _free_port()
    # a short path of its own: Ray's sockets live under it, and AF_UNIX paths stop at 107 bytes (pytest's
    # /tmp/pytest-of-USER/pytest-NN/popen-gwN/... plus Ray's session name went past that)
    tmp = Path(tempfile.mkdtemp(prefix="bray-", dir="/tmp"))
    # Ray's token authentication, with a token of this cluster's own (HOME/.ray/auth_token) for every node and driver
    ENV.update(HOME=str(tmp), RAY_USAGE_STATS_ENABLED="0", BIPEDBC_MODEL_CACHE=str(tmp / "models"))
    env = dict(ENV)
    subprocess.run([str(RAY), "get-auth-token", "--generate"], check=True, env=env, capture_output=True, timeout=120)
    common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats"]
    head = [str(RAY), "start", "--head", f"--port={port}", "--include-dashboard=false",
            f"--temp-dir={tmp}", *common]
    _ray_start(head, env)
    try:
        _ray_start([str(RAY), "start", f"--address=127.0.0.1:{port}", *common], env)
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(RAY), "stop", "--force"], env=env, capture_output=True, timeout=120)
        shutil.rmtree(tmp, ignore_errors=True)


def _bipedbc(*args, **kw) -> subprocess.Popen:
    env = dict(ENV)
    return subprocess.Popen([str(BIN / "bipedbc"), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, **kw)


def _cases(out: Path) -> dict:
    """Every threshold of the run (the pulses of results.json), and the case files on disk."""
    res = json.loads((out / "results.json").read_text())
    key = lambda r: json.dumps(r, sort_keys=True)  # noqa: E731
    return {"pulses": sorted(res["pulses"], key=key), "case_files": len(list((out / "cases").glob("*.json")))}


@pytest.fixture(scope="module")
def local_eval(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "eval"
    p = _bipedbc(*EVAL, "--out", str(out), "--workers", "2")
    assert p.wait(timeout=600) == 0, p.stderr.read()
    return _cases(out)


def _worker_pids(task: str) -> list[int]:
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout.splitlines()
    return [int(line.split()[0]) for line in ps if f"ray::{task}" in line and "grep" not in line]


def test_evaluate_on_ray_equals_local_and_survives_a_killed_worker(cluster, local_eval, tmp_path):
    """The suite's jobs as Ray tasks over two nodes: a worker process is killed while it runs a job; the
    task is retried, every case is written once, and the results are those of the local process pool."""
    out = tmp_path / "ray"
    p = _bipedbc(*EVAL, "--out", str(out), "--cluster", cluster)
    deadline = time.time() + 300
    killed = False
    while time.time() < deadline and p.poll() is None and not killed:
        pids = _worker_pids("_run_job_detached")
        if pids:
            time.sleep(1.0)  # in the middle of the job
            os.kill(pids[0], signal.SIGKILL)
            killed = True
        time.sleep(0.2)
    assert killed, "no Ray worker ran a job"
    assert p.wait(timeout=600) == 0, p.stderr.read()
    assert _cases(out) == local_eval
    res = json.loads((out / "results.json").read_text())
    assert res["cluster"] == cluster


def test_an_interrupted_ray_driver_resumes_from_the_finished_cases(cluster, local_eval, tmp_path):
    out = tmp_path / "ray"
    p = _bipedbc(*EVAL, *ONE_CASE_PER_TASK, "--out", str(out), "--cluster", cluster)
    deadline = time.time() + 300
    while time.time() < deadline and p.poll() is None and not list((out / "cases").glob("*.json")):
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=120) == 130, p.stderr.read()
    finished = {f.name for f in (out / "cases").glob("*.json")}
    assert 0 < len(finished) < local_eval["case_files"]
    p = _bipedbc(*EVAL, *ONE_CASE_PER_TASK, "--out", str(out), "--cluster", cluster)
    assert p.wait(timeout=600) == 0, p.stderr.read()
    assert _cases(out) == local_eval
    assert finished <= {f.name for f in (out / "cases").glob("*.json")}


def test_collect_on_ray_writes_the_local_dataset(cluster, tmp_path):
    import h5py

    outs = {}
    for name, extra in (("local", ["--workers", "2"]), ("ray", ["--cluster", cluster])):
        outs[name] = tmp_path / f"{name}.h5"
        p = _bipedbc("collect", "--episodes", "4", "--seed", "3", "--out", str(outs[name]), *extra)
        assert p.wait(timeout=600) == 0, p.stderr.read()
    with h5py.File(outs["local"]) as a, h5py.File(outs["ray"]) as b:
        assert sorted(a["data"]) == sorted(b["data"]) and len(a["data"]) == 4
        for ep in a["data"]:
            for col in a["data"][ep]:
                assert np.array_equal(a["data"][ep][col][()], b["data"][ep][col][()]), (ep, col)


def test_a_model_only_the_driver_has_travels_to_the_nodes(cluster, tmp_path):
    """bc on Ray with a model directory named by a path relative to the driver's working directory (no node
    can open it: their workers run elsewhere): the nodes get its files, write them into their model cache, and
    the thresholds are those of the local pool."""
    from bipedbc.control.bc.model_dir import PRETRAINED
    from bipedbc.rollout.cluster import pack_model

    shutil.copytree(PRETRAINED, tmp_path / "my-model")
    args = ["evaluate", "--quick", "--controllers", "bc", "--parts", "pulses", "--widths", "100", "--eval-seeds", "0",
            "--model", "my-model"]
    results = {}
    for name, extra in (("local", ["--workers", "2"]), ("ray", ["--cluster", cluster])):
        p = _bipedbc(*args, "--out", name, *extra, cwd=tmp_path)
        assert p.wait(timeout=600) == 0, p.stderr.read()
        results[name] = _cases(tmp_path / name)
    assert results["ray"] == results["local"]
    digest, files = pack_model(str(tmp_path / "my-model"))
    copy = Path(ENV["BIPEDBC_MODEL_CACHE"]) / "bipedbc-models" / digest
    assert sorted(f.relative_to(copy).as_posix() for f in copy.rglob("*") if f.is_file()) == sorted(files)


def test_tune_frc_on_ray_finds_what_the_local_pool_finds(cluster, tmp_path):
    """Two trials of the FRC gain search, their tuning pushes as Ray tasks: the same trials, objectives, jitter and
    best gains as the local pool (the same seed)."""
    best = {}
    for name, extra in (("local", ["--workers", "2"]), ("ray", ["--cluster", cluster])):
        p = _bipedbc("tune-frc", "--trials", "2", "--seed", "5", "--out", str(tmp_path / name), *extra)
        assert p.wait(timeout=600) == 0, p.stderr.read()
        best[name] = json.loads((tmp_path / name / "frc_best.json").read_text())
    keys = ("trial", "objective_mean_fraction_of_limit", "jitter_Nm", "fractions_by_push", "gains")
    assert {k: best["ray"][k] for k in keys} == {k: best["local"][k] for k in keys}


FAILING_JOB = """
import sys
from pathlib import Path
from bipedbc.evaluation.protocol import Case, SuiteConfig, controller_spec
from bipedbc.evaluation.suite import run_cases
# a case whose push no node can build: the job fails on the cluster, not on the driver
case = Case("pulses", "threshold", controller_spec("frc"), "square:amp=1,width=-0.1,start=1")
try:
    run_cases([case], SuiteConfig(), Path(sys.argv[1]), workers=1, progress=False, batch=1, cluster=sys.argv[2])
except Exception as e:
    print(type(e).__name__)
    print(str(e))
"""


def test_a_job_that_fails_on_a_node_raises_its_own_one_line_error_on_the_driver(cluster, tmp_path):
    """Ray wraps a task's exception with the node's traceback; the driver raises the job's own exception, so the
    command line's error stays the one line the local run gives."""
    r = subprocess.run([sys.executable, "-c", FAILING_JOB, str(tmp_path / "ev"), cluster], env=dict(ENV),
                       capture_output=True, text=True, timeout=600)
    kind, *message = r.stdout.strip().splitlines()
    assert kind == "PushSpecError", r.stdout + r.stderr
    assert message == ["push spec 'square:amp=1,width=-0.1,start=1': field 'width' must be > 0, got -0.1"]
