"""The console's input devices beyond the browser: a Wii Balance Board (or any four-cell plate) read through Linux
evdev, and recorded device streams.

**Board.** The kernel's ``hid-wiimote`` driver exposes the board's four load cells as ``ABS_HAT0X`` (top right),
``ABS_HAT0Y`` (bottom right), ``ABS_HAT1X`` (top left) and ``ABS_HAT1Y`` (bottom left), calibrated to 10 g per
unit, one ``SYN_REPORT`` per sample. :class:`EvdevParser` turns the raw ``struct input_event`` stream (from
``/dev/input/eventN``, a virtual ``uinput`` device, or a recorded file of the same bytes) into samples;
:class:`BoardCalibration` zeroes the empty board, then weighs the person standing still.

**Recorded streams.** ``*.jsonl``: one JSON object per line, ``{"tick": k, "cop": .., "load": .., "tilt": ..}``,
the command the device gave from tick k on (what the console writes for every episode, so any recording can be
replayed through the same path). ``*.evdev``: a recorded board, the raw event bytes.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bipedbc.core.errors import ConfigError, DataError
from bipedbc.teleop.device import BOARD_UNIT_KG, DeviceCommand, board_reading

EVENT = struct.Struct("llHHi")
"""``struct input_event`` on a 64-bit Linux: seconds, microseconds, type, code, value (24 bytes)."""
EV_SYN, EV_ABS, SYN_REPORT = 0, 3, 0
CELL_CODES = (0x10, 0x11, 0x12, 0x13)
"""ABS_HAT0X, ABS_HAT0Y, ABS_HAT1X, ABS_HAT1Y: top right, bottom right, top left, bottom left."""
BOARD_NAME = "Nintendo Wii Remote Balance Board"
"""The input device name hid-wiimote gives the board (``/proc/bus/input/devices``)."""


class EvdevParser:
    """Raw ``input_event`` bytes in, board samples out: (time s, four cells in kg) at every ``SYN_REPORT``."""

    def __init__(self):
        self.cells = [0, 0, 0, 0]
        self._buf = b""

    def feed(self, data: bytes) -> list[tuple[float, list[float]]]:
        self._buf += data
        n = len(self._buf) // EVENT.size
        out = []
        for i in range(n):
            sec, usec, typ, code, value = EVENT.unpack_from(self._buf, i * EVENT.size)
            if typ == EV_ABS and code in CELL_CODES:
                self.cells[CELL_CODES.index(code)] = value
            elif typ == EV_SYN and code == SYN_REPORT:
                out.append((sec + usec * 1e-6, [c * BOARD_UNIT_KG for c in self.cells]))
        self._buf = self._buf[n * EVENT.size:]
        return out


def board_events(t: float, cells_kg) -> bytes:
    """The bytes hid-wiimote sends for one board sample (four cells in kg at time ``t``): for recorded streams,
    tests and a virtual ``uinput`` board."""
    sec, usec = int(t), int(round((t - int(t)) * 1e6))
    out = b"".join(EVENT.pack(sec, usec, EV_ABS, code, int(round(kg / BOARD_UNIT_KG)))
                   for code, kg in zip(CELL_CODES, cells_kg, strict=True))
    return out + EVENT.pack(sec, usec, EV_SYN, SYN_REPORT, 0)


@dataclass
class BoardCalibration:
    """Zero, then weigh. ``zero``: the board empty for ``zero_s`` seconds; the mean of each cell is its offset.
    ``weigh``: the person stands on it; once the total has stayed within ``steady_kg`` for ``weigh_s`` seconds,
    its mean is their mass. Then ``ready``: :meth:`reading` gives the CoP (m) and the load (N)."""

    zero_s: float = 1.0
    weigh_s: float = 2.0
    steady_kg: float = 1.5
    min_mass_kg: float = 20.0
    phase: str = "zero"
    offsets: list[float] = field(default_factory=lambda: [0.0] * 4)
    mass: float | None = None
    _window: list = field(default_factory=list)

    def add(self, t: float, cells_kg) -> None:
        if self.phase == "ready":
            return
        self._window.append((t, list(cells_kg)))
        span = self._window[-1][0] - self._window[0][0]
        if self.phase == "zero":
            if span >= self.zero_s:
                self.offsets = np.mean([c for _, c in self._window], axis=0).tolist()
                self.phase, self._window = "weigh", []
            return
        totals = [sum(c) - sum(self.offsets) for _, c in self._window]
        if totals[-1] < self.min_mass_kg or max(totals) - min(totals) > self.steady_kg:
            self._window = self._window[-1:] if totals[-1] >= self.min_mass_kg else []
            return
        if span >= self.weigh_s:
            self.mass = float(np.mean(totals))
            self.phase, self._window = "ready", []

    def reading(self, cells_kg) -> tuple[float, float]:
        return board_reading([c - o for c, o in zip(cells_kg, self.offsets, strict=True)])

    def status(self) -> str:
        return {"zero": "calibrating: keep the board empty",
                "weigh": "calibrating: stand still on the board",
                "ready": f"calibrated: {self.mass:.1f} kg" if self.mass else "ready"}[self.phase]


def find_board() -> str:
    """The ``/dev/input/eventN`` of a connected balance board, from ``/proc/bus/input/devices``."""
    try:
        text = Path("/proc/bus/input/devices").read_text()
    except OSError:
        text = ""
    for block in text.split("\n\n"):
        if BOARD_NAME in block:
            for line in block.splitlines():
                if line.startswith("H: Handlers="):
                    for h in line.split("=", 1)[1].split():
                        if h.startswith("event"):
                            return f"/dev/input/{h}"
    raise ConfigError(f"no {BOARD_NAME} found in /proc/bus/input/devices: pair it (bluetoothctl) and load "
                      "hid-wiimote, or give --board /dev/input/eventN")


class CommandStream:
    """A recorded ``*.jsonl`` device stream: the command in force at each tick, each line checked like a message
    from the page."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise ConfigError(f"device file {self.path} does not exist")
        self.changes: list[tuple[int, DeviceCommand]] = []
        for n, line in enumerate(self.path.read_text().splitlines(), start=1):
            if not line.strip():
                continue
            try:
                msg = json.loads(line)
                tick = msg["tick"]
                if isinstance(tick, bool) or not isinstance(tick, int) or tick < 0:
                    raise ConfigError(f"tick must be a non-negative integer, not {tick!r}")
                self.changes.append((tick, DeviceCommand.from_message(msg)))
            except (ValueError, KeyError, TypeError, ConfigError) as e:
                raise DataError(f"{self.path}:{n}: not a device command ({e})") from None
        if any(b[0] < a[0] for a, b in zip(self.changes, self.changes[1:], strict=False)):
            raise DataError(f"{self.path}: ticks are not in order")
        self._i = 0

    @property
    def last_tick(self) -> int:
        return self.changes[-1][0] if self.changes else 0

    def reset(self) -> None:
        self._i = 0

    def at(self, tick: int) -> DeviceCommand | None:
        """The command that starts at ``tick`` (None: the previous one goes on)."""
        cmd = None
        while self._i < len(self.changes) and self.changes[self._i][0] <= tick:
            cmd = self.changes[self._i][1]
            self._i += 1
        return cmd


def command_line(tick: int, c: DeviceCommand) -> str:
    return json.dumps({"tick": tick, "cop": c.cop, "load": c.load, "tilt": c.tilt})


def device_kind(device: str) -> str:
    """keyboard, gamepad, board, or file (a recorded stream)."""
    if device in ("keyboard", "gamepad", "board"):
        return device
    if Path(device).suffix in (".jsonl", ".evdev"):
        return "file"
    raise ConfigError(f"--device must be keyboard, gamepad, board or a recorded stream (*.jsonl, *.evdev), "
                      f"not {device!r}")

