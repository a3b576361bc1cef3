"""What a demonstration push's amplitude is a fraction of (``--push-limits``): a module of its own, without the
simulator, so the command line can offer the choices without importing MuJoCo."""

from __future__ import annotations

from bipedbc.core.errors import ConfigError

PUSH_LIMITS = {"nominal": ("square", "series", "ramp", "irregular"), "robot": (),
               "robot-pulses": ("ramp",)}
"""``--push-limits``: what each push's amplitude is a fraction of, as the push kinds drawn against the nominal
robot's reference limits (the rest against the episode's own robot's, :func:`~bipedbc.sim.limit.pendulum_of`).
``nominal`` (the default): every kind, whatever robot the episode runs on. ``robot``: none. ``robot-pulses``: the
ramps alone (pulses, series and irregular pushes against the robot's own). Recorded in the header as
``push_limits``; a resume does not mix them. Measured over three training seeds on randomised robots
(docs/robustness.md, "Three training seeds"), ``robot`` wins the pulse goal on heavy trunks and weak motors and
loses the ramp goal there, hence the per-kind rule."""


def check_push_limits(push_limits: str) -> None:
    if push_limits not in PUSH_LIMITS:
        raise ConfigError(f"--push-limits: expected one of {', '.join(PUSH_LIMITS)}, got {push_limits!r}")
