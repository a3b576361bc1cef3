"""One training run, step by step, on the small real dataset: what an epoch reports, how the learning rate decays,
when early stopping stops and which weights it keeps, which optimiser a config names, and what the run writes.

Every expected value is computed here from the windows and the model (a forward pass and a mean), never read
back from the training code. A learning rate of 0 keeps the weights fixed, so an epoch's reported loss is a
plain mean over the windows it drew and every validation loss is the same number: early stopping must then
keep the first epoch and stop after ``patience`` more."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest
import torch

from bipedbc.core.errors import ConfigError, ModelError
from bipedbc.core.params import TELEOP
from bipedbc.learning.config import ArchConfig, TrainConfig
from bipedbc.learning.train import TrainingRun, optimizer_for, train

TINY = ArchConfig("mlp", [8], "relu", "linear")
FROZEN = TrainConfig("mse", "adam", 0.0, 0.0, 256, epochs=10, patience=2, seed=0, max_train_windows=10 ** 6,
                     max_val_windows=10 ** 6)
"""lr 0: the weights never move."""


def _with(cfg: TrainConfig, **changes) -> TrainConfig:
    return TrainConfig(**{**cfg.__dict__, **changes})


def _mse_over(run: TrainingRun, windows, idx: np.ndarray) -> float:
    """The scaled MSE of the run's model over windows ``idx``, in one forward pass."""
    x, y = windows.batch(idx)
    with torch.no_grad():
        pred = run.model(torch.from_numpy(x)).numpy().astype(np.float64)
    s = run.axis_scale.numpy().astype(np.float64)
    return float(np.mean(((pred - y) * s) ** 2))


@pytest.fixture(scope="module")
def dataset(demos_seed1):
    return demos_seed1


def test_an_epoch_reports_the_mean_loss_over_every_window_it_drew(dataset, tmp_path):
    """With every training window drawn (the cap above their number) and the weights fixed, the epoch's loss is
    the mean over all of them, whatever the order and however the last batch falls short."""
    run = TrainingRun(dataset, "w", TINY, _with(FROZEN, batch_size=300), tmp_path)
    n = len(run.train_set)
    assert n % 300 != 0  # a short last batch
    expected = _mse_over(run, run.train_set, np.arange(n))
    assert run.train_epoch() == pytest.approx(expected, rel=1e-5)
    assert run.train_epoch() == pytest.approx(expected, rel=1e-5)  # reshuffled, the same windows


def test_an_epoch_draws_the_capped_number_of_distinct_windows(dataset, tmp_path):
    """Capped at k windows, an epoch's loss is the mean over k distinct windows: the loss of one window each is
    known, so the reported mean is the mean of some k of them, and two epochs draw different ones."""
    run = TrainingRun(dataset, "w", TINY, _with(FROZEN, max_train_windows=500, batch_size=64), tmp_path)
    x, y = run.train_set.batch(np.arange(len(run.train_set)))
    with torch.no_grad():
        pred = run.model(torch.from_numpy(x)).numpy().astype(np.float64)
    per_window = np.mean(((pred - y) * run.axis_scale.numpy()) ** 2, axis=1)
    first, second = run.train_epoch(), run.train_epoch()
    lo, hi = np.sort(per_window)[:500].mean(), np.sort(per_window)[-500:].mean()
    for loss in (first, second):
        assert lo <= loss <= hi
    assert first != second


def test_the_learning_rate_decays_as_lr_over_one_plus_decay_times_the_step(dataset, tmp_path):
    """Keras' inverse-time decay: after an epoch of k optimiser steps (one per batch, the last one short) the
    rate is lr / (1 + decay k); the history records it."""
    cfg = _with(FROZEN, lr=1e-3, decay=0.25, max_train_windows=1000, batch_size=300, epochs=1)
    run = TrainingRun(dataset, "w", TINY, cfg, tmp_path)
    run.run(progress=False)
    steps = math.ceil(1000 / 300)
    assert run.sched.get_last_lr()[0] == pytest.approx(1e-3 / (1 + 0.25 * steps), rel=1e-12)
    assert run.history[0]["lr"] == pytest.approx(1e-3 / (1 + 0.25 * steps), rel=1e-12)


