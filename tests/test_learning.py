"""Behaviour-cloning networks on a small real dataset: windows, the three architectures, training
lowers the loss, save/load, mismatch refusal, resume, ONNX parity."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from bipedbc.control.bc.model_dir import ModelMismatchError
from bipedbc.learning.artifact import load_net
from bipedbc.learning.config import ArchConfig, ConvBlock, TrainConfig
from bipedbc.learning.models import build
from bipedbc.learning.onnx_check import export_and_check
from bipedbc.learning.train import TrainingRun, train
from bipedbc.learning.windows import Normalizer, WindowSet, load_split

SMALL = {
    "mlp": ArchConfig("mlp", [32, 16], "relu", "linear"),
    "cnn_mlp": ArchConfig("cnn_mlp", [16], "relu", "tanh", [ConvBlock(2, 8, 5, "relu", 2, "max", True),
                                                              ConvBlock(1, 8, 3, "tanh", 3, "average", False)]),
    "lstm_mlp": ArchConfig("lstm_mlp", [16], "tanh", "linear", lstm_layers=2, lstm_units=8),
}
FAST = TrainConfig("mse", "adam", 3e-3, 1e-4, 256, epochs=2, patience=5, seed=0, max_train_windows=4000,
                   max_val_windows=2000)
QUICK = TrainConfig(**{**FAST.__dict__, "epochs": 1, "max_train_windows": 512, "max_val_windows": 256})
"""For tests that need a trained model of each kind, not a good one: one short epoch."""


@pytest.fixture(scope="module")
def dataset(demos_seed1):
    return demos_seed1  # seed 1: splits train, valid, test, train


def test_windows_never_cross_episodes_and_pad_with_the_first_state(dataset):
    split = load_split(dataset, "train", "w")
    norm = Normalizer.fit(split)
    ws = WindowSet(split, norm)
    assert len(ws) == sum(len(x) for x in split.features)
    first_len = len(split.features[0])
    x, y = ws.batch(np.array([0, 5, first_len - 1, first_len]))
    ep0 = norm.x(split.features[0])
    np.testing.assert_allclose(x[0], np.repeat(ep0[:1], 100, axis=0), rtol=1e-6)  # start: all first state
    np.testing.assert_allclose(x[1][-6:], ep0[:6], rtol=1e-6)
    np.testing.assert_allclose(x[2], ep0[first_len - 100:first_len], rtol=1e-6)
    if len(split.features) > 1:
        ep1 = norm.x(split.features[1])
        np.testing.assert_allclose(x[3], np.repeat(ep1[:1], 100, axis=0), rtol=1e-6)  # a new episode starts fresh
    np.testing.assert_allclose(y[0], norm.y(split.targets[0][0]), rtol=1e-6)
    assert ws.views.base is not None  # a strided view, not 100 copies


@pytest.mark.parametrize("arch", list(SMALL))
def test_each_architecture_trains_and_lowers_its_loss(dataset, arch, tmp_path):
    run = TrainingRun(dataset, "w", SMALL[arch], FAST, tmp_path)
    # the loss it minimises, on fixed training windows (four episodes are too few to promise that the
    # held-out episode improves after two epochs)
    idx = np.sort(np.random.default_rng(0).choice(len(run.train_set), 2000, replace=False))
    before, _ = run.evaluate(run.train_set, idx)
    run.run(progress=False)
    after, _ = run.evaluate(run.train_set, idx)
    assert after < 0.8 * before
    out = build(SMALL[arch])(torch.zeros(3, 100, 9))
    assert out.shape == (3, 3)


def test_save_load_round_trip_and_onnx_parity(dataset, tmp_path):
    for arch in SMALL:
        d = tmp_path / arch
        train(dataset, "dcm", SMALL[arch], QUICK, d, progress=False)
        net = load_net(d)
        split = load_split(dataset, "train", "dcm")
        norm = net.norm
        ws = WindowSet(split, norm)
        xb, _ = ws.batch(np.arange(0, len(ws), max(1, len(ws) // 64)))
        raw = xb * norm.x_std + norm.x_mean  # real windows in physical units
        p1 = net.predict(raw)
        p2 = load_net(d).predict(raw)
        np.testing.assert_array_equal(p1, p2)
        r = export_and_check(d, windows=raw)
        assert r["max_abs_diff"] < 1e-5 and r["max_abs_diff_physical"] < 1e-4
        if arch == "mlp":  # ONNX Runtime has no float64 Conv or LSTM
            from bipedbc.control.bc.onnx_runtime import onnx_input_dtype, onnx_session

            assert onnx_input_dtype(onnx_session(d / "model.onnx")) is np.float32
            r64 = export_and_check(d, windows=raw, precision="float64")
            assert r64["max_abs_diff_physical"] < 1e-10
            assert onnx_input_dtype(onnx_session(d / "model.onnx")) is np.float64
            np.testing.assert_array_equal(net.predict(raw), p1)  # the float64 reference left the net as it was


def test_mismatched_model_is_refused(dataset, tmp_path):
    train(dataset, "w", SMALL["mlp"], QUICK, tmp_path / "m", progress=False)
    with pytest.raises(ModelMismatchError, match="window"):
        load_net(tmp_path / "m", window=50)
    with pytest.raises(ModelMismatchError, match="period"):
        load_net(tmp_path / "m", control_period=0.002)
    with pytest.raises(ModelMismatchError, match="features"):
        load_net(tmp_path / "m", feature_names=("a",) * 9)
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    meta["arch"]["fc_layers"] = [8]
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelMismatchError, match="weights"):
        load_net(tmp_path / "m")
    with pytest.raises(ValueError, match="not empty"):
        train(dataset, "w", SMALL["mlp"], QUICK, tmp_path / "m", progress=False)


def test_resume_continues_the_same_run(dataset, tmp_path):
    cfg3 = TrainConfig(**{**FAST.__dict__, "epochs": 3})
    train(dataset, "w", SMALL["mlp"], cfg3, tmp_path / "straight", progress=False)
    # an interrupted run: stopped after one epoch (its checkpoint), then resumed to the end
    cfg1 = TrainConfig(**{**FAST.__dict__, "epochs": 1})
    train(dataset, "w", SMALL["mlp"], cfg1, tmp_path / "resumed", progress=False)
    ck = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=False)
    ck["train"]["epochs"] = 3  # the same run, asked for its full length
    torch.save(ck, tmp_path / "resumed" / "checkpoint.pt")
    train(dataset, "w", SMALL["mlp"], cfg3, tmp_path / "resumed", resume=True, progress=False)
    a = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=False)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_nets_report_tables_and_figure(dataset, tmp_path):
    from bipedbc.learning.nets_report import run_nets_report

    dirs = []
    for net, arch in (("dcm", "mlp"), ("w", "cnn_mlp")):
        d = tmp_path / f"{net}_{arch}"
        cfg = TrainConfig(**{**FAST.__dict__, "epochs": 1})
        train(dataset, net, SMALL[arch], cfg, d, progress=False)
        dirs.append(d)
    r = run_nets_report(dataset, dirs, tmp_path / "report")
    assert len(r["models"]) == 2
    for row in r["models"]:
        assert len(row["rmse"]) == 3 and row["onnx_ms"]["median"] > 0 and row["torch_ms"]["p99"] > 0
    assert (tmp_path / "report" / "predictions.png").stat().st_size > 10_000
    assert "| dcm | mlp |" in (tmp_path / "report" / "nets_report.md").read_text()


def test_bias_augmentation_offsets_are_constant_per_window_and_consistent(dataset, tmp_path):
    cfg = TrainConfig(**{**FAST.__dict__, "epochs": 1, "bias_augmentation": 1.0})
    run = TrainingRun(dataset, "w", SMALL["mlp"], cfg, tmp_path)
    off = run._bias_offsets(1000) * run.norm.x_std  # back to physical units
    np.testing.assert_array_equal(off[:, 2:4], 0.0)  # no velocity bias
    np.testing.assert_allclose(off[:, 6], off[:, 0], rtol=1e-5, atol=1e-9)  # the DCM moves with the CoM
    assert 0.001 < off[:, 0].std() < 0.002
    run.run(progress=False)
    assert np.isfinite(run.best)


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_bias_augmentation_draws_the_documented_sensor_errors(dataset, tmp_path, scale):
    """TrainConfig.bias_augmentation's figures restated: per window one offset with standard deviations CoM
    1.5 mm in x and 0.5 mm in z, trunk angle 0.15 deg (0.0026 rad), rate 0.1 deg/s (0.0017 rad/s), times the
    factor, zero mean, independent; the DCM features consistent (x and z as the CoM's, the trunk DCM as angle
    + T rate with T = sqrt(0.40 / 9.81)); no velocity offset."""
    cfg = TrainConfig(**{**FAST.__dict__, "epochs": 1, "bias_augmentation": scale})
    run = TrainingRun(dataset, "w", SMALL["mlp"], cfg, tmp_path)
    off = run._bias_offsets(40000).astype(np.float64) * run.norm.x_std.astype(np.float64)
    for col, sigma in ((0, 0.0015), (1, 0.0005), (4, 0.0026), (5, 0.0017)):
        assert off[:, col].std() == pytest.approx(scale * sigma, rel=0.03), col
        assert abs(off[:, col].mean()) < 0.03 * scale * sigma
    np.testing.assert_array_equal(off[:, 2:4], 0.0)
    np.testing.assert_allclose(off[:, 6], off[:, 0], rtol=1e-5, atol=1e-10)
    np.testing.assert_allclose(off[:, 7], off[:, 1], rtol=1e-5, atol=1e-10)
    np.testing.assert_allclose(off[:, 8], off[:, 4] + np.sqrt(0.40 / 9.81) * off[:, 5], rtol=1e-4, atol=1e-9)
    assert abs(np.corrcoef(off[:, [0, 1, 4, 5]].T)[np.triu_indices(4, 1)]).max() < 0.03


def test_variance_axis_weighting_gives_every_axis_the_same_weight_per_standard_deviation(dataset, tmp_path):
    """With ``axis_weighting="variance"`` an error of one target standard deviation costs the same on
    the trunk moment W_y (a small signal in a wide range) as on the lateral force W_x; with the paper's
    ``range`` weighting W_y's costs far less. The constant axis (W_z = m g) keeps factor 1."""
    costs = {}
    for weighting in ("range", "variance"):
        cfg = TrainConfig(**{**FAST.__dict__, "axis_weighting": weighting})
        run = TrainingRun(dataset, "w", SMALL["mlp"], cfg, tmp_path / weighting)
        y = run.train_set.targets
        std = y.std(axis=0)
        assert std[1] < 1e-6 and std[0] > 0.05 and std[2] > 1e-3  # x varies, z is m g, y varies
        s = run.axis_scale.numpy()
        assert s[1] == 1.0
        for ax in (0, 2):
            err = np.zeros_like(y)
            err[:, ax] = std[ax]  # one standard deviation of error on this axis only
            pred = torch.from_numpy((y + err) * s)
            costs[weighting, ax] = float(run.loss(pred, torch.from_numpy(y * s)))
    assert costs["variance", 0] == pytest.approx(costs["variance", 2], rel=1e-4)
    assert costs["range", 2] < 0.5 * costs["range", 0]


