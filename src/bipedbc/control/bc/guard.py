"""What counts as a physical prediction or label of the two networks: one definition, used by the cloned
controller's guard (an absurd prediction falls back to FRC for that tick) and by dataset validation (an
operator label beyond it is refused)."""

from __future__ import annotations

import math

import numpy as np

from bipedbc.control.scaling import scale_factors
from bipedbc.core.params import HUMAN, JOINT_TORQUE, ROBOT

WRENCH_BOUNDS = (
    2.0 * JOINT_TORQUE.fz_max * ROBOT.friction,
    2.0 * JOINT_TORQUE.fz_max,
    2.0 * JOINT_TORQUE.fz_max * (ROBOT.stance_width / 2 + ROBOT.friction * ROBOT.com_height),
)
"""|F_x| (N), F_z upper bound (N; lower bound 0) and |M_y| (N·m) beyond which no pair of foot contacts
could produce a wrench (both feet at the QP's 150 N normal-force cap, full friction, the longest lever):
a W Net prediction W_ref beyond them is garbage, and the guard swaps in FRC for that tick."""

XI_REF_BOUNDS = (3.0, 2.0, float(scale_factors(HUMAN, ROBOT).beta[2]) * math.pi / 2)
"""|xi_x|, xi_z upper bound (lower bound 0, exclusive) and |xi_y| of a DCM Net prediction, in equation 4's
normalised operator units (beta xi_H: x per foot distance, z per CoM height, y the trunk DCM angle scaled by
beta_y): an operator DCM three support widths to the side, twice its height or 90 deg tilted is garbage. The
guard checks the networks' predictions, not the final W_D: near a fall, equation 4's feedback on the robot's
own state asks for far more than the feet can give, which the QP clips exactly as in the teleoperated loop."""


def prediction_is_physical(xi_ref, w_ref) -> bool:
    """One tick's (xi_ref (3,), W_ref (3,)): finite and within the bounds above. Read as Python floats (a tick's
    cost); every component has a bound, and a comparison with NaN is false, so a non-finite value fails."""
    bx, bz, bm = WRENCH_BOUNDS
    cx, cz, cy = XI_REF_BOUNDS
    (x, z, y), (fx, fz, my) = np.asarray(xi_ref).tolist(), np.asarray(w_ref).tolist()
    return (abs(fx) <= bx and 0.0 <= fz <= bz and abs(my) <= bm
            and abs(x) <= cx and 0.0 < z <= cz and abs(y) <= cy)


def labels_are_physical(xi_ref: np.ndarray, w_ref: np.ndarray) -> np.ndarray:
    """Per row of (N, 3) arrays: the same test as :func:`prediction_is_physical`, vectorised."""
    xi_ref, w_ref = np.asarray(xi_ref, dtype=float), np.asarray(w_ref, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(xi_ref).all(axis=1) & np.isfinite(w_ref).all(axis=1)
        ok &= (np.abs(w_ref[:, 0]) <= WRENCH_BOUNDS[0]) & (w_ref[:, 1] >= 0) & (w_ref[:, 1] <= WRENCH_BOUNDS[1])
        ok &= np.abs(w_ref[:, 2]) <= WRENCH_BOUNDS[2]
        ok &= (np.abs(xi_ref[:, 0]) <= XI_REF_BOUNDS[0]) & (xi_ref[:, 1] > 0) & (xi_ref[:, 1] <= XI_REF_BOUNDS[1])
        ok &= np.abs(xi_ref[:, 2]) <= XI_REF_BOUNDS[2]
    return ok