def test_each_optimiser_is_the_one_named_with_its_documented_settings():
    params = [torch.nn.Parameter(torch.zeros(2))]
    sgd = optimizer_for(_with(FROZEN, optimizer="sgd", lr=0.5), params)
    assert type(sgd) is torch.optim.SGD
    assert sgd.param_groups[0]["lr"] == 0.5 and sgd.param_groups[0]["momentum"] == 0.9
    rms = optimizer_for(_with(FROZEN, optimizer="rmsprop", lr=0.25), params)
    assert type(rms) is torch.optim.RMSprop and rms.param_groups[0]["lr"] == 0.25
    adam = optimizer_for(_with(FROZEN, optimizer="adam", lr=0.125), params)
    assert type(adam) is torch.optim.Adam and adam.param_groups[0]["lr"] == 0.125


def test_without_improvement_the_run_keeps_the_first_epoch_and_stops_after_patience_more(dataset, tmp_path):
    """lr 0: every validation loss is the first one, which is never beaten (a tie is no improvement), so with
    patience 2 the run stops after epoch 3 of 10. The weights file, the meta file, the history, the checkpoint,
    the callback and the returned summary all say so."""
    calls = []
    run = TrainingRun(dataset, "w", TINY, FROZEN, tmp_path)
    expected = _mse_over(run, run.val_set, run.val_idx)
    out = run.run(progress=False, on_epoch=lambda e, v: calls.append((e, v)))
    assert out == {"net": "w", "epochs": 3, "best_epoch": 1, "val_loss": pytest.approx(expected, rel=1e-5),
                   "out": str(tmp_path)}
    assert [c[0] for c in calls] == [1, 2, 3] and all(v == calls[0][1] for _, v in calls)
    assert [h["epoch"] for h in run.history] == [1, 2, 3]
    for h in run.history:
        assert h["val_loss"] == pytest.approx(expected, rel=1e-5) and h["lr"] == 0.0
        assert h["train_loss"] == pytest.approx(_mse_over(run, run.train_set, np.arange(len(run.train_set))),
                                                rel=1e-5)
    meta = json.loads((tmp_path / "model.json").read_text())
    assert meta["best_epoch"] == 1 and meta["val_loss"] == pytest.approx(expected, rel=1e-5)
    assert len(meta["history"]) == 1  # written when epoch 1 was the best, not since
    assert meta["dataset_path"] == str(dataset) and meta["residual_gamma"] is None
    assert meta["coupling"] == {"K": list(TELEOP.K), "dcm_filter_hz": TELEOP.dcm_filter_hz,
                                "dcm_filter_axes": TELEOP.dcm_filter_axes}  # the loop the demonstrations ran
    ck = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert (ck["epoch"], ck["best_epoch"], ck["bad"]) == (3, 1, 2)


def test_patience_one_still_trains_one_epoch_and_patience_zero_trains_none(dataset, tmp_path):
    (tmp_path / "one").mkdir()
    (tmp_path / "none").mkdir()
    one = TrainingRun(dataset, "w", TINY, _with(FROZEN, patience=1), tmp_path / "one").run(progress=False)
    assert (one["epochs"], one["best_epoch"]) == (2, 1)
    none = TrainingRun(dataset, "w", TINY, _with(FROZEN, patience=0), tmp_path / "none").run(progress=False)
    assert (none["epochs"], none["best_epoch"], none["val_loss"]) == (0, -1, float("inf"))


def test_the_weights_file_holds_the_best_validation_epoch(dataset, tmp_path):
    """Learning: each epoch's weights are caught by the callback; the file holds those of the epoch with the
    lowest validation loss, and the summary names that epoch and its loss."""
    cfg = _with(FROZEN, lr=3e-3, epochs=4, patience=10, max_train_windows=2000)
    run = TrainingRun(dataset, "w", TINY, cfg, tmp_path)
    seen = {}
    out = run.run(progress=False, on_epoch=lambda e, v: seen.__setitem__(e, ({k: t.clone() for k, t in
                                                                             run.model.state_dict().items()}, v)))
    best = min(seen, key=lambda e: seen[e][1])
    assert out["best_epoch"] == best and out["val_loss"] == seen[best][1] and out["epochs"] == 4
    saved = torch.load(tmp_path / "weights.pt", weights_only=True)
    for k, t in saved.items():
        torch.testing.assert_close(t, seen[best][0][k], rtol=0, atol=0)
    assert seen[1][1] > seen[best][1] or best == 1


def test_a_run_that_diverges_stops_with_a_model_error(dataset, tmp_path):
    cfg = _with(FROZEN, optimizer="sgd", lr=1e30, epochs=3, max_train_windows=2000)
    with pytest.raises(ModelError, match=r"training diverged at epoch 1 \(validation loss"):
        TrainingRun(dataset, "w", TINY, cfg, tmp_path).run(progress=False)


