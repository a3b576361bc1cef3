"""Demonstration collection and the dataset file: determinism, interruption and resume, validation."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import wait_for_progress

from bipedbc.data.collect import collect, collect_episode
from bipedbc.data.dataset import DatasetError, episode_name, info, open_dataset, validate
from bipedbc.data.schedule import AMPLITUDE_RANGES, _limit, episode_schedule


@pytest.mark.slow
def test_schedule_is_seeded_and_spaced():
    a, da = episode_schedule(5, "mixed")
    b, db = episode_schedule(5, "mixed")
    assert a == b and da == db
    for p, q in zip(a, a[1:], strict=False):
        assert q.start >= p.end + 1.99  # each push after the robot recovered from the last
    # pushes come easiest first, so a loss (which ends the episode) costs only the hardest one
    for seed in range(20):
        pushes, _ = episode_schedule(seed, "mixed")
        fracs = []
        for p in pushes:
            kind = "series" if p.count > 1 else p.kind
            lo, hi = AMPLITUDE_RANGES[kind]
            fracs.append((abs(p.amplitude) / _limit(p) - lo) / (hi - lo))
        assert all(f0 <= f1 + 0.05 for f0, f1 in zip(fracs, fracs[1:], strict=False))
    paper, _ = episode_schedule(5, "paper")
    assert all(p.kind == "square" and p.width == 0.18 and p.point is None for p in paper)
    assert len({np.sign(p.amplitude) for s in range(10) for p in episode_schedule(s, "paper")[0]}) == 2


def test_collect_writes_a_valid_deterministic_file(tmp_path):
    a = tmp_path / "a.h5"
    b = tmp_path / "b.h5"
    collect(a, 3, seed=1, workers=1, progress=False)
    collect(b, 3, seed=1, workers=2, progress=False)
    assert validate(a) == [] and validate(b) == []
    d = info(a)
    assert d["episodes"] == 3 and d["samples"] > 1000
    with h5py.File(a) as fa, h5py.File(b) as fb:
        for name in fa["data"]:
            for key in ("robot_features", "W_ref", "xi_ref", "F_ext"):
                np.testing.assert_array_equal(fa["data"][name][key][()], fb["data"][name][key][()])
        g = fa["data"]["ep_000000"]
        # the targets are the scaled operator signals (equation 4's alpha and beta)
        alpha = np.array(json.loads(fa.attrs["alpha"]))
        np.testing.assert_allclose(g["W_ref"][()], g["W_H"][()] * alpha, rtol=1e-9)
    with pytest.raises(DatasetError, match="exists"):
        collect(a, 3, seed=1, workers=1, progress=False)


def test_deterministic_operator_is_recorded_and_not_mixed_on_resume(tmp_path):
    quiet = tmp_path / "quiet.h5"
    collect(quiet, 1, seed=3, workers=1, progress=False, operator_noise="none")
    with h5py.File(quiet) as f:
        header = json.loads(f.attrs["header"])
        assert header["operator_noise"] == "none" and header["human"]["cop_noise"] == 0.0
        w_quiet = f["data"]["ep_000000"]["W_ref"][()]
    lit = tmp_path / "lit.h5"
    collect(lit, 1, seed=3, workers=1, progress=False)
    with h5py.File(lit) as f:
        w_lit = f["data"]["ep_000000"]["W_ref"][()]
    n = min(len(w_quiet), len(w_lit), 500)  # standing, before the first push
    # standing, the deterministic operator only answers the robot's sensor noise (measured: 4x calmer)
    assert np.std(np.diff(w_quiet[:n, 0])) < 0.5 * np.std(np.diff(w_lit[:n, 0]))
    with pytest.raises(DatasetError, match="operator_noise"):
        collect(quiet, 2, seed=3, workers=1, progress=False, resume=True)


def test_the_coupling_of_a_collection_is_recorded_and_not_mixed_on_resume(tmp_path):
    """``coupling="latency-robust"``: the header records its K and filter, which a net trained on the file copies
    (``dataset_schema``); the same episode's trunk moment differs from the default coupling's (K_y 225 against 300
    on the same operator); resuming with another coupling is refused."""
    from bipedbc.control.coupling import coupling_record
    from bipedbc.core.params import TELEOP, TELEOP_LATENCY_ROBUST
    from bipedbc.learning.windows import dataset_schema

    robust, default = tmp_path / "robust.h5", tmp_path / "default.h5"
    collect(robust, 1, seed=3, workers=1, progress=False, coupling="latency-robust")
    collect(default, 1, seed=3, workers=1, progress=False)
    with h5py.File(robust) as f:
        header = json.loads(f.attrs["header"])
        my_robust = f["data"]["ep_000000"]["W_D"][()][:, 2]
    assert header["coupling"] == "latency-robust" and header["K"] == [200.0, 700.0, 225.0]
    assert dataset_schema(robust)["coupling"] == coupling_record(TELEOP_LATENCY_ROBUST)
    assert dataset_schema(default)["coupling"] == coupling_record(TELEOP)
    with h5py.File(default) as f:
        my_default = f["data"]["ep_000000"]["W_D"][()][:, 2]
    n = min(len(my_robust), len(my_default))
    assert np.max(np.abs(my_robust[:n] - my_default[:n])) > 1e-3
    with pytest.raises(DatasetError, match="coupling"):
        collect(robust, 2, seed=3, workers=1, progress=False, resume=True)


@pytest.mark.slow
def test_interrupted_collection_keeps_finished_episodes_and_resumes(tmp_path):
    out = tmp_path / "demo.h5"
    cmd = [sys.executable, "-m", "bipedbc.cli", "collect", "--episodes", "40", "--out", str(out), "--seed", "2",
           "--workers", "1", "--batch", "2"]  # jobs of two episodes: the file grows two at a time
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_progress(proc, 2)  # two episodes written
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert validate(out) == []
    kept = info(out)["episodes"]
    assert 2 <= kept < 40
    r = subprocess.run(cmd[:5] + [str(kept + 2)] + cmd[6:] + ["--resume"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert info(out)["episodes"] == kept + 2 and validate(out) == []
    # the resumed episodes are the ones an uninterrupted collection would have written: each episode depends on
    # its index and the dataset seed alone, so the last one, collected by itself, is the same
    index, arrays, _ = collect_episode((kept + 1, 2, "mixed", "realistic", None, 0.5, "literature", "", False))
    with h5py.File(out) as fo:
        np.testing.assert_array_equal(fo["data"][episode_name(index)]["W_ref"][()], arrays["W_ref"])


def test_corrupt_truncated_and_foreign_files_are_rejected(tmp_path):
    good = _tiny_file(tmp_path / "good.h5", n=400)
    assert validate(good) == []
    truncated = tmp_path / "trunc.h5"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(DatasetError):
        validate(truncated)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=[1, 2, 3])
    with pytest.raises(DatasetError, match="not a bipedbc"):
        open_dataset(foreign)
    nan = tmp_path / "nan.h5"
    nan.write_bytes(good.read_bytes())
    with h5py.File(nan, "a") as f:
        f["data"]["ep_000000"]["W_ref"][5, 0] = np.nan
    assert any("NaN" in p for p in validate(nan))


def test_the_dataset_commands_refuse_a_damaged_file_in_one_line(tmp_path):
    good = _tiny_file(tmp_path / "good.h5", n=400)
    truncated = tmp_path / "trunc.h5"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    nan = tmp_path / "nan.h5"
    nan.write_bytes(good.read_bytes())
    with h5py.File(nan, "a") as f:
        f["data"]["ep_000000"]["W_ref"][5, 0] = np.nan
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "dataset", "validate", str(nan)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "dataset", "info", str(truncated)], capture_output=True,
                       text=True, timeout=60, env={**os.environ})
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(os.environ.get("HDF5_USE_FILE_LOCKING", "").upper() == "FALSE", reason="HDF5 file locking off")
def test_a_file_another_process_is_writing_is_named_as_in_use(tmp_path):
    """While a collect holds the file for writing, HDF5 locks it: a reader is told so, not that it is corrupt."""
    path = tmp_path / "busy.h5"
    collect(path, 1, seed=0, workers=1, progress=False)
    with h5py.File(path, "a"):
        r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "dataset", "info", str(path)], capture_output=True,
                           text=True, timeout=60)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "in use by another process" in r.stderr and "not a readable" not in r.stderr


def _tiny_file(path, n: int = 6, episodes: int = 3):
    """A valid dataset of ``episodes`` short episodes written by the real writer (labels within the guard)."""
    from bipedbc.data.dataset import DatasetWriter

    rng = np.random.default_rng(0)
    w = DatasetWriter(path, {"seed": 1, "sample_period_s": 0.0018, "feature_names": [f"f{i}" for i in range(9)]})
    for i in range(episodes):
        arrays = {"t": np.arange(n) * 0.0018, "robot_features": rng.normal(0, 0.01, (n, 9)), "F_ext": np.zeros(n),
                  "xi_R": np.zeros((n, 3)), "xi_H": np.zeros((n, 3)), "W_H": np.zeros((n, 3)), "W_D": np.zeros((n, 3)),
                  "xi_ref": np.tile([0.0, 1.0, 0.0], (n, 1)), "W_ref": np.tile([0.0, 58.9, 0.0], (n, 1)),
                  "felt_wrench": np.zeros((n, 2))}
        w.write_episode(i, arrays, {"seed": i})
    w.close()
    return path


def test_validate_names_each_kind_of_damage(tmp_path):
    """Each defect of a dataset file, made on a copy of a valid one, is reported by ``validate`` in its own words
    (or, where the file cannot be read as a dataset at all, refused with a DatasetError)."""
    import shutil

    good = _tiny_file(tmp_path / "good.h5")
    assert validate(good) == []

    def damaged(name, change):
        path = tmp_path / f"{name}.h5"
        shutil.copy(good, path)
        with h5py.File(path, "r+") as f:
            change(f)
        return path

    def replace(f, key, value, ep="ep_000000"):
        del f["data"][ep][key]
        f["data"][ep].create_dataset(key, data=value)

    cases = {
        "units attribute does not list every column":
            lambda f: f.attrs.__setitem__("units", json.dumps({"t": "s"})),
        "ep_000000/felt_wrench: shape (6, 3), expected (T, 2)": lambda f: replace(f, "felt_wrench", np.zeros((6, 3))),
        "ep_000000/robot_features: shape (6,), expected (T, 9)": lambda f: replace(f, "robot_features", np.zeros(6)),
        "ep_000000: arrays of different lengths [5, 6]": lambda f: replace(f, "F_ext", np.zeros(5)),
        "ep_000000/W_D: NaN or inf": lambda f: replace(f, "W_D", np.full((6, 3), np.nan)),
        "ep_000001: 6 samples with non-physical labels":
            lambda f: replace(f, "W_ref", np.tile([0.0, -5.0, 0.0], (6, 1)), "ep_000001"),
        "ep_000000: samples not 1.8 ms apart": lambda f: replace(f, "t", np.arange(6) * 0.002),
        "ep_000002: no valid split attribute": lambda f: f["data"]["ep_000002"].attrs.__setitem__("split", "other"),
        "names a missing episode ep_000009":
            lambda f: (f["mask"].__delitem__("test"), f["mask"].create_dataset("test", data=np.array([b"ep_000009"]))),
        "no /mask group (splits)": lambda f: f.__delitem__("mask"),
        "ep_000001: unreadable or incomplete": lambda f: f["data"]["ep_000001"].__delitem__("xi_ref"),
        "splits do not cover every episode":
            lambda f: (f["mask"].__delitem__("train"), f["mask"].create_dataset("train", data=np.array([], "S"))),
    }
    with h5py.File(good, "r") as f:
        first_split = f["data"]["ep_000000"].attrs["split"]
    other = next(s for s in ("train", "valid", "test") if s != first_split)

    def listed_twice(f):
        names = [x for x in f["mask"][other][()]] + [b"ep_000000"]
        del f["mask"][other]
        f["mask"].create_dataset(other, data=np.array(names, dtype="S"))
    a, b = sorted([first_split, other], key=("train", "valid", "test").index)  # the order validate reads them
    cases[f"episode ep_000000 is in both {a} and {b}"] = listed_twice
    # 3 parts per million off the 1.8 ms period is a wrong sample period (the tolerance is 1e-9 s + 1 ppm)
    cases["ep_000001: samples not 1.8 ms apart"] = lambda f: replace(f, "t", np.arange(6) * 0.0018 * (1 + 3e-6),
                                                                    "ep_000001")
    for message, change in cases.items():
        problems = validate(damaged(message[:12].replace("/", "_").replace(" ", "_"), change))
        assert any(message in p for p in problems), (message, problems)
    short = _tiny_file(tmp_path / "one_sample.h5", n=1)  # one sample: no spacing to check
    assert validate(short) == []
    two = tmp_path / "two.h5"
    _tiny_file(two, n=2)
    with h5py.File(two, "r+") as f:
        replace(f, "t", np.array([0.0, 0.01]))
    assert any("1.8 ms apart" in p for p in validate(two))
    with pytest.raises(DatasetError, match="attributes incomplete"):
        validate(damaged("noperiod", lambda f: f.attrs.__delitem__("sample_period_s")))
    with pytest.raises(DatasetError, match="no /data group"):
        validate(damaged("nodata", lambda f: f.__delitem__("data")))


def test_splits_are_drawn_per_episode_80_10_10_from_the_seed():
    """The split of episode i follows from (dataset seed, i) alone: 80 % train, 10 % valid, 10 % test over many
    episodes; with seed 1 the first four are train, valid, test, train (the learning tests rely on it)."""
    from bipedbc.data.dataset import split_of

    draws = [split_of(5, i) for i in range(20000)]
    for name, share in (("train", 0.8), ("valid", 0.1), ("test", 0.1)):
        assert abs(draws.count(name) / len(draws) - share) < 0.01, name
    assert [split_of(1, i) for i in range(4)] == ["train", "valid", "test", "train"]
    assert draws == [split_of(5, i) for i in range(20000)]
    assert [split_of(6, i) for i in range(200)] != draws[:200]


def test_info_counts_episodes_samples_losses_and_splits_and_gives_each_columns_statistics(tmp_path):
    """``dataset info`` in-process: every number recomputed here from the arrays that were written."""
    from bipedbc.data.dataset import DatasetWriter, split_of

    rng = np.random.default_rng(5)
    path = tmp_path / "info.h5"
    w = DatasetWriter(path, {"seed": 3, "sample_period_s": 0.0018, "pushes": "mixed"})
    written = []
    for i, n in enumerate((4, 7, 5, 3)):
        arrays = {"t": np.arange(n) * 0.0018, "robot_features": rng.normal(0, 1, (n, 9)), "F_ext": rng.normal(0, 5, n),
                  "xi_R": rng.normal(0, 1, (n, 3)), "xi_H": rng.normal(0, 1, (n, 3)), "W_H": rng.normal(0, 1, (n, 3)),
                  "W_D": rng.normal(0, 1, (n, 3)), "xi_ref": rng.normal(0, 1, (n, 3)),
                  "W_ref": rng.normal(0, 1, (n, 3)), "felt_wrench": rng.normal(0, 1, (n, 2))}
        human = {"operator_kind": "human"} if i in (0, 2) else {}
        w.write_episode(i, arrays, {"seed": i, "balance_lost": i in (1, 3), **human, **({"aborted": True} if i == 2
                                                                                       else {})})
        written.append(arrays)
    w.close()
    r = info(path)
    assert (r["episodes"], r["samples"], r["seed"], r["pushes"]) == (4, 19, 3, "mixed")
    assert r["file"] == str(path) and r["origins"] == {"human": 2, "synthetic": 2} and r["aborted"] == 1
    assert r["duration_s"] == pytest.approx(19 * 0.0018, abs=1e-12) and r["sample_period_s"] == 0.0018
    assert r["episodes_ending_in_loss"] == 2
    want = {s: sum(split_of(3, i) == s for i in range(4)) for s in ("train", "valid", "test")}
    assert r["splits"] == want and sum(want.values()) == 4
    from bipedbc.data.dataset import ARRAYS

    assert set(r["columns"]) == set(ARRAYS)
    for key in ARRAYS:
        arr = np.concatenate([np.asarray(a[key]).reshape(len(a["t"]), -1) for a in written])
        got = r["columns"][key]
        for stat, f in (("mean", np.mean), ("std", np.std), ("min", np.min), ("max", np.max)):
            np.testing.assert_allclose(got[stat], f(arr, axis=0), rtol=1e-12, atol=1e-12)
    empty = tmp_path / "empty.h5"
    DatasetWriter(empty, {"seed": 3, "sample_period_s": 0.0018}).close()
    r = info(empty)
    assert (r["episodes"], r["samples"], r["columns"], r["aborted"]) == (0, 0, {}, 0)
    assert r["origins"] == {"human": 0, "synthetic": 0} and r["splits"] == {"train": 0, "valid": 0, "test": 0}
    one = tmp_path / "one.h5"
    w = DatasetWriter(one, {"seed": 3, "sample_period_s": 0.0018})
    w.write_episode(0, written[0], {"seed": 0, "balance_lost": False})
    w.close()
    assert info(one)["episodes"] == 1 and set(info(one)["columns"]) == set(ARRAYS)


def test_the_writer_creates_refuses_and_resumes_files_as_documented(tmp_path):
    """A new file in a new directory; an existing file refused unless resumed; resume=True on a missing file
    creates it; a resumed file keeps its episodes and takes more; header values of any type round-trip (dicts
    and lists as JSON, numbers as numbers); arrays are stored as float64 whatever they came as; an array of the
    wrong shape is refused by name."""
    from bipedbc.core.errors import DataError
    from bipedbc.data.dataset import DatasetWriter

    nested = tmp_path / "a" / "b" / "new.h5"
    _tiny_file(nested, episodes=2)
    assert validate(nested) == []
    header = {"seed": 1, "sample_period_s": 0.0018}
    with pytest.raises(DatasetError, match="exists: resume it, or write to another file"):
        DatasetWriter(nested, header)
    w = DatasetWriter(nested, header, resume=True)
    assert w.done() == {0, 1}
    n = 4
    arrays = {"t": np.arange(n) * 0.0018, "robot_features": np.zeros((n, 9), dtype=np.int32), "F_ext": np.zeros(n),
              "xi_R": np.zeros((n, 3)), "xi_H": np.zeros((n, 3)), "W_H": np.zeros((n, 3)), "W_D": np.zeros((n, 3)),
              "xi_ref": np.tile([0.0, 1.0, 0.0], (n, 1)), "W_ref": np.tile([0.0, 58.9, 0.0], (n, 1)),
              "felt_wrench": np.zeros((n, 2))}
    w.write_episode(7, arrays, {"seed": 7, "push": ["square:amp=3,width=0.1"], "note": None})
    for key, bad in (("felt_wrench", np.zeros((n, 3))), ("robot_features", np.zeros(n))):
        with pytest.raises(DataError, match=f"episode ep_000008: array {key} has shape"):
            w.write_episode(8, {**arrays, key: bad}, {"seed": 8})
    assert w.done() >= {0, 1, 7}
    w.close()
    with h5py.File(nested, "r") as f:
        g = f["data"]["ep_000007"]
        assert g["robot_features"].dtype == np.float64
        assert json.loads(g.attrs["push"]) == ["square:amp=3,width=0.1"] and json.loads(g.attrs["note"]) is None
        assert g.attrs["seed"] == 7
    fresh = tmp_path / "fresh.h5"
    w = DatasetWriter(fresh, {"seed": 2, "sample_period_s": 0.0018, "pushes": {"kind": "mixed"}}, resume=True)
    w.close()
    with h5py.File(fresh, "r") as f:
        assert f.attrs["seed"] == 2 and json.loads(f.attrs["pushes"]) == {"kind": "mixed"}


def test_files_that_cannot_be_read_are_named_for_what_they_are(tmp_path):
    with pytest.raises(DatasetError, match=r"missing[.]h5: no such dataset file"):
        open_dataset(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all" * 100)
    with pytest.raises(DatasetError, match=r"junk[.]h5: not a readable HDF5 file"):
        open_dataset(junk)


def _console_episode(n: int = 5, **attrs):
    """A console episode's arrays (the required ones, plus qpos, operator_body and plate) and its origin attributes."""
    arrays = {"t": np.arange(n) * 0.0018, "robot_features": np.zeros((n, 9)), "F_ext": np.zeros(n),
              "xi_R": np.zeros((n, 3)), "xi_H": np.zeros((n, 3)), "W_H": np.zeros((n, 3)), "W_D": np.zeros((n, 3)),
              "xi_ref": np.tile([0.0, 1.0, 0.0], (n, 1)), "W_ref": np.tile([0.0, 58.9, 0.0], (n, 1)),
              "felt_wrench": np.zeros((n, 2)), "qpos": np.ones((n, 9), dtype=np.float32),
              "operator_body": np.zeros((n, 4)), "plate": np.zeros((n, 3))}
    origin = {"operator_kind": "human", "device": "keyboard", "operator_name": "Ada",
              "recorded_at": "2026-12-20T10:00:00", "time_scale": 1.0,
              "lateness_ms": json.dumps({"median": 0.1, "p99": 0.0}), "ticks_late": 0,
              "outcome": "survived", "aborted": False}
    return arrays, {"seed": 0, "balance_lost": False, **origin, **attrs}


