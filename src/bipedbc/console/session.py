"""A recording session at the operator console: the real-time loop, the controls, and the dataset.

The loop thread advances the live episode one 1.8 ms tick at a time at wall-clock pace (``time_scale`` times
slower when asked, or when the machine cannot keep up: then the session says so, and the factor is recorded
with the episode). Each tick's lateness, how long after its due time it started, is measured. The page (or a
recorded stream) sets the operator's command; the controls are start, stop, discard, re-record and next push.
Each finished episode is written to ``OUT/demonstrations.h5`` at once, with the collection's schema and its
origin in its attributes; ``OUT/device/ep_NNNNNN.jsonl`` keeps the device stream that drove it, so any episode
can be replayed (``--device OUT/device/ep_NNNNNN.jsonl``).
"""

from __future__ import annotations

import json
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.core.params import SIM
from bipedbc.data.collect import dataset_header, episode_seed
from bipedbc.data.dataset import DatasetWriter
from bipedbc.data.schedule import PUSH_SETS, episode_schedule
from bipedbc.sim.pushes import Push, parse_push
from bipedbc.teleop.device import DeviceCommand, DeviceOperator

from .devices import BoardCalibration, CommandStream, EvdevParser, command_line, device_kind
from .live import SETTLE, LiveEpisode

FRAME_TICKS = 15
"""A frame for the page every 15 ticks (27 ms: 37 frames per second of simulated time)."""
LAG_LIMIT = 0.25
"""Seconds behind wall-clock time after which the session slows simulated time (automatic time scale)..."""
SLOWDOWN = 1.25
"""...by this factor each time, up to MAX_TIME_SCALE."""
MAX_TIME_SCALE = 8.0
CONTROLS = ("start", "stop", "discard", "rerecord", "next_push", "abort")
DATASET = "demonstrations.h5"


@dataclass
class ConsoleConfig:
    out: Path
    device: str = "keyboard"
    pushes: tuple[str, ...] = ("paper",)
    """``paper`` or ``mixed`` (a push set, drawn per episode from its seed, :mod:`bipedbc.data.schedule`), or push
    specs (every episode gets these)."""
    operator_name: str = "anonymous"
    seed: int = 0
    sensing: str = "realistic"
    time_scale: float | None = None
    """Simulated time runs this many times slower than wall-clock time; None: 1, raised when the machine falls
    behind."""
    board: str | None = None
    """The board's ``/dev/input/eventN`` (default: found by name)."""
    settle: float = SETTLE
    """Seconds the episode goes on after its last push (the recovery it records)."""
    coupling: str = "default"
    """Equation 4's robot-side coupling of the person's loop (a name of :data:`~bipedbc.control.coupling.COUPLINGS`),
    recorded in the dataset header: a model cloned from these episodes runs the loop they were recorded with."""

    def push_set(self) -> str | list[Push]:
        if len(self.pushes) == 1 and self.pushes[0] in PUSH_SETS:
            return self.pushes[0]
        if any(p in PUSH_SETS for p in self.pushes):
            raise ConfigError(f"--pushes: give one push set ({', '.join(PUSH_SETS)}) or push specs, not both")
        return [parse_push(p) for p in self.pushes]


@dataclass
class Pacing:
    """Wall-clock pacing of the ticks and their lateness."""

    period: float = SIM.control_period
    scale: float = 1.0
    auto: bool = True
    lateness: list = field(default_factory=list)
    changes: list = field(default_factory=list)
    compute: list = field(default_factory=list)
    """Seconds each tick's work took (the controller, the operator, the physics, the recording)."""

    def start(self, tick: int) -> None:
        self._t0, self._k0 = time.perf_counter(), tick
        self.lateness = []
        self.compute = []

    def wait(self, tick: int) -> str | None:
        """Wait for ``tick``'s due time; record its lateness; a notice if the time scale had to change."""
        due = self._t0 + (tick - self._k0) * self.period * self.scale
        now = time.perf_counter()
        if due - now > 0.0005:
            time.sleep(due - now - 0.0004)
        while time.perf_counter() < due:
            pass
        late = time.perf_counter() - due
        self.lateness.append(late)
        if self.auto and late > LAG_LIMIT and self.scale < MAX_TIME_SCALE:
            self.scale = min(MAX_TIME_SCALE, self.scale * SLOWDOWN)
            self.changes.append((round(tick * self.period, 4), round(self.scale, 4)))
            self._t0, self._k0 = time.perf_counter(), tick
            return (f"this machine cannot keep up in real time: simulated time now runs {self.scale:.2f}x slower "
                    "(recorded with the episode)")
        return None

    def stats(self) -> dict:
        a = np.asarray(self.lateness) * 1000.0
        if not len(a):
            return {"median": 0.0, "p99": 0.0, "max": 0.0}
        return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}

    def compute_stats(self) -> dict:
        a = np.asarray(self.compute) * 1000.0
        if not len(a):
            return {"median": 0.0, "p99": 0.0, "max": 0.0}
        return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}

    def ticks_late(self) -> int:
        return int(np.count_nonzero(np.asarray(self.lateness) > self.period))


