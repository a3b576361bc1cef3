"""Real people as the operator: a body on the force plate whose centre of pressure a device sets or measures.

Whatever the device, the operator is what equations 2-3 describe: a body on a force plate, whose plate reaction
gives W_H = [F_x, F_z, M_y] at its CoM and whose motion gives xi_H. Two kinds:

- :class:`DeviceOperator` (keyboard, mouse, gamepad): the device sets where the person wants their weight, the
  centre of pressure at which the body comes to rest (``cop`` in [-1, 1], the fraction of the way from the middle
  to the operator's foot, less the literature's lean margin), a squat that changes the vertical load (``load`` in
  [0, 1]) and a trunk lean (``tilt`` in [-1, 1], the hip strategy). The body's *automatic* balance, what a person
  does without deciding to (the delayed neural law on the extrapolated CoM, the intrinsic ankle stiffness; the
  same laws and figures as the synthetic human, :class:`bipedbc.core.params.HumanParams`), takes the body
  there; the voluntary part, leaning into a push that builds up, is the person's. Without it the BFI's
  feedback force carries the body along (it comes to rest at x_ref + F h / (m g k), k the DCM gain). The
  BFI's force and moment act on this body.
- a force plate or a Wii Balance Board *measures* where the person puts their centre of pressure, and that
  sets the same body's (``cop`` = the measured CoP over the lean range). A plate that senses only vertical load
  cannot give the horizontal force or the CoM live: the body's dynamics give them, as for the other devices, and
  the person's own CoM is estimated after the episode from the CoP record (:func:`com_from_cop`). Without BFI
  arms the feedback cannot push the person: the console shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.core.params import GRAVITY, HUMAN, SIM, HumanParams
from bipedbc.teleop.human import body_step
from bipedbc.teleop.operator import BFIFeedback, OperatorOutput

SQUAT_DEPTH = 0.10
"""How far (m) a full ``load`` command lowers the operator's CoM: the squat that changes the plate's vertical
load while it moves."""
TILT_MAX = 0.20
"""Trunk lean (rad) of a full ``tilt`` command (the hip strategy). Estimate: a deliberate sideways bend."""

BOARD_SENSOR_SPACING = 0.433
"""Distance between the left and right load cells of a Wii Balance Board (m), along the long side on which a
person stands with one foot each side (Clark et al., Gait & Posture 31 (2010) use 433 x 238 mm)."""
BOARD_UNIT_KG = 0.01
"""One unit of the hid-wiimote driver's calibrated cell values (ABS_HAT0X..ABS_HAT1Y): its calibration maps the
board's 0/17/34 kg points to 0/1700/3400, so a unit is 10 g."""


@dataclass(frozen=True)
class DeviceCommand:
    """What a device asks of the operator's body this tick (see the module docstring)."""

    cop: float = 0.0
    load: float = 0.0
    tilt: float = 0.0

    RANGES = {"cop": (-1.0, 1.0), "load": (0.0, 1.0), "tilt": (-1.0, 1.0)}

    @staticmethod
    def from_message(msg: dict) -> DeviceCommand:
        """A command from a device message (a dict with numbers under ``cop``, ``load``, ``tilt``; missing keys are
        0). Raises ConfigError, naming the field, for anything that is not a finite number in its range: a centre
        of pressure outside the feet is refused, not clipped."""
        values = {}
        for key, (lo, hi) in DeviceCommand.RANGES.items():
            v = msg.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{key} must be a finite number, not {v!r}")
            if not lo <= v <= hi:
                raise ConfigError(f"{key} {v} is outside [{lo:g}, {hi:g}]"
                                  + (" (a centre of pressure outside the feet)" if key == "cop" else ""))
            values[key] = float(v)
        return DeviceCommand(**values)


def device_params(params: HumanParams = HUMAN) -> HumanParams:
    """The body's automatic balance only: the person, not the model, supplies the lean, the reaction to the felt
    force, the sway and the trial-to-trial variation."""
    return params.without_variability()


