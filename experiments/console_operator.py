"""What the console's operator body does by itself and what leaning adds (docs/console.md, "Devices").

A scripted person at the console (no browser, no wall clock): the device's command held at 0 ("still"), or at
full weight against the push from its start until 0.2 s after it ends ("lean"), for the pushes below. Prints
whether the robot stood, and the operator's largest CoM excursion.

    python experiments/console_operator.py
"""

from __future__ import annotations

import numpy as np

from bipedbc.console.live import LiveEpisode
from bipedbc.sim.pushes import parse_push
from bipedbc.teleop.device import DeviceCommand, DeviceOperator

PUSHES = ("square:amp=20,width=0.1,start=1.0", "square:amp=12,width=0.5,start=1.0",
          "ramp:peak=10,rise=1.0,hold=1.0,start=1.0", "ramp:peak=16,rise=1.0,hold=1.0,start=1.0")


def run(spec: str, lean: bool, seed: int = 1) -> tuple[str, float]:
    push = parse_push(spec)
    op = DeviceOperator()
    ep = LiveEpisode(0, seed, [push], op)
    while ep.running:
        t = ep.sim.time
        against = -np.sign(push.amplitude) if lean and push.start <= t < push.end + 0.2 else 0.0
        op.set_command(DeviceCommand(cop=float(against)))
        ep.tick()
    return ep.state(), float(np.abs(ep.rows["human_com_x"][:ep.run.k]).max())


if __name__ == "__main__":
    print(f"{'push':<44} {'still':<24} lean")
    for spec in PUSHES:
        cells = [f"{s} (CoM {x * 100:.1f} cm)" for s, x in (run(spec, False), run(spec, True))]
        print(f"{spec:<44} {cells[0]:<24} {cells[1]}")