def test_a_constant_axis_with_float_rounding_jitter_keeps_factor_one():
    """W_z = m g answered by a network varies by ~1e-7 N of float32 rounding. Normalised over its (floored)
    range, that jitter has a spread like a real axis'; the variance weighting must still treat it as constant,
    or its 1 / std outweighs W_x and W_y (measured: a distilled DCM Net with a 0.1 m error)."""
    from bipedbc.learning.train import axis_scale
    from bipedbc.learning.windows import Split

    rng = np.random.default_rng(0)
    y = np.stack([rng.normal(0, 8.0, 5000), 25.0 + rng.normal(0, 1e-7, 5000), rng.normal(0, 0.2, 5000)], axis=1)
    norm = Normalizer.fit(Split([np.zeros((5000, 9), np.float32)], [y.astype(np.float32)], ["ep"]))
    assert list(norm.constant_axes()) == [False, True, False]
    s = axis_scale(norm.y(y).astype(np.float32), "variance", norm.constant_axes())
    assert s[1] == 1.0
    # the two real axes: factors 1 / std of their normalised targets, mean square 1
    std = norm.y(y).std(axis=0)
    assert s[0] * std[0] == pytest.approx(s[2] * std[2], rel=1e-4)
    assert (s[0] ** 2 + s[2] ** 2) / 2 == pytest.approx(1, rel=1e-4)