def test_a_console_episode_stores_its_optional_arrays_and_its_origin_is_checked_field_by_field(tmp_path):
    """qpos (any number of columns), operator_body (4) and plate (3) are stored as float64, compressed, under their
    names; a wrong shape is refused by name; every origin attribute of a human episode is checked, each problem
    in its own words."""
    import h5py

    from bipedbc.core.errors import DataError
    from bipedbc.data.dataset import DatasetWriter, episode_origin, human_attr_problems

    path = tmp_path / "console.h5"
    w = DatasetWriter(path, {"seed": 2, "sample_period_s": 0.0018})
    arrays, attrs = _console_episode()
    w.write_episode(0, arrays, attrs)
    for key, bad, want in (("operator_body", np.zeros((5, 3)), "4"), ("qpos", np.zeros(5), "n"),
                           ("plate", np.zeros((5, 3, 1)), "3")):
        with pytest.raises(DataError) as e:
            w.write_episode(1, {**arrays, key: bad}, attrs)
        assert str(e.value) == f"episode ep_000001: array {key} has shape {bad.shape}, expected (T, {want})"
    assert w.done() == {0}  # a refused episode leaves nothing behind
    w.close()
    assert validate(path) == []
    with h5py.File(path, "r") as f:
        g = f["data"]["ep_000000"]
        for key in ("qpos", "operator_body", "plate"):
            assert g[key].dtype == np.float64 and g[key].compression == "gzip"
            np.testing.assert_array_equal(g[key][()], arrays[key])
        assert episode_origin(g.attrs) == "human"
    assert episode_origin({}) == "synthetic" and episode_origin({"operator_kind": "synthetic"}) == "synthetic"
    assert human_attr_problems(attrs) == []
    assert human_attr_problems({k: v for k, v in attrs.items() if k != "device"}) == ["lacks attribute device"]
    cases = [({"device": "joystick"}, "device 'joystick' is not one of keyboard, gamepad, board, file"),
             ({"operator_name": "  "}, "operator_name is empty"),
             ({"recorded_at": "yesterday"}, "recorded_at 'yesterday' is not YYYY-MM-DDTHH:MM:SS"),
             ({"time_scale": 0.5}, "time_scale 0.5 is not a finite factor >= 1"),
             ({"lateness_ms": json.dumps({"median": -0.1, "p99": 1.0})},
              "lateness_ms has a negative or non-finite value"),
             ({"lateness_ms": json.dumps({"median": float("nan"), "p99": 1.0})},
              "lateness_ms has a negative or non-finite value"),
             ({"lateness_ms": "[]"}, "lateness_ms is not a JSON object with median and p99"),
             ({"ticks_late": -1}, "ticks_late is negative"),
             ({"outcome": "won", "aborted": False}, "outcome 'won' is not one of survived, lost, stopped, aborted"),
             ({"aborted": True}, "aborted and outcome disagree")]
    for change, problem in cases:
        assert human_attr_problems({**attrs, **change}) == [problem], change
    assert human_attr_problems({**attrs, "outcome": "aborted", "aborted": True}) == []