def test_evaluate_gives_the_rmse_of_each_axis_in_physical_units(dataset, tmp_path):
    """Against the targets as stored in the file (newtons), over more windows than one evaluation chunk."""
    run = TrainingRun(dataset, "w", TINY, FROZEN, tmp_path)
    idx = np.arange(len(run.train_set))
    assert len(idx) > 4096
    loss, rmse = run.evaluate(run.train_set, idx)
    assert loss == pytest.approx(_mse_over(run, run.train_set, idx), rel=1e-5)
    x, _ = run.train_set.batch(idx)
    with torch.no_grad():
        pred = run.model(torch.from_numpy(x)).numpy().astype(np.float64)
    with h5py.File(dataset, "r") as f:
        names = [n.decode() for n in f["mask"]["train"][()]]
        raw = np.concatenate([f["data"][n]["W_ref"][()] for n in names])
    physical = pred * run.norm.y_half_range.astype(np.float64) + run.norm.y_center.astype(np.float64)
    np.testing.assert_allclose(rmse, np.sqrt(np.mean((physical - raw) ** 2, axis=0)), rtol=1e-4, atol=1e-6)
    weighted = TrainingRun(dataset, "w", TINY, _with(FROZEN, axis_weighting="variance"), tmp_path / "v")
    assert not np.allclose(weighted.axis_scale.numpy(), 1.0)  # the loss is of the errors times each axis' factor
    few = np.arange(0, len(idx), 7)
    assert weighted.evaluate(weighted.train_set, few)[0] == pytest.approx(
        _mse_over(weighted, weighted.train_set, few), rel=1e-5)


def test_only_a_residual_dcm_run_learns_a_residual_and_the_validation_draw_is_fixed_by_the_seed(dataset, tmp_path):
    plain = TrainingRun(dataset, "dcm", TINY, FROZEN, tmp_path / "a")
    w_residual = TrainingRun(dataset, "w", TINY, _with(FROZEN, dcm_residual=True), tmp_path / "b")
    assert plain.residual_gamma is None and w_residual.residual_gamma is None
    capped = _with(FROZEN, max_val_windows=100)
    a = TrainingRun(dataset, "w", TINY, capped, tmp_path / "c").val_idx
    b = TrainingRun(dataset, "w", TINY, capped, tmp_path / "d").val_idx
    np.testing.assert_array_equal(a, b)
    assert len(a) == 100 and np.all(np.diff(a) > 0)


def test_train_refuses_a_used_directory_and_creates_a_missing_one(dataset, tmp_path):
    used = tmp_path / "used"
    used.mkdir()
    (used / "notes.txt").write_text("someone's")
    with pytest.raises(ConfigError, match="is not empty"):
        train(dataset, "w", TINY, _with(FROZEN, epochs=1), used, progress=False)
    out = train(dataset, "w", TINY, _with(FROZEN, epochs=1), tmp_path / "deep" / "new", progress=False)
    assert out["epochs"] == 1 and (tmp_path / "deep" / "new" / "weights.pt").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert train(dataset, "w", TINY, _with(FROZEN, epochs=1), empty, progress=False)["epochs"] == 1


@pytest.fixture(scope="module")
def residual_felt_dcm(dataset, tmp_path_factory):
    """A DCM Net that reads the felt wrench too (12 features) and learns the residual: the widest inference path."""
    out = tmp_path_factory.mktemp("residual_felt")
    cfg = _with(FROZEN, lr=3e-3, epochs=1, max_train_windows=512, max_val_windows=256, dcm_residual=True)
    train(dataset, "dcm", ArchConfig("mlp", [8], "relu", "linear", inputs="robot+felt"), cfg, out, progress=False)
    return out


def _raw_windows(dataset, n_features: int) -> np.ndarray:
    """Three real windows of 100 rows (physical units, float64) from the first training episode, the newest row
    of one moved away from the rows before it."""
    with h5py.File(dataset, "r") as f:
        name = sorted(n for n in f["data"] if f["data"][n].attrs["split"] == "train")[0]
        x = f["data"][name]["robot_features"][()].astype(np.float64)
        if n_features == 12:
            x = np.concatenate([x, f["data"][name]["felt_wrench"][()].astype(np.float64)], axis=1)
    raw = np.stack([x[k:k + 100] for k in (0, 300, 600)])
    raw[1, -1, 6:9] += [0.01, 0.002, 0.03]
    return raw


