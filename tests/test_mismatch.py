"""Model mismatch: the simulated robot differs from the controllers' model (issue 17), each key checked against
what it must change in MuJoCo or at the joints, with the values restated here."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from bipedbc.rollout.episode import run_episode
from bipedbc.sim.mismatch import KEYS, MismatchError, parse_mismatch, robot_for
from bipedbc.sim.pushes import parse_push
from bipedbc.sim.simulator import Simulator


def test_a_spec_is_parsed_into_its_canonical_form_and_bad_ones_are_refused_by_key():
    m = parse_mismatch(" friction=0.5 , trunk_mass=1.1,latency_ticks=2,torque_scale=1")
    assert m.spec() == "trunk_mass=1.1,friction=0.5,latency_ticks=2"  # KEYS order; nominal values dropped
    assert m.as_dict() == {"trunk_mass": 1.1, "friction": 0.5, "latency_ticks": 2}
    assert parse_mismatch("").nominal and parse_mismatch(None).nominal and parse_mismatch(m.spec()) == m
    for spec, message in (("trunk_mas=1.1", "unknown key 'trunk_mas'"), ("friction=slippery", "must be a number"),
                          ("friction", "is not key=value"), ("friction=nan", "must be finite"),
                          ("latency_ticks=1.5", "whole number"), ("trunk_mass=0.1", "outside [0.5, 2]"),
                          ("friction=0.5,friction=0.6", "given twice"), ("ground_tilt=0.5", "outside [-0.1, 0.1]")):
        with pytest.raises(MismatchError, match=message.replace("[", r"\[").replace("]", r"\]")):
            parse_mismatch(spec)
    assert {"trunk_mass", "friction", "latency_ticks", "torque_scale"} <= set(KEYS)


def test_each_model_key_changes_what_mujoco_simulates():
    nominal = robot_for(parse_mismatch("")).model
    m = robot_for(parse_mismatch("trunk_mass=1.2,trunk_com_x=0.01,friction=0.3,contact_stiffness=2,"
                                 "contact_damping=0.5,joint_friction=0.1,ground_tilt=0.05")).model
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    assert m.body_mass[trunk] == pytest.approx(5.10 * 1.2)  # the trunk's 5.1 kg, 20 % heavier
    assert m.body_subtreemass[trunk] == pytest.approx(6.0 + 5.10 * 0.2)
    np.testing.assert_allclose(m.body_inertia[trunk], 1.2 * nominal.body_inertia[trunk])
    assert m.body_ipos[trunk][0] == pytest.approx(0.01)
    for side in ("left", "right"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        assert m.geom_friction[g][0] == pytest.approx(0.3)
        np.testing.assert_allclose(m.geom_solref[g], [-60000.0 * 2, -500.0 * 0.5])
    leg_dofs = [m.jnt_dofadr[j] for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) != "trunk_rot_y"]
    np.testing.assert_allclose(m.dof_frictionloss[leg_dofs], 0.1)
    np.testing.assert_allclose(m.opt.gravity, [9.81 * np.sin(0.05), 0.0, -9.81 * np.cos(0.05)])
    assert nominal.body_mass[trunk] == pytest.approx(5.10)  # the nominal robot is untouched


def test_longer_legs_stand_on_the_ground_and_raise_the_com():
    sim = Simulator([], 0.1, mismatch="thigh_length=1.1,shank_length=1.05")
    radius = 0.015
    np.testing.assert_allclose([sim.data.xpos[b][2] for b in sim.robot.foot_bodies], radius, atol=1e-9)
    nominal = Simulator([], 0.1)
    rise = sim.data.subtree_com[sim.robot.trunk_body][2] - nominal.data.subtree_com[nominal.robot.trunk_body][2]
    assert 0.02 < rise < 0.04  # 0.2 m x 0.1 + 0.2 m x 0.05, times the legs' cos of their angles, minus the legs' share


def test_the_motors_deliver_the_command_late_scaled_and_within_their_speed_line():
    """latency_ticks=2: tick k gets the command of tick k - 2 (nothing before the start); torque_scale=0.5:
    half of it; speed_scale=0.5: a joint moving at 10 rad/s the way it is driven gets at most
    17 - 10 x 17 / 20 = 8.5 N·m before the scale."""
    sim = Simulator([], 0.2, mismatch="latency_ticks=2,torque_scale=0.5")
    commands = [np.full(6, 0.1 * (k + 1)) for k in range(5)]
    applied = []
    for c in commands:
        sim.step(c)
        applied.append(np.array(sim.applied_torque))
    np.testing.assert_allclose(applied[0], 0.0)
    np.testing.assert_allclose(applied[1], 0.0)
    for k in range(2, 5):
        np.testing.assert_allclose(applied[k], 0.5 * commands[k - 2], atol=1e-12)
    slow = Simulator([], 0.2, mismatch="speed_scale=0.5")
    slow.data.qvel[slow.robot.joint_dofs] = [10.0, 10.0, -10.0, 10.0, 10.0, -10.0]
    np.testing.assert_allclose(slow.saturate([17.0, -17.0, 17.0, 5.0, 0.0, -17.0]), [8.5, -17.0, 17.0, 5.0, 0.0, -8.5])


def test_the_imu_reads_its_mounting_offset_and_the_ground_tilt():
    sim = Simulator([], 0.1, mismatch="imu_offset=0.02,ground_tilt=-0.03")
    angle, rate = sim.imu_truth()
    assert sim.imu_reading() == (pytest.approx(angle + 0.02 - 0.03), rate)
    ep = run_episode("frc", [], duration=0.02, sensing="ideal", mismatch="imu_offset=0.02")
    log = ep.log
    np.testing.assert_allclose(log["est_trunk_angle"], log["true_trunk_angle"] + 0.02, atol=1e-12)


@pytest.mark.parametrize("spec", ["trunk_mass=1.15", "trunk_com_z=0.02", "friction=0.4", "contact_stiffness=0.3",
                                  "torque_scale=0.85", "speed_scale=0.7", "joint_friction=0.05", "latency_ticks=1",
                                  "imu_offset=0.01", "ground_tilt=0.02", "shank_length=0.9"])
def test_frc_stands_and_takes_a_moderate_push_on_each_moderately_mismatched_robot(spec):
    ep = run_episode("frc", [parse_push("square:amp=10,width=0.1,start=0.3")], duration=1.2, sensing="realistic",
                     record=False, mismatch=spec)
    s = ep.summary
    assert s["mismatch"] == parse_mismatch(spec).as_dict() and s["mismatch"]
    assert not s["balance_lost"], s["loss_reason"]


def test_a_malformed_mismatch_option_is_a_one_line_error_with_exit_2(tmp_path):
    for cmd in (["simulate", "--out", str(tmp_path / "x")], ["threshold", "--push", "square:amp=1,width=0.1"]):
        r = subprocess.run([sys.executable, "-m", "bipedbc.cli", *cmd, "--mismatch", "friction=9"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
        assert "friction=9 is outside [0.05, 2]" in r.stderr


def test_the_docs_list_every_key_with_its_unit_and_range():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "robustness.md").read_text()
    for k, v in KEYS.items():
        assert f"| `{k}` | {v.what} | {v.unit} | {v.nominal:g} | {v.low:g} .. {v.high:g} | {v.grid[0]:g}, " \
               f"{v.grid[1]:g} |" in text, k


def test_the_torque_ripple_follows_the_joint_angle_at_126_cycles_per_radian():
    """21 pole pairs behind a 6:1 gear: one ripple per electrical cycle, 126 per radian of the joint."""
    sim = Simulator([], 0.1, mismatch="torque_ripple=0.1,torque_scale=0.9")
    cmd = np.array([3.0, -2.0, 1.0, 4.0, -5.0, 0.5])
    q = sim.data.qpos[sim.robot.joint_qpos].copy()
    sim.step(cmd)
    np.testing.assert_allclose(sim.applied_torque, cmd * 0.9 * (1 + 0.1 * np.sin(126.0 * q)), rtol=1e-12)


def test_the_hardware_variant_combines_documented_mismatches_and_the_given_keys_override_them():
    from pathlib import Path

    from bipedbc.sim.mismatch import HARDWARE, HARDWARE_SOURCES, robot_mismatch

    hw = robot_mismatch("hardware")
    assert len(hw.values) >= 8 and robot_mismatch("nominal").nominal
    assert set(hw.as_dict()) == set(HARDWARE_SOURCES)  # every value says where it comes from
    assert {"trunk_mass", "friction", "latency_ticks", "torque_scale", "torque_ripple", "contact_stiffness"} <= \
        set(hw.as_dict())  # a soft contact and a ripple beside the plain mismatches
    both = robot_mismatch("hardware", "friction=0.9,ground_tilt=0.01").as_dict()
    assert both["friction"] == 0.9 and both["ground_tilt"] == 0.01 and both["trunk_mass"] == hw.get("trunk_mass")
    with pytest.raises(MismatchError, match="--robot must be one of nominal, hardware"):
        robot_mismatch("cheetah")
    text = (Path(__file__).resolve().parents[1] / "docs" / "robustness.md").read_text()
    for k, v in parse_mismatch(HARDWARE).as_dict().items():
        assert f"| `{k}` | {v:g} |" in text, k


def test_a_randomised_robot_is_drawn_from_the_grid_by_its_seed_alone():
    from bipedbc.sim.mismatch import draw_mismatch

    a, b = draw_mismatch(11), draw_mismatch(12)
    assert a == draw_mismatch(11) and a != b
    for m in (a, b):
        for k, v in m.as_dict().items():
            lo, hi = KEYS[k].grid
            assert lo <= v <= hi, (k, v)
    assert all(isinstance(m.as_dict()["latency_ticks"], int) for m in (a, b) if "latency_ticks" in m.as_dict())


def test_batched_episodes_on_a_mismatched_robot_equal_one_at_a_time():
    from conftest import same_summary

    from bipedbc.rollout.batch import run_batch

    spec = "trunk_mass=1.1,latency_ticks=2,torque_scale=0.9,speed_scale=0.8,imu_offset=0.01,torque_ripple=0.05"
    pushes = [[parse_push(f"square:amp={a},width=0.1,start=0.3")] for a in (10, 25, 40)]
    batched = run_batch("frc_i", pushes, 1.2, [0, 1, 2], mismatch=spec)
    for p, seed, s in zip(pushes, (0, 1, 2), batched, strict=True):
        alone = run_episode("frc_i", p, 1.2, seed=seed, record=False, mismatch=spec).summary
        assert same_summary(s, alone)
    assert batched[2]["balance_lost"] and not batched[0]["balance_lost"]  # the batch held different outcomes


@pytest.mark.parametrize("scratch_from", [None, 1])
def test_one_batch_with_a_robot_per_episode_equals_each_episode_on_its_robot_alone(scratch_from, monkeypatch):
    """A randomised collection's batch: every episode on its own drawn robot (its own compiled model, motors, IMU
    offset), a nominal one among them; each equals its episode run alone on that robot. Also when the batch steps
    through scratch data (sim.scratch: one per compiled model)."""
    from conftest import same_summary

    from bipedbc.rollout.batch import run_batch
    from bipedbc.sim import scratch
    from bipedbc.sim.mismatch import draw_mismatch

    if scratch_from is not None:
        monkeypatch.setattr(scratch, "MIN_BATCH", scratch_from)

    robots = [draw_mismatch(3).spec(), "", draw_mismatch(4).spec(), "imu_offset=0.02,motor_scale_left_knee=0.6"]
    pushes = [[parse_push(f"square:amp={a},width=0.1,start=0.3")] for a in (10, 25, 18, 40)]
    batched = run_batch("teleop", pushes, 1.2, [0, 1, 2, 3], mismatch=robots)
    for p, seed, r, s in zip(pushes, range(4), robots, batched, strict=True):
        alone = run_episode("teleop", p, 1.2, seed=seed, record=False, mismatch=r).summary
        assert same_summary(s, alone), r
    assert len({s["max_trunk_angle_deg"] for s in batched}) == 4


def test_robustness_measures_each_robot_with_the_thresholds_the_threshold_command_finds(tmp_path):
    from bipedbc.evaluation.protocol import SuiteConfig, square
    from bipedbc.evaluation.robustness import run_robustness
    from bipedbc.evaluation.threshold import contact_and_slip_thresholds, search_bounds
    from bipedbc.sim.limit import reference_limit
    from bipedbc.sim.mismatch import HARDWARE

    cfg = SuiteConfig(controllers=("frc",), evaluation_seeds=(0,))
    res = run_robustness(cfg, tmp_path, keys=("latency_ticks",), workers=1, progress=False,
                         measures=("pulse_100ms_N",))
    rows = {r["variant"]: r for r in res["rows"]}
    assert list(rows) == ["nominal", "latency_ticks=1", "latency_ticks=3", "hardware"]
    push = parse_push(square(100, False))
    start, cap = search_bounds(reference_limit(push)["reference_limit_N"])
    own = contact_and_slip_thresholds("frc", push, seed=0, start=start, max_amp=cap, mismatch=HARDWARE)
    assert rows["hardware"]["median"] == own["contact_loss_N"]  # the robot of every key at once, searched alone
    assert rows["nominal"]["fraction_of_nominal"] == 1.0
    late = rows["latency_ticks=3"]
    assert late["fraction_of_nominal"] == late["median"] / rows["nominal"]["median"]
    for name in ("robustness.json", "robustness.md", "robustness.png"):
        assert (tmp_path / name).stat().st_size > 0
    from bipedbc.evaluation.robustness import load_robustness, write_robustness_report

    write_robustness_report(load_robustness(tmp_path / "robustness.json"), tmp_path / "docs" / "again.md")
    assert (tmp_path / "docs" / "again.md").read_text() == \
        (tmp_path / "robustness.md").read_text().replace("robustness.png", "again.png")  # from the file alone
    episodes = len(list((tmp_path / "episodes").glob("*.json")))
    again = run_robustness(cfg, tmp_path, keys=("latency_ticks",), workers=1, progress=False,
                           measures=("pulse_100ms_N",))
    assert again["rows"] == res["rows"] and len(list((tmp_path / "episodes").glob("*.json"))) == episodes


def test_robustness_and_randomise_options_refuse_bad_combinations_in_one_line(tmp_path):
    for args, message in ((["evaluate", "--robustness", "--variants", "mass", "--out", str(tmp_path / "a")],
                           "--variants: unknown mass"),
                          (["evaluate", "--variants", "friction", "--out", str(tmp_path / "a")],
                           "options of --robustness"),
                          (["evaluate", "--robustness", "--robot", "hardware", "--out", str(tmp_path / "a")],
                           "runs its own grid"),
                          (["evaluate", "--robustness", "--measures", "pulse_1ms", "--out", str(tmp_path / "a")],
                           "--measures: unknown pulse_1ms"),
                          (["collect", "--episodes", "1", "--randomise", "--robot", "hardware", "--out",
                            str(tmp_path / "d.h5")], "--mismatch or --randomise, not both"),
                          (["reproduce", "--coupling", "stiff", "--out", str(tmp_path / "r")],
                           "--coupling: invalid choice: 'stiff'"),
                          (["reproduce", "--seeds", "0,1", "--randomise", "--robot", "hardware", "--out",
                            str(tmp_path / "r")], "--mismatch or --randomise, not both"),
                          (["threshold", "--controller", "frc", "--coupling", "latency-robust", "--push",
                            "square:amp=1,width=0.1"], "--coupling is an option of --controller teleop"),
                          (["view", "--controller", "frc_i", "--coupling", "latency-robust", "--duration", "0.1"],
                           "--coupling is an option of --controller teleop")):
        if args[0] == "evaluate":
            args = [*args, "--controllers", "frc"]
        r = subprocess.run([sys.executable, "-m", "bipedbc.cli", *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
        assert message in r.stderr, (args, r.stderr)


def test_randomised_demonstrations_store_each_episodes_robot_and_a_resume_keeps_the_recipe(tmp_path):
    import json

    import h5py

    from bipedbc.core.errors import DataError
    from bipedbc.data.collect import collect, episode_seed
    from bipedbc.data.dataset import validate
    from bipedbc.sim.mismatch import draw_mismatch

    out = tmp_path / "rand.h5"
    collect(out, 1, seed=4, workers=1, progress=False, randomise=True)
    assert validate(out) == []
    with h5py.File(out) as f:
        assert json.loads(f.attrs["header"])["randomise"] is True
        robot = f["data"]["ep_000000"].attrs["mismatch"]
    assert robot == draw_mismatch(episode_seed(4, 0)).spec() and len(parse_mismatch(robot).values) >= 10
    with pytest.raises(DataError, match="different randomise"):
        collect(out, 2, seed=4, workers=1, progress=False, resume=True)  # the nominal robot: another recipe
    from bipedbc.data.schedule import episode_schedule
    from bipedbc.sim.limit import pendulum_of
    from bipedbc.sim.pushes import format_push

    s = episode_seed(4, 0)
    own = tmp_path / "own.h5"  # --push-limits robot: the episode's pushes are fractions of its own robot's limits
    collect(own, 1, seed=4, workers=1, progress=False, randomise=True, push_limits="robot")
    heavy = pendulum_of(parse_mismatch(robot))
    for path, limits, pushes in ((out, None, episode_schedule(s, "mixed")[0]),
                                 (own, "robot", episode_schedule(s, "mixed", robot=heavy)[0])):
        with h5py.File(path) as f:
            assert json.loads(f.attrs["header"]).get("push_limits") == limits
            assert json.loads(f["data"]["ep_000000"].attrs["pushes"]) == [format_push(p) for p in pushes]
    with pytest.raises(DataError, match="different push_limits"):
        collect(own, 2, seed=4, workers=1, progress=False, resume=True, randomise=True)
    from bipedbc.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^--push-limits: expected one of nominal, robot, robot-pulses, got 'own'$"):
        collect(tmp_path / "x.h5", 1, seed=4, workers=1, progress=False, randomise=True, push_limits="own")


def test_a_heavier_robot_resists_a_proportionally_larger_force_and_is_pushed_that_much_harder():
    """The reference model of a mismatched robot (:func:`pendulum_of`): a 20 % heavier trunk raises the whole robot's
    mass by the compiled models' ratio, and the linear pendulum's limit of every push scales with the mass (all its
    forces are a mass times an acceleration), so a randomised collection draws that robot's pushes this much harder:
    drawn against the nominal limits, its demonstrations stopped short of its own threshold. Longer legs raise the
    CoM and lower the limit; what acts only at run time (motors, latency) changes nothing."""
    from bipedbc.data.schedule import episode_schedule
    from bipedbc.robot.model import load_model
    from bipedbc.sim.limit import PendulumModel, pendulum_of, reference_limit
    from bipedbc.sim.mismatch import robot_for
    from bipedbc.sim.pushes import parse_push

    assert pendulum_of(parse_mismatch("")) == PendulumModel()
    assert pendulum_of(parse_mismatch("torque_scale=0.85,latency_ticks=3")) == PendulumModel()
    heavy = pendulum_of(parse_mismatch("trunk_mass=1.2"))
    nominal, heavier = load_model("planar").model, robot_for(parse_mismatch("trunk_mass=1.2")).model
    ratio = heavier.body_mass.sum() / nominal.body_mass.sum()
    assert 1.1 < ratio < 1.2 and heavy.mass == pytest.approx(PendulumModel().mass * ratio, rel=1e-12)
    pulse = parse_push("square:amp=1,width=0.1")
    same_height = PendulumModel(mass=heavy.mass)
    assert reference_limit(pulse, same_height)["reference_limit_N"] == \
        pytest.approx(ratio * reference_limit(pulse)["reference_limit_N"], rel=1e-3)
    assert reference_limit(pulse, heavy)["reference_limit_N"] > 1.1 * reference_limit(pulse)["reference_limit_N"]
    assert pendulum_of(parse_mismatch("thigh_length=1.05,shank_length=1.05")).height > PendulumModel().height
    light_pushes, _ = episode_schedule(7, "mixed")
    heavy_pushes, _ = episode_schedule(7, "mixed", robot=heavy)
    for a, b in zip(light_pushes, heavy_pushes, strict=True):  # the same draw, scaled (amplitudes to 0.1 N)
        assert (a.kind, a.width, a.point) == (b.kind, b.width, b.point)
        assert abs(b.amplitude) > abs(a.amplitude) * 1.1
    # --push-limits robot-pulses: ramps stay fractions of the nominal limits, every other kind scales with the robot
    mixed = [episode_schedule(s, "mixed", robot=heavy, nominal_kinds=("ramp",))[0] for s in range(7, 12)]
    plain = [episode_schedule(s, "mixed")[0] for s in range(7, 12)]
    kinds = set()
    for a, b in zip(sum(plain, []), sum(mixed, []), strict=True):
        assert (a.kind, a.width, a.point) == (b.kind, b.width, b.point)
        kinds.add(a.kind)
        if a.kind == "ramp":
            assert b.amplitude == a.amplitude
        else:
            assert abs(b.amplitude) > abs(a.amplitude) * 1.1
    assert kinds >= {"ramp", "square"}


def test_one_weak_motor_delivers_its_own_fraction_and_the_others_the_common_scale():
    """motor_scale_left_knee=0.5 with torque_scale=0.9: the left knee gets 0.45 of its command, the other five 0.9;
    a randomised robot draws each motor's factor from its grid range; the robustness grid leaves them out unless
    named."""
    from bipedbc.evaluation.robustness import variants
    from bipedbc.sim.mismatch import MOTOR_KEYS, draw_mismatch

    sim = Simulator([], 0.1, mismatch="torque_scale=0.9,motor_scale_left_knee=0.5")
    command = np.array([1.0, -2.0, 3.0, -1.5, 2.5, -3.0])
    sim.step(command)
    np.testing.assert_allclose(sim.applied_torque, command * [0.9, 0.9, 0.45, 0.9, 0.9, 0.9], rtol=0, atol=1e-15)
    same = Simulator([], 0.1, mismatch="torque_scale=0.9")
    same.step(command)
    np.testing.assert_array_equal(same.applied_torque, command * 0.9)
    drawn = draw_mismatch(5)
    factors = [drawn.get(k) for k in MOTOR_KEYS]
    assert all(0.8 <= f <= 1.1 for f in factors) and len(set(factors)) == 6
    assert not any(k in label for label, _ in variants() for k in MOTOR_KEYS)
    assert [label for label, _ in variants(("motor_scale_right_hip_abad",))][1:3] == \
        ["motor_scale_right_hip_abad=0.8", "motor_scale_right_hip_abad=1.1"]


def test_the_robustness_goals_over_several_models_pair_each_models_seeds_and_bootstrap_the_training_seeds(tmp_path):
    """``robustness-report A B C``: per variant, bc minus frc on each (model, evaluation seed), their mean and a
    nested interval. Every model 2 N below frc under one mismatch: missed, whatever the others do elsewhere; one model
    2 N below and one 1 N above: the interval straddles the bar, not shown; files of other grids are refused."""
    import json
    import subprocess
    import sys

    from bipedbc.core.errors import ConfigError
    from bipedbc.evaluation.protocol import SuiteConfig
    from bipedbc.evaluation.robustness import _goals, _rows, goals_over_models

    cfg = SuiteConfig(controllers=("frc", "bc"), evaluation_seeds=(0, 1, 2))
    grid = [("nominal", ""), ("trunk_mass=1.2", "trunk_mass=1.2")]

    def doc(bc_heavy: list[float], variants=grid) -> dict:
        values = {("nominal", "frc", "pulse_100ms_N"): {0: 31, 1: 31, 2: 32},
                  ("nominal", "bc", "pulse_100ms_N"): {0: 31, 1: 31, 2: 32},
                  ("trunk_mass=1.2", "frc", "pulse_100ms_N"): {0: 36, 1: 36, 2: 37},
                  ("trunk_mass=1.2", "bc", "pulse_100ms_N"): dict(enumerate(bc_heavy))}
        rows = _rows(values, variants, cfg, ("pulse_100ms_N",))
        return {"schema": "bipedbc.robustness/1", "command": "x", "controllers": list(cfg.controllers), "model": "m",
                "sensing": "realistic", "evaluation_seeds": [0, 1, 2], "measures": ["pulse_100ms_N"],
                "variants": [{"label": lb} for lb, _ in variants], "rows": rows, "goals": _goals(rows, cfg)}

    low = [34, 34, 35]  # 2 N below frc on every seed
    (g,) = goals_over_models([doc(low), doc(low), doc(low)])
    assert g["verdict"] == "missed" and g["worst_variant"] == "trunk_mass=1.2" and g["estimate"] == -2.0
    (g,) = goals_over_models([doc(low), doc([37, 37, 38])])
    assert g["verdict"] == "not shown" and g["estimate"] == -0.5 and g["ci"][0] < -1 < g["ci"][1]
    (g,) = goals_over_models([doc([37, 36, 37]), doc([36, 36, 37])])
    assert g["verdict"] == "met" and g["ci"][0] >= -1
    with pytest.raises(ConfigError, match="differ in their variants"):
        goals_over_models([doc(low), doc(low[:1] * 3, grid[:1])])
    files = []
    for i, d in enumerate((doc(low), doc([37, 37, 38]))):
        files.append(tmp_path / f"r{i}.json")
        files[-1].write_text(json.dumps(d))
    r = subprocess.run([sys.executable, "-m", "bipedbc.cli", "robustness-report", *map(str, files), "--out",
                        str(tmp_path / "over.md")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "over.md").read_text()
    assert "| trunk_mass=1.2 | -0.5 [" in text and "not shown" in text
