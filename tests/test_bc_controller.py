"""The cloned controller's own machinery on saved (untrained) nets, without the simulator: a batch of robots in
lockstep gives each robot what its own controller gives it (with robots leaving the batch), for the fused graph and
the per-net graphs, with and without the felt wrench, with the output filters and through the guard; the tick
through the bound fused graph equals the plain call; the felt-wrench inputs are the observer's answers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import saved_net

from bipedbc.control.bc.controller import BCController
from bipedbc.control.coupling import ExternalWrenchEstimator
from bipedbc.core.features import INPUT_SETS
from bipedbc.core.params import TELEOP
from bipedbc.core.types import Measurement
from bipedbc.learning.artifact import export_fused_onnx, export_onnx
from bipedbc.learning.config import ArchConfig
from bipedbc.learning.windows import Normalizer
from bipedbc.robot.mjcf import nominal_stance

TARGETS = {"dcm": ([0.0, 1.0, 0.0], [0.3, 0.05, 0.2]), "w": ([0.0, 29.4, 0.0], [3.0, 1.0, 0.3])}
"""Output centre and half range of each net: an untrained net then answers near a standing operator."""


def _model(root, inputs: str = "robot", fused: bool = True, scale: float = 1.0, settings: dict | None = None):
    n = len(INPUT_SETS[inputs])
    arch = ArchConfig("mlp", [8], "tanh", "linear", inputs=inputs)
    for seed, net in enumerate(("dcm", "w")):
        centre, half = TARGETS[net]
        norm = Normalizer(np.zeros(n, np.float32), np.full(n, 0.05, np.float32), np.float32(centre),
                          np.float32(half) * np.float32(scale if net == "w" else 1.0))
        export_onnx(saved_net(root / net, net, arch, norm, seed=seed))
    if fused:
        export_fused_onnx(root)
    if settings:
        (root / "controller.json").write_text(json.dumps(settings))
    return root


def _measurements(n_robots: int, ticks: int, seed: int = 0) -> list[list[Measurement]]:
    """Each robot's own smooth sway about the nominal stance, tick by tick."""
    rng = np.random.default_rng(seed)
    q0 = np.asarray(nominal_stance().joints, dtype=float)
    amp, freq = rng.normal(0.0, 0.03, (n_robots, 7)), rng.uniform(0.5, 3.0, (n_robots, 7))
    out = []
    for k in range(ticks):
        t = 0.0018 * k
        s = amp * np.sin(2 * np.pi * freq * t)
        c = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t)
        out.append([Measurement(float(s[i, 6]), float(c[i, 6]), q0 + s[i, :6], c[i, :6]) for i in range(n_robots)])
    return out


def _batch_measurement(ms: list[Measurement]) -> Measurement:
    return Measurement(np.array([m.imu_angle for m in ms]), np.array([m.gyro for m in ms]),
                       np.stack([m.q for m in ms]), np.stack([m.qd for m in ms]))


