"""The model directory's layout and the checks of a net's model.json, in plain files (no training): where every
file lives, which shipped names exist, and every refusal as one line that names the directory and what is
wrong."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bipedbc.control.bc import model_dir as md
from bipedbc.control.bc.model_dir import ModelDir, ModelMismatchError, net_dirs, read_meta, shipped
from bipedbc.core.errors import ModelError
from bipedbc.core.features import FEATURE_NAMES, FELT_NAMES

NINE = list(FEATURE_NAMES)


def _net(path: Path, **meta) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    base = {"feature_names": NINE, "window": 100, "control_period_s": 0.0018, "dataset_fingerprint": "abc123"}
    (path / "model.json").write_text(json.dumps({**base, **meta}))
    return path


def test_the_layout_names_every_file_of_a_model_and_lists_those_that_exist(tmp_path):
    m = ModelDir(tmp_path)
    assert m.path == tmp_path and m.__fspath__() == str(tmp_path) and repr(m) == f"ModelDir({str(tmp_path)!r})"
    assert m.net("dcm") == tmp_path / "dcm" and m.meta("w") == tmp_path / "w" / "model.json"
    assert m.weights("dcm") == tmp_path / "dcm" / "weights.pt"
    assert m.net_onnx("w") == tmp_path / "w" / "model.onnx"
    assert m.fused_onnx == tmp_path / "bc.onnx" and m.controller_file == tmp_path / "controller.json"
    assert m.missing_nets() == ["dcm", "w"] and not m.is_complete and m.files() == []
    _net(tmp_path / "dcm")
    assert m.missing_nets() == ["w"]
    _net(tmp_path / "w")
    (tmp_path / "w" / "weights.pt").write_bytes(b"")
    (tmp_path / "bc.onnx").write_bytes(b"")
    assert m.is_complete and m.require() is m
    assert m.files() == [tmp_path / "bc.onnx", tmp_path / "dcm" / "model.json", tmp_path / "w" / "model.json",
                         tmp_path / "w" / "weights.pt"]


def test_shipped_names_map_to_package_folders_and_nothing_else_does():
    assert shipped("pretrained") == md.PRETRAINED
    assert shipped("pretrained-student") == md.PRETRAINED.parent / "pretrained_student"
    assert shipped("pretrained-hardware") == md.PRETRAINED.parent / "pretrained_hardware"
    for other in ("pretrained-", "pretrained-a/b", "pretrainedx", "models/pretrained", "pretrained-1x"):
        assert shipped(other) is None, other
    assert ModelDir("pretrained").path == md.PRETRAINED


def test_an_incomplete_directory_or_a_missing_shipped_model_is_one_line(tmp_path):
    _net(tmp_path / "dcm")
    with pytest.raises(ModelError) as e:
        ModelDir(tmp_path).require()
    assert str(e.value) == (f"{tmp_path}: a bc model directory holds dcm/ and w/ (bipedbc train writes both); "
                            "missing w")
    with pytest.raises(ModelError) as e:
        ModelDir("pretrained-nosuchmodel").require()
    assert str(e.value).startswith("the shipped model pretrained-nosuchmodel is missing from this installation (")


def test_net_dirs_takes_a_net_or_a_model_and_refuses_neither(tmp_path):
    dcm, w = _net(tmp_path / "m" / "dcm"), _net(tmp_path / "m" / "w")
    single = _net(tmp_path / "single")
    assert net_dirs([tmp_path / "m", single]) == [dcm, w, single]
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelError) as e:
        net_dirs([tmp_path / "empty"])
    empty = tmp_path / "empty"
    assert str(e.value) == f"{empty}: no saved model here (model.json) nor in {empty}/dcm, {empty}/w"


def test_read_meta_accepts_what_matches_and_refuses_each_mismatch_in_one_line(tmp_path):
    net = _net(tmp_path / "net")
    assert read_meta(net, NINE, 100, 0.0018, "abc123")["window"] == 100
    assert read_meta(net, None)["feature_names"] == NINE  # any known input set
    assert read_meta(net, NINE, 100, 0.0018 + 5e-10)  # the same period, up to 1e-9 s
    felt = _net(tmp_path / "felt", feature_names=NINE + list(FELT_NAMES))
    assert read_meta(felt, None)["feature_names"] == NINE + list(FELT_NAMES)

    def refusal(*args, **kw) -> str:
        with pytest.raises(ModelMismatchError) as e:
            read_meta(*args, **kw)
        assert "\n" not in str(e.value)
        return str(e.value)

    assert refusal(tmp_path / "nothing", NINE) == f"{tmp_path / 'nothing'}: not a saved model (model.json expected)"
    assert refusal(net, NINE[:8]) == f"{net}: trained on features {NINE}, but the caller provides {NINE[:8]}"
    assert refusal(net, NINE, 50) == f"{net}: trained on windows of 100 steps, not 50"
    assert refusal(net, NINE, None, 0.0018 + 2e-9) == f"{net}: trained at a 1.80 ms period, not 1.80 ms"
    assert refusal(net, NINE, None, 0.002) == f"{net}: trained at a 1.80 ms period, not 2.00 ms"
    coarse = _net(tmp_path / "coarse", control_period_s=0.0125)
    assert refusal(coarse, NINE, None, 0.0375) == f"{coarse}: trained at a 12.50 ms period, not 37.50 ms"
    assert refusal(net, NINE, None, None, "other") == f"{net}: trained on dataset abc123, not other"
    odd = _net(tmp_path / "odd", feature_names=["com_x"])
    assert refusal(odd, None) == f"{odd}: trained on unknown inputs ['com_x']"
    broken = tmp_path / "broken"
    broken.mkdir()
    for text in ("{not json", json.dumps({"window": 100}), json.dumps({**json.loads((net / "model.json").read_text()),
                                                                      "window": "many"})):
        (broken / "model.json").write_text(text)
        assert refusal(broken, NINE).startswith(f"{broken / 'model.json'}: unreadable model description (")
