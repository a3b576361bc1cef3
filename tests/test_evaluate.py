"""The evaluation suite's pieces: jerk on an analytic signal, the cached search against the linear
scan, batched against one-at-a-time episodes, DAgger's blend, the pretrained BC in the loop."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_for_progress

from bipedbc.control.bc.model_dir import resolve_model
from bipedbc.core.params import SIM
from bipedbc.evaluation.protocol import controller_spec
from bipedbc.evaluation.searches import run_push
from bipedbc.evaluation.threshold import failed, linear_scan, search_thresholds
from bipedbc.rollout.episode import run_episode
from bipedbc.rollout.jerk import jerk_costs
from bipedbc.sim.pushes import parse_push

PRETRAINED = resolve_model("pretrained")


def test_jerk_cost_of_a_sinusoid_matches_the_analytic_value_and_ignores_high_frequencies():
    dt = SIM.control_period
    t = np.arange(0, 4.0, dt)
    w = 2 * np.pi * 1.0  # 1 Hz body motion, well inside the 10 Hz band
    a_v, a_r = 0.05, 0.3
    log = {"t": t, "true_com_vx": a_v * np.sin(w * t), "true_com_vz": np.zeros_like(t),
           "true_trunk_rate": a_r * np.sin(w * t)}
    sel = (t >= 1.0) & (t < 3.0)
    exact_l = np.sum((a_v * w**2 * np.sin(w * t[sel])) ** 2)
    exact_a = np.sum((a_r * w**2 * np.sin(w * t[sel])) ** 2)
    # the zero-phase filter (first order, forward-backward twice) passes |H|^4 = 1 / (1 + (f/fc)^2)^2 at 1 Hz
    gain2 = (1 / (1 + (1.0 / 10.0) ** 2)) ** 4
    j = jerk_costs(log, push_start=1.0)
    assert j["J_L"] == pytest.approx(exact_l * gain2, rel=0.02)
    assert j["J_A"] == pytest.approx(exact_a * gain2, rel=0.02)
    # 60 Hz sensor-like ripple on the velocity (its raw jerk is 36x the motion's) is filtered out
    noisy = dict(log, true_com_vx=log["true_com_vx"] + 0.01 * a_v * np.sin(2 * np.pi * 60 * t))
    assert jerk_costs(noisy, push_start=1.0)["J_L"] == pytest.approx(j["J_L"], rel=0.02)


def test_the_suite_search_returns_the_linear_scan_answer(tmp_path):
    spec = controller_spec("frc")
    push = parse_push("square:amp=1,width=0.5,start=1.0")

    def run(a: int) -> dict:
        return run_push(tmp_path, spec, push.scaled(float(a)), "realistic", 0)

    fast = search_thresholds(run, start=8, max_amp=60)
    assert fast["contact_loss"] == linear_scan(lambda a: failed(run(a)), 60)
    assert 8 <= fast["contact_loss"] <= 16  # a 500 ms push: reference limit 14.5 N
    assert fast["foot_slip"] == linear_scan(lambda a: run(a)["foot_slip"], fast["contact_loss"])
    # a rerun of the search is served from the episode cache: the same answer, no new episode
    files = sorted(tmp_path.glob("*.json"))
    assert 0 < len(files) <= 16
    assert search_thresholds(run, start=8, max_amp=60) == fast
    assert sorted(tmp_path.glob("*.json")) == files


def test_pretrained_bc_survives_a_moderate_push_and_has_no_fallbacks():
    ep = run_episode("bc", [parse_push("square:amp=15,width=0.1,start=0.6")], 2.5, seed=0, model_dir=PRETRAINED)
    assert not ep.summary["balance_lost"]
    assert ep.summary["bc_fallbacks"] == 0
    ep = run_episode("bc", [parse_push("square:amp=120,width=0.1,start=0.6")], 2.5, seed=0, model_dir=PRETRAINED)
    assert ep.summary["balance_lost"]  # beyond the reference limit (34 N): physics still wins


def test_dagger_with_beta_one_is_exactly_teleoperation():
    from bipedbc.data.dagger import DAggerController

    push = [parse_push("square:amp=20,width=0.2,start=0.5")]
    tele = run_episode("teleop", push, 1.5, seed=7, sensing="realistic")
    dag = run_episode(DAggerController(PRETRAINED, 1.0, seed=7), push, 1.5, seed=7, sensing="realistic")
    np.testing.assert_allclose(dag.log["true_com_x"], tele.log["true_com_x"], atol=1e-12)
    np.testing.assert_allclose(dag.log["W_ref_x"], tele.log["W_ref_x"], atol=1e-12)


def test_dagger_with_beta_zero_is_exactly_the_cloned_controller_and_batches_alike():
    """beta = 0: the blend commands the cloned controller's wrench (the operator only shadows), tick by tick, for
    one robot and for a batch of them (the cloned controller's wrench path, one window per robot)."""
    from bipedbc.data.dagger import DAggerController
    from bipedbc.rollout.batch import run_batch

    push = [parse_push("square:amp=20,width=0.2,start=0.5")]
    bc = run_episode("bc", push, 1.2, seed=7, sensing="realistic", model_dir=PRETRAINED)
    dag = run_episode(DAggerController(PRETRAINED, 0.0, seed=7), push, 1.2, seed=7, sensing="realistic")
    np.testing.assert_allclose(dag.log["true_com_x"], bc.log["true_com_x"], atol=1e-12)
    np.testing.assert_allclose(dag.log["wrench_fx"], bc.log["wrench_fx"], atol=1e-9)
    pushes = [[parse_push(f"square:amp={a},width=0.2,start=0.5")] for a in (10, 20)]
    batch = run_batch([DAggerController(PRETRAINED, 0.0, seed=s) for s in (7, 8)], pushes, 1.2, seeds=[7, 8], batch=2)
    for p, seed, b in zip(pushes, [7, 8], batch, strict=True):
        one = run_episode("bc", p, 1.2, seed=seed, record=False, model_dir=PRETRAINED).summary
        assert b["max_trunk_angle_deg"] == one["max_trunk_angle_deg"] and b["balance_lost"] == one["balance_lost"]


def test_pretrained_bc_needs_no_torch_and_no_mujoco():
    code = ("import sys; from bipedbc.control.bc.controller import BCController; c = BCController(sys.argv[1]); "
            "assert c.nets.kind == 'onnx_fused', c.nets.kind; "
            "assert 'torch' not in sys.modules and 'mujoco' not in sys.modules; print('ok')")
    r = subprocess.run([sys.executable, "-c", code, PRETRAINED], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


@pytest.mark.parametrize("argv, needle", [
    (["--controllers", "frc,walker"], "unknown walker"),
    (["--controllers", "bc"], "--model"),
    (["--controllers", "frc", "--parts", "pulses,dance"], "--parts"),
    (["--controllers", "frc", "--eval-seeds", "4-1"], "--eval-seeds"),
    (["--controllers", "frc", "--eval-seeds", "0,x"], "--eval-seeds"),
    (["--controllers", "frc", "--eval-seeds", "1,1"], "--eval-seeds"),
])
def test_evaluate_bad_arguments_are_one_line_errors(tmp_path, argv, needle):
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "evaluate", "--out", str(tmp_path), *argv],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr


@pytest.mark.slow
@pytest.mark.study
def test_reproduce_tiny_over_two_training_seeds_end_to_end(tmp_path):
    """Two pipelines (training seeds 0 and 1) at the tiny size, every final model and the baselines on the same
    suite and evaluation seeds; the goals judged over both; each seed's own report complete; a rerun resumes."""
    out = tmp_path / "rep"
    argv = [sys.executable, "-m", "bipedbc.cli", "reproduce", "--tiny", "--seeds", "0,1", "--side-by-side", "--out",
            str(out)]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=1500)
    assert r.returncode == 0, r.stderr[-2000:]
    study = json.loads((out / "results.json").read_text())
    assert study["training_seeds"] == [0, 1] and study["finished_seeds"] == [0, 1] and not study["failed_seeds"]
    assert study["evaluation_seeds"] == [0]  # the tiny size: one evaluation seed per model
    assert study["goals"] and all(g["verdict"] in ("met", "not shown", "missed") for g in study["goals"])
    for g in study["goals"]:
        assert g["ci"] is None or (len(g["ci"]) == 2 and g["ci"][0] <= g["ci"][1])
    assert "several training seeds" in (out / "report.md").read_text()
    report = (out / "report.md").read_text()
    assert (out / "study_thresholds.png").stat().st_size > 1000 and "study_thresholds.png" in report
    assert (out / "study_jerk_front.png").stat().st_size > 1000 and "study_jerk_front.png" in report
    assert "training seeds [0, 1] of [0, 1]" in r.stdout
    # the thresholds over both models: every push of the suite, each training seed's median beside the mean
    rows = {t["push"]: t for t in study["thresholds"]}
    assert {"100 ms square", "irregular pushes"} <= set(rows) and any(p.startswith("ramp ") for p in rows)
    for t in study["thresholds"]:
        bc = t["controllers"]["bc"]
        assert set(bc["per_training_seed"]) == {"0", "1"}
        values = [x for g in bc["per_evaluation_seed"].values() for x in g if x is not None]
        assert bc["mean"] == pytest.approx(sum(values) / len(values))
        assert bc["ci95"] is None or bc["ci95"][0] <= bc["mean"] <= bc["ci95"][1]
        # a baseline does not depend on the training seed: the same cases, shared by both pipelines
        assert len(set(t["controllers"]["frc"]["per_training_seed"].values())) == 1
    # the published table, generated from the study's results.json
    md = tmp_path / "results.md"
    r3 = subprocess.run([sys.executable, "-m", "bipedbc.cli", "results", str(out / "results.json"), "--out", str(md),
                         "--no-readme"], capture_output=True, text=True, timeout=120)
    assert r3.returncode == 0, r3.stderr
    text = md.read_text()
    assert "multi-seed study" in text and "training seeds 0, 1 (2 of 2 finished)" in text
    assert "| 100 ms square |" in text and all(g["goal"] in text for g in study["goals"])
    for k in (0, 1):
        report = (out / f"seed_{k}" / "report.md").read_text()
        for section in ("## Goals", "## 1. Resistance", "## 2. Jerk", "## 3. Sustained", "## 4. Resistance against",
                        "## 5. Impulse", "The learned controllers step by step"):
            assert section in report
        # the comparison models (plain cloning, the paper's design): trained and evaluated for the first seed only
        assert ("paper's design: 9 features" in report) == (k == 0)
        assert (out / f"seed_{k}" / "models" / "paper").exists() == (k == 0)
        assert (out / f"seed_{k}" / "evaluation_round0").exists() == (k == 0)
        res = json.loads((out / f"seed_{k}" / "evaluation" / "results.json").read_text())
        assert res["schema"] == "bipedbc.evaluate/1" and res["evaluation_seeds"] == [0]
        assert {r["controller"] for r in res["pulses"]} == {"frc", "frc_i", "bc", "teleop"}
        cands = [Path(c["model"]) for c in json.loads((out / f"seed_{k}" / "reproduce.json").read_text())
                 ["selection"]["candidates"]]
        filtered = [c for c in cands if c.name.endswith("_xi8hz")]
        assert len(filtered) == 2 and len(cands) == 4
        assert json.loads((filtered[0] / "controller.json").read_text())["xi_ref_filter_hz"] == 8.0
    for fig in ("fig13_pulses.png", "ramps.png", "front.png", "fig14_impulse.png", "fig15_impulse_jerk.png"):
        assert (out / "seed_0" / "evaluation" / fig).stat().st_size > 1000
    # the baselines' cases ran once for both models: the shared store holds them once
    frc = [c for c in (out / "evaluation_store" / "cases").glob("*.json")]
    per_seed = json.loads((out / "seed_0" / "evaluation" / "results.json").read_text())["timings"]["cases"]
    assert len(frc) < 2 * per_seed
    # resumable: a rerun finds every step done and rebuilds the reports from the cache
    r2 = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert r2.returncode == 0 and "trained (skipped)" in r2.stdout
    assert json.loads((out / "results.json").read_text())["goals"] == study["goals"]
    # the pipelines ran side by side, a process each, each logging to its own file: the same study as one after
    # another (the default), every threshold and goal the same
    assert "side by side" in r.stdout and "[seed 1] [3/5] DAgger round 1" in r.stdout
    assert "[1/5] demonstrations" in (out / "seed_1" / "log.txt").read_text()
    serial = tmp_path / "serial"
    r4 = subprocess.run([a for a in argv[:-1] if a != "--side-by-side"] + [str(serial)], capture_output=True,
                        text=True, timeout=1500)
    assert r4.returncode == 0 and "=== training seed 1 (2 of 2) ===" in r4.stdout, r4.stderr[-2000:]
    other = json.loads((serial / "results.json").read_text())
    assert other["goals"] == study["goals"] and other["thresholds"] == study["thresholds"]
    for k in (0, 1):
        a, b = (json.loads((d / f"seed_{k}" / "evaluation" / "results.json").read_text()) for d in (out, serial))
        for part in ("pulses", "ramps", "jerk", "impulse"):
            assert a[part] == b[part]
    # the model the study ships: its final models scored alike by the selection rule, the best one installed
    from bipedbc.studies.reproduce import choose_from_study, install_pretrained
    shipped = choose_from_study(out, study, "realistic", 2, False)
    finals = {k: d["final_model"] for k, d in study["per_seed"].items()}
    assert shipped["model"] == finals[str(shipped["training_seed"])] and shipped["evaluation_seeds"] == [0]
    assert shipped["mean_scores"][str(shipped["training_seed"])] == max(shipped["mean_scores"].values())
    assert json.loads((out / "shipped.json").read_text()) == shipped
    dest = install_pretrained(Path(shipped["model"]), tmp_path / "shipped", shipped)
    assert json.loads((dest / "SOURCE.json").read_text())["chosen_from"]["training_seeds"] == [0, 1]


