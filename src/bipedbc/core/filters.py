"""The one online low-pass of the project: first order, discretised exactly for a fixed step
(y += a (x - y), a = 1 - exp(-2 pi f dt)). Offline filtering of recorded signals uses scipy.signal."""

from __future__ import annotations

import math

import numpy as np

from bipedbc.core.ops import join


def lowpass_gain(cutoff_hz: float, dt: float) -> float:
    """Per-step gain ``a`` of a first-order low-pass at ``cutoff_hz`` sampled every ``dt`` s (1: no filter,
    the output follows the input, for a cut-off of 0 or below)."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt) if cutoff_hz > 0 else 1.0


class LowPass:
    """First-order low-pass of a scalar or an array signal. ``gain`` may be an array (one per axis; 1 on an
    axis passes it through). The first sample initialises the state unless ``initial`` is given."""
    def __init__(self, gain, initial=None):
        self.gain = gain
        self.initial = initial
        self.reset()

    @classmethod
    def at(cls, cutoff_hz: float, dt: float, initial=None) -> LowPass:
        return cls(lowpass_gain(cutoff_hz, dt), initial)

    def reset(self) -> None:
        self.y = None if self.initial is None else np.array(self.initial, dtype=float) \
            if np.ndim(self.initial) else float(self.initial)

    def __call__(self, x):
        if self.y is None or (np.ndim(self.gain) == 0 and self.gain >= 1.0):
            self.y = np.array(x, dtype=float) if np.ndim(x) else float(x)
        else:
            self.y = self.y + self.gain * (x - self.y)
        return self.y

    def masked(self, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """A batch of signals (B, n): advance only the rows where ``ok``; the others keep their state and pass
        their input through (a rejected sample never enters the filter). A row's first accepted sample
        initialises it."""
        if self.y is None:
            self.y = np.full(np.shape(x), np.nan)
        fresh = ok & np.isnan(self.y).any(axis=-1)
        step = self.y + self.gain * (x - self.y)
        self.y = np.where(fresh[:, None], x, np.where(ok[:, None], step, self.y))
        return np.where(ok[:, None], self.y, x)

    def keep(self, idx) -> None:
        """Batch only: keep rows ``idx`` of the state."""
        if self.y is not None and np.ndim(self.y):
            self.y = self.y[idx]

    def join(self, other: LowPass, idx) -> None:
        """Batch only: append copies of rows ``idx`` of ``other``'s state (:func:`bipedbc.core.ops.join`)."""
        join(self, other, idx, ("y",))