def test_validate_names_a_console_episodes_bad_optional_array_and_bad_origin(tmp_path):
    import h5py

    from bipedbc.data.dataset import DatasetWriter

    path = tmp_path / "bad.h5"
    w = DatasetWriter(path, {"seed": 2, "sample_period_s": 0.0018})
    arrays, attrs = _console_episode()
    w.write_episode(0, arrays, attrs)
    w.write_episode(1, {k: v for k, v in arrays.items() if k != "qpos"}, {"seed": 1, "balance_lost": False})
    w.close()
    assert validate(path) == []
    with h5py.File(path, "r+") as f:
        g = f["data"]["ep_000000"]
        del g["plate"]
        g.create_dataset("plate", data=np.zeros((4, 3)))  # one sample short
        g["operator_body"][2, 1] = np.nan
        del g["qpos"]
        g.create_dataset("qpos", data=np.zeros(5))  # not (T, nq)
        g.attrs["device"] = "joystick"
    assert validate(path) == ["ep_000000/qpos: shape (5,) does not match the episode's samples",
                              "ep_000000/operator_body: NaN or inf",
                              "ep_000000/plate: shape (4, 3) does not match the episode's samples",
                              "ep_000000: device 'joystick' is not one of keyboard, gamepad, board, file"]


def test_a_resumed_file_must_come_from_the_same_recipe(tmp_path):
    from bipedbc.data.dataset import RESUME_KEYS, DatasetWriter

    path = tmp_path / "r.h5"
    DatasetWriter(path, {"seed": 2, "sample_period_s": 0.0018, "pushes": "mixed"}).close()
    assert "pushes" in RESUME_KEYS
    with pytest.raises(DatasetError) as e:
        DatasetWriter(path, {"seed": 2, "sample_period_s": 0.0018, "pushes": "paper"}, resume=True)
    assert str(e.value) == f"{path}: resumed with a different pushes ('paper', file has 'mixed')"
    DatasetWriter(path, {"seed": 2, "sample_period_s": 0.0018, "pushes": "mixed"}, resume=True).close()