def test_a_malformed_seed_list_is_a_one_line_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "reproduce", "--tiny", "--seeds", "3-1", "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--seeds" in r.stderr


def test_a_bad_w_lead_is_one_line_and_a_resume_with_another_lead_is_refused(tmp_path):
    """``--w-lead`` outside 0-200 ms: one line, exit 2. A round trained with one lead is not resumed with another
    (its nets would silently keep the first): one line, before anything trains."""
    from bipedbc.core.errors import ConfigError
    from bipedbc.studies.reproduce import SIZES, _train_rounds

    for bad in ("300", "-5", "x"):
        r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "reproduce", "--tiny", "--w-lead", bad, "--out",
                            str(tmp_path)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--w-lead" in r.stderr
    (tmp_path / "round0").mkdir()
    (tmp_path / "round0" / "done.json").write_text(json.dumps({"data": "demos.h5", "members": 1}))
    with pytest.raises(ConfigError, match="--w-lead 0, not 60"):
        _train_rounds(tmp_path / "demos.h5", [(tmp_path / "round0", "robot+felt", 1, 0.06)], SIZES["tiny"], 0,
                      lambda msg: None, workers=1, progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("stream", [True, False], ids=["streamed", "in rounds"])
def test_batched_evaluation_gives_the_one_at_a_time_answers(tmp_path, monkeypatch, stream):
    """The searches of a group streamed (rollout/stream.py: each search's next episode joins the running batch) or
    in rounds (every search's next episode in one batch): the answers of the searches run episode by episode."""
    import bipedbc.evaluation.searches as searches
    from bipedbc.evaluation.protocol import SuiteConfig, build_cases
    from bipedbc.evaluation.suite import run_cases

    monkeypatch.setattr(searches, "STREAM", stream)

    cfg = SuiteConfig(controllers=("frc", "bc"), model=PRETRAINED, widths_ms=(100,), series_widths_ms=(),
                      parts=("pulses", "impulse"), impulse_sets=1, impulse_cases=1)
    # both controllers on the pulse (bc's batched network call), frc alone on the irregular push (the simulator's
    # per-substep force path, which does not depend on the controller)
    cases = [c for c in build_cases(cfg) if not (c.part == "impulse" and c.spec["name"] == "bc")]
    one = run_cases(cases, cfg, tmp_path / "one", workers=1, progress=False, batch=1)
    many = run_cases(cases, cfg, tmp_path / "many", workers=1, progress=False, batch=8)
    keys = ("contact_loss_N", "foot_slip_N", "contact_loss_Ns", "episodes")
    for c in cases:
        assert {k: one[c.key].get(k) for k in keys} == {k: many[c.key].get(k) for k in keys}


def test_the_example_drives_bc_from_a_recorded_sensor_log_without_mujoco(tmp_path):
    script = str(Path(__file__).resolve().parents[1] / "examples" / "replay_sensor_log.py")
    log = str(tmp_path / "log.csv")
    r = subprocess.run([sys.executable, script, "record", log], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, script, "replay", log], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "max |tau - logged tau| = 0.00e+00" in r.stdout
    assert "mujoco imported: False, torch imported: False" in r.stdout


@pytest.mark.slow
def test_an_interrupted_evaluation_keeps_its_episodes_and_resumes(tmp_path):
    import signal

    out = tmp_path / "ev"
    argv = [sys.executable, "-m", "bipedbc.cli", "evaluate", "--controllers", "frc", "--quick", "--parts",
            "pulses", "--eval-seeds", "0", "--workers", "1", "--out", str(out)]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_progress(p, 1)  # a whole case (a threshold search of several episodes) finished
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    last = err.strip().splitlines()[-1]  # above it: the progress bar
    assert p.returncode == 130 and "interrupted" in last and "resume" in last and "Traceback" not in err, err[-2000:]
    kept = {f.name for f in (out / "episodes").glob("*.json")}
    assert len(kept) >= 3
    r = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and (out / "results.json").exists()
    assert kept <= {f.name for f in (out / "episodes").glob("*.json")}  # nothing finished was lost


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the swallow, on purpose
def test_a_ctrl_c_swallowed_by_a_finaliser_still_stops_the_evaluation():
    """Python prints a KeyboardInterrupt raised inside ``__del__`` as "ignored" and goes on; the suite's
    handler remembers the signal, so the run stops at the next finished job all the same."""
    from bipedbc.rollout.pool import CtrlC

    with CtrlC() as ctrl_c:
        class Finaliser:
            def __del__(self):
                ctrl_c._handler(2, None)  # what the signal does if it lands in a finaliser

        f = Finaliser()
        del f  # the KeyboardInterrupt is raised in __del__ and swallowed by the interpreter
        assert ctrl_c.pressed
        with pytest.raises(KeyboardInterrupt):
            ctrl_c.check()


@pytest.mark.slow
@pytest.mark.study  # a two-seed evaluation (90 s): with the whole-study tests, out of make test's 10 minutes
def test_thresholds_over_evaluation_seeds_have_intervals_and_goals_have_verdicts(tmp_path):
    """Two evaluation seeds: every threshold row carries each seed's value, the median, a 95 % interval and the
    pooled 50 % amplitude; every goal a verdict (met, not shown, missed) with its estimate and interval."""
    out = tmp_path / "ev"
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "evaluate", "--controllers", "frc,bc", "--model",
                        "pretrained", "--quick", "--parts", "pulses", "--widths", "100", "--eval-seeds", "3,5",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    assert res["evaluation_seeds"] == [3, 5]
    for row in res["pulses"]:
        per = row["contact_loss_per_seed_N"]
        assert row["evaluation_seeds"] == [3, 5] and len(per) == 2
        assert row["contact_loss_N"] == float(np.median(per))
        lo, hi = row["contact_loss_ci95_N"]
        assert min(per) <= lo <= row["contact_loss_N"] <= hi <= max(per)
        assert min(per) - 3 <= row["contact_loss_p50_N"] <= max(per) + 1
    assert sorted((row["width_ms"], row["series"]) for row in res["pulses"] if row["controller"] == "frc") == \
        [(100, False), (100, True)]  # --widths 100: the 100 ms pulse alone and in series
    # each seed's value is that seed's own search: the threshold command with seed 5 finds the same
    from bipedbc.evaluation.threshold import contact_and_slip_thresholds, search_bounds
    from bipedbc.sim.limit import reference_limit
    from bipedbc.sim.pushes import parse_push

    push = parse_push("square:amp=1,width=0.1,start=1")
    start, cap = search_bounds(reference_limit(push)["reference_limit_N"])
    own = contact_and_slip_thresholds("frc", push, seed=5, start=start, max_amp=cap)["contact_loss_N"]
    row = next(r for r in res["pulses"] if r["controller"] == "frc" and not r["series"])
    assert row["contact_loss_per_seed_N"][1] == own
    goal = next(g for g in res["goals"] if "square-pulse" in g["goal"])
    assert goal["verdict"] in ("met", "not shown", "missed") and len(goal["ci"]) == 2
    assert goal["ci"][0] <= goal["estimate"] <= goal["ci"][1]
    assert "verdict" in (out / "report.md").read_text()


def test_the_points_part_measures_each_push_at_its_point_against_that_points_limit_with_the_hold_sway(tmp_path):
    from bipedbc.evaluation.protocol import SuiteConfig
    from bipedbc.evaluation.suite import evaluate
    from bipedbc.sim.limit import reference_limit
    from bipedbc.sim.pushes import parse_push

    cfg = SuiteConfig(controllers=("frc",), parts=("points",), points=((0.0, 0.1),),
                      point_pushes=("pulse_100ms", "ramp_1s"), evaluation_seeds=(0,))
    res = evaluate(cfg, tmp_path, workers=1, progress=False)
    rows = {r["shape"]: r for r in res["points"]}
    assert set(rows) == {"pulse_100ms", "ramp_1s"} and all(r["point"] == [0.0, 0.1] for r in rows.values())
    pulse, ramp = rows["pulse_100ms"], rows["ramp_1s"]
    top = reference_limit(parse_push("square:amp=1,width=0.1,start=1,point=0:0.1"))["reference_limit_N"]
    assert pulse["reference_limit_N"] == top and pulse["contact_loss_fraction"] == pulse["contact_loss_N"] / top
    assert pulse["hold_sway_m"] is None  # a pulse has no hold
    # the sway of the largest amplitude survived, one below the first failing one on the 1 N grid
    assert ramp["hold_sway_amplitude_N"] == ramp["contact_loss_N"] - 1
    assert 0.0 <= ramp["hold_sway_m"] < 0.005  # FRC leans (or stands) still while the force is held
    text = (tmp_path / "report.md").read_text()
    assert "## Pushes away from the CoM" in text and "| 0:0.1 |" in text and (tmp_path / "points.png").exists()


def test_the_batched_engine_logs_the_true_com_as_one_robot_alone_records_it():
    from bipedbc.rollout.batch import run_batch
    from bipedbc.rollout.episode import run_episode
    from bipedbc.sim.pushes import parse_push

    pushes = [[parse_push("ramp:peak=8,rise=0.3,hold=0.3,start=0.2,point=0:0.1")],
              [parse_push("square:amp=12,width=0.1,start=0.2")]]
    batched = run_batch("frc", pushes, 1.0, [0, 1], log=("t", "true_com_x"))
    for p, seed, s in zip(pushes, (0, 1), batched, strict=True):
        alone = run_episode("frc", p, 1.0, seed=seed).log
        np.testing.assert_array_equal(s["log"]["true_com_x"], alone["true_com_x"])
        assert np.ptp(alone["true_com_x"]) > 1e-4  # the push moved the CoM: the column is not a constant


@pytest.mark.parametrize("name", ["frc_i", "teleop", "bc"])
def test_every_controller_in_a_batch_logs_the_true_com_as_it_runs_alone(name):
    """The points part logs the CoM's sway in the batched engine for every controller (bc, batched, once failed
    there: its logged signals assumed one robot)."""
    from bipedbc.control.bc.model_dir import resolve_model
    from bipedbc.rollout.batch import run_batch
    from bipedbc.rollout.controllers import make_controller
    from bipedbc.rollout.episode import run_episode
    from bipedbc.sim.pushes import parse_push

    model = resolve_model("pretrained") if name == "bc" else None
    pushes = [[parse_push("ramp:peak=6,rise=0.3,hold=0.3,start=0.2,point=0:0.1")],
              [parse_push("square:amp=10,width=0.1,start=0.2")]]
    ctls = [make_controller(name, seed=s, model_dir=model) for s in (0, 1)]
    batched = run_batch(ctls, pushes, 1.0, [0, 1], log=("t", "true_com_x", "est_com_x"))
    for p, seed, s in zip(pushes, (0, 1), batched, strict=True):
        alone = run_episode(make_controller(name, seed=seed, model_dir=model), p, 1.0, seed=seed).log
        np.testing.assert_array_equal(s["log"]["true_com_x"], alone["true_com_x"])
        np.testing.assert_array_equal(s["log"]["est_com_x"], alone["est_com_x"])


def test_the_goals_at_push_points_pair_bc_with_each_baseline_on_the_same_point_shape_and_seed():
    """Three seeds at two points: the pulse goal is met where bc is within 1 N of frc on every seed, the ramp goal
    missed where bc's held force is below 1.3x frc_i's on every seed, the sway goal met below 5 mm; a run without
    the points part has none of these goals."""
    from bipedbc.evaluation.goals import goals

    def row(ctl, point, shape, per, sway=None):
        r = {"controller": ctl, "point": point, "shape": shape, "contact_loss_N": float(np.median(per)),
             "contact_loss_per_seed_N": per, "evaluation_seeds": [0, 1, 2]}
        if sway is not None:
            r["hold_sway_m"], r["hold_sway_per_seed_m"] = float(np.median(sway)), sway
        return r

    points = []
    for pt in (None, [0.0, 0.1]):
        points += [row("frc", pt, "pulse_100ms", [30, 31, 30]), row("bc", pt, "pulse_100ms", [30, 30, 30]),
                   row("teleop", pt, "pulse_100ms", [30, 31, 31]),
                   row("frc_i", pt, "ramp_1s", [11, 11, 12], [0.001] * 3),
                   row("teleop", pt, "ramp_1s", [15, 16, 15], [0.002] * 3),
                   row("bc", pt, "ramp_1s", [12, 12, 13], [0.002, 0.003, 0.001])]
    res = {"pulses": [], "ramps": [], "jerk": [], "points": points,
           "impulse": {"per_controller": {}, "welch": []},
           "front": {"on_or_beyond_front": {}, "family_front": [], "amplitude_N": None}}
    by_id = {g["id"]: g for g in goals(res)}
    assert by_id["points_pulses"]["verdict"] == "met" and by_id["points_pulses"]["ci"][0] >= -1
    ramps = by_id["points_ramps"]
    assert ramps["verdict"] == "missed" and ramps["ci"][1] < 1.3 and not ramps["met"]
    assert "0:0.1 ramp_1s: bc 12.0 N, frc_i 11.0 N" in ramps["detail"]
    assert by_id["points_teacher"]["verdict"] == "missed"  # 11 of teleop's 14-15 held on the ramp
    assert by_id["points_sway"]["verdict"] == "met" and by_id["points_sway"]["ci"][1] < 5
    assert set(by_id) == {"points_pulses", "points_ramps", "points_teacher", "points_sway"}  # the points part alone
    full = json.loads((Path(__file__).resolve().parents[1] / "docs/results/pretrained_full.json").read_text())
    assert not any(g["id"].startswith("points_") for g in goals(full))  # a suite without the points part


def test_the_points_over_seeds_script_judges_the_point_goals_over_two_models_and_their_seeds(tmp_path):
    """experiments/points_over_seeds.py with two shipped models at one point and one shape, two evaluation seeds:
    each model's results, a table cell per controller (bc: two models x two seeds), the point goals judged over
    both models."""
    import bipedbc

    pkg = Path(bipedbc.__file__).resolve().parent
    script = Path(__file__).resolve().parents[1] / "experiments" / "points_over_seeds.py"
    models = f"a={pkg / 'pretrained'},b={pkg / 'pretrained_student'}"
    r = subprocess.run([sys.executable, str(script), "--models", models,
                        "--points", "0:0.1", "--shapes", "pulse_100ms", "--eval-seeds", "0,1", "--workers", "1",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "points_over_seeds.json").read_text())
    (row,) = doc["table"]
    assert (row["shape"], row["point"]) == ("pulse_100ms", "0:0.1")
    assert [len(g) for g in row["bc"]["per_model_seed_N"]] == [2, 2] and len(row["frc"]["per_model_seed_N"]) == 1
    for label in ("a", "b"):
        res = json.loads((tmp_path / label / "results.json").read_text())
        assert {x["controller"] for x in res["points"]} == {"frc", "frc_i", "teleop", "bc"}
    pulses = next(g for g in doc["goals"] if g["id"] == "points_pulses")
    assert pulses["verdict"] in ("met", "not shown", "missed") and pulses["ci"] is not None
    assert next(g for g in doc["goals"] if g["id"] == "points_ramps")["verdict"] == "not shown"  # no ramp was run
    assert "| pulse_100ms | 0:0.1 |" in (tmp_path / "points_over_seeds.md").read_text()


@pytest.mark.slow
def test_the_hold_margin_script_reruns_the_holds_the_sway_goal_read(tmp_path):
    """experiments/hold_margin.py after points_over_seeds.py (the shipped model, the 1 s ramp-and-hold 5 cm above the
    trunk origin, one evaluation seed): each hold at the largest force the search survived, run again, survives
    and sways as the evaluation stored it; the share of the hold at the QP's preload floor is a fraction; a model
    directory that is not one is refused in one line before anything runs."""
    import bipedbc

    root, pkg = Path(__file__).resolve().parents[1], Path(bipedbc.__file__).resolve().parent
    models = f"a={pkg / 'pretrained'}"
    r = subprocess.run([sys.executable, str(root / "experiments" / "points_over_seeds.py"), "--models", models,
                        "--points", "0:0.05", "--shapes", "ramp_1s", "--eval-seeds", "0", "--workers", "1",
                        "--out", str(tmp_path / "points")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    script = root / "experiments" / "hold_margin.py"
    r = subprocess.run([sys.executable, str(script), "--points", str(tmp_path / "points"), "--models", models,
                        "--controllers", "bc,teleop", "--out", str(tmp_path / "hm.json")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "hm.json").read_text())
    assert doc["sway_matches"] == [2, 2] and {h["controller"] for h in doc["holds"]} == {"bc", "teleop"}
    for h in doc["holds"]:
        assert h["survived"] and 0.0 <= h["floor_share"] <= 1.0 and h["lighter_foot_median_N"] >= doc["fz_min_N"] - 1e-6
        assert h["com_x_mean_mm"] < -10  # leaning into a force that pushes towards +x
    assert "| bc | 1 |" in r.stdout and "| teleop | 1 |" in r.stdout
    bad = subprocess.run([sys.executable, str(script), "--points", str(tmp_path / "points"), "--models",
                          f"a={tmp_path}", "--out", str(tmp_path / "bad.json")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad.json").exists()


def test_the_goals_over_models_script_judges_a_student_and_its_teacher_as_a_study_would(tmp_path):
    """experiments/goals_over_models.py on two stored full-suite evaluations (the student and its teacher, 10
    evaluation seeds each): the ramp goal both meet stays met; the pulse goal, which the student misses on the 10 ms
    series (11 N below its teacher), is not met over the two; a points-only evaluation is another suite, refused in
    one line."""
    root = Path(__file__).resolve().parents[1]
    script, res = root / "experiments" / "goals_over_models.py", root / "docs" / "results"
    pair = f"teacher={res / 'pretrained_full_paper_scale.json'},student={res / 'student_full.json'}"
    r = subprocess.run([sys.executable, str(script), "--results", pair, "--out", str(tmp_path / "g.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    by_id = {g["id"]: g for g in json.loads((tmp_path / "g.json").read_text())["goals"]}
    assert by_id["ramps"]["verdict"] == "met" and by_id["ramps"]["ci"][0] >= 1.3
    assert by_id["pulses"]["met"] is False and by_id["pulses"]["verdict"] != "met"
    assert "over 2 training seeds" in by_id["pulses"]["detail"] and "| bc holds at least 1.3x" in r.stdout
    other = subprocess.run([sys.executable, str(script), "--results",
                            pair + f",points={res / 'points_shipped_seed0.json'}", "--out", str(tmp_path / "h.json")],
                           capture_output=True, text=True, timeout=120)
    assert other.returncode == 2 and "another suite" in other.stderr and len(other.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "h.json").exists()
    (tmp_path / "empty.json").write_text("{}")
    for bad in (f"teacher={tmp_path / 'empty.json'}", f"a={res / 'student_full.json'},a={res / 'student_full.json'}"):
        r = subprocess.run([sys.executable, str(script), "--results", bad, "--out", str(tmp_path / "h.json")],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "h.json").exists()


@pytest.mark.parametrize("script, good, other", [
    ("transfer_table.py", "hardware_reproduce.json", "robustness_rlrp_grid_seed0.json"),
    ("points_table.py", "points_shipped_seed0.json", "student_full.json"),
    ("robustness_side_by_side.py", "robustness_rlrp_grid_seed0.json", "student_full.json"),
])
def test_the_side_by_side_scripts_tabulate_their_files_and_refuse_others_in_one_line(tmp_path, script, good, other):
    """The table scripts on a stored file of their kind print a Markdown table with a column for its label; a
    file of another kind (for points_table: an evaluation without the points part), a missing file, an item without
    a label and a label given twice are each one line on stderr with exit 2 (the same LABEL=PATH rule,
    ``cli.parser.labelled_paths``, as goals_over_models and points_over_seeds)."""
    root = Path(__file__).resolve().parents[1]
    res = root / "docs" / "results"

    def run(*items):
        return subprocess.run([sys.executable, str(root / "experiments" / script), *items], capture_output=True,
                              text=True, timeout=120)

    r = run(f"mine={res / good}")
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert lines[0].startswith("| ") and "mine:" in lines[0] and lines[1].startswith("|---") and len(lines) > 3
    for bad in ([f"x={res / other}"], [f"x={tmp_path / 'missing.json'}"], [str(res / good)],
                [f"x={res / good}", f"x={res / good}"]):
        r = run(*bad)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, bad
        assert r.stdout == ""


def test_results_under_keys_the_driver_did_not_ask_for_stop_the_run(tmp_path):
    """A worker names each result by its case's key, which includes the code that measured it; a key the driver did
    not ask for means the workers run other code (bipedbc's source changed during the run): a clear error, not a
    missing result later."""
    from bipedbc.core.errors import BipedbcError
    from bipedbc.evaluation.protocol import Case
    from bipedbc.evaluation.searches import run_group
    from bipedbc.evaluation.suite import _check_keys

    case = Case("jerk", "jerk", controller_spec("frc"), "square:amp=5,width=0.1,start=0.3")
    done = run_group(([case], "ideal", str(tmp_path), 8))
    _check_keys(done, {case.key})
    other = Case("jerk", "jerk", controller_spec("frc"), "square:amp=6,width=0.1,start=0.3")
    with pytest.raises(BipedbcError, match="source changed"):
        _check_keys(done, {other.key})


def test_a_randomised_selection_scores_each_candidate_on_every_robot_and_averages(tmp_path):
    """The selection's robots are real robots: the shipped model holds less of a 70 ms pulse on motors delivering
    half their torque than on the nominal robot, and the candidate's score is the mean over the robots. The
    randomised study's robots come from their own random stream, never a demonstration's robot."""
    from bipedbc.data.collect import episode_seed
    from bipedbc.sim.mismatch import draw_mismatch
    from bipedbc.studies.reproduce import select_model, selection_robots

    model = resolve_model("pretrained")
    push = ("square:amp=1,width=0.07,start=0.5",)
    sel = select_model([model], tmp_path / "sel", "realistic", 0, 1, False, pushes=push, robots=("torque_scale=0.5",))
    (row,) = sel["candidates"]
    nominal, weak = row["robot_scores"]["nominal"], row["robot_scores"]["torque_scale=0.5"]
    assert weak < nominal and sel["robots"] == ["", "torque_scale=0.5"] and "1 randomised robot" in sel["rule"]
    assert row["score"] == pytest.approx((nominal + weak) / 2)
    plain = select_model([model], tmp_path / "sel", "realistic", 0, 1, False, pushes=push)
    assert plain["candidates"][0]["score"] == pytest.approx(nominal) and "robots" not in plain
    robots = selection_robots(4)
    assert robots == selection_robots(4) and len(set(robots)) == 4
    collected = {draw_mismatch(episode_seed(s, i)).spec() for s in range(3) for i in range(300)}
    assert not collected & set(robots)