def test_model_files_from_before_axis_weighting_read_as_range():
    d = {k: v for k, v in FAST.__dict__.items() if k != "axis_weighting"}
    assert TrainConfig.from_dict(d).axis_weighting == "range"
    with pytest.raises(ValueError, match="axis_weighting"):
        TrainConfig.from_dict({**FAST.__dict__, "axis_weighting": "uniform"}).validate()


def test_the_operators_motor_noise_sets_a_floor_under_w_x_and_none_under_the_trunk_moment():
    """experiments/label_noise_floor.py on one real teleoperated episode: this tick's CoP noise changes
    W_x by cop_noise * m g / h (a few % of its spread) and never the trunk moment, which the hip
    strategy sets (equation 2 tilts the GRF about the CoM)."""
    import subprocess
    import sys
    from pathlib import Path

    script = str(Path(__file__).resolve().parents[1] / "experiments" / "label_noise_floor.py")
    r = subprocess.run([sys.executable, script, "--episodes", "1", "--json"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    floor = json.loads(r.stdout.strip().splitlines()[-1])["normalised_floor"]
    assert 0.005 < floor["cop_noise"]["W_x"] < 0.1
    assert floor["cop_noise_and_sway"]["W_x"] > floor["cop_noise"]["W_x"]
    assert floor["cop_noise"]["W_y"] < 1e-9 and floor["cop_noise_and_sway"]["W_y"] < 1e-9


def test_the_offline_accuracy_recipe_trains_both_nets_with_its_settings(dataset, tmp_path):
    """``bipedbc train --config examples/offline_accuracy.json`` (the documented recipe for the 0.05 goal)
    as a user runs it, one short epoch: both nets get the recipe's structure and loss weighting."""
    import subprocess
    import sys
    from pathlib import Path

    recipe = Path(__file__).resolve().parents[1] / "examples" / "offline_accuracy.json"
    out = tmp_path / "nets"
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "train", "--data", str(dataset), "--net", "both",
                        "--arch", "mlp", "--inputs", "robot+felt", "--epochs", "1", "--config", str(recipe),
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    for net in ("dcm", "w"):
        meta = json.loads((out / net / "model.json").read_text())
        assert meta["arch"]["activation"] == "relu" and meta["arch"]["output_activation"] == "linear"
        assert meta["train"]["axis_weighting"] == "variance" and meta["train"]["decay"] == 0.001
        loaded = load_net(out / net)
        assert len(loaded.norm.x_mean) == 11  # nine robot features + the felt wrench


def test_the_closed_loop_score_refuses_a_directory_without_a_fused_model(tmp_path):
    """examples/closed_loop_score.py on a directory that holds no bc.onnx: one line naming the fix, exit 2."""
    import subprocess
    import sys
    from pathlib import Path

    script = str(Path(__file__).resolve().parents[1] / "examples" / "closed_loop_score.py")
    r = subprocess.run([sys.executable, script, "--models", str(tmp_path), "--out", str(tmp_path / "s")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and f"bipedbc export {tmp_path}" in r.stderr
    assert not (tmp_path / "s" / "score.json").exists()


def test_training_and_validation_windows_come_from_their_own_episodes_only(dataset, tmp_path):
    """The split is by episode (each episode's ``split`` attribute, read here straight from the file): the
    training windows are exactly the training episodes' samples, the validation windows exactly the
    validation episodes', in file order, each padded at its own start; no episode is in both and the test
    episodes are in neither."""
    import h5py

    run = TrainingRun(dataset, "w", SMALL["mlp"], FAST, tmp_path)
    with h5py.File(dataset, "r") as f:
        split_of = {n: f["data"][n].attrs["split"] for n in f["data"]}
        raw = {n: f["data"][n]["robot_features"][()].astype(np.float32) for n in f["data"]}
        masks = {s: sorted(x.decode() for x in f["mask"][s][()]) for s in ("train", "valid", "test")}
    names = {s: sorted(n for n in split_of if split_of[n] == s) for s in ("train", "valid", "test")}
    assert names == masks
    assert names["train"] and names["valid"] and names["test"]
    for ws, split in ((run.train_set, "train"), (run.val_set, "valid")):
        rows = []
        for n in names[split]:
            xn = run.norm.x(raw[n])
            rows += [np.repeat(xn[:1], 99, axis=0), xn]
        np.testing.assert_allclose(ws.data, np.concatenate(rows), atol=1e-6)
        assert len(ws) == sum(len(raw[n]) for n in names[split])
    assert run.val_idx.max() < len(run.val_set)


def test_resume_refuses_a_checkpoint_of_another_dataset_arch_or_config(dataset, tmp_path):
    """A checkpoint is resumed only by the run it belongs to: another dataset, another architecture or other
    training settings are each refused with a one-line error that says which."""
    import shutil

    import h5py

    from bipedbc.core.errors import ConfigError

    cfg1 = TrainConfig(**{**FAST.__dict__, "epochs": 1})
    train(dataset, "w", SMALL["mlp"], cfg1, tmp_path / "run", progress=False)
    other_data = tmp_path / "other.h5"
    shutil.copy(dataset, other_data)

    with h5py.File(other_data, "r+") as f:  # another recipe in the header: another fingerprint
        f.attrs["header"] = json.dumps({**json.loads(f.attrs["header"]), "note": "another recipe"})
    wider = ArchConfig("mlp", [48, 16], "relu", "linear")
    cases = [(other_data, SMALL["mlp"], cfg1, "another dataset"), (dataset, wider, cfg1, "another configuration"),
             (dataset, SMALL["mlp"], TrainConfig(**{**cfg1.__dict__, "lr": 1e-3}), "another configuration")]
    for data, arch, cfg, message in cases:
        with pytest.raises(ConfigError, match=message):
            train(data, "w", arch, cfg, tmp_path / "run", resume=True, progress=False)


def test_bias_augmentation_leaves_the_felt_wrench_unbiased(dataset, tmp_path):
    """With the felt wrench as input (11 features) the offsets cover the nine robot features only: the two felt
    columns stay zero (the momentum observer's estimate carries no sensor offset of its own)."""
    cfg = TrainConfig(**{**FAST.__dict__, "epochs": 1, "bias_augmentation": 1.0})
    arch = ArchConfig("mlp", [16], "relu", "linear", inputs="robot+felt")
    run = TrainingRun(dataset, "w", arch, cfg, tmp_path)
    off = run._bias_offsets(500)
    assert off.shape == (500, 11)
    np.testing.assert_array_equal(off[:, 9:], 0.0)
    assert (off[:, [0, 1, 4, 5]].std(axis=0) > 0).all()


def test_a_residual_dcm_net_adds_gamma_times_the_robots_own_dcm_in_every_path(dataset, tmp_path):
    """With ``dcm_residual`` the net learns xi_ref - gamma xi_R: every inference path adds back gamma (.) the
    window's newest DCM features (the robot's xi_R, columns 6-8), in float32, float64 and ONNX alike, with
    gamma equation 4's scale factors."""
    from bipedbc.control.scaling import scale_factors

    cfg = TrainConfig(**{**FAST.__dict__, "epochs": 1, "dcm_residual": True})
    train(dataset, "dcm", SMALL["mlp"], cfg, tmp_path / "res", progress=False)
    net = load_net(tmp_path / "res")
    gamma = np.asarray(scale_factors().gamma, dtype=np.float64)
    np.testing.assert_allclose(net.residual_gamma, gamma, rtol=1e-6)
    split = load_split(dataset, "train", "dcm")
    raw = np.stack([split.features[0][k:k + 100] for k in (0, 300, 600)]).astype(np.float32)
    raw[1, -1, 6:9] += np.float32([0.01, 0.002, 0.03])  # a newest row unlike the ones before it
    with torch.no_grad():
        z = net.module(torch.from_numpy(net.norm.x(raw).astype(np.float32))).numpy()
    expected = net.norm.y_inverse(z).astype(np.float64) + gamma * raw[:, -1, 6:9].astype(np.float64)
    np.testing.assert_allclose(net.predict(raw), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(net.predict_float64(raw), expected, rtol=1e-5, atol=1e-6)
    r = export_and_check(tmp_path / "res", windows=raw, precision="float64")
    assert r["max_abs_diff_physical"] < 1e-10


def test_a_residual_run_trains_on_xi_ref_minus_gamma_times_the_robots_dcm(dataset, tmp_path):
    """``dcm_residual``: the training and validation targets are xi_ref - gamma (.) xi_R (the sample's own DCM
    features), normalised; read straight from the file here."""
    import h5py

    from bipedbc.control.scaling import scale_factors

    cfg = TrainConfig(**{**FAST.__dict__, "dcm_residual": True})
    run = TrainingRun(dataset, "dcm", SMALL["mlp"], cfg, tmp_path)
    gamma = np.asarray(scale_factors().gamma, dtype=np.float32)
    with h5py.File(dataset, "r") as f:
        for ws, split in ((run.train_set, "train"), (run.val_set, "valid")):
            names = sorted(n for n in f["data"] if f["data"][n].attrs["split"] == split)
            raw = [(f["data"][n]["xi_ref"][()].astype(np.float32),
                    f["data"][n]["robot_features"][()].astype(np.float32)) for n in names]
            expected = np.concatenate([xi - gamma * x[:, 6:9] for xi, x in raw])
            np.testing.assert_allclose(run.norm.y_inverse(ws.targets), expected, rtol=1e-4, atol=1e-5)


def test_a_run_needs_training_and_validation_samples_and_validates_on_distinct_windows(dataset, tmp_path):
    """A dataset whose validation split is empty is refused (DataError); the validation windows are distinct, and
    all of them when the cap exceeds their number; variance weighting through a run keeps the constant W_z at
    factor 1."""
    import shutil

    import h5py

    from bipedbc.core.errors import DataError

    run = TrainingRun(dataset, "w", SMALL["mlp"], TrainConfig(**{**FAST.__dict__, "max_val_windows": 10 ** 6}),
                      tmp_path)
    np.testing.assert_array_equal(run.val_idx, np.arange(len(run.val_set)))
    capped = TrainingRun(dataset, "w", SMALL["mlp"], TrainConfig(**{**FAST.__dict__, "max_val_windows": 300}),
                         tmp_path / "c")
    assert len(capped.val_idx) == 300 and len(set(capped.val_idx.tolist())) == 300
    variance = TrainConfig(**{**FAST.__dict__, "axis_weighting": "variance"})
    weighted = TrainingRun(dataset, "w", SMALL["mlp"], variance, tmp_path / "v")
    assert float(weighted.axis_scale[1]) == 1.0  # W_z = m g: constant
    empty = tmp_path / "no_valid.h5"
    shutil.copy(dataset, empty)
    with h5py.File(empty, "r+") as f:
        del f["mask"]["valid"]
        f["mask"].create_dataset("valid", data=np.array([], dtype="S"))
    with pytest.raises(DataError, match="train and validation"):
        TrainingRun(empty, "w", SMALL["mlp"], FAST, tmp_path / "e")


def test_varying_axes_is_a_spread_above_1e_4_of_the_magnitude_or_of_1():
    """The constant-axis rule restated: an axis varies when its standard deviation exceeds 1e-4 x max(1, |mean|),
    column by column."""
    from bipedbc.core.errors import DataError
    from bipedbc.learning.windows import Split, varying_axes

    rng = np.random.default_rng(0)
    n = 4000
    cols = [np.full(n, 58.86),                       # W_z = m g: constant
            rng.normal(0.0, 1e-3, n),                # a small real spread about 0: varies
            58.86 + rng.normal(0.0, 1e-7, n),        # float jitter about m g: constant
            1.5 + rng.normal(0.0, 1.2e-4, n),        # 1.2e-4 < 1e-4 x 1.5: constant
            0.5 + rng.normal(0.0, 1.2e-4, n),        # 1.2e-4 > 1e-4 x max(1, 0.5): varies
            3.0 + rng.normal(0.0, 3.6e-4, n)]        # 3.6e-4 > 1e-4 x 3: varies
    x = np.column_stack(cols)
    assert varying_axes(x).tolist() == [False, True, False, False, True, True]
    assert varying_axes(x[:, [0, 1, 2]].astype(np.float32)).tolist() == [False, True, False]
    with pytest.raises(DataError, match="training split is empty"):
        Normalizer.fit(Split([], [], []))


def test_the_normaliser_maps_the_training_range_onto_plus_minus_0_9(dataset):
    """Targets: the training minimum maps to -0.9 and the maximum to +0.9 on every varying axis (a tanh output
    can reach both); a constant axis gets the floor 1e-6 / 0.9 as its half range; inputs are z-scored."""
    for net in ("w", "dcm"):
        split = load_split(dataset, "train", net)
        norm = Normalizer.fit(split)
        y = np.concatenate(split.targets).astype(np.float64)
        lo, hi = y.min(axis=0), y.max(axis=0)
        varying = (hi - lo) > 2e-6
        np.testing.assert_allclose(norm.y(lo)[varying], -0.9, atol=1e-5)
        np.testing.assert_allclose(norm.y(hi)[varying], 0.9, atol=1e-5)
        np.testing.assert_allclose(norm.y_half_range[~varying], 1e-6 / 0.9, rtol=1e-5)
        x = norm.x(np.concatenate(split.features).astype(np.float64))
        np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=1e-3)
        np.testing.assert_allclose(x.std(axis=0)[x.std(axis=0) > 0.5], 1.0, rtol=1e-3)


def test_load_split_refuses_a_file_without_splits_and_skips_empty_episodes(dataset, tmp_path):
    import shutil

    import h5py

    from bipedbc.data.dataset import DatasetError

    bare = tmp_path / "no_mask.h5"
    shutil.copy(dataset, bare)
    with h5py.File(bare, "r+") as f:
        del f["mask"]
    with pytest.raises(DatasetError, match="no 'train' split"):
        load_split(bare, "train", "w")
    holed = tmp_path / "empty_episode.h5"
    shutil.copy(dataset, holed)
    with h5py.File(holed, "r+") as f:
        names = [x.decode() for x in f["mask"]["train"][()]]
        g = f["data"][names[0]]
        for key in list(g):
            data = g[key][()]
            del g[key]
            g.create_dataset(key, data=data[:0])
    full, skipped = load_split(dataset, "train", "w"), load_split(holed, "train", "w")
    assert len(skipped.features) == len(full.features) - 1 and len(full.features) >= 2
    np.testing.assert_array_equal(skipped.features[-1], full.features[-1])  # the episodes after it still load
    assert skipped.names == names


def test_a_checkpoint_is_read_as_weights_only(dataset, tmp_path):
    """A checkpoint file is data, never code: one that carries a pickled object is refused on resume (torch's
    weights_only loading), so a directory someone else wrote cannot run code in a training job."""
    import pickle

    run = TrainingRun(dataset, "w", SMALL["mlp"], QUICK, tmp_path)
    run.save_checkpoint()
    torch.save({"fingerprint": run.fingerprint, "payload": _NotATensor()}, tmp_path / "checkpoint.pt")
    with pytest.raises(pickle.UnpicklingError):
        TrainingRun(dataset, "w", SMALL["mlp"], QUICK, tmp_path).load_checkpoint()


class _NotATensor:
    """An arbitrary object: what weights-only loading must refuse."""