class ConsoleSession:
    """The session: its dataset, its episodes, its operator, its loop thread (see the module docstring)."""

    def __init__(self, config: ConsoleConfig):
        self.cfg = config
        self.kind = device_kind(config.device)
        if config.time_scale is not None and not (1.0 <= config.time_scale <= MAX_TIME_SCALE):
            raise ConfigError(f"--time-scale must be within [1, {MAX_TIME_SCALE:g}], not {config.time_scale}")
        if not (0.0 <= config.settle <= 60.0):
            raise ConfigError(f"--settle must be within [0, 60] s, not {config.settle}")
        if not config.operator_name.strip():
            raise ConfigError("--operator-name must not be empty")
        self.push_set = config.push_set()
        self.out = Path(config.out)
        self.stream = CommandStream(config.device) if self.kind == "file" and config.device.endswith(".jsonl") \
            else None
        self.board = self.kind == "board" or config.device.endswith(".evdev")
        self.calibration = BoardCalibration() if self.board else None
        self.operator = DeviceOperator()
        pushes_key = self.push_set if isinstance(self.push_set, str) else list(config.pushes)
        header = dataset_header(config.seed, pushes_key, config.sensing, coupling=config.coupling)
        header["operator"] = "human (bipedbc console)"
        self.path = self.out / DATASET
        self.writer = DatasetWriter(self.path, header, resume=True)
        (self.out / "device").mkdir(parents=True, exist_ok=True)
        self.episodes = self._recorded()
        self.pacing = Pacing(scale=config.time_scale or 1.0, auto=config.time_scale is None)
        self.requests: queue.Queue = queue.Queue()
        self.command = DeviceCommand()
        self.plate: tuple[float, float] | None = None
        """The board's latest (CoP m, load N), once calibrated."""
        self.live: LiveEpisode | None = None
        self.frame: dict | None = None
        self.frame_seq = 0
        self.notices: list[str] = []
        self.refused: dict[str, int] = {}
        self.last_index: int | None = None
        self.closing = False
        self.error: str | None = None
        """Why the loop stopped, if it failed (the command reports it in one line)."""
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="bipedbc-console-loop", daemon=True)
        self._device_log: list[str] = []
        self._episode_refused = 0

    # --- the outside (server thread, device threads) ------------------------------------------------------------
    def start(self) -> None:
        self.thread.start()

    def request(self, action: str) -> None:
        if action not in CONTROLS:
            raise ConfigError(f"unknown control {action!r}")
        self.requests.put(action)

    def set_command(self, msg: dict) -> None:
        """A device message from the page: refused (ConfigError) unless every value is finite and in range."""
        if self.board or self.stream is not None:
            raise ConfigError("this session's device is not the page")
        self.command = DeviceCommand.from_message(msg)

    def count_refused(self, reason: str) -> None:
        self.refused[reason] = self.refused.get(reason, 0) + 1
        self._episode_refused += 1

    def board_sample(self, t: float, cells_kg) -> None:
        """One plate sample from the board reader: calibration first; then the measured CoP sets the operator
        body's (clipped to its lean range), and the live episode records the plate."""
        cal = self.calibration
        if cal.phase != "ready":
            cal.add(t, cells_kg)
            if cal.phase != "ready":
                return
            self.notices.append(cal.status())
        cop, load = cal.reading(cells_kg)
        self.plate = (cop, load)
        self.command = DeviceCommand(cop=min(1.0, max(-1.0, cop / self.operator.lean_max)))
        if self.kind == "file" and self.live is None and not self.episodes and self.requests.empty():
            self.requests.put("start")  # a recorded board: its episode starts once it is calibrated and read

    def close(self) -> None:
        """End the session: a live episode is written as aborted, the file closed."""
        self.closing = True
        if self.thread.is_alive():
            self.thread.join(timeout=30)
        else:
            self._end_live("aborted")
        self.writer.close()
        self._write_session()

    def status(self) -> dict:
        cal = self.calibration
        return {"device": self.kind, "operator_name": self.cfg.operator_name, "episodes": self.episodes,
                "recording": self.live is not None, "time_scale": self.pacing.scale, "refused": self.refused,
                "lateness_ms": self.pacing.stats(), "ticks_late": self.pacing.ticks_late(),
                "calibration": None if cal is None else cal.status(), "notices": self.notices[-5:],
                "dataset": str(self.path)}

    # --- the loop thread ------------------------------------------------------------------------------------
    def _loop(self) -> None:
        try:
            if self.stream is not None:
                self.requests.put("start")
            replayed = self.kind == "file"
            while not self.closing:
                self._handle_requests()
                live = self.live
                if live is None:
                    time.sleep(0.005)
                    continue
                if not live.running:
                    self._end_live(self._outcome(live))
                    if replayed:  # a recorded stream drives one episode
                        break
                    continue
                k = live.run.k
                notice = self.pacing.wait(k)
                if notice:
                    self.notices.append(notice)
                cmd = self.stream.at(k) if self.stream is not None else self.command
                if cmd is not None and cmd != self.operator.command:
                    self.operator.set_command(cmd)
                    self._device_log.append(command_line(k, cmd))
                t0 = time.perf_counter()
                live.tick(self.plate)
                if k % FRAME_TICKS == 0:
                    self._publish(live)
                self.pacing.compute.append(time.perf_counter() - t0)
            if self.live is not None:
                self._end_live("aborted")
        except Exception as e:  # noqa: BLE001 -- the loop reports any failure to the page and the command, then stops
            self.error = " ".join(f"{type(e).__name__}: {e}".split())
            self.notices.append(f"the session stopped: {self.error}")
            self.live = None
        finally:
            self.done.set()

    def _handle_requests(self) -> None:
        while True:
            try:
                action = self.requests.get_nowait()
            except queue.Empty:
                return
            live = self.live
            if action == "start" and live is None:
                self._begin(self._next_index())
            elif action == "stop" and live is not None:
                live.stopped = True
                self._end_live("stopped")
            elif action == "abort" and live is not None:
                self._end_live("aborted")
            elif action == "discard":
                if live is not None:
                    self.live = None
                    self.notices.append(f"episode {live.index} discarded (not written)")
                elif self.last_index is not None:
                    self._discard(self.last_index)
            elif action == "rerecord":
                if live is not None:
                    self.live = None
                    index = live.index
                else:
                    index = self.last_index
                    if index is not None:
                        self._discard(index)
                self._begin(self._next_index() if index is None else index)
            elif action == "next_push" and live is not None:
                live.next_push()

    def _begin(self, index: int) -> None:
        if self.board and self.calibration.phase != "ready":
            self.notices.append("the board is not calibrated yet: " + self.calibration.status())
            return
        seed = episode_seed(self.cfg.seed, index)
        pushes = episode_schedule(seed, self.push_set)[0] if isinstance(self.push_set, str) else list(self.push_set)
        self.operator.reset()
        if self.stream is not None:
            self.stream.reset()
        self.operator.set_command(DeviceCommand())
        self._device_log = [command_line(0, DeviceCommand())]
        self._episode_refused = 0
        self.recorded_at = time.strftime("%Y-%m-%dT%H:%M:%S")
        self.live = LiveEpisode(index, seed, pushes, self.operator, self.cfg.sensing, plate=self.board,
                                settle=self.cfg.settle, coupling=self.cfg.coupling)
        self.pacing.changes = []
        self.pacing.start(0)
        self._publish(self.live)

    def _outcome(self, live: LiveEpisode) -> str:
        return "lost" if live.state() == "lost" else "survived"

    def _end_live(self, outcome: str) -> None:
        live, self.live = self.live, None
        if live is None or live.run.k == 0:
            return
        scale = max([self.pacing.scale, *(s for _, s in self.pacing.changes)])
        attrs = {"operator_kind": "human", "device": self.kind, "operator_name": self.cfg.operator_name,
                 "recorded_at": self.recorded_at, "time_scale": float(scale),
                 "time_scale_changes": [list(c) for c in self.pacing.changes],
                 "lateness_ms": self.pacing.stats(), "ticks_late": self.pacing.ticks_late(),
                 "tick_ms": self.pacing.compute_stats(), "outcome": outcome, "aborted": outcome == "aborted",
                 "refused_messages": self._episode_refused,
                 "device_stream": f"device/ep_{live.index:06d}.jsonl"}
        index, arrays, attrs = live.finish(attrs)
        self.writer.write_episode(index, arrays, attrs)
        (self.out / "device" / f"ep_{index:06d}.jsonl").write_text("\n".join(self._device_log) + "\n")
        self.last_index = index
        self.episodes = [e for e in self.episodes if e["index"] != index] + [self._entry(index, attrs)]
        self._publish(live)
        self._write_session()

    def _discard(self, index: int) -> None:
        if self.writer.delete_episode(index):
            (self.out / "device" / f"ep_{index:06d}.jsonl").unlink(missing_ok=True)
            self.episodes = [e for e in self.episodes if e["index"] != index]
            self.notices.append(f"episode {index} discarded (removed from {self.path.name})")
        self.last_index = None
        self._write_session()

    def _next_index(self) -> int:
        done = self.writer.done()
        return max(done) + 1 if done else 0

    def _publish(self, live: LiveEpisode) -> None:
        f = live.frame()
        f["lateness_ms"] = self.pacing.stats() if live.run.k % (FRAME_TICKS * 32) == 0 or self.frame is None \
            else self.frame.get("lateness_ms")
        f["time_scale"] = self.pacing.scale
        self.frame = f
        self.frame_seq += 1

    @staticmethod
    def _entry(index: int, attrs: dict) -> dict:
        return {"index": index, "outcome": attrs["outcome"], "samples": int(attrs["num_samples"]),
                "pushes": len(attrs["pushes"]), "loss_reason": attrs.get("loss_reason"),
                "time_scale": attrs.get("time_scale", 1.0)}

    def _recorded(self) -> list[dict]:
        self.writer.f.flush()
        out = []
        for name in sorted(self.writer.f["data"].keys()):
            a = self.writer.f["data"][name].attrs
            pushes = json.loads(a["pushes"]) if isinstance(a["pushes"], str) else list(a["pushes"])
            out.append({"index": int(name.split("_")[1]), "outcome": a.get("outcome", "synthetic"),
                        "samples": int(a["num_samples"]), "pushes": len(pushes), "loss_reason": a.get("loss_reason"),
                        "time_scale": float(a.get("time_scale", 1.0))})
        return out

    def _write_session(self) -> None:
        s = self.status()
        s.update(config={k: str(v) if isinstance(v, Path) else v for k, v in vars(self.cfg).items()})
        (self.out / "session.json").write_text(json.dumps(s, indent=2, default=str) + "\n")


class BoardReader(threading.Thread):
    """Reads a board's events (a device, or a recorded ``*.evdev`` stream replayed at its own pace) into the
    session; a device that disappears aborts the live episode."""

    def __init__(self, session: ConsoleSession, path: str, replay: bool):
        super().__init__(name="bipedbc-board", daemon=True)
        self.session, self.path, self.replay = session, path, replay
        self.parser = EvdevParser()
        self.error: str | None = None

    def run(self) -> None:
        s = self.session
        try:
            with open(self.path, "rb", buffering=0) as f:
                t_first = wall0 = None
                while not s.closing:
                    data = f.read(24 * 64) if self.replay else f.read(24 * 5)
                    if not data:
                        if self.replay:
                            break
                        raise OSError("the board sent nothing (disconnected?)")
                    for t, cells in self.parser.feed(data):
                        if self.replay:
                            if t_first is None:
                                t_first, wall0 = t, time.perf_counter()
                            delay = wall0 + (t - t_first) - time.perf_counter()
                            if delay > 0:
                                time.sleep(delay)
                        s.board_sample(t, cells)
        except OSError as e:
            self.error = f"board {self.path}: {e}"
            s.notices.append(self.error)
            s.request("abort")

