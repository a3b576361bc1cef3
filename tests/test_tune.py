"""Hyperparameter search: a small real search, the Pareto pick, two workers sharing one study on a
PostgreSQL server, and resuming."""

from __future__ import annotations

import json
import subprocess
import sys

import optuna
import pytest

from bipedbc.data.collect import collect


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("tune") / "demos.h5"
    collect(path, 4, seed=3, workers=1, progress=False)
    return path


def _tune(dataset, out, trials, storage=None):
    cmd = [sys.executable, "-m", "bipedbc.cli", "tune", "--data", str(dataset), "--net", "w", "--arch", "mlp",
           "--trials", str(trials), "--epochs", "1", "--windows", "1500", "--out", str(out)]
    if storage:
        cmd += ["--storage", storage, "--study", "shared"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
@pytest.mark.cluster
def test_two_workers_share_one_study_on_postgresql_and_a_rerun_resumes(dataset, tmp_path, postgres_url):
    """The search across machines: two ``bipedbc tune`` processes on one study in a real PostgreSQL server."""
    storage = postgres_url
    a = _tune(dataset, tmp_path / "a", 4, storage)
    b = _tune(dataset, tmp_path / "b", 4, storage)
    outs = [p.communicate(timeout=600) for p in (a, b)]
    assert a.returncode == 0 and b.returncode == 0, outs
    study = optuna.load_study(study_name="shared", storage=storage)
    finished = [t for t in study.trials if t.state.is_finished()]
    # the workers stop together once the shared study holds 4 finished trials (one more may be in flight)
    assert 4 <= len(finished) <= 5
    assert "trial" in outs[0][0] and "trial" in outs[1][0]
    numbers = {t.number for t in study.trials}
    assert len(numbers) == len(study.trials)  # no trial counted twice
    # a rerun asking for more trials resumes the same study
    c = _tune(dataset, tmp_path / "a", len(finished) + 1, storage)
    out, err = c.communicate(timeout=600)
    assert c.returncode == 0, err
    assert f"{len(finished)} trials finished" in out
    assert len([t for t in optuna.load_study(study_name="shared", storage=storage).trials
                if t.state.is_finished()]) >= len(finished) + 1
    pick = json.loads((tmp_path / "a" / "pareto.json").read_text())["picked"]
    assert pick["normalised_rmse"] > 0 and pick["inference_s"] > 0
    cfg = json.loads((tmp_path / "a" / "best_config.json").read_text())
    assert cfg["arch"]["kind"] == "mlp" and "lr" in cfg["train"]