def test_which_episodes_train_for_each_operator_choice_and_a_discarded_one_leaves_the_splits(tmp_path):
    from bipedbc.core.errors import DataError
    from bipedbc.data.dataset import DatasetWriter, trains

    human, synthetic = {"operator_kind": "human"}, {}
    assert [trains(a, op) for a in (human, synthetic) for op in ("all", "human", "synthetic")] == \
        [True, True, False, True, False, True]
    assert not trains({**human, "aborted": True}, "all") and not trains({"aborted": True}, "synthetic")
    assert trains(human)  # all by default
    with pytest.raises(DataError) as e:
        trains(human, "robots")
    assert str(e.value) == "operator must be human, synthetic or all, not 'robots'"
    path = tmp_path / "d.h5"
    w = DatasetWriter(path, {"seed": 2, "sample_period_s": 0.0018})
    arrays, attrs = _console_episode()
    for i in range(3):
        w.write_episode(i, arrays, attrs)
    assert w.delete_episode(1) and not w.delete_episode(1) and not w.delete_episode(7)
    assert w.done() == {0, 2}
    w.close()
    assert validate(path) == []  # the masks no longer name the discarded episode
    with h5py.File(path, "r") as f:
        named = sorted(n.decode() for s in ("train", "valid", "test") for n in f["mask"][s][()])
    assert named == ["ep_000000", "ep_000002"]


