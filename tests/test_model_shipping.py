"""A learned controller's model travels with the cluster jobs that name it: packed once on the driver, written
into each node's own model cache, and the job reads that copy (the nodes share no disk)."""

from __future__ import annotations

import os
import shutil

import numpy as np

from bipedbc.control.bc.controller import BCController
from bipedbc.control.bc.model_dir import PRETRAINED, ModelDir
from bipedbc.evaluation.protocol import SuiteConfig, build_cases
from bipedbc.rollout.cluster import MODEL_CACHE_ENV, _replace, materialise, model_bundles


def _model_copy(tmp_path):
    model = tmp_path / "driver" / "my-model"
    shutil.copytree(PRETRAINED, model)
    return model


def test_a_model_named_in_the_jobs_is_written_into_the_node_cache_and_the_jobs_read_the_copy(tmp_path, monkeypatch):
    """The suite's bc cases carry the model's path: it is found, packed with its files' bytes and times,
    written once per digest into the cache, and the rewritten cases name the copy; a controller built from the
    copy gives the original's torques. Baseline cases carry no model and nothing is shipped for them."""
    model = _model_copy(tmp_path)
    cases = build_cases(SuiteConfig.quick(controllers=("frc", "bc"), model=str(model), parts=("pulses",)))
    jobs = [("group", (cases, "realistic", "/tmp/out", 64))]
    bundles = model_bundles(jobs)
    assert list(bundles) == [str(model)]
    digest, files = bundles[str(model)]
    assert sorted(files) == sorted(f.relative_to(model).as_posix() for f in ModelDir(model).files())

    monkeypatch.setenv(MODEL_CACHE_ENV, str(tmp_path / "node"))
    local = materialise(bundles)[str(model)]
    assert local == str(tmp_path / "node" / "bipedbc-models" / digest)
    for rel, (data, mtime) in files.items():
        assert (tmp_path / "node" / "bipedbc-models" / digest / rel).read_bytes() == data
        assert os.stat(os.path.join(local, rel)).st_mtime_ns == mtime
    assert materialise(bundles)[str(model)] == local  # the second job on the node reuses it

    moved = _replace(jobs, {str(model): local})
    specs = [c.spec for c in moved[0][1][0]]
    assert {s.get("model") for s in specs} == {None, local}
    assert [c.key for c in moved[0][1][0]] == [c.key for c in cases]  # the cache keys do not name the path
    assert model_bundles([("group", ([c for c in cases if c.spec["name"] == "frc"], "realistic", "/o", 64))]) == {}

    shutil.rmtree(tmp_path / "driver")  # the node's copy is all there is now
    a, b = BCController(local), BCController(str(PRETRAINED))
    window = np.random.default_rng(0).normal(size=(100, len(a.nets.feature_names))).astype(np.float32)
    for x, y in zip(a.nets(window), b.nets(window), strict=True):
        np.testing.assert_array_equal(x, y)


def test_two_models_with_other_files_get_two_copies(tmp_path, monkeypatch):
    """A model whose files differ (here its controller settings) has another digest: it never reuses the other's
    copy."""
    a = _model_copy(tmp_path)
    b = tmp_path / "driver" / "other"
    shutil.copytree(a, b)
    (b / "controller.json").write_text('{"xi_ref_filter_hz": 20}')
    bundles = model_bundles([{"model": str(a)}, {"model": str(b)}])
    monkeypatch.setenv(MODEL_CACHE_ENV, str(tmp_path / "node"))
    local = materialise(bundles)
    assert len(set(local.values())) == 2
    assert os.path.exists(os.path.join(local[str(b)], "controller.json"))
    assert not os.path.exists(os.path.join(local[str(a)], "controller.json"))


def test_a_model_cache_that_cannot_be_made_is_one_line_and_nothing_is_written(tmp_path, monkeypatch):
    from bipedbc.core.errors import ConfigError

    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv(MODEL_CACHE_ENV, str(blocker))
    bundles = model_bundles([{"model": str(_model_copy(tmp_path))}])
    try:
        materialise(bundles)
    except ConfigError as e:
        assert str(e).startswith(f"{MODEL_CACHE_ENV}: cannot make the model cache") and "\n" not in str(e)
    else:
        raise AssertionError("no error")
    assert blocker.read_text() == "not a directory"
