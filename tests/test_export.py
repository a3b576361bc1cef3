"""``bipedbc dataset export``: LeRobot v3.0 and robomimic layouts, read back frame by frame against the source."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

pq = pytest.importorskip("pyarrow.parquet")

BIN = str(Path(sys.executable).parent / "bipedbc")
PERIOD = 0.0018


def _source(path: Path) -> list[tuple[str, str, dict]]:
    with h5py.File(path) as f:
        return [(n, f["data"][n].attrs["split"], {k: f["data"][n][k][()] for k in f["data"][n]})
                for n in sorted(f["data"])]


def test_the_lerobot_export_holds_every_frame_with_its_episode_split_and_statistics(demos_seed1, tmp_path):
    out = tmp_path / "lerobot"
    r = subprocess.run([BIN, "dataset", "export", str(demos_seed1), "--format", "lerobot", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    src = _source(demos_seed1)
    order = sorted(src, key=lambda e: (("train", "valid", "test").index(e[1]), e[0]))  # train, valid, test
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == pytest.approx(1 / PERIOD)
    assert info["total_episodes"] == 4 and info["total_frames"] == sum(len(e[2]["t"]) for e in src)
    assert info["splits"] == {"train": "0:2", "valid": "2:3", "test": "3:4"}
    assert info["features"]["observation.state"]["shape"] == [9]
    table = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0))
    rows = table.to_pydict()
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    for i, (name, split, arrays) in enumerate(order):
        ep = episodes[i]
        assert ep["episode_index"] == i and ep["bipedbc/source_episode"] == name and ep["bipedbc/split"] == split
        lo, hi = ep["dataset_from_index"], ep["dataset_to_index"]
        assert hi - lo == len(arrays["t"]) == ep["length"]
        assert rows["episode_index"][lo:hi] == [i] * (hi - lo) and rows["frame_index"][lo:hi] == list(range(hi - lo))
        np.testing.assert_array_equal(np.array(rows["observation.state"][lo:hi]),
                                      arrays["robot_features"].astype(np.float32))
        np.testing.assert_array_equal(np.array(rows["action"][lo:hi]),
                                      np.column_stack([arrays["xi_ref"], arrays["W_ref"]]).astype(np.float32))
        np.testing.assert_array_equal(np.array(rows["action.wrench"][lo:hi]), arrays["W_D"].astype(np.float32))
        np.testing.assert_allclose(rows["timestamp"][lo:hi], np.arange(hi - lo) * PERIOD, rtol=1e-6, atol=1e-6)
    stats = json.loads((out / "meta" / "stats.json").read_text())
    every = np.concatenate([e[2]["robot_features"] for e in order]).astype(np.float32)
    np.testing.assert_allclose(stats["observation.state"]["mean"], every.mean(axis=0), rtol=1e-5, atol=1e-7)
    assert stats["observation.state"]["count"] == [len(every)]


def test_the_lerobot_export_loads_as_lerobot_reads_it(demos_seed1, tmp_path, monkeypatch):
    datasets = pytest.importorskip("datasets")
    import pandas as pd

    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    out = tmp_path / "lerobot"
    from bipedbc.data.export import TASK, export_lerobot

    export_lerobot(demos_seed1, out)
    ds = datasets.load_dataset("parquet", data_files=str(out / "data" / "*" / "*.parquet"), split="train")
    ds.set_format("numpy")
    assert len(ds) == json.loads((out / "meta" / "info.json").read_text())["total_frames"]
    assert ds[0]["observation.state"].shape == (9,) and ds[0]["action"].shape == (6,)
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")
    assert list(tasks.index) == [TASK] and int(tasks.loc[TASK, "task_index"]) == 0


def test_the_robomimic_export_holds_every_frame_and_its_splits(demos_seed1, tmp_path):
    out = tmp_path / "robomimic.hdf5"
    r = subprocess.run([BIN, "dataset", "export", str(demos_seed1), "--format", "robomimic", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    src = {name: (split, arrays) for name, split, arrays in _source(demos_seed1)}
    with h5py.File(out) as f:
        env = json.loads(f["data"].attrs["env_args"])
        assert env["env_name"] == "bipedbc-frontal-balance" and env["env_kwargs"]["control_period_s"] == PERIOD
        assert f["data"].attrs["total"] == sum(len(a["t"]) for _, a in src.values())
        masks = {s: sorted(x.decode() for x in f["mask"][s][()]) for s in ("train", "valid", "test")}
        for demo in f["data"]:
            d = f["data"][demo]
            split, arrays = src[d.attrs["bipedbc_episode"]]
            assert demo in masks[split] and d.attrs["num_samples"] == len(arrays["t"])
            np.testing.assert_array_equal(d["obs/robot_features"][()], arrays["robot_features"])
            np.testing.assert_array_equal(d["obs/xi_H"][()], arrays["xi_H"])
            np.testing.assert_array_equal(d["actions"][()], np.column_stack([arrays["xi_ref"], arrays["W_ref"]]))
            assert d["dones"][-1] == 1 and d["dones"][()].sum() == 1


def test_an_export_into_a_used_place_or_of_a_broken_file_is_a_one_line_error(demos_seed1, tmp_path):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "x").write_text("")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    for args, code in [([str(demos_seed1), "--format", "lerobot", "--out", str(tmp_path / "used")], 2),
                       ([str(bad), "--format", "robomimic", "--out", str(tmp_path / "r.hdf5")], 1),
                       ([str(demos_seed1), "--format", "rlds", "--out", str(tmp_path / "z")], 2)]:
        r = subprocess.run([BIN, "dataset", "export", *args], capture_output=True, text=True, timeout=60)
        assert r.returncode == code and r.stderr.count("\n") == 1, r.stderr
