"""Controllers by name, for every command that takes ``--controller``."""

from __future__ import annotations

from pathlib import Path

from bipedbc.control.frc import BalanceController, make_frc

CONTROLLERS = ("frc", "frc_i", "teleop", "bc")
"""Names accepted by :func:`make_controller`."""


def resolve_model(model: str | Path | None) -> str | None:
    """``pretrained`` is the small model shipped inside the package (``bipedbc/pretrained``)."""
    if model is None:
        return None
    if str(model) == "pretrained":
        path = Path(__file__).resolve().parent.parent / "pretrained"
        if not (path / "dcm" / "model.json").exists():
            from bipedbc.errors import CliError

            raise CliError(f"the pretrained model is missing from this installation ({path})")
        return str(path)
    return str(model)


def make_operator(spec: str | None, seed: int = 0, human=None):
    """``None`` or 'human': the synthetic human (seeded; ``human``: its HumanParams, default
    ``params.HUMAN``); anything else: a recording to replay (which takes no parameters)."""
    if spec in (None, "human"):
        from bipedbc.params import HUMAN
        from bipedbc.teleop.human import SyntheticHuman

        return SyntheticHuman(HUMAN if human is None else human, seed=seed)
    if human is not None:
        raise ValueError("a recorded operator takes no HumanParams")
    from bipedbc.teleop.operator import ReplayOperator

    return ReplayOperator(spec)


def make_controller(name: str, model_dir: str | Path | None = None, seed: int = 0,
                    operator: str | None = None, human=None) -> BalanceController:
    """A fresh controller instance. ``seed`` seeds a synthetic operator's variation; ``operator``
    selects it ('human' or the path of a recording) and ``human`` its HumanParams; ``model_dir`` is for
    learned controllers."""
    if name in ("frc", "frc_i"):
        return make_frc(name)
    if name == "bc":
        if model_dir is None:
            from bipedbc.errors import CliError

            raise CliError("--controller bc needs --model DIR (a directory with dcm/ and w/ from bipedbc train)", 2)
        from bipedbc.control.bc import BCController

        return BCController(resolve_model(model_dir))
    if name == "teleop":
        from bipedbc.teleop.bfi import TeleopController

        return TeleopController(make_operator(operator, seed, human))
    raise ValueError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
