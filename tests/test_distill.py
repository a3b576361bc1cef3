"""Distillation into a student with a stride: the net reads block means and the newest row, the relabelled
targets are the teacher's answers on the controller's own windows, and the student runs as a bc controller."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from bipedbc.control.bc.model_dir import ModelDir, resolve_model
from bipedbc.control.bc.nets import BCNets
from bipedbc.data.collect import collect
from bipedbc.data.dataset import open_dataset
from bipedbc.learning.artifact import load_net
from bipedbc.learning.config import ArchConfig
from bipedbc.learning.distill import distill, relabel
from bipedbc.learning.models import build
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push


@pytest.mark.parametrize("kind", ["mlp", "cnn_mlp", "lstm_mlp"])
def test_a_net_with_a_stride_reads_block_means_and_the_newest_row(kind):
    cfg = ArchConfig.from_dict({"kind": kind, "fc_layers": [8], "stride": 4, "conv_blocks": (
        [{"n_conv": 1, "filters": 4, "kernel": 3, "pool_size": 2}] if kind == "cnn_mlp" else [])})
    torch.manual_seed(0)
    net = build(cfg).eval()
    x = torch.randn(2, 100, 9)

    def changed(x2):
        return bool((net(x2) - net(x)).abs().max() > 1e-5)  # beyond the rounding of a mean taken in another order

    with torch.no_grad():
        for a, b, same_block in ((0, 3, True), (96, 99, False), (91, 92, False), (40, 42, True)):
            swapped = x.clone()
            swapped[:, [a, b]] = x[:, [b, a]]
            # rows a and b in one block of 4 (0-3, 4-7, ...): the same mean; 99 is also read alone
            assert changed(swapped) is not same_block, (a, b)
        bumped = x.clone()
        bumped[:, 84] += 1.0  # a row inside the window counts, through its block's mean
        assert changed(bumped)
    if kind == "mlp":  # 25 block means and the newest row
        assert net.inner.head[0].in_features == 26 * 9


def test_stride_is_validated():
    from bipedbc.core.errors import ConfigError

    for bad in (0, 3, 101, 2.5):
        with pytest.raises(ConfigError, match="stride"):
            ArchConfig.from_dict({"stride": bad})


@pytest.fixture(scope="module")
def teacher_driven(built_once):
    """Three episodes the shipped model drove (the operator as shadow labeller)."""
    def build(d):
        collect(d / "demos.h5", 3, seed=1, workers=1, progress=False, dagger_model=resolve_model("pretrained"),
                beta=0.0)
    return built_once("teacher_driven", build) / "demos.h5"


def test_relabelled_targets_are_the_teachers_answers_on_the_controllers_windows(teacher_driven, tmp_path):
    out = tmp_path / "relabelled.h5"
    r = relabel(teacher_driven, resolve_model("pretrained"), out, progress=False)
    nets = BCNets.load(ModelDir(resolve_model("pretrained")))
    with open_dataset(teacher_driven) as f0, open_dataset(out) as f1:
        assert r["episodes"] == len(f1["data"]) == len(f0["data"])
        assert "teacher" in json.loads(f1.attrs["header"])["labels"]
        g0, g1 = f0["data"]["ep_000000"], f1["data"]["ep_000000"]
        x = np.concatenate([g0["robot_features"][()], g0["felt_wrench"][()]], axis=1).astype(np.float32)
        np.testing.assert_array_equal(g1["robot_features"][()], g0["robot_features"][()])
        for k in (0, 50, 99, 100, len(x) - 1):
            # the controller's ring at tick k: the first state repeated, then every state up to k
            rows = [x[max(0, i)] for i in range(k - 99, k + 1)]
            xi, w = nets(np.stack(rows))
            np.testing.assert_allclose(g1["xi_ref"][k], xi, rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(g1["W_ref"][k], w, rtol=1e-5, atol=1e-5)
        # the axes that never vary (the DCM's z, W_z = m g) are exactly the operator's constants
        for key, axis in (("xi_ref", 1), ("W_ref", 1)):
            assert np.ptp(g1[key][:, axis]) == 0 and g1[key][0, axis] == pytest.approx(g0[key][0, axis], rel=1e-6)
        assert not np.allclose(g1["W_ref"][()], g0["W_ref"][()])  # the operator's labels are gone


def test_a_distilled_student_is_a_bc_model_and_keeps_a_robot_standing(teacher_driven, tmp_path):
    out = tmp_path / "student"
    fast = {"train": {"epochs": 3, "max_train_windows": 20000, "max_val_windows": 5000}}
    distill(resolve_model("pretrained"), teacher_driven, out, fast, progress=False)
    for net in ("dcm", "w"):
        loaded = load_net(out / net)
        assert loaded.arch.stride == 4 and loaded.meta["window"] == 100
    r = run_episode("bc", [parse_push("square:amp=8,width=0.1,start=0.5")], duration=2.0, sensing="ideal",
                    model_dir=out)
    assert not r.summary["balance_lost"] and r.summary.get("bc_fallbacks", 0) == 0
    with pytest.raises(Exception, match="not empty"):
        distill(resolve_model("pretrained"), teacher_driven, out, fast, progress=False)
