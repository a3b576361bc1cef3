"""The behaviour-cloning controller: ring buffer, networks in the loop, the FRC fallback guard."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import same_summary

from bipedbc.control.bc.controller import BCController
from bipedbc.learning.artifact import export_fused_onnx
from bipedbc.learning.config import ArchConfig, TrainConfig
from bipedbc.learning.onnx_check import export_fused_and_check
from bipedbc.learning.train import train
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.pushes import parse_push

TINY = ArchConfig("mlp", [16], "relu", "linear")
CFG = TrainConfig("mse", "adam", 3e-3, 0.0, 256, epochs=1, patience=2, seed=0, max_train_windows=3000,
                  max_val_windows=1000)


@pytest.fixture(scope="module")
def model_dir(built_once, demos_seed1):
    def build(root):
        data = demos_seed1
        for net in ("dcm", "w"):
            train(data, net, TINY, CFG, root / "model" / net, progress=False)
        export_fused_and_check(root / "model")
    return built_once("bc_model", build) / "model"


def _changed_copy(model_dir, dest, change):
    """A copy of the model whose nets' weights are ``change(state_dict)``, exported to ONNX as the controller
    runs it."""
    import shutil

    shutil.copytree(model_dir, dest)
    for net in ("dcm", "w"):
        weights = torch.load(dest / net / "weights.pt", weights_only=True)
        torch.save(change(weights), dest / net / "weights.pt")
    export_fused_onnx(dest)
    return dest


def _nan_copy(model_dir, dest):
    """A copy of the model whose weights are all NaN."""
    return _changed_copy(model_dir, dest, lambda w: {k: torch.full_like(v, float("nan")) for k, v in w.items()})


def test_ring_buffer_keeps_the_last_100_states_in_order(model_dir):
    ctl = BCController(model_dir)
    for k in range(250):
        window = ctl._push(np.full(9, float(k), dtype=np.float32))
    np.testing.assert_array_equal(window[:, 0], np.arange(150, 250, dtype=np.float32))
    ctl.reset()
    window = ctl._push(np.full(9, 7.0, dtype=np.float32))
    assert np.all(window == 7.0)  # filled with the first state at start-up


def test_bc_runs_in_the_loop_and_reports_its_fallbacks(model_dir):
    from bipedbc.control.bc.guard import prediction_is_physical

    ep = run_episode("bc", [], duration=0.5, seed=0, model_dir=model_dir)
    xi = np.column_stack([ep.log[f"xi_ref_{a}"] for a in "xzy"])
    w = np.column_stack([ep.log[f"W_ref_{a}"] for a in "xzy"])
    assert np.isfinite(w).all() and len(w) == round(0.5 / 0.0018)
    # the reported count is the guard's rule applied to the logged predictions, tick by tick
    assert ep.summary["bc_fallbacks"] == sum(not prediction_is_physical(x, y) for x, y in zip(xi, w, strict=True))


def test_a_broken_model_falls_back_to_frc_every_tick(model_dir, tmp_path):
    broken = _nan_copy(model_dir, tmp_path / "broken")
    ep = run_episode("bc", [], duration=1.0, seed=0, sensing="ideal", model_dir=broken)
    assert ep.summary["bc_fallbacks"] == int(round(1.0 / 0.0018))
    assert not ep.summary["balance_lost"]  # the FRC fallback holds the robot


def test_bc_without_a_model_is_a_one_line_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "simulate", "--controller", "bc", "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--model" in r.stderr
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "simulate", "--controller", "bc", "--model",
                        str(tmp_path), "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "dcm/ and w/" in r.stderr


def test_a_felt_wrench_model_trains_exports_and_runs_its_own_observer(tmp_path_factory, model_dir, demos_seed1):
    """inputs "robot+felt": 11 input channels; in the loop the controller runs its own momentum
    observer on the wrench it produced, so motion it causes itself is not felt as a push (this tiny
    model drives the robot away within 0.3 s: its felt force must stay near zero meanwhile)."""

    data = demos_seed1
    out = tmp_path_factory.mktemp("felt") / "model"
    felt = ArchConfig("mlp", [16], "relu", "linear", inputs="robot+felt")
    for net in ("dcm", "w"):
        train(data, net, felt, CFG, out / net, progress=False)
    export_fused_and_check(out)
    ctl = BCController(out)
    assert ctl.nets.kind == "onnx_fused" and ctl.ring.shape == (200, 11)
    ep = run_episode(ctl, [], duration=0.2, seed=0, sensing="ideal")
    assert np.all(np.abs(ep.log["felt_force_x"]) < 1.0)
    assert np.array_equal(ctl.ring[ctl.head + 99, 9:], np.float32([ctl.felt.f, ctl.felt.mom]))


def test_controller_json_low_passes_the_dcm_reference_only(model_dir, tmp_path):
    """MODEL/controller.json's cut-off turns a step of the cloned xi_ref into a first-order response
    (63 % after one time constant 1 / (2 pi f)); W_ref passes unfiltered; the model's hash changes."""
    import json
    import shutil
    from types import SimpleNamespace

    from bipedbc.evaluation.protocol import model_id

    m = tmp_path / "filtered"
    shutil.copytree(model_dir, m)
    before = model_id(m)
    (m / "controller.json").write_text(json.dumps({"xi_ref_filter_hz": 8.0}))
    assert model_id(m) != before  # cached episodes of the unfiltered model are not reused
    ctl = BCController(m)
    est = SimpleNamespace(features=np.zeros(9))
    ctl._combine(est, np.array([0.0, 1.0, 0.0]), np.array([0.0, 60.0, 0.0]))  # the filter starts here
    ticks = round(1.0 / (2 * np.pi * 8.0) / 0.0018)
    for _ in range(ticks):  # xi_ref in equation 4's normalised units: z = 1 is the operator standing
        ctl._combine(est, np.array([0.1, 1.0, 0.0]), np.array([1.0, 60.0, 0.0]))
    assert 0.6 < ctl.last_xi_ref[0] / 0.1 < 0.66
    assert ctl.last_w_ref[0] == 1.0 and ctl.fallbacks == 0
    ctl._combine(est, np.array([0.1, -1.0, 0.0]), np.array([1.0, 60.0, 0.0]))  # an operator below the floor
    assert ctl.fallbacks == 1


