"""The command line as a user meets it: real subprocesses, real files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np


def bipedbc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "bipedbc.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_help_lists_commands_and_units():
    r = bipedbc("--help")
    assert r.returncode == 0
    for cmd in ("simulate", "limit", "view", "demo", "tune-frc", "build-model"):
        assert cmd in r.stdout
    r = bipedbc("simulate", "--help")
    text = " ".join(r.stdout.split())  # argparse wraps lines
    assert r.returncode == 0 and "episode length (s)" in text and "Units: N, s, N*s" in text


def test_simulate_writes_summary_timeseries_and_figure(tmp_path):
    out = tmp_path / "ep"
    r = bipedbc("simulate", "--controller", "frc", "--push", "square:amp=10,width=0.1,start=0.5",
                "--duration", "1.5", "--seed", "0", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    for key in ("balance_lost", "loss_reason", "loss_time", "foot_slip", "slip_time", "max_trunk_angle_deg",
                "sensing"):
        assert key in s
    assert s["balance_lost"] is False and s["sensing"] == "realistic"
    data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    assert len(data) == int(round(1.5 / 0.0018))
    assert np.max(data["push_fx"]) == 10.0
    assert (out / "episode.png").stat().st_size > 10_000


def test_simulate_reports_a_huge_push_as_loss_and_still_exits_0(tmp_path):
    r = bipedbc("simulate", "--push", "square:amp=300,width=0.18,start=0.5", "--duration", "2",
                "--sensing", "ideal", "--out", str(tmp_path), "--no-figure")
    assert r.returncode == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["balance_lost"] and s["loss_time"] > 0.5 and s["sensing"] == "ideal"


def test_malformed_push_is_one_line_exit_2(tmp_path):
    r = bipedbc("simulate", "--push", "square:amp=oops,width=0.1", "--out", str(tmp_path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'amp'" in lines[0]
    assert not (tmp_path / "summary.json").exists()


def test_limit_json():
    r = bipedbc("limit", "--push", "square:amp=1,width=0.1", "--json")
    assert r.returncode == 0
    d = json.loads(r.stdout)
    assert abs(d["reference_limit_N"] - d["closed_form_square_N"]) < 0.05
    assert d["assumptions"]


def test_build_model_check():
    r = bipedbc("build-model", "--check")
    assert r.returncode == 0, r.stderr


def test_video_without_gl_or_encoder_is_a_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "view", "--duration", "0.1", "--video",
                        str(tmp_path / "a.mp4")], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "MUJOCO_GL": "nonexistent-backend", "DISPLAY": ""})
    assert r.returncode != 0
    assert len(r.stderr.strip().splitlines()) == 1 and "error" in r.stderr


def test_simulate_teleop_writes_the_human_signals_and_replays_them(tmp_path):
    out = tmp_path / "tele"
    r = bipedbc("simulate", "--controller", "teleop", "--push", "square:amp=10,width=0.1,start=0.3",
                "--duration", "1.0", "--out", str(out), "--no-figure")
    assert r.returncode == 0, r.stderr
    data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    for col in ("W_H_x", "W_H_z", "W_H_y", "xi_H_x", "human_com_x", "human_cop_x", "bfi_force_x"):
        assert col in data.dtype.names
    # the recorded operator signals are a valid replay file for the same pipeline
    rec = tmp_path / "operator.csv"
    cols = ["t", "W_H_x", "W_H_z", "W_H_y", "xi_H_x", "xi_H_z", "xi_H_y"]
    np.savetxt(rec, np.column_stack([data[c] for c in cols]), delimiter=",", header=",".join(cols), comments="")
    r = bipedbc("simulate", "--controller", "teleop", "--operator", str(rec), "--duration", "1.0",
                "--out", str(tmp_path / "replay"), "--no-figure")
    assert r.returncode == 0, r.stderr
    r = bipedbc("simulate", "--controller", "teleop", "--operator", str(tmp_path / "missing.csv"),
                "--duration", "0.5", "--out", str(tmp_path / "x"))
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and "does not exist" in r.stderr


STUDY_RESULTS = "docs/results/reproduce_seeds012.json"
"""The multi-seed study whose goals and thresholds docs/results.md and the README publish (make reproduce)."""


def test_the_published_results_are_generated_from_the_committed_results_files(tmp_path):
    """docs/results.md and the README's table are exactly what `bipedbc results` makes of the committed study
    results, docs/results_pretrained.md of the shipped model's full evaluation: nobody edited a number by hand, and
    none is stale."""
    import shutil

    repo = Path(__file__).resolve().parents[1]
    (tmp_path / "docs" / "results").mkdir(parents=True)
    for name in (Path(STUDY_RESULTS).name, "pretrained_full.json", "study_seed0_full.json", "bench.json"):
        shutil.copy(repo / "docs" / "results" / name, tmp_path / "docs" / "results")
    text = (repo / "README.md").read_text()
    start, end = text.index("<!-- results:start"), text.index("<!-- results:end -->")
    (tmp_path / "README.md").write_text(text[:start] + "<!-- results:start (generated by bipedbc results; do not "
                                        "edit) -->\n| stale | table |\n" + text[end:])
    r = bipedbc("results", STUDY_RESULTS, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "docs" / "results.md").read_text() == (repo / "docs" / "results.md").read_text()
    assert (tmp_path / "README.md").read_text() == text
    assert (tmp_path / "docs" / "results_thresholds.png").stat().st_size > 1000  # the study's figure, linked
    assert "](results_thresholds.png)" in (repo / "docs" / "results.md").read_text()
    r = bipedbc("results", "docs/results/pretrained_full.json", "--out", "docs/results_pretrained.md", "--no-readme",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "docs" / "results_pretrained.md").read_text() == \
        (repo / "docs" / "results_pretrained.md").read_text()
    r = bipedbc("results", "docs/results/study_seed0_full.json", "--out", "docs/results_study_seed0.md", "--no-readme",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "docs" / "results_study_seed0.md").read_text() == \
        (repo / "docs" / "results_study_seed0.md").read_text()
    assert "| 100 ms square | 33.9 N |" in text  # the 100 ms pulse's limit: m g (d/2) / h / (1 - exp(-w T))
    study = json.loads((repo / STUDY_RESULTS).read_text())
    assert len(study["finished_seeds"]) >= 3 and f"training seeds {study['finished_seeds'][0]}-" in text


def test_results_refuses_a_file_that_is_not_an_evaluation(tmp_path):
    bad = tmp_path / "r.json"
    bad.write_text('{"schema": "something else"}')
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "results", str(bad), "--out", str(tmp_path / "o.md"),
                        "--no-readme"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and "bipedbc.evaluate/1" in r.stderr
    assert not (tmp_path / "o.md").exists()


def test_the_physics_only_replay_is_the_same_episode():
    """bench's physics-only rate replays an frc episode's recorded actuator inputs and push through mj_step
    alone: it must be that episode, state for state, or the rate would time another motion."""
    from bipedbc.studies.bench import physics_only

    r = physics_only(repeats=1)
    assert r["final_qpos_error"] == 0.0 and r["episodes_per_s"] > 0


def test_bench_reports_the_physics_only_rate_and_every_controllers_ratio():
    r = bipedbc("bench", "--no-throughput", "--json", "--episodes", "2")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["physics_only_episodes_per_s"] > 0
    assert set(out["ratio_to_physics"]) >= {"frc", "frc_i", "teleop", "bc"}
    assert all(v > 0 for v in out["ratio_to_physics"].values())  # measured, not judged: no timing asserts here


def test_each_ratio_to_physics_comes_from_paired_runs_and_the_speed_table_shows_them():
    """The ratio of a controller's throughput to the physics alone: each run is the controller's rate over the
    physics rate measured just before it (the mean over as many replays as episodes); the speed table prints the
    median and every run, at the batch they ran."""
    from bipedbc.evaluation.results_table import speed_markdown
    from bipedbc.studies.bench import paired_ratios, physics_only

    runs = paired_ratios("frc", None, 2, 2, pairs=2)
    assert len(runs) == 2 and all(0 < r < 5 for r in runs)
    phys = physics_only(repeats=3)
    assert phys["mean_episodes_per_s"] <= phys["episodes_per_s"]  # the mean of the replays, the best of them
    bench = {"physics_only_episodes_per_s": 40.0, "physics_only": {"tick_us": 15.0}, "cpu_count": 2,
             "tick_ms": {"bc": {"median": 0.09, "p99": 0.2}},
             "ratio_to_physics": {"frc": 0.51, "frc_i": 0.5, "teleop": 0.49, "bc": 0.3},
             "ratio_to_physics_runs": {c: [0.49, v, 0.6] for c, v in
                                       {"frc": 0.51, "frc_i": 0.5, "teleop": 0.49, "bc": 0.3}.items()},
             "ratio_batch": {"frc": 64, "frc_i": 256, "teleop": 64, "bc": 256}}
    text = "\n".join(speed_markdown(bench, Path("bench.json")))
    row = ("| frc, one worker, batch 64 | 0.510 of physics: median of 3 paired runs (0.490, 0.510, 0.600) "
           "| >= 0.5 | met |")
    assert row in text
    assert "| teleop, one worker, batch 64 | 0.490 of physics" in text and "**missed**" in text


def test_the_scratch_batch_size_comes_from_the_environment_and_a_bad_one_is_one_line(tmp_path):
    """BIPEDBC_SCRATCH_MIN_BATCH sets where a batch starts stepping through one scratch MjData (0: never); a value that
    is not a number of robots stops a command before any episode, in one line, exit 2."""
    import os

    probe = "import sys; from bipedbc.sim import scratch; print(scratch.MIN_BATCH == sys.maxsize, scratch.MIN_BATCH)"
    for value, want in (("0", "True"), ("16", "False 16")):
        r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                           env={**os.environ, "BIPEDBC_SCRATCH_MIN_BATCH": value})
        assert r.returncode == 0 and r.stdout.split()[:len(want.split())] == want.split(), r.stderr
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "evaluate", "--controllers", "frc", "--quick", "--parts",
                        "jerk", "--out", str(tmp_path / "e")], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "BIPEDBC_SCRATCH_MIN_BATCH": "many"})
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "BIPEDBC_SCRATCH_MIN_BATCH" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "e" / "results.json").exists()
