"""Controllers by name, for every command that takes ``--controller``."""

from __future__ import annotations

from pathlib import Path

from bipedbc.control.frc import BalanceController, make_frc

CONTROLLERS = ("frc", "frc_i")
"""Names accepted by :func:`make_controller`."""


def make_controller(name: str, model_dir: str | Path | None = None) -> BalanceController:
    """A fresh controller instance. ``model_dir`` is for learned controllers (later issues)."""
    if name in ("frc", "frc_i"):
        return make_frc(name)
    raise ValueError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