def test_a_bad_controller_json_is_a_one_line_error(model_dir, tmp_path):
    import shutil

    m = tmp_path / "bad"
    shutil.copytree(model_dir, m)
    (m / "controller.json").write_text('{"xi_ref_filter_hz": -3}')
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "simulate", "--controller", "bc", "--model", str(m),
                        "--duration", "0.1", "--no-figure", "--out", str(tmp_path / "sim")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1 and "controller.json" in r.stderr


def test_install_pretrained_carries_the_controller_settings(tmp_path):
    import shutil

    from bipedbc.control.bc.model_dir import resolve_model
    from bipedbc.studies.reproduce import install_pretrained

    src = tmp_path / "src"
    shutil.copytree(resolve_model("pretrained"), src)
    (src / "controller.json").write_text('{"xi_ref_filter_hz": 5.0}')
    dest = install_pretrained(src, tmp_path / "dest")
    assert BCController(dest).settings["xi_ref_filter_hz"] == 5.0
    (src / "controller.json").unlink()
    install_pretrained(src, dest)  # a model without settings leaves none behind
    assert BCController(dest).settings["xi_ref_filter_hz"] == 0.0


def test_the_suite_splits_fallback_ticks_by_episode_outcome(model_dir, tmp_path):
    """A NaN model runs on the FRC fallback every tick: its pulse search counts fallbacks both in the
    episodes it survives (below the threshold) and in the ones it loses."""
    from bipedbc.evaluation.protocol import SuiteConfig, build_cases
    from bipedbc.evaluation.suite import run_cases

    broken = _nan_copy(model_dir, tmp_path / "broken")
    cfg = SuiteConfig(controllers=("bc",), model=str(broken), widths_ms=(100,), series_widths_ms=(), parts=("pulses",))
    (case,) = build_cases(cfg)
    r = run_cases([case], cfg, tmp_path / "ev", workers=1, progress=False)[case.key]
    assert r["contact_loss_N"] is not None and 0 < r["bc_fallbacks_survived"] < r["bc_fallbacks"]