VARIANTS = {
    "fused": {},
    "per_net": {"fused": False},
    "felt": {"inputs": "robot+felt"},
    "felt_per_net": {"inputs": "robot+felt", "fused": False},
    "filtered": {"settings": {"xi_ref_filter_hz": 8.0, "w_ref_filter_hz": 20.0, "filter_axes": "xy"}},
    "guarded": {"scale": 100.0, "settings": {"w_ref_filter_hz": 20.0}},  # W_ref often beyond the feet
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_a_batch_gives_each_robot_its_own_controllers_torques_as_robots_leave(variant, tmp_path):
    model = _model(tmp_path / "model", **VARIANTS[variant])
    ticks = _measurements(3, 160)
    serial = [BCController(model) for _ in range(3)]
    batch = BCController(model, batch=3)
    alive = [0, 1, 2]
    nan_tick = _measurements(3, 1)[0][2]
    ticks[50][2] = Measurement(float("nan"), nan_tick.gyro, nan_tick.q, nan_tick.qd)  # robot 2: one NaN reading
    for k, ms in enumerate(ticks):
        if k == 120:  # robot 1's episode ends: the batch keeps robots 0 and 2
            alive = [0, 2]
            batch.keep(np.array([0, 2]))
        tau = batch.step(_batch_measurement([ms[i] for i in alive]))
        signals = batch.log_signals()
        for row, i in enumerate(alive):
            np.testing.assert_allclose(tau[row], serial[i].step(ms[i]), rtol=1e-5, atol=1e-5)
            own = serial[i].log_signals()
            assert set(own) == set(signals)
            for name, v in own.items():
                assert isinstance(v, float)
                assert signals[name][row] == pytest.approx(v, rel=1e-5, abs=1e-5, nan_ok=True), name
    for row, i in enumerate(alive):
        assert batch.episode_stats(row) == serial[i].episode_stats()
    fallbacks = [serial[i].episode_stats()["bc_fallbacks"] for i in range(3)]
    assert fallbacks[2] >= 100  # the NaN stays in robot 2's window for 100 ticks: FRC meanwhile
    if variant == "guarded":
        assert any(0 < f < 120 for f in fallbacks[:2]) and min(fallbacks) < max(fallbacks)  # per tick and robot
    else:
        assert fallbacks[:2] == [0, 0]


def test_the_tick_through_the_bound_fused_graph_is_the_plain_call(tmp_path):
    """step() of one robot runs the fused graph bound to the ring in place (from its first tick); the same ticks
    through observe, the networks on the returned window and act give the same torques, and the window is the last
    100 inputs."""
    model = _model(tmp_path / "model")
    bound, plain = BCController(model), BCController(model)
    assert bound._bound is None  # bound at its first tick (a controller built to join a batch never binds)
    for k, (m,) in enumerate(_measurements(1, 230, seed=3)):
        tau = bound.step(m)
        assert bound._bound is not None
        window = plain.observe(m)
        np.testing.assert_allclose(tau, plain.act(*plain.nets(window)), rtol=1e-6, atol=1e-6)
        if k == 229:
            est = plain._est
            np.testing.assert_array_equal(window[-1], est.features.astype(np.float32))
    assert window.shape == (100, 9)


def test_the_felt_wrench_inputs_are_the_observers_answers_to_the_produced_wrench(tmp_path):
    """Columns 9 and 10 of a felt model's input are the external-wrench observer's estimate from the CoM x velocity
    (feature 2), the trunk rate (feature 5) and the wrench the feet produced on the tick before."""
    model = _model(tmp_path / "model", inputs="robot+felt")
    ctl = BCController(model)
    observer = ExternalWrenchEstimator(TELEOP)
    produced = np.zeros(3)
    for (m,) in _measurements(1, 60, seed=5):
        window = ctl.observe(m)
        f = ctl._est.features
        expected = observer.update(f[2], f[5], produced)
        np.testing.assert_allclose(window[-1, 9:], np.float32(expected), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(window[-1, :9], f.astype(np.float32), rtol=1e-7)
        ctl.act(*ctl.nets(window))
        produced = ctl.produced_wrench()
        np.testing.assert_array_equal(ctl.produced, produced)
    assert ctl.log_signals()["felt_force_x"] == pytest.approx(float(observer.f))
    assert ctl.log_signals()["felt_moment_y"] == pytest.approx(float(observer.mom))


def test_nets_that_do_not_fit_the_controller_are_refused_in_one_line(tmp_path):
    """Two nets on different inputs; nets on another window; no graph at all (a graph exported from other weights:
    the next test)."""
    import shutil

    from bipedbc.control.bc.model_dir import ModelDir, ModelMismatchError
    from bipedbc.control.bc.nets import BCNets
    from bipedbc.core.errors import ModelError

    plain, felt = _model(tmp_path / "plain"), _model(tmp_path / "felt", inputs="robot+felt")
    mixed = tmp_path / "mixed"
    shutil.copytree(plain, mixed)
    shutil.rmtree(mixed / "w")
    shutil.copytree(felt / "w", mixed / "w")
    with pytest.raises(ModelMismatchError) as e:
        BCNets(ModelDir(mixed))
    assert str(e.value) == (f"{mixed}: dcm and w nets take different inputs ({tuple(INPUT_SETS['robot'])}, "
                            f"{tuple(INPUT_SETS['robot+felt'])})")
    for name, net, change, refusal in (
            ("short", "dcm", {"window": 50}, r"dcm: trained on windows of 50 steps, not 100$"),
            ("slow", "w", {"control_period_s": 0.002}, r"w: trained at a 2.00 ms period, not 1.80 ms$")):
        copy = tmp_path / name
        shutil.copytree(plain, copy)
        meta = json.loads((copy / net / "model.json").read_text())
        (copy / net / "model.json").write_text(json.dumps({**meta, **change}))
        with pytest.raises(ModelMismatchError, match=refusal):
            BCNets(ModelDir(copy))
    assert BCNets(ModelDir(plain)).kind == "onnx_fused"
    (plain / "bc.onnx").unlink()
    assert BCNets(ModelDir(plain)).kind == "onnx"
    (plain / "w" / "model.onnx").unlink()
    with pytest.raises(ModelError) as e:
        BCNets(ModelDir(plain))
    assert str(e.value) == f"{plain}: no ONNX graph (bc.onnx or {{dcm,w}}/model.onnx): run bipedbc export {plain}"


def test_controller_json_is_read_field_by_field_and_each_bad_one_is_one_line(tmp_path):
    from bipedbc.control.bc.controller import controller_settings
    from bipedbc.control.bc.model_dir import ModelDir
    from bipedbc.core.errors import ModelError

    model = ModelDir(tmp_path)
    defaults = {"xi_ref_filter_hz": 0.0, "w_ref_filter_hz": 0.0, "filter_axes": "xzy"}
    assert controller_settings(model) == defaults  # no file: no filter
    path = tmp_path / "controller.json"
    path.write_text(json.dumps({"xi_ref_filter_hz": 8, "filter_axes": "x", "note": "chosen on the tuning pushes"}))
    assert controller_settings(model) == {**defaults, "xi_ref_filter_hz": 8.0, "filter_axes": "x"}
    for bad in ({"xi_ref_filter_hz": -1.0}, {"w_ref_filter_hz": float("nan")}, {"filter_axes": "xq"},
                {"cutoff": 3.0}):
        path.write_text(json.dumps(bad))
        with pytest.raises(ModelError) as e:
            controller_settings(model)
        assert str(e.value) == (f"{path}: expected {{xi_ref_filter_hz, w_ref_filter_hz: Hz >= 0, filter_axes: subset "
                                f"of 'xzy'}}, got {bad}")
    for text in ("{not json", "[1, 2]", json.dumps({"xi_ref_filter_hz": "fast"})):
        path.write_text(text)
        with pytest.raises(ModelError) as e:
            controller_settings(model)
        assert str(e.value).startswith(f"{path}: not a controller settings file (")


def test_the_output_filter_acts_only_on_the_axes_it_names(tmp_path):
    """filter_axes "x": DCM Net's xi_ref x is low-passed, its z and y and all of W_ref pass as the nets answer."""
    model = _model(tmp_path / "model", settings={"xi_ref_filter_hz": 5.0, "filter_axes": "x"})
    ctl = BCController(model)
    differs = 0
    for (m,) in _measurements(1, 80, seed=7):
        window = ctl.observe(m)
        xi, w = ctl.nets(window)
        ctl.act(xi, w)
        np.testing.assert_array_equal(ctl.last_xi_ref[1:], xi[1:])
        np.testing.assert_array_equal(ctl.last_w_ref, w)
        differs += ctl.last_xi_ref[0] != xi[0]
    assert differs > 70  # x lags its input


def test_a_model_runs_the_equation_4_coupling_its_demonstrations_ran(tmp_path):
    """A model records the coupling of its training data (``model.json`` ``coupling``) and the controller closes
    equation 4 with it: a trunk DCM error of 0.01 rad commands K_y gamma_y 0.01 of moment with the recorded K_y, and
    with the loop before the record (K_y 300) for a model that has none, as the shipped ones. Nets that disagree,
    or a record that is not one, are refused in one line."""
    import shutil

    from bipedbc.control.bc.model_dir import ModelMismatchError
    from bipedbc.control.coupling import coupling_record
    from bipedbc.core.errors import ModelError
    from bipedbc.core.params import TELEOP_LATENCY_ROBUST, TELEOP_OF_UNRECORDED_MODELS

    def trunk_moment(model) -> float:
        c = BCController(model).coupling
        return float(c(np.zeros(3), np.array([0.0, 0.4, 0.0]), np.array([0.0, 0.4, -0.01]))[2])

    unrecorded = _model(tmp_path / "unrecorded")
    gamma_y = BCController(unrecorded).coupling.gamma[2]
    assert trunk_moment(unrecorded) == pytest.approx(300.0 * gamma_y * 0.01, rel=1e-12)
    assert BCController(unrecorded).coupling.K.tolist() == list(TELEOP_OF_UNRECORDED_MODELS.K)
    recorded = tmp_path / "recorded"
    shutil.copytree(unrecorded, recorded)
    for net in ("dcm", "w"):
        meta = json.loads((recorded / net / "model.json").read_text())
        (recorded / net / "model.json").write_text(json.dumps({**meta, "coupling": coupling_record(
            TELEOP_LATENCY_ROBUST)}))
    assert TELEOP_LATENCY_ROBUST.K[2] == 225.0
    assert trunk_moment(recorded) == pytest.approx(225.0 * gamma_y * 0.01, rel=1e-12)
    meta = json.loads((recorded / "w" / "model.json").read_text())
    (recorded / "w" / "model.json").write_text(json.dumps({**meta, "coupling": {**meta["coupling"], "K": [1, 2, 3]}}))
    with pytest.raises(ModelMismatchError, match=r"dcm and w nets were trained under different equation-4 couplings"):
        BCController(recorded)
    for bad in ({**meta["coupling"], "K": [1, 2]}, {"K": "stiff"}, {**meta["coupling"], "dcm_filter_hz": -1}):
        for net in ("dcm", "w"):
            m = json.loads((recorded / net / "model.json").read_text())
            (recorded / net / "model.json").write_text(json.dumps({**m, "coupling": bad}))
        with pytest.raises(ModelError, match=r"model.json: not a coupling record") as e:
            BCController(recorded)
        assert "\n" not in str(e.value)


def test_onnx_sessions_run_on_one_thread():
    from bipedbc.control.bc import onnx_runtime
    from bipedbc.control.bc.model_dir import ModelDir

    s = onnx_runtime.onnx_session(ModelDir("pretrained").fused_onnx)
    opts = s.get_session_options()
    assert (opts.intra_op_num_threads, opts.inter_op_num_threads) == (1, 1)
    assert s.get_providers() == ["CPUExecutionProvider"]


def test_a_fused_graph_knows_the_weights_it_was_exported_from(tmp_path):
    """A copy that does not keep file times (the fused graph now older than the weights) still loads, since the graph
    records the digest of the weights it came from; a net retrained after the export is refused with a one-line
    error; a graph without the digest (an older export) falls back to the file times."""
    import os
    import shutil

    import onnx

    from bipedbc.control.bc.model_dir import ModelDir, ModelMismatchError
    from bipedbc.control.bc.nets import BCNets

    model = ModelDir(shutil.copytree(_model(tmp_path / "model"), tmp_path / "copy"))
    current = model.weights("w").stat().st_mtime_ns
    os.utime(model.fused_onnx, ns=(current, current))  # exported at the same instant as the weights: current
    assert BCNets(model).kind == "onnx_fused"
    later = model.weights("w").stat().st_mtime_ns
    os.utime(model.fused_onnx, ns=(later - 10**9, later - 10**9))
    assert BCNets(model).kind == "onnx_fused"

    graph = onnx.load(str(model.fused_onnx))
    del graph.metadata_props[:]
    onnx.save(graph, str(model.fused_onnx))
    os.utime(model.fused_onnx, ns=(later - 10**9, later - 10**9))
    with pytest.raises(ModelMismatchError) as e:
        BCNets(model)
    assert str(e.value) == (f"{model.fused_onnx} is older than the weights (retrained?): rerun bipedbc export "
                            f"{model.path}")

    retrained = _model(tmp_path / "retrained")
    export_fused_onnx(retrained)
    arch = ArchConfig("mlp", [8], "tanh", "linear", inputs="robot")
    norm = Normalizer(np.zeros(9, np.float32), np.full(9, 0.05, np.float32), np.float32(TARGETS["w"][0]),
                      np.float32(TARGETS["w"][1]))
    shutil.rmtree(retrained / "w")
    saved_net(retrained / "w", "w", arch, norm, seed=7)  # a new w net; bc.onnx still holds the old one
    with pytest.raises(ModelMismatchError, match="exported from other weights"):
        BCNets(ModelDir(retrained))


def test_the_ensemble_script_answers_the_mean_of_its_members(tmp_path):
    """experiments/ensemble_models.py on two saved models: the ensemble's fused graph gives, window by window, the
    mean of the members' xi_ref and W_ref, and the controller loads it as any model."""
    import subprocess
    import sys
    from pathlib import Path

    from bipedbc.control.bc.model_dir import ModelDir
    from bipedbc.control.bc.nets import BCNets

    a, b = _model(tmp_path / "a"), _model(tmp_path / "b", scale=3.0)
    script = Path(__file__).resolve().parents[1] / "experiments" / "ensemble_models.py"
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "ens"), str(a), str(b)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    windows = np.random.default_rng(0).normal(0.0, 0.05, (16, 100, len(INPUT_SETS["robot"]))).astype(np.float32)
    (xa, wa), (xb, wb) = BCNets(ModelDir(a)).batch(windows), BCNets(ModelDir(b)).batch(windows)
    assert np.max(np.abs(wa - wb)) > 0.1  # the members differ
    ens = BCNets(ModelDir(tmp_path / "ens"))
    assert ens.kind == "onnx_fused"
    xe, we = ens.batch(windows)
    np.testing.assert_allclose(xe, (xa + xb) / 2, atol=1e-5)
    np.testing.assert_allclose(we, (wa + wb) / 2, atol=1e-4)


def test_the_teleop_baseline_and_the_dagger_operator_run_the_coupling_they_are_given(tmp_path):
    """An evaluation's teleop spec carries a non-default coupling into the controller it builds (and into its cache
    key); a cloned controller's spec ignores it (it runs its model's); a DAgger episode's operator closes equation 4
    with the coupling of the model in the loop; an unknown name is refused in one line."""
    from bipedbc.control.coupling import coupling_record
    from bipedbc.core.errors import ConfigError
    from bipedbc.core.params import TELEOP_LATENCY_ROBUST
    from bipedbc.data.dagger import DAggerController
    from bipedbc.evaluation.protocol import build_controller, controller_spec

    spec = controller_spec("teleop", coupling="latency-robust")
    assert spec["options"] == {"coupling": "latency-robust"}
    assert build_controller(spec, 0).params == TELEOP_LATENCY_ROBUST
    assert build_controller(controller_spec("teleop"), 0).params == TELEOP
    model = _model(tmp_path / "model")
    assert "options" not in controller_spec("bc", str(model), coupling="latency-robust")
    for net in ("dcm", "w"):
        meta = json.loads((model / net / "model.json").read_text())
        (model / net / "model.json").write_text(json.dumps({**meta, "coupling": coupling_record(
            TELEOP_LATENCY_ROBUST)}))
    dagger = DAggerController(model, 0.5, seed=0)
    assert dagger.expert.params == TELEOP_LATENCY_ROBUST
    assert dagger.bc.coupling.K.tolist() == list(TELEOP_LATENCY_ROBUST.K)
    with pytest.raises(ConfigError, match=r"^--coupling: expected one of default, latency-robust, got 'stiff'$"):
        controller_spec("teleop", coupling="stiff")