def test_open_dataset_names_a_file_another_process_holds_for_writing(tmp_path):
    """In-process: another process (plain h5py) holds the file open for writing; the reader is told who, in one
    line, not that the file is corrupt."""
    path = _tiny_file(tmp_path / "held.h5")
    holder = subprocess.Popen([sys.executable, "-c", "import h5py, sys, time; f = h5py.File(sys.argv[1], 'a'); "
                               "print('ready', flush=True); time.sleep(60)", str(path)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ready"
        with pytest.raises(DatasetError) as e:
            open_dataset(path)
        assert str(e.value) == f"{path}: in use by another process (is a collect still writing it?)"
    finally:
        holder.kill()
        holder.wait()


def test_arrays_encoded_where_they_were_simulated_read_back_bit_for_bit_through_hdf5s_own_filters(tmp_path):
    """A collection worker compresses an episode's arrays itself (encode_arrays) and the driver copies the chunk bytes
    into the file: HDF5 reads them back through its shuffle and deflate filters to the very values, an empty array and
    a raw one beside encoded ones included; an encoded array of the wrong shape is refused by name; the split masks
    kept in memory equal those read from the episodes' attributes, also after a resume."""
    from bipedbc.core.errors import DataError
    from bipedbc.data.dataset import SPLITS, DatasetWriter, EncodedArray, encode_array, encode_arrays

    rng = np.random.default_rng(3)
    arrays, attrs = _console_episode(n=700)
    arrays = {k: np.asarray(v, dtype=float) + rng.normal(scale=1e-3, size=np.shape(v))
              for k, v in arrays.items() if k != "t"} | {"t": arrays["t"]}
    path = tmp_path / "encoded.h5"
    w = DatasetWriter(path, {"seed": 4, "sample_period_s": 0.0018})
    encoded = encode_arrays(arrays)
    assert isinstance(encoded["W_D"], EncodedArray) and isinstance(encode_array(np.zeros((0, 9))), np.ndarray)
    w.write_episode(0, encoded, attrs)
    w.write_episode(1, {**encoded, "W_H": arrays["W_H"]}, attrs)
    with pytest.raises(DataError) as e:
        w.write_episode(2, {**encoded, "xi_R": encode_array(arrays["xi_R"][:, :2])}, attrs)
    assert str(e.value) == "episode ep_000002: array xi_R has shape (700, 2), expected (T, 3)"
    w.close()
    w = DatasetWriter(path, {"seed": 4}, resume=True)
    for i in range(2, 12):
        w.write_episode(i, encoded, attrs)
    w.close()
    assert validate(path) == []
    with h5py.File(path, "r") as f:
        for name in ("ep_000000", "ep_000001", "ep_000011"):
            g = f["data"][name]
            for key, a in arrays.items():
                assert g[key].compression == "gzip" and g[key].shuffle and g[key].shape == a.shape
                np.testing.assert_array_equal(g[key][()], a)
        names = sorted(f["data"])
        for split in SPLITS:
            want = [n for n in names if f["data"][n].attrs["split"] == split]
            assert [n.decode() for n in f["mask"][split][()]] == want
        assert sum(len(f["mask"][s]) for s in SPLITS) == 12
    w = DatasetWriter(path, {"seed": 4}, resume=True)
    empty, _ = _console_episode(n=0)
    w.write_episode(12, encode_arrays(empty), attrs)
    w.close()
    with h5py.File(path, "r") as f:
        assert f["data"]["ep_000012"]["robot_features"].shape == (0, 9)
        assert sum(len(f["mask"][s]) for s in SPLITS) == 13
