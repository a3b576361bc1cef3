"""The operator console without a browser: the operator's body, the devices, the real server and its protocol,
recording, replay, and the dataset's origins. (tests/test_console_browser.py drives the page in Chromium.)"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import stopped_after_the_test

from bipedbc.console.devices import BoardCalibration, CommandStream, EvdevParser, board_events, device_kind
from bipedbc.core.errors import ConfigError, DataError
from bipedbc.data.dataset import DatasetWriter, info, trains, validate
from bipedbc.learning.windows import load_split
from bipedbc.teleop.device import DeviceCommand, DeviceOperator, com_from_cop
from bipedbc.teleop.operator import BFIFeedback

G = 9.81
MASS, STATURE, COM_RATIO = 88.0, 1.85, 0.553  # the paper's operator (params.HUMAN restated)
HALF_FEET, LEAN_MARGIN = 0.15, 0.07
BIN = [str(Path(sys.executable).parent / "bipedbc")]
PULSE = "square:amp=6,width=0.1,start=0.4"
SETTLE = "0.8"  # --settle: the episodes here end 0.8 s after their push


@pytest.mark.parametrize("msg, field", [
    ({"cop": float("nan")}, "cop"), ({"cop": 1.2}, "cop"), ({"cop": -1.01}, "cop"), ({"load": -0.1}, "load"),
    ({"tilt": "left"}, "tilt"), ({"cop": True}, "cop"), ({"load": float("inf")}, "load"), ({"tilt": None}, "tilt"),
])
def test_a_device_command_that_is_not_finite_or_outside_the_feet_is_refused_naming_its_field(msg, field):
    with pytest.raises(ConfigError, match=field):
        DeviceCommand.from_message(msg)
    assert DeviceCommand.from_message({"cop": -1, "load": 1, "tilt": 0.5}) == DeviceCommand(-1.0, 1.0, 0.5)


def _settle(op: DeviceOperator, seconds: float, force: float = 0.0):
    out = None
    for _ in range(int(seconds / 0.0018)):
        out = op.step(BFIFeedback(force_x=force))
    return out


def test_the_operator_body_comes_to_rest_where_the_device_puts_its_weight():
    op = DeviceOperator()
    op.set_command(DeviceCommand(cop=1.0))
    out = _settle(op, 6.0)
    lean = HALF_FEET - LEAN_MARGIN  # a full command: the CoP at the foot, less the literature's margin
    assert op.x == pytest.approx(lean, abs=5e-4) and op.cop == pytest.approx(lean, abs=5e-4)
    assert out.wrench[0] == pytest.approx(0.0, abs=0.2)  # at rest: no horizontal force on the plate
    assert out.wrench[1] == pytest.approx(MASS * G, rel=1e-3)
    assert out.dcm[0] == pytest.approx(lean, abs=1e-3)


def test_a_held_bfi_force_is_resisted_by_the_plate_and_the_body_stays_where_the_person_stands():
    op = DeviceOperator()
    out = _settle(op, 6.0, force=60.0)
    assert out.wrench[0] == pytest.approx(-60.0, abs=0.3)  # equation 2: the plate's reaction balances the arms
    # the automatic postural response puts the CoP where it balances the felt force: p - x = F h / (m g)
    h = COM_RATIO * STATURE
    assert op.cop - op.x == pytest.approx(60.0 * h / (MASS * G), rel=0.02)
    assert abs(op.x) < 2e-3


def test_the_squat_and_the_trunk_lean_show_on_the_plate():
    op = DeviceOperator()
    op.set_command(DeviceCommand(load=1.0))
    loads = [op.step(BFIFeedback()).wrench[1] for _ in range(300)]
    assert min(loads) < MASS * G - 50  # going down unloads the plate
    op.set_command(DeviceCommand(tilt=1.0))
    moments = [op.step(BFIFeedback()).wrench[2] for _ in range(300)]
    assert max(np.abs(moments)) > 5.0 and op.th > 0.05  # the hip strategy tilts the trunk by a moment about the CoM


def test_the_posturographic_com_recovers_a_known_sway_from_the_cop_alone():
    h = COM_RATIO * STATURE
    w2 = G / h
    dt = 0.0018
    t = np.arange(0, 20, dt)
    x = 0.01 * np.sin(2 * np.pi * 0.3 * t) + 0.005 * np.sin(2 * np.pi * 0.8 * t + 1)
    xdd = -0.01 * (2 * np.pi * 0.3) ** 2 * np.sin(2 * np.pi * 0.3 * t) - 0.005 * (2 * np.pi * 0.8) ** 2 * np.sin(
        2 * np.pi * 0.8 * t + 1)
    cop = x - xdd / w2  # the inverted pendulum: x'' = g/h (x - p)
    est = com_from_cop(cop, dt, h)
    inner = slice(int(1 / dt), -int(1 / dt))
    assert np.max(np.abs(est - x)[inner]) < 1e-3 < np.max(np.abs(cop - x)[inner])


def _board_stream(path: Path, person_kg=70.0, cop=0.03, empty_s=1.2, standing_s=9.0, rate=100.0):
    """A board's events: empty (0.4 kg on each cell, the board's own offset), then a person standing with their
    CoP ``cop`` to the right: the cells share the load by the lever rule over the 433 mm between them."""
    offset = 0.4
    data = b""
    for i in range(int(round((empty_s + standing_s) * rate))):
        t = i / rate
        if t < empty_s:
            cells = [offset] * 4
        else:
            right = person_kg / 2 * (1 + 2 * cop / 0.433)
            left = person_kg - right
            cells = [offset + right / 2, offset + right / 2, offset + left / 2, offset + left / 2]
        data += board_events(100.0 + t, cells)
    path.write_bytes(data)


def test_board_events_parse_and_calibrate_to_the_persons_weight_and_centre_of_pressure(tmp_path):
    _board_stream(tmp_path / "b.evdev")
    raw = (tmp_path / "b.evdev").read_bytes()
    parser, cal = EvdevParser(), BoardCalibration()
    samples = []
    for i in range(0, len(raw), 37):  # arbitrary read sizes: events split across reads
        samples += parser.feed(raw[i:i + 37])
    assert len(samples) == 1020
    assert samples[1][0] - samples[0][0] == pytest.approx(0.01, abs=1e-6)
    for t, cells in samples:
        cal.add(t, cells)
    assert cal.phase == "ready" and cal.mass == pytest.approx(70.0, abs=0.05)
    cop, load = cal.reading(samples[-1][1])
    assert cop == pytest.approx(0.03, abs=5e-4) and load == pytest.approx(70.0 * G, rel=1e-3)


def test_a_recorded_device_stream_with_a_bad_line_or_an_unknown_device_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"tick": 0, "cop": 0}\n{"tick": 5, "cop": 7}\n')
    with pytest.raises(DataError, match=r"bad.jsonl:2: .*cop 7"):
        CommandStream(bad)
    with pytest.raises(ConfigError, match="--device must be keyboard, gamepad, board"):
        device_kind("telepathy")
    r = subprocess.run([*BIN, "console", "--out", str(tmp_path / "o"), "--device", str(bad), "--no-browser",
                        "--port", "0", "--seed", "3"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "bad.jsonl:2" in r.stderr


def _console(out: Path, device: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([*BIN, "console", "--out", str(out), "--device", device, "--no-browser", "--port", "0",
                           "--pushes", PULSE, "--settle", SETTLE, *extra], capture_output=True, text=True, timeout=120)


def test_a_replayed_device_stream_reproduces_its_episode_exactly_and_the_file_validates(tmp_path):
    stream = tmp_path / "lean.jsonl"
    stream.write_text('{"tick": 0, "cop": 0}\n{"tick": 150, "cop": -0.7}\n{"tick": 450, "cop": 0.2, "tilt": 0.3}\n')
    r = _console(tmp_path / "a", str(stream), "--operator-name", "tester")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].startswith("http://127.0.0.1:")  # the URL on a line of its own
    data = tmp_path / "a" / "demonstrations.h5"
    assert validate(data) == []
    recorded = tmp_path / "a" / "device" / "ep_000000.jsonl"
    r = _console(tmp_path / "b", str(recorded), "--operator-name", "tester")
    assert r.returncode == 0, r.stderr
    with h5py.File(data) as a, h5py.File(tmp_path / "b" / "demonstrations.h5") as b:
        ga, gb = a["data/ep_000000"], b["data/ep_000000"]
        assert ga.attrs["operator_kind"] == "human" and ga.attrs["operator_name"] == "tester"
        assert ga.attrs["device"] == "file" and ga.attrs["outcome"] in ("survived", "lost")
        assert json.loads(ga.attrs["lateness_ms"])["p99"] >= 0 and ga.attrs["time_scale"] >= 1.0
        body = ga["operator_body"][()]
        assert body[:, 0].min() < -0.01  # the recorded lean: the operator's CoM went left
        assert len(ga["t"]) > 600 and set(ga.keys()) == set(gb.keys())
        for key in ga:
            np.testing.assert_array_equal(ga[key][()], gb[key][()], err_msg=key)
    d = info(data)
    assert d["origins"] == {"synthetic": 0, "human": 1} and d["aborted"] == 0
    # a session resumes into its file: the next episode is the next index (its own seed), the first untouched
    assert _console(tmp_path / "a", str(stream), "--operator-name", "tester").returncode == 0
    with h5py.File(data) as a:
        assert sorted(a["data"]) == ["ep_000000", "ep_000001"] and a["data/ep_000001"].attrs["seed"] == 1
        with h5py.File(tmp_path / "b" / "demonstrations.h5") as b:
            np.testing.assert_array_equal(a["data/ep_000000/W_D"][()], b["data/ep_000000/W_D"][()])


def test_a_recorded_board_drives_an_episode_after_calibration(tmp_path):
    _board_stream(tmp_path / "board.evdev", cop=0.03, standing_s=6.5)
    r = _console(tmp_path / "o", str(tmp_path / "board.evdev"), "--settle", "2")
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "o" / "demonstrations.h5") as f:
        g = f["data/ep_000000"]
        plate = g["plate"][()]
        assert plate[:, 0] == pytest.approx(0.03, abs=5e-4)  # the person's CoP, as the cells measured it
        assert plate[:, 1] == pytest.approx(70.0 * G, rel=2e-3)
        # the operator body follows the person's weight (3 cm of its 6 cm lean range): over the last second its CoP
        # and its CoM are near the person's, well off the middle of its feet
        last = g["operator_body"][-int(1 / 0.0018):]
        assert last[:, 3].mean() == pytest.approx(0.03, abs=6e-3) and last[:, 0].mean() > 0.015
    assert validate(tmp_path / "o" / "demonstrations.h5") == []


class Server:
    """A real console server in a subprocess, on a free loopback port."""

    def __init__(self, out: Path, *extra: str):
        argv = [*BIN, "console", "--out", str(out), "--no-browser", "--port", "0", *extra]
        self.proc = stopped_after_the_test(subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                            text=True))
        self.url = self.proc.stdout.readline().strip()
        assert self.url.startswith("http://"), self.proc.stderr.read()

    def status(self) -> dict:
        base = self.url.split("?")[0]
        query = self.url[len(base):]
        with urllib.request.urlopen(base + "api/status" + query, timeout=10) as r:
            return json.loads(r.read())

    def interrupt(self) -> subprocess.CompletedProcess:
        self.proc.send_signal(signal.SIGINT)
        out, err = self.proc.communicate(timeout=60)
        return subprocess.CompletedProcess(self.proc.args, self.proc.returncode, out, err)


def test_the_server_refuses_and_counts_bad_messages_gives_a_second_browser_a_read_only_view_and_aborts_on_leave(
        tmp_path):
    import aiohttp

    server = Server(tmp_path / "s", "--pushes", "square:amp=6,width=0.1,start=30")
    ws_url = server.url.replace("http://", "ws://") + "ws"

    async def session():
        async with aiohttp.ClientSession() as http:
            op = await http.ws_connect(ws_url)
            hello = await op.receive_json()
            assert hello["type"] == "hello" and hello["role"] == "operator"
            viewer = await http.ws_connect(ws_url)
            assert (await viewer.receive_json())["role"] == "viewer"
            replies = []
            for text in ["{not json", "[1, 2]", '{"type": "input", "cop": NaN}', '{"type": "input", "cop": 3}',
                         '{"type": "teleport"}', '{"type": "control", "action": "explode"}']:
                await op.send_str(text)
                replies.append(await _next(op, "refused"))
            await op.send_bytes(b"\x00\x01")
            replies.append(await _next(op, "refused"))
            await viewer.send_str('{"type": "control", "action": "start"}')
            replies.append(await _next(viewer, "refused"))
            await op.send_str('{"type": "control", "action": "start"}')
            await op.send_str('{"type": "input", "cop": -0.5}')
            frame = await _next(op, "frame")
            assert frame["push"]["next_in_s"] > 20 and frame["state"] == "standing"
            await asyncio.sleep(1.0)
            await op.close()  # the operator's browser leaves mid-episode: a device that disappeared
            promoted = await _next(viewer, "hello")
            assert promoted["role"] == "operator"
            await asyncio.sleep(1.5)
            await viewer.close()
            return replies

    replies = asyncio.run(session())
    reasons = [r["reason"] for r in replies]
    assert reasons[0] == "not JSON" and reasons[1] == "not a JSON object"
    assert "cop must be a finite number" in reasons[2] and "outside the feet" in reasons[3]
    assert "unknown message type" in reasons[4] and "unknown control" in reasons[5]
    assert reasons[6] == "binary message" and reasons[7].startswith("read-only view")
    status = server.status()
    assert sum(status["refused"].values()) == 8
    assert [e["outcome"] for e in status["episodes"]] == ["aborted"]
    r = server.interrupt()
    assert r.returncode == 130 and "every finished episode" in r.stderr
    data = tmp_path / "s" / "demonstrations.h5"
    assert validate(data) == []
    with h5py.File(data) as f:
        g = f["data/ep_000000"]
        assert bool(g.attrs["aborted"]) and g.attrs["outcome"] == "aborted" and not trains(g.attrs)
        assert g["operator_body"][-1, 0] < -0.005  # the lean the operator asked for before leaving


async def _next(ws, kind: str, timeout: float = 10.0) -> dict:
    async with asyncio.timeout(timeout):
        while True:
            m = await ws.receive_json()
            if m["type"] == kind:
                return m


def test_off_the_loopback_name_the_console_needs_the_token_of_its_printed_url(tmp_path):
    server = Server(tmp_path / "t", "--host", "127.0.0.2")  # still loopback, but not the local name: token needed
    assert "?token=" in server.url
    bare = server.url.split("?")[0]
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(bare, timeout=10)
    assert e.value.code == 403
    with urllib.request.urlopen(server.url, timeout=10) as r:
        assert r.status == 200 and b"bipedbc console" in r.read()
    script = bare + "static/console.js"
    with pytest.raises(urllib.error.HTTPError):
        urllib.request.urlopen(script, timeout=10)
    browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())  # keeps the page's cookie
    browser.open(server.url, timeout=10).read()
    assert b"WebSocket" in browser.open(script, timeout=10).read()  # the page's own files load with the cookie
    assert server.status()["mode"] == "record"
    assert server.interrupt().returncode == 130


def _human_attrs(**over) -> dict:
    a = {"seed": 1, "pushes": [PULSE], "balance_lost": False, "loss_reason": None, "loss_time_s": None,
         "kept_until_s": 1.0, "num_samples": 4, "executor": "console", "labels_cut_at_s": None,
         "operator_kind": "human", "device": "keyboard", "operator_name": "a", "recorded_at": "2026-12-17T10:00:00",
         "time_scale": 1.0, "lateness_ms": {"median": 0.01, "p99": 0.1}, "ticks_late": 0, "outcome": "survived",
         "aborted": False}
    a.update(over)
    return a


def _copy_episodes(src: Path, dest: Path, human: dict[int, dict]) -> None:
    """``dest``: ``src``'s episodes (real collected data), those in ``human`` relabelled as a person's."""
    with h5py.File(src) as f:
        header = json.loads(f.attrs["header"])
        episodes = [(int(n[3:]), {k: f["data"][n][k][()] for k in f["data"][n]},
                     {k: (json.loads(v) if k == "pushes" else v) for k, v in f["data"][n].attrs.items()
                      if k != "split"}) for n in sorted(f["data"])]
    w = DatasetWriter(dest, header)
    for i, arrays, attrs in episodes:
        attrs = {k: (None if isinstance(v, str) and v == "null" else v) for k, v in attrs.items()}
        w.write_episode(i, arrays, {**attrs, **human[i]} if i in human else attrs)
    w.close()


def test_training_takes_human_synthetic_or_all_episodes_and_never_an_aborted_one(demos_seed1, tmp_path):
    mixed = tmp_path / "mixed.h5"
    # episode 0 (train): a person's; episode 3 (train): a person's, aborted
    _copy_episodes(demos_seed1, mixed, {0: _human_attrs(), 3: _human_attrs(outcome="aborted", aborted=True)})
    assert validate(mixed) == []
    assert info(mixed)["origins"] == {"synthetic": 2, "human": 2} and info(mixed)["aborted"] == 1
    assert load_split(mixed, "train", "w", operator="human").names == ["ep_000000"]
    assert load_split(mixed, "train", "w", operator="synthetic").names == []
    assert load_split(mixed, "train", "w", operator="all").names == ["ep_000000"]
    assert load_split(mixed, "valid", "w", operator="synthetic").names == ["ep_000001"]
    r = subprocess.run([*BIN, "train", "--data", str(mixed), "--net", "w", "--operator", "synthetic", "--epochs", "1",
                        "--out", str(tmp_path / "m")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "training split is empty" in r.stderr


@pytest.mark.parametrize("over, problem", [
    ({"device": "telepathy"}, "device 'telepathy'"), ({"time_scale": 0.5}, "time_scale 0.5"),
    ({"recorded_at": "yesterday"}, "recorded_at"), ({"outcome": "aborted"}, "aborted and outcome disagree"),
    ({"lateness_ms": {"median": float("nan"), "p99": 1}}, "lateness_ms"), ({"operator_name": " "}, "operator_name"),
])
def test_dataset_validate_checks_the_origin_of_a_persons_episode(demos_seed1, tmp_path, over, problem):
    bad = tmp_path / "bad.h5"
    _copy_episodes(demos_seed1, bad, {0: _human_attrs(**over)})
    problems = validate(bad)
    assert len(problems) == 1 and problem in problems[0] and problems[0].startswith("ep_000000")


def test_an_unknown_operator_for_training_is_refused():
    with pytest.raises(DataError, match="operator must be"):
        trains({}, "robots")


def test_the_controls_stop_discard_rerecord_and_bring_the_next_push_forward(tmp_path):
    import aiohttp

    server = Server(tmp_path / "c", "--pushes", "square:amp=6,width=0.1,start=20")
    ws_url = server.url.replace("http://", "ws://") + "ws"

    async def control(ws, action):
        await ws.send_str(json.dumps({"type": "control", "action": action}))

    async def session():
        async with aiohttp.ClientSession() as http:
            op = await http.ws_connect(ws_url)
            await _next(op, "hello")
            await control(op, "start")
            assert (await _next(op, "frame"))["push"]["next_in_s"] > 15
            await control(op, "next_push")  # the push at 20 s comes 1.5 s from now
            for _ in range(50):
                f = await _next(op, "frame")
                if f["push"]["next_in_s"] is not None and f["push"]["next_in_s"] < 1.6:
                    break
            assert f["push"]["next_in_s"] < 1.6 and f["duration"] < 6.0
            await asyncio.sleep(2.0)  # the push acts
            await control(op, "stop")
            await asyncio.sleep(0.8)
            first = server.status()["episodes"]
            await control(op, "discard")
            await asyncio.sleep(0.5)
            after_discard = server.status()["episodes"]
            await control(op, "rerecord")  # the discarded episode's seed and pushes again
            await asyncio.sleep(0.8)
            await control(op, "stop")
            await asyncio.sleep(0.8)
            await op.close()
            return first, after_discard

    first, after_discard = asyncio.run(session())
    assert [e["outcome"] for e in first] == ["stopped"] and after_discard == []
    server.interrupt()
    with h5py.File(tmp_path / "c" / "demonstrations.h5") as f:
        assert list(f["data"]) == ["ep_000000"]  # the re-recorded one
        g = f["data/ep_000000"]
        assert g.attrs["outcome"] == "stopped" and g["F_ext"][()].max() == 0.0  # stopped before its push
    assert validate(tmp_path / "c" / "demonstrations.h5") == []


def test_a_loop_that_falls_behind_says_so_and_slows_simulated_time_by_a_recorded_factor():
    import time

    from bipedbc.console.session import LAG_LIMIT, SLOWDOWN, Pacing

    pacing = Pacing()
    pacing.start(0)
    assert pacing.wait(0) is None
    time.sleep(LAG_LIMIT + 0.05)  # a stall: the machine could not keep up
    notice = pacing.wait(1)
    assert notice is not None and "slower" in notice and pacing.scale == pytest.approx(SLOWDOWN)
    assert pacing.changes == [(0.0018, SLOWDOWN)]
    t0 = time.perf_counter()
    for k in range(2, 40):
        pacing.wait(k)
    # from the change on, a tick takes its period times the new scale of wall-clock time (never less; more only if
    # the machine is busy): 38 ticks at scale 1 would take 68 ms
    assert 38 * 0.0018 * SLOWDOWN - 0.002 <= time.perf_counter() - t0 < 1.0
    fixed = Pacing(scale=2.0, auto=False)
    fixed.start(0)
    time.sleep(LAG_LIMIT + 0.05)
    assert fixed.wait(1) is None and fixed.scale == 2.0  # a fixed --time-scale stays


def test_the_viewer_reads_a_console_recording_and_a_collected_episode(demos_seed1, tmp_path):
    from bipedbc.console.viewer import load_recording

    stream = tmp_path / "s.jsonl"
    stream.write_text('{"tick": 0, "cop": 0.5}\n')
    assert _console(tmp_path / "v", str(stream)).returncode == 0
    rec = load_recording(tmp_path / "v")  # a session directory: its last episode
    assert rec["frames"][0]["robot"]["legs"] and "operator" in rec["frames"][-1]
    assert rec["frames"][-1]["t"] == pytest.approx(1.3, abs=0.05)
    assert max(f["push"] for f in rec["frames"]) == pytest.approx(6.0)
    collected = load_recording(demos_seed1, episode=2)
    assert "robot" not in collected["frames"][0] and "com_x" in collected["frames"][0]
    with pytest.raises(DataError, match="no episode 9"):
        load_recording(demos_seed1, episode=9)


def test_a_console_session_runs_and_records_the_coupling_it_is_given(tmp_path):
    """``--coupling latency-robust``: the header records it (a model cloned from the session runs that loop), the
    person's same device stream gives another trunk moment than under the default coupling (K_y 225 against 300),
    and resuming the session with another coupling is refused in one line."""
    stream = tmp_path / "lean.jsonl"
    stream.write_text('{"tick": 0, "cop": 0}\n{"tick": 150, "cop": -0.7}\n{"tick": 450, "cop": 0.2, "tilt": 0.3}\n')
    assert _console(tmp_path / "a", str(stream)).returncode == 0
    r = _console(tmp_path / "b", str(stream), "--coupling", "latency-robust")
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "a" / "demonstrations.h5") as a, h5py.File(tmp_path / "b" / "demonstrations.h5") as b:
        ha, hb = json.loads(a.attrs["header"]), json.loads(b.attrs["header"])
        assert "coupling" not in ha and hb["coupling"] == "latency-robust"
        assert hb["teleop"]["K"][2] == 225 and ha["teleop"]["K"][2] == 300
        my_a, my_b = a["data/ep_000000/W_D"][()][:, 2], b["data/ep_000000/W_D"][()][:, 2]
        assert np.max(np.abs(my_a - my_b)) > 0.01
    r = _console(tmp_path / "b", str(stream))
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and "different coupling" in r.stderr, r.stderr