def test_one_physical_bound_for_predictions_and_labels_pinned_on_both_sides():
    """The guard's bounds from the QP's limits, restated by hand: both feet at 150 N with friction 0.8 give
    |F_x| <= 240 N and F_z <= 300 N; the longest lever (half the 0.18 m stance plus 0.8 x the 0.40 m CoM
    height) gives |M_y| <= 300 x 0.41 = 123 N·m. Just inside each bound passes, just outside fails, for the
    per-tick guard and for the vectorised dataset check alike."""
    from bipedbc.control.bc.guard import WRENCH_BOUNDS, XI_REF_BOUNDS, labels_are_physical, prediction_is_physical

    np.testing.assert_allclose(WRENCH_BOUNDS, (240.0, 300.0, 123.0), rtol=1e-12)
    assert XI_REF_BOUNDS[:2] == (3.0, 2.0)
    xi_ok, w_ok = np.array([0.0, 1.0, 0.0]), np.array([0.0, 59.0, 0.0])
    assert prediction_is_physical(xi_ok, w_ok)
    bx, bz, bm = WRENCH_BOUNDS
    cy = XI_REF_BOUNDS[2]

    def beyond(b):
        return np.nextafter(b, np.copysign(np.inf, b))
    # every bound is inclusive but xi_z's lower one: the bound itself passes, the next float beyond it fails
    cases = [(None, 0, bx, beyond(bx)), (None, 0, -bx, beyond(-bx)), (None, 1, bz, beyond(bz)),
             (None, 1, 0.0, -1e-300), (None, 2, bm, beyond(bm)), (None, 2, -bm, beyond(-bm)),
             (0, None, 3.0, beyond(3.0)), (0, None, -3.0, beyond(-3.0)), (1, None, 2.0, beyond(2.0)),
             (1, None, 1e-300, 0.0), (2, None, cy, beyond(cy)), (2, None, -cy, beyond(-cy))]
    rows_xi, rows_w, expected = [], [], []
    for xi_axis, w_axis, inside, outside in cases:
        for value, ok in ((inside, True), (outside, False)):
            xi, w = xi_ok.copy(), w_ok.copy()
            if xi_axis is not None:
                xi[xi_axis] = value
            else:
                w[w_axis] = value
            assert prediction_is_physical(xi, w) is ok, (xi, w)
            rows_xi.append(xi), rows_w.append(w), expected.append(ok)
    rows_xi.append(np.array([np.nan, 1.0, 0.0])), rows_w.append(w_ok), expected.append(False)
    assert not prediction_is_physical(rows_xi[-1], w_ok)
    rows_xi.append(xi_ok), rows_w.append(np.array([np.nan, 59.0, 0.0])), expected.append(False)
    assert not prediction_is_physical(xi_ok, rows_w[-1])
    rows_xi.append(xi_ok), rows_w.append(w_ok), expected.append(True)  # a good row after the bad ones stays good
    assert labels_are_physical(np.array(rows_xi), np.array(rows_w)).tolist() == expected


def test_shipped_models_by_name_and_the_student_is_the_smaller_one():
    """``pretrained`` is the model a study shipped, ``pretrained-student`` the small model distilled from a bigger one;
    an unknown shipped name is a one-line error naming it. The student's first layers read 26 rows, not 100."""
    from bipedbc.control.bc.model_dir import ModelDir, read_meta, resolve_model
    from bipedbc.core.errors import ModelError

    teacher, student = ModelDir("pretrained").require(), ModelDir("pretrained-student").require()
    assert student.path != teacher.path and student.path.name == "pretrained_student"
    for net in ("dcm", "w"):
        s, t = read_meta(student.net(net), None), read_meta(teacher.net(net), None)
        assert s["feature_names"] == t["feature_names"] and s["window"] == t["window"] == 100
        assert s["arch"]["stride"] == 4 and t["arch"].get("stride", 1) == 1
        assert max(s["arch"]["fc_layers"]) <= 128 < max(t["arch"]["fc_layers"])
    full = ModelDir("pretrained-full").require()  # the paper-scale model shipped before, kept by name
    assert full.path.name == "pretrained_full"
    for net in ("dcm", "w"):
        f, t = read_meta(full.net(net), None)["arch"], read_meta(teacher.net(net), None)["arch"]
        assert (f["fc_layers"], f["inputs"], f.get("stride", 1)) == (t["fc_layers"], t["inputs"], t.get("stride", 1))
    with pytest.raises(ModelError, match="shipped model pretrained-nothing is missing"):
        resolve_model("pretrained-nothing")


