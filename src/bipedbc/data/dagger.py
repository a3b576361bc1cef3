"""DAgger for the behaviour-cloned controller: the synthetic operator relabels the states BC visits.

Plain behaviour cloning trains only on states the operator's own loop visited. In closed loop the
networks' small errors move the robot into states the demonstrations never showed (a sensor bias
read as a lean, a push resisted a little too weakly), where their answers are worse still: the
compounding error of imitation learning. DAgger (Ross, Gordon & Bagnell 2011) fixes it by running
the learner and asking the expert what it would have done in the learner's states.

Our expert can be asked at every tick: the synthetic operator feels, through the BFI, the external
wrench the robot's momentum observer estimates, which does not depend on who produces the robot's
wrench. So the operator runs in the loop as a *shadow*: it gets the same feedback as under
teleoperation, its W_ref and xi_ref are recorded as labels, and the robot executes the blend

    W_D = beta * W_D(operator) + (1 - beta) * W_D(BC)

(beta = 1 is teleoperation, beta = 0 pure BC). Episodes are appended to the demonstration dataset
(``bipedbc collect --dagger-model DIR``) and the networks are retrained on the aggregate.
"""

from __future__ import annotations

import numpy as np

from bipedbc.control.base import BalanceController
from bipedbc.control.bc.controller import BCController
from bipedbc.core.errors import ConfigError
from bipedbc.core.params import HUMAN, HumanParams
from bipedbc.teleop.bfi import TeleopController, make_operator


class DAggerController(BalanceController):
    """Executes a blend of BC and the teleoperated loop; logs the operator's labels (TELEOP_SIGNALS)."""

    name = "dagger"

    def __init__(self, model_dir, beta: float, seed: int = 0, human: HumanParams = HUMAN,
                 parts: tuple[BCController, TeleopController] | None = None):
        super().__init__(batch=None if parts is None else parts[0].batch)
        if not 0.0 <= beta <= 1.0:
            raise ConfigError(f"beta must lie in [0, 1], not {beta}")
        self.beta, self.model_dir, self.human = beta, model_dir, human
        if parts is None:
            bc = BCController(model_dir)  # the operator closes equation 4 as the model's demonstrations did
            parts = (bc, TeleopController(make_operator(None, seed, human), bc.nets.coupling))
        self.bc, self.expert = parts
        self.reset()

    def batch_of(self, ctls: list) -> DAggerController | None:
        """The blend for many robots: the batched cloned controller beside the batched teleoperated loop."""
        if not all(type(c) is DAggerController and c.beta == self.beta and c.model_dir == self.model_dir
                   for c in ctls):
            return None
        bc = self.bc.batch_of([c.bc for c in ctls])
        expert = self.expert.batch_of([c.expert for c in ctls])
        if bc is None or expert is None:
            return None
        return DAggerController(self.model_dir, self.beta, parts=(bc, expert))

    def keep(self, idx) -> None:
        super().keep(idx)
        self.bc.keep(idx)
        self.expert.keep(idx)

    def reset(self) -> None:
        self.bc.reset()
        self.expert.reset()

    def wrench(self, est) -> np.ndarray:
        w_expert = self.expert.wrench(est)
        w_bc = self.bc.wrench(est)
        return self.beta * w_expert + (1.0 - self.beta) * w_bc

    def step(self, meas):
        tau = super().step(meas)
        # both observers need the wrench the robot really produced, whoever commanded it
        self.expert.produced = self.bc.produced = self.produced_wrench()
        return tau

    def episode_stats(self, i: int | None = None) -> dict:
        return {"dagger_beta": self.beta, **self.bc.episode_stats(i)}

    def log_signals(self) -> dict:
        return self.expert.log_signals()
