"""How much of the demonstrations' W_ref no network can predict: the synthetic operator's motor noise.

The literature operator (``bipedbc collect``, default ``--operator-noise literature``) adds white noise
to its commanded CoP every 1.8 ms and a slow (0.5 Hz) sway to its CoM reference
(:class:`bipedbc.core.params.HumanParams` ``cop_noise``, ``sway_noise``). A draw of this tick's CoP noise
changes this tick's label and cannot be in any window of the past, so it is a strict floor under the
normalised test RMSE of W Net; the sway is slow and partly readable from the robot's past motion (in
teleoperation the robot follows it), so its share is an upper bound of what is lost.

For each teleoperated episode (the real schedule and controller of ``bipedbc collect``) this runs the
operator and, at every tick, the same operator in the same state with (a) this tick's CoP noise draw set
to zero and (b) also no sway; the differences, scaled like W_ref (alpha), over the standard deviation of
W_ref on the same samples, are the floors. Usage:

    python experiments/label_noise_floor.py --episodes 20 --seed 0
"""

from __future__ import annotations

import argparse
import copy
import json

import numpy as np

from bipedbc.control.scaling import scale_factors
from bipedbc.core.ops import SlotBlocks
from bipedbc.data.collect import collect_episode
from bipedbc.teleop import human as human_mod

RECORD: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
_step = human_mod.SyntheticHumans.step


def _clone(op, sway: bool):
    """The operators in the same state, stepping independently (history copied), with no noise this tick (and
    no sway if not ``sway``): their draws are zeros, so they never touch the real operators' generators."""
    c = copy.copy(op)
    c._hist = op._hist.copy()
    c._noise = SlotBlocks([np.zeros((len(op.seeds), op._CHUNK, 2))])
    c._i = np.zeros(len(op.seeds), dtype=int)  # every operator at the start of its (zero) chunk
    c._fresh = op._CHUNK
    if not sway:
        c._sway = np.zeros_like(op._sway)
    return c


def _recording_step(self, force_x, moment_y):
    quiet, no_sway = _clone(self, True), _clone(self, False)
    out = _step(self, force_x, moment_y)
    a = _step(quiet, force_x, moment_y)[0]
    b = _step(no_sway, force_x, moment_y)[0]
    RECORD.append((out[0][0].copy(), a[0], b[0]))  # one episode at a time: operator 0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="also print the floors as one JSON line")
    args = ap.parse_args()
    human_mod.SyntheticHumans.step = _recording_step
    alpha = np.asarray(scale_factors().alpha)
    w_ref, d_white, d_all = [], [], []
    for i in range(args.episodes):
        RECORD.clear()
        _, arrays, _ = collect_episode((i, args.seed, "mixed", "realistic", None, 1.0, "literature", "", False))
        w = arrays["W_ref"]
        rec = np.array([[r[0], r[1], r[2]] for r in RECORD]) * alpha  # (ticks, 3 variants, 3 axes)
        # one operator step per control tick; the episode's kept samples are the first len(w) ticks
        rec = rec[:len(w)]
        if len(rec) < len(w) or not np.allclose(rec[:, 0, 0], w[:, 0], atol=1e-5):
            raise SystemExit(f"episode {i}: the recorded wrench does not match the dataset's W_ref")
        w_ref.append(w)
        d_white.append(rec[:, 0] - rec[:, 1])
        d_all.append(rec[:, 0] - rec[:, 2])
        print(f"episode {i}: {len(w)} samples", flush=True)
    w_ref, d_white, d_all = (np.concatenate(a) for a in (w_ref, d_white, d_all))
    std = w_ref.std(axis=0)
    floors = {}
    for key, name, d in (("cop_noise", "CoP noise of the tick (strict floor)", d_white),
                         ("cop_noise_and_sway", "CoP noise + sway (upper bound)", d_all)):
        rms = np.sqrt(np.mean(d ** 2, axis=0))
        floors[key] = {"W_x": float(rms[0] / std[0]), "W_y": float(rms[2] / std[2])}
        print(f"{name}: W_x {rms[0] / std[0]:.3f}, W_y {rms[2] / std[2]:.3f} of the target's std "
              f"({rms[0]:.3f} N, {rms[2]:.4f} N*m; std {std[0]:.2f} N, {std[2]:.4f} N*m)")
    if args.json:
        print(json.dumps({"episodes": args.episodes, "seed": args.seed, "samples": len(w_ref),
                          "normalised_floor": floors}))


if __name__ == "__main__":
    main()