def test_the_controller_normalises_its_inputs_as_training_did(model_dir, demos_seed1):
    """The normaliser restated from its contract, on the training episodes read straight from the file (the
    episodes whose own split attribute is ``train``): inputs z-scored per feature with the training mean and
    standard deviation; outputs mapped back from [-0.9, 0.9] over the training targets' range. The network
    on inputs normalised by hand gives what the controller's fused ONNX graph and the PyTorch model give on
    the raw window; and the training windows are the raw ones normalised the same way."""
    import h5py

    from bipedbc.control.bc.model_dir import ModelDir
    from bipedbc.control.bc.nets import BCNets
    from bipedbc.learning.artifact import load_net
    from bipedbc.learning.windows import Normalizer, WindowSet, load_split

    data = demos_seed1
    with h5py.File(data, "r") as f:
        eps = [f["data"][n] for n in sorted(f["data"]) if f["data"][n].attrs["split"] == "train"]
        feats = [g["robot_features"][()].astype(np.float32) for g in eps]
        targets = {net: np.concatenate([g[key][()] for g in eps]) for net, key in (("dcm", "xi_ref"), ("w", "W_ref"))}
    x = np.concatenate(feats).astype(np.float64)
    mean, std = x.mean(axis=0), np.maximum(x.std(axis=0), 1e-6)
    raw = np.stack([feats[0][k:k + 100] for k in (0, 250, len(feats[0]) - 100)]).astype(np.float32)
    xi, w = BCNets(ModelDir(model_dir)).batch(raw)
    for net, got in (("dcm", xi), ("w", w)):
        y = targets[net].astype(np.float64)
        lo, hi = y.min(axis=0), y.max(axis=0)
        center, half = (hi + lo) / 2, np.maximum((hi - lo) / 2, 1e-6) / 0.9
        loaded = load_net(model_dir / net)
        with torch.no_grad():
            z = loaded.module(torch.from_numpy(((raw - mean) / std).astype(np.float32))).numpy()
        expected = z * half + center
        tol = 1e-4 * max(1.0, np.abs(expected).max())
        np.testing.assert_allclose(got, expected, atol=tol)
        np.testing.assert_allclose(loaded.predict(raw), expected, atol=tol)
    split = load_split(data, "train", "w")
    windows, _ = WindowSet(split, Normalizer.fit(split)).batch(np.array([len(feats[0]) - 1]))
    # float32 data: the CoM height (0.4 m, spread 7e-5 m) is resolved to 3e-8 m, 5e-4 of its spread
    np.testing.assert_allclose(windows[0], (feats[0][-100:] - mean) / std, atol=1e-3)


def _scaled_copy(model_dir, dest, factor: float):
    """A copy whose output layers are ``factor`` times larger: finite predictions far beyond the guard's bounds."""
    def scale(weights):
        last = list(k for k in weights if k.endswith(".weight"))[-1].rsplit(".", 1)[0]  # state dicts keep layer order
        for k in (f"{last}.weight", f"{last}.bias"):
            weights[k] = weights[k] * factor + (factor if k.endswith("bias") else 0.0)
        return weights

    return _changed_copy(model_dir, dest, scale)


