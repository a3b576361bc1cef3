"""The shipped model simulates and evaluates where PyTorch is not installed (the package's core install,
without the bipedbc[train] extra): the robot side and the evaluation run on ONNX Runtime alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NO_TORCH = {**os.environ, "PYTHONPATH": str(Path(__file__).with_name("no_torch"))}


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "bipedbc.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=NO_TORCH)


def test_the_environment_really_has_no_torch():
    r = subprocess.run([sys.executable, "-c", "import torch"], capture_output=True, text=True, env=NO_TORCH)
    assert r.returncode != 0 and "No module named 'torch'" in r.stderr


def test_simulate_bc_with_the_shipped_model_without_torch(tmp_path):
    r = _cli("simulate", "--controller", "bc", "--model", "pretrained", "--push", "square:amp=20,width=0.1,start=1.0",
             "--duration", "2.5", "--no-figure", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["controller"] == "bc" and not s["balance_lost"] and s["bc_fallbacks"] == 0


@pytest.mark.slow
@pytest.mark.study  # a whole quick suite (50 s); make test-without-torch runs it on a real torch-less install too
def test_the_quick_suite_runs_without_torch(tmp_path):
    """Its pulse searches for bc (the network path on ONNX Runtime alone; the other controllers never touch torch,
    and the whole quick suite without torch, every controller, is ``make test-without-torch``, run by CI)."""
    r = _cli("evaluate", "--controllers", "bc", "--model", "pretrained", "--quick",
             "--parts", "pulses", "--eval-seeds", "0", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((tmp_path / "results.json").read_text())
    bc = [p for p in res["pulses"] if p["controller"] == "bc"]
    assert bc and all(p["contact_loss_N"] is not None for p in bc)
    assert (tmp_path / "report.md").exists()