class DeviceOperator:
    """A person at a keyboard, mouse or gamepad, as a body on the force plate (the module docstring)."""

    name = "human"

    def __init__(self, params: HumanParams | None = None):
        self.p = device_params() if params is None else params
        self.dt = SIM.control_period
        self.h = self.p.com_height
        self.T = math.sqrt(self.h / GRAVITY)
        self.half = self.p.foot_distance / 2
        self.lean_max = self.half - self.p.lean_margin
        self.delay_ticks = max(1, int(round(self.p.delay / self.dt)))
        self.reflex_ticks = min(self.delay_ticks, max(1, int(round(self.p.reflex_delay / self.dt))))
        self._fast_gain = self.dt / self.p.resist_time_constant
        self.capacity = self.p.mass * GRAVITY * self.half / self.h
        """The largest lateral force the body resists standing (N, m g d/2 / h): a scale for the feedback."""
        self.command = DeviceCommand()
        self.reset_signals = self.reset().signals
        """The logged signals of the body at rest (before its first tick)."""

    def set_command(self, command: DeviceCommand) -> None:
        self.command = command

    def reset(self) -> OperatorOutput:
        self.x = self.vx = self.th = self.om = self.vz = 0.0
        self.z = self.h
        self.cop = 0.0
        self.fx, self.fz, self.my = 0.0, self.p.mass * GRAVITY, 0.0
        self._hist = [(0.0, 0.0)] * (self.delay_ticks + 1)  # (x, vx) of the last ticks, oldest first
        self._felt = [0.0] * (self.reflex_ticks + 1)  # the BFI force of the last ticks, oldest first
        self._force_fast = 0.0
        return self._out(0.0, 0.0)

    def step(self, feedback: BFIFeedback) -> OperatorOutput:
        p, c = self.p, self.command
        x_ref = c.cop * self.lean_max
        x_d, vx_d = self._hist[0]
        self._hist = self._hist[1:] + [(self.x, self.vx)]
        f_reflex = self._felt[0]
        self._felt = self._felt[1:] + [feedback.force_x]
        self._force_fast += self._fast_gain * (f_reflex - self._force_fast)
        xi_d = x_d + self.T * vx_d
        cop = (xi_d + p.dcm_gain * (xi_d - x_ref) + self._force_fast * self.h / (p.mass * GRAVITY)
               + p.intrinsic_stiffness * (self.x - x_d) + p.intrinsic_damping * (self.vx - vx_d))
        cop = min(max(cop, -self.half), self.half)
        out = body_step(p, self.x, self.vx, self.z, self.vz, self.th, self.om, cop, feedback.force_x,
                        feedback.moment_y, self.dt, z_ref=self.h - SQUAT_DEPTH * c.load, th_ref=TILT_MAX * c.tilt)
        self.fx, self.fz, self.my, self.x, self.vx, self.z, self.vz, self.th, self.om = (float(v) for v in out)
        self.cop = cop
        return self._out(feedback.force_x, feedback.moment_y, x_ref)

    def _out(self, force_x: float, moment_y: float, x_ref: float = 0.0) -> OperatorOutput:
        T = self.T
        return OperatorOutput(
            np.array([self.fx, self.fz, self.my]),
            np.array([self.x + T * self.vx, self.z + T * self.vz, self.th + T * self.om]), self.vx, self.om,
            {"human_com_x": self.x, "human_com_z": self.z, "human_angle": self.th, "human_cop_x": self.cop,
             "human_x_ref": x_ref, "bfi_force_x": force_x, "bfi_moment_y": moment_y})


def com_from_cop(cop, dt: float, com_height: float) -> np.ndarray:
    """The lateral CoM of a standing person from their centre of pressure, as posturography does (the
    frequency-domain method of Caron, Faure & Breniere, J Biomech 30 (1997)): the inverted pendulum ties the two,
    x'' = omega^2 (x - p), so X(f) = P(f) omega^2 / (omega^2 + (2 pi f)^2), a zero-phase low-pass. It needs the whole
    record (it is not causal), so the console applies it to a finished board episode; live, the board's CoP sets
    the operator body's (:class:`DeviceOperator`). The record is mirrored at both ends against edge effects."""
    p = np.asarray(cop, dtype=float)
    ext = np.concatenate([p[::-1], p, p[::-1]])
    w2 = GRAVITY / com_height
    f = np.fft.rfftfreq(len(ext), dt)
    x = np.fft.irfft(np.fft.rfft(ext) * w2 / (w2 + (2 * np.pi * f) ** 2), len(ext))
    return x[len(p):2 * len(p)]


def board_reading(cells_kg, spacing: float = BOARD_SENSOR_SPACING) -> tuple[float, float]:
    """Lateral centre of pressure (m, + to the right) and vertical load (N) from a Wii Balance Board's four cells,
    (top-right, bottom-right, top-left, bottom-left) in kg, the hid-wiimote order, the person standing on the long
    side with a foot each side."""
    tr, br, tl, bl = (float(c) for c in cells_kg)
    total = tr + br + tl + bl
    if total <= 0.0:
        return 0.0, 0.0
    return spacing / 2 * ((tr + br) - (tl + bl)) / total, total * GRAVITY