@pytest.mark.parametrize("variant", ["broken", "huge", "filtered", "plain"])
def test_batched_bc_equals_serial_through_the_guard_and_the_filter(model_dir, tmp_path, variant):
    """The batched controller's own paths, robot by robot equal to the serial episodes: the guard's fallback (a
    NaN model, or finite predictions far out of bounds: FRC's wrench every tick), the low-pass on xi_ref
    (controller.json) and the plain tiny model (the guard rejects some ticks of some robots), with episodes that
    end at different ticks (a push beyond the limit stops its episode early and the batch drops that robot)."""
    import json
    import shutil

    from bipedbc.evaluation.threshold import FAILURE_EVENTS
    from bipedbc.rollout.batch import run_batch

    if variant == "broken":
        m = _nan_copy(model_dir, tmp_path / "m")
    elif variant == "huge":
        m = _scaled_copy(model_dir, tmp_path / "m", 1e4)
    elif variant == "plain":
        m = model_dir
    else:
        m = tmp_path / "m"
        shutil.copytree(model_dir, m)
        (m / "controller.json").write_text(json.dumps({"xi_ref_filter_hz": 8.0}))
    pushes = [[parse_push(f"square:amp={a},width=0.1,start=0.3")] for a in (5, 60, 20)]
    seeds, rule = [1, 2, 3], {"stop_after_loss": 0.0, "stop_on": FAILURE_EVENTS}
    batch = run_batch("bc", pushes, 1.2, seeds=seeds, model_dir=m, batch=3, **rule)
    for p, seed, b in zip(pushes, seeds, batch, strict=True):
        one = run_episode("bc", p, 1.2, seed=seed, record=False, model_dir=m, **rule).summary
        assert same_summary(b, one)
    assert len({b["simulated_s"] for b in batch}) > 1  # robots left the batch at different ticks
    if variant in ("broken", "huge"):
        assert [b["bc_fallbacks"] for b in batch] == [round(b["simulated_s"] / 0.0018) for b in batch]


def test_bc_controllers_batch_together_only_with_the_same_model(model_dir, tmp_path):
    import shutil

    other = tmp_path / "other"
    shutil.copytree(model_dir, other)
    a, b, c = BCController(model_dir), BCController(model_dir), BCController(other)
    together = a.batch_of([a, b])
    assert isinstance(together, BCController) and together.batch == 2 and together.model_dir == a.model_dir
    assert a.batch_of([a, c]) is None
    from bipedbc.control.frc import make_frc

    assert a.batch_of([a, make_frc("frc")]) is None


def test_a_round_of_several_initialisations_answers_the_mean_of_its_members(tmp_path, demos_seed1):
    """``reproduce --ensemble 2``'s training step at the tiny size: a round trains two members (the round's own seed
    and one 1000 apart), its fused graph answers the mean of the two, window by window, and member 0 is the very
    round an ensemble of one trains (the same weights)."""
    import json
    from dataclasses import replace

    from bipedbc.control.bc.model_dir import ModelDir
    from bipedbc.control.bc.nets import BCNets
    from bipedbc.studies.reproduce import SIZES, _train_rounds

    size = replace(SIZES["tiny"], ensemble=2)
    rounds = [(tmp_path / "ens", "robot+felt", 2, 0.0), (tmp_path / "one", "robot+felt", 1, 0.0)]
    _train_rounds(demos_seed1, rounds, size, 3, lambda msg: None, workers=1, progress=False)
    members = [tmp_path / "ens" / "members" / m for m in ("m0", "m1")]
    assert json.loads((tmp_path / "ens" / "done.json").read_text())["members"] == 2
    for n in ("dcm", "w"):
        assert (members[0] / n / "weights.pt").read_bytes() == (tmp_path / "one" / n / "weights.pt").read_bytes()
        assert (members[0] / n / "weights.pt").read_bytes() != (members[1] / n / "weights.pt").read_bytes()
    nets = BCNets(ModelDir(tmp_path / "ens"))
    assert nets.kind == "onnx_fused" and nets.felt
    windows = np.random.default_rng(0).normal(0.0, 0.05, (8, 100, len(nets.feature_names))).astype(np.float32)
    (xa, wa), (xb, wb) = (BCNets(ModelDir(m)).batch(windows) for m in members)
    xe, we = nets.batch(windows)
    np.testing.assert_allclose(xe, (xa + xb) / 2, atol=1e-5)
    np.testing.assert_allclose(we, (wa + wb) / 2, atol=1e-4)