def test_inference_normalises_in_float32_as_the_graph_on_the_robot_does(residual_felt_dcm, dataset):
    """The saved net, fed float64 windows, answers exactly as when fed the same windows rounded to float32 (the
    ONNX graph's input); its answer is the net's output on (x - mean) / std, scaled back, plus gamma times the
    newest row's DCM columns; float64 evaluation agrees to float32 rounding and leaves the float32 net as it was."""
    from bipedbc.control.scaling import scale_factors
    from bipedbc.learning.artifact import export_onnx, load_net

    net = load_net(residual_felt_dcm)
    raw = _raw_windows(dataset, 12)
    p32 = net.predict(raw)
    assert p32.dtype == np.float32  # as trained, residual included
    np.testing.assert_array_equal(p32, net.predict(raw.astype(np.float32)))
    gamma = np.asarray(scale_factors().gamma, dtype=np.float64)
    n = net.norm
    z = (raw - n.x_mean.astype(np.float64)) / n.x_std.astype(np.float64)
    with torch.no_grad():
        y = net.module(torch.from_numpy(z.astype(np.float32))).numpy().astype(np.float64)
    expected = y * n.y_half_range + n.y_center + gamma * raw[:, -1, 6:9]
    np.testing.assert_allclose(p32, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(net.predict_float64(raw), expected, rtol=1e-5, atol=1e-6)
    assert all(p.dtype == torch.float32 for p in net.module.parameters())
    np.testing.assert_array_equal(net.predict(raw), p32)
    from bipedbc.control.bc.onnx_runtime import onnx_session

    session = onnx_session(export_onnx(residual_felt_dcm))
    onnx_out = session.run(None, {"window": raw.astype(np.float32)})[0]
    np.testing.assert_allclose(onnx_out, expected, rtol=1e-5, atol=1e-5)


def test_export_refuses_an_unknown_precision_and_float64_for_a_net_onnx_runtime_cannot_run(residual_felt_dcm,
                                                                                          tmp_path):
    from bipedbc.learning.artifact import export_onnx

    with pytest.raises(ConfigError) as e:
        export_onnx(residual_felt_dcm, "float16")
    assert str(e.value) == "precision must be float32 or float64, not 'float16'"


def _saved_net(out, net: str, arch: ArchConfig, window: int = 100, seed: int = 0):
    """A saved untrained net (conftest.saved_net) whose normaliser puts its answers near a standing robot's W."""
    from conftest import saved_net

    from bipedbc.core.features import INPUT_SETS
    from bipedbc.learning.windows import Normalizer

    n = len(INPUT_SETS[arch.inputs])
    rng = np.random.default_rng(seed)
    norm = Normalizer(rng.normal(0, 0.1, n).astype(np.float32), np.full(n, 0.5, np.float32),
                      np.array([0.0, 29.4, 0.0], np.float32), np.array([20.0, 1.0, 2.0], np.float32))
    return saved_net(out, net, arch, norm, window, seed)


def test_the_fused_graph_runs_a_batch_and_names_its_input_and_outputs(tmp_path, dataset):
    """bc.onnx: "window" (B, 100, F) in, "xi_ref" and "W_ref" (B, 3) out, each what its own net predicts; the
    per-net graph: "window" in, "target" out. Both take any batch size."""
    from bipedbc.control.bc.onnx_runtime import onnx_session
    from bipedbc.learning.artifact import export_fused_onnx, export_onnx, load_net

    _saved_net(tmp_path / "m" / "dcm", "dcm", TINY, seed=1)
    _saved_net(tmp_path / "m" / "w", "w", TINY, seed=2)
    raw = _raw_windows(dataset, 9).astype(np.float32)
    session = onnx_session(export_fused_onnx(tmp_path / "m"))
    assert [i.name for i in session.get_inputs()] == ["window"]
    assert [o.name for o in session.get_outputs()] == ["xi_ref", "W_ref"]
    xi, w = session.run(None, {"window": raw})
    np.testing.assert_allclose(xi, load_net(tmp_path / "m" / "dcm").predict(raw), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(w, load_net(tmp_path / "m" / "w").predict(raw), rtol=1e-5, atol=1e-5)
    single = onnx_session(export_onnx(tmp_path / "m" / "w"))
    assert [i.name for i in single.get_inputs()] == ["window"] and [o.name for o in single.get_outputs()] == ["target"]
    np.testing.assert_allclose(single.run(None, {"window": raw})[0], w, rtol=1e-6, atol=1e-6)
    import onnx

    for graph in (tmp_path / "m" / "bc.onnx", tmp_path / "m" / "w" / "model.onnx"):  # what older runtimes on a
        assert [o.version for o in onnx.load(graph).opset_import if o.domain == ""] == [17]  # robot's computer run


def test_nets_that_do_not_fit_together_or_a_float64_graph_onnx_runtime_cannot_run_are_refused(tmp_path):
    from bipedbc.control.bc.model_dir import ModelMismatchError
    from bipedbc.learning.artifact import export_fused_onnx, export_onnx

    felt = ArchConfig("mlp", [8], "relu", "linear", inputs="robot+felt")
    _saved_net(tmp_path / "a" / "dcm", "dcm", felt)
    _saved_net(tmp_path / "a" / "w", "w", TINY)
    with pytest.raises(ModelMismatchError) as e:
        export_fused_onnx(tmp_path / "a")
    assert str(e.value) == f"{tmp_path / 'a'}: dcm and w nets take different inputs (robot+felt, robot)"
    _saved_net(tmp_path / "b" / "dcm", "dcm", TINY)
    _saved_net(tmp_path / "b" / "w", "w", TINY, window=50)
    with pytest.raises(ModelMismatchError) as e:
        export_fused_onnx(tmp_path / "b")
    assert str(e.value) == f"{tmp_path / 'b'}: dcm and w nets use different windows (100, 50)"
    from bipedbc.learning.artifact import export_ensemble_onnx

    with pytest.raises(ModelMismatchError) as e:  # a member that is no model is refused as the fused export does
        export_ensemble_onnx(tmp_path / "ens", [tmp_path / "b", tmp_path / "b"])
    assert str(e.value) == f"{tmp_path / 'b'}: dcm and w nets use different windows (100, 50)"
    lstm = _saved_net(tmp_path / "lstm", "w", ArchConfig("lstm_mlp", [8], "tanh", "linear", lstm_layers=1,
                                                         lstm_units=4))
    with pytest.raises(ConfigError) as e:
        export_onnx(lstm, "float64")
    assert str(e.value) == "float64 export is available for mlp only (ONNX Runtime has no float64 Conv or LSTM)"


def test_a_run_shows_its_progress_per_epoch_unless_told_not_to(dataset, tmp_path, capsys):
    """The bar (stderr): 'train w', epochs done of the total (a resumed run starts at its epoch), and each epoch's
    train, validation and best losses and the seconds so far. progress=False prints nothing."""
    import re

    cfg = _with(FROZEN, epochs=2, patience=10, max_train_windows=300)
    train(dataset, "w", TINY, cfg, tmp_path / "a")  # progress is the default
    err = capsys.readouterr().err
    assert "train w" in err and "1/2" in err and "2/2" in err and "epoch" in err
    seconds = re.findall(r"best=[0-9.e+-]+, s=(\d+), train=[0-9.e+-]+, val=[0-9.e+-]+", err)  # tqdm sorts keys
    assert seconds and all(int(x) < 600 for x in seconds)  # seconds since the run started
    assert "3/2" not in err and "4/2" not in err
    ck = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=True)
    ck["train"]["epochs"] = 4
    del ck["train"]["target_lead_s"]  # a checkpoint written before the field existed resumes with its default
    torch.save(ck, tmp_path / "a" / "checkpoint.pt")
    train(dataset, "w", TINY, _with(cfg, epochs=4), tmp_path / "a", resume=True)
    err = capsys.readouterr().err
    assert "2/4" in err and "4/4" in err and "0/4" not in err and "1/4" not in err
    meta = json.loads((tmp_path / "a" / "model.json").read_text())
    assert re.fullmatch(r"[0-9a-f]{16}", meta["dataset_fingerprint"])
    seen = []
    train(dataset, "w", TINY, cfg, tmp_path / "b", progress=False, on_epoch=lambda e, v: seen.append(e))
    assert capsys.readouterr().err == "" and seen == [1, 2]
    (tmp_path / "c").mkdir()
    TrainingRun(dataset, "w", TINY, _with(cfg, epochs=1), tmp_path / "c").run()  # the bar by default
    assert "1/1" in capsys.readouterr().err


def test_a_constant_target_with_float_jitter_keeps_weight_one_in_a_variance_weighted_run(dataset, tmp_path):
    """DCM Net's xi_ref z (1 in operator units) written with a float32 rounding jitter of one ulp (1.2e-7): the
    normaliser's range is at its floor, so the axis is constant (factor 1) although, normalised by that floor, the
    jitter has a spread like a real axis'; the varying axes are weighted by their spread."""
    import shutil

    jittered = tmp_path / "jitter.h5"
    shutil.copy(dataset, jittered)
    one_ulp = float(np.nextafter(np.float32(1.0), np.float32(2.0))) - 1.0
    with h5py.File(jittered, "r+") as f:
        for name in f["data"]:
            xi = f["data"][name]["xi_ref"]
            xi[:, 1] = 1.0 + one_ulp * (np.arange(xi.shape[0]) % 2)
    run = TrainingRun(jittered, "dcm", TINY, _with(FROZEN, axis_weighting="variance"), tmp_path / "run")
    assert run.norm.constant_axes().tolist() == [False, True, False]
    scale = run.axis_scale.numpy()
    assert scale[1] == 1.0 and scale[0] != 1.0 and scale[2] != 1.0


def test_position_augmentation_shifts_com_x_and_dcm_x_of_a_window_together_by_a_drawn_offset(dataset, tmp_path):
    """Each window's CoM x and DCM x (columns 0 and 6) move by one offset of the given spread (m), in normalised
    units; no other column moves."""
    run = TrainingRun(dataset, "w", TINY, _with(FROZEN, position_augmentation=0.01), tmp_path)
    off = run._position_offsets(20000)
    assert off.shape == (20000, 9) and off.dtype == np.float32
    metres = off * run.norm.x_std
    np.testing.assert_allclose(metres[:, 0], metres[:, 6], rtol=1e-5)
    assert np.all(off[:, [1, 2, 3, 4, 5, 7, 8]] == 0.0)
    assert metres[:, 0].std() == pytest.approx(0.01, rel=0.03) and abs(metres[:, 0].mean()) < 5e-4


def test_height_augmentation_shifts_com_z_and_dcm_z_of_a_window_together_and_a_negative_one_is_refused(dataset,
                                                                                                        tmp_path):
    """Each window's CoM z and DCM z (columns 1 and 7) move by one offset of the given spread (m); nothing else."""
    run = TrainingRun(dataset, "w", TINY, _with(FROZEN, height_augmentation=0.005), tmp_path)
    off = run._height_offsets(20000)
    metres = off * run.norm.x_std
    np.testing.assert_allclose(metres[:, 1], metres[:, 7], rtol=1e-5)
    assert np.all(off[:, [0, 2, 3, 4, 5, 6, 8]] == 0.0)
    assert metres[:, 1].std() == pytest.approx(0.005, rel=0.03) and abs(metres[:, 1].mean()) < 2.5e-4
    with pytest.raises(ConfigError, match="height_augmentation must be a number >= 0"):
        TrainConfig.from_dict({"height_augmentation": -0.01})


def test_the_three_losses_are_the_named_ones():
    """mse; Huber with delta 1 (quadratic within 1, linear beyond); log-cosh, restated as log(cosh(e))."""
    from bipedbc.learning.train import loss_fn

    e = torch.tensor([-3.0, -0.5, 0.0, 0.2, 2.5], dtype=torch.float64)
    zero = torch.zeros_like(e)
    assert float(loss_fn("mse")(e, zero)) == pytest.approx(float(torch.mean(e ** 2)))
    huber = torch.where(e.abs() <= 1.0, 0.5 * e ** 2, e.abs() - 0.5)
    assert float(loss_fn("huber")(e, zero)) == pytest.approx(float(huber.mean()))
    assert float(loss_fn("logcosh")(e, zero)) == pytest.approx(float(torch.log(torch.cosh(e)).mean()), rel=1e-12)
    assert float(loss_fn("logcosh")(zero, e)) == pytest.approx(float(torch.log(torch.cosh(e)).mean()), rel=1e-12)
    a = torch.tensor([1.0, -2.0, 0.5, 3.0, -0.25], dtype=torch.float64)
    assert float(loss_fn("logcosh")(a, e)) == pytest.approx(float(torch.log(torch.cosh(a - e)).mean()), rel=1e-12)
    assert float(loss_fn("mse")(a, e)) == pytest.approx(float(torch.mean((a - e) ** 2)))


def _episode_arrays(rng, n: int) -> dict:
    """A short episode of a standing operator: every array the dataset holds, labels within the guard."""
    return {"t": np.arange(n) * 0.0018, "robot_features": rng.normal(0, 0.01, (n, 9)), "F_ext": np.zeros(n),
            "xi_R": np.zeros((n, 3)), "xi_H": np.zeros((n, 3)), "W_H": np.zeros((n, 3)), "W_D": np.zeros((n, 3)),
            "xi_ref": np.tile([0.0, 1.0, 0.0], (n, 1)) + rng.normal(0, 0.01, (n, 3)),
            "W_ref": np.tile([0.0, 58.9, 0.0], (n, 1)) + rng.normal(0, 1, (n, 3)), "felt_wrench": np.zeros((n, 2))}


def test_one_training_window_is_enough_to_run(tmp_path):
    """A training split of a single one-sample episode (seed 1 puts episode 0 in train, 1 in valid) trains."""
    from bipedbc.core.features import FEATURE_NAMES
    from bipedbc.data.dataset import DatasetWriter

    path = tmp_path / "one.h5"
    w = DatasetWriter(path, {"seed": 1, "sample_period_s": 0.0018, "feature_names": list(FEATURE_NAMES)})
    rng = np.random.default_rng(0)
    for i, n in enumerate((1, 6)):
        w.write_episode(i, _episode_arrays(rng, n), {"seed": i, "balance_lost": False})
    w.close()
    (tmp_path / "run").mkdir()
    run = TrainingRun(path, "w", TINY, _with(FROZEN, epochs=1), tmp_path / "run")
    assert (len(run.train_set), len(run.val_set)) == (1, 6)
    assert run.run(progress=False)["epochs"] == 1


def test_splits_and_loss_factors_are_float32_as_the_networks_take_them(dataset):
    from bipedbc.control.scaling import scale_factors
    from bipedbc.learning.train import axis_scale
    from bipedbc.learning.windows import load_split

    gamma = [float(g) for g in scale_factors().gamma]
    for split in (load_split(dataset, "train", "w"), load_split(dataset, "train", "dcm", gamma),
                  load_split(dataset, "valid", "dcm", gamma, "robot+felt")):
        assert all(a.dtype == np.float32 for a in split.features + split.targets)
    y = np.random.default_rng(0).normal(size=(50, 3))
    for weighting in ("range", "variance"):
        assert axis_scale(y, weighting).dtype == np.float32


def test_load_net_refuses_what_does_not_fit_in_one_line_and_reads_what_it_was_given(tmp_path):
    import pickle

    from bipedbc.control.bc.model_dir import ModelMismatchError
    from bipedbc.learning.artifact import load_net

    short = _saved_net(tmp_path / "short", "w", TINY, window=50)
    net = load_net(short)
    assert (net.net, net.window, net.path, net.train) == ("w", 50, short, TrainConfig())
    assert net.module(torch.zeros(2, 50, 9)).shape == (2, 3)
    with pytest.raises(ModelMismatchError, match=r"trained on dataset fp, not other$"):
        load_net(short, fingerprint="other")
    bare = _saved_net(tmp_path / "bare", "w", TINY)
    (bare / "weights.pt").unlink()
    with pytest.raises(ModelMismatchError) as e:
        load_net(bare)
    assert str(e.value) == f"{bare}: not a saved model (model.json and weights.pt expected)"
    wrong = _saved_net(tmp_path / "wrong", "w", TINY)
    torch.save(build_other(), wrong / "weights.pt")
    with pytest.raises(ModelMismatchError) as e:
        load_net(wrong)
    assert str(e.value).startswith(f"{wrong}: weights do not match the architecture (Error(s) in loading")
    assert "\n" not in str(e.value)
    odd = _saved_net(tmp_path / "odd", "w", TINY)
    meta = json.loads((odd / "model.json").read_text())
    del meta["normalizer"]
    (odd / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelMismatchError) as e:
        load_net(odd)
    assert str(e.value).startswith(f"{odd / 'model.json'}: unreadable model description (")
    evil = _saved_net(tmp_path / "evil", "w", TINY)
    torch.save({"payload": _NotATensor()}, evil / "weights.pt")
    with pytest.raises(pickle.UnpicklingError):
        load_net(evil)


class _NotATensor:
    """An arbitrary object in a weights file: what weights-only loading must refuse."""


def build_other():
    """Weights of another architecture (two hidden layers)."""
    from bipedbc.learning.models import build

    return build(ArchConfig("mlp", [8, 8], "relu", "linear")).state_dict()


def test_augmentation_shifts_each_window_by_its_own_constant_and_without_it_nothing_is_drawn(dataset, tmp_path):
    plain = TrainingRun(dataset, "w", TINY, FROZEN, tmp_path / "plain")
    x, _ = plain.train_set.batch(np.arange(64))
    state = plain.rng.bit_generator.state
    assert plain.augment(x) is x and plain.rng.bit_generator.state == state
    for kw, column in (({"bias_augmentation": 0.5}, 0), ({"position_augmentation": 0.005}, 0),
                       ({"height_augmentation": 0.005}, 1)):
        run = TrainingRun(dataset, "w", TINY, _with(FROZEN, **kw), tmp_path / next(iter(kw)))
        shift = run.augment(x) - x
        np.testing.assert_allclose(shift, np.repeat(shift[:, :1], x.shape[1], axis=1), atol=1e-6)  # per window
        assert len({round(float(v), 6) for v in shift[:, 0, column]}) == 64  # each window its own draw
    variance = TrainingRun(dataset, "w", TINY, _with(FROZEN, axis_weighting="variance"), tmp_path / "var")
    assert variance.train_epoch() == pytest.approx(
        _mse_over(variance, variance.train_set, np.arange(len(variance.train_set))), rel=1e-5)


def test_a_run_trains_and_validates_on_the_operators_it_is_told_to(tmp_path):
    """Seed 1 puts episodes 0 and 3 in train, 1 and 9 in valid; 0 and 1 were recorded by a person, 3 and 9 by the
    synthetic operator. operator=synthetic trains on 3 and validates on 9 alone; all takes both of each."""
    from bipedbc.core.features import FEATURE_NAMES
    from bipedbc.data.dataset import DatasetWriter, split_of

    path = tmp_path / "mixed.h5"
    w = DatasetWriter(path, {"seed": 1, "sample_period_s": 0.0018, "feature_names": list(FEATURE_NAMES)})
    rng = np.random.default_rng(1)
    lengths = {0: 7, 1: 5, 3: 9, 9: 4}
    assert [split_of(1, i) for i in lengths] == ["train", "valid", "train", "valid"]
    for i, n in lengths.items():
        w.write_episode(i, _episode_arrays(rng, n),
                        {"seed": i, "balance_lost": False, **({"operator_kind": "human"} if i < 2 else {})})
    w.close()
    for operator, sizes in (("synthetic", (9, 4)), ("human", (7, 5)), ("all", (7 + 9, 5 + 4))):
        (tmp_path / operator).mkdir()
        run = TrainingRun(path, "w", TINY, _with(FROZEN, operator=operator), tmp_path / operator)
        assert (len(run.train_set), len(run.val_set)) == sizes, operator


def test_an_exactly_constant_axis_keeps_factor_one_whatever_the_mask_says():
    """The mask of the normaliser's constant axes adds to the spread test; it never makes a constant axis vary."""
    from bipedbc.learning.train import axis_scale

    y = np.random.default_rng(3).normal(size=(200, 3))
    y[:, 1] = 0.25
    for mask in (None, np.zeros(3, bool), np.array([False, True, False])):
        s = axis_scale(y, "variance", mask)
        assert s[1] == 1.0 and np.all(np.isfinite(s))


def test_a_target_lead_trains_on_the_operator_command_that_many_samples_later(dataset, tmp_path):
    """TrainConfig.target_lead_s: window k's target is the one ``lead`` samples later in its episode (the last held
    at the end), what the run draws its windows against, recorded with the model; a lead outside 0-1 s is refused."""
    from bipedbc.learning.windows import dataset_schema, lead_samples, load_split

    lead = lead_samples(0.06, dataset_schema(dataset)["sample_period_s"])
    assert lead == round(0.06 / 0.0018) == 33
    plain, led = load_split(dataset, "train", "w"), load_split(dataset, "train", "w", lead=lead)
    for y, z in zip(plain.targets, led.targets, strict=True):
        n = len(y)
        np.testing.assert_array_equal(z[:max(0, n - lead)], y[lead:])
        np.testing.assert_array_equal(z[max(0, n - lead):], np.repeat(y[-1:], min(n, lead), axis=0))
    assert any(not np.array_equal(y, z) for y, z in zip(plain.targets, led.targets, strict=True))
    run = TrainingRun(dataset, "w", TINY, _with(FROZEN, epochs=1, target_lead_s=0.06), tmp_path)
    np.testing.assert_array_equal(run.train_set.targets, np.concatenate([run.norm.y(z) for z in led.targets]))
    run.run(progress=False)
    assert json.loads((tmp_path / "model.json").read_text())["train"]["target_lead_s"] == 0.06
    for bad in (-0.01, 1.5, "60"):
        with pytest.raises(ConfigError, match="target_lead_s"):
            TrainConfig.from_dict({"target_lead_s": bad})
