"""Many simulators' physics stepped through one scratch ``MjData`` per compiled model.

Why: a MuJoCo step of this robot touches about 28 kB of its ``MjData`` (its arrays and the arena's stack). A batch
of 128-256 episodes, each with its own ``MjData``, cycles 4-7 MB through a 1 MB L2 cache every tick, so every step
starts from cold memory; measured on the 2-core machine of docs/scaling.md, a step of 256 distinct ``MjData`` costs
more than a step of 32 of them. Stepped instead through one scratch ``MjData`` that takes each episode's integration
state before its step and gives it back after, 256 episodes cost what a few do.

Exactness: ``mjSTATE_INTEGRATION`` (time, qpos, qvel, controls, applied forces, the solver's warm start) is
everything ``mj_step`` reads from the past, so the scratch computes the numbers the episode's own ``MjData`` would.
What a step leaves behind besides that state (positions and sensors of its last forward pass) is read right after
the step, while the scratch still holds it, except the trunk's pose that a push reads before the next step
(:meth:`~bipedbc.sim.simulator.Simulator.push_pose`): that is kept per episode when the next tick has a push.
``tests/test_batch.py`` compares batched episodes with episodes run alone, number for number.
"""

from __future__ import annotations

import mujoco
import numpy as np

SPEC = mujoco.mjtState.mjSTATE_INTEGRATION

MIN_BATCH = 64
"""Batches from this size step through the scratch. Measured (``python experiments/scratch_speedup.py``, frc, docs/
scaling.md): 0.99x at 32 robots (they fit the cache with their own ``MjData`` and only pay the state copies), 1.28x
at 64, 1.34x at 128, 1.40x at 256."""


class ScratchPhysics:
    """The physics of ``sims`` (simulators of the batched engine, one thread) through one ``MjData`` per compiled
    model. While they belong to it their ``data`` is that scratch: read it only between :meth:`enter` and
    :meth:`leave` of the same row."""

    def __init__(self, sims: list):
        self._scratch: dict[int, mujoco.MjData] = {}
        self.state = np.empty((0, mujoco.mj_stateSize(sims[0].model, SPEC)))
        self.pose = np.empty((0, 18))
        m = sims[0].model
        start = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)  # the state's layout: time, qpos, qvel, ...
        self._qpos, self._qvel = slice(start, start + m.nq), slice(start + m.nq, start + m.nq + m.nv)
        self.sims: list = []
        self.pushing: list[bool] = []
        """Per row: whether a push acts during its next tick (its pose is kept for it)."""
        self.add(sims)

    def add(self, sims: list, rows: list[int] | None = None) -> None:
        """Take ``sims`` in, as new rows at the end: from their own data, or (``rows``) as copies of those rows (a
        shared start's copies, whose episode state :meth:`Simulator.take_state` copied)."""
        state = np.empty((len(sims), self.state.shape[1]))
        pose = np.empty((len(sims), 18))
        pushing = [False] * len(sims)
        for j, sim in enumerate(sims):
            if rows is None:
                mujoco.mj_getState(sim.model, sim.data, state[j], SPEC)
                pose[j] = sim.push_pose()
                if not (np.array_equal(state[j, self._qpos], sim.data.qpos)
                        and np.array_equal(state[j, self._qvel], sim.data.qvel)):
                    raise RuntimeError("mjSTATE_INTEGRATION is not laid out as time, qpos, qvel: update sim.scratch")
            else:
                state[j], pose[j] = self.state[rows[j]], self.pose[rows[j]]
            pushing[j] = sim.pushes_next_tick()
            if id(sim.model) not in self._scratch:
                self._scratch[id(sim.model)] = mujoco.MjData(sim.model)
            sim.use_data(self._scratch[id(sim.model)])
        self.state = np.concatenate([self.state, state])
        self.pose = np.concatenate([self.pose, pose])
        self.sims = self.sims + list(sims)
        self.pushing = self.pushing + pushing

    def qpos(self, rows: slice) -> np.ndarray:
        """The rows' qpos after their last step (from their integration states; qvel alike)."""
        return self.state[rows, self._qpos]

    def qvel(self, rows: slice) -> np.ndarray:
        return self.state[rows, self._qvel]

    def enter(self, i: int) -> None:
        """Row ``i``'s state into its scratch, before its step."""
        sim = self.sims[i]
        mujoco.mj_setState(sim.model, sim.data, self.state[i], SPEC)
        if self.pushing[i]:
            sim.set_push_pose(self.pose[i])

    def leave(self, i: int, keep_pose: bool = False) -> None:
        """Row ``i``'s state back from its scratch, after its step (and its trunk's pose when the next tick pushes it,
        or always with ``keep_pose``)."""
        sim = self.sims[i]
        mujoco.mj_getState(sim.model, sim.data, self.state[i], SPEC)
        pushing = self.pushing[i] = sim.pushes_next_tick()
        if keep_pose or pushing:
            self.pose[i] = sim.push_pose()
        if sim.unstable is not None:  # the scratch's warning counters must not carry to the next row
            sim.data.warning.number[:] = 0

    def keep(self, idx) -> None:
        """Keep only rows ``idx``; the others step through their own data again, which takes their last state."""
        kept = {int(i) for i in idx}
        for i, sim in enumerate(self.sims):
            if i not in kept:
                sim.use_data(None)
                mujoco.mj_setState(sim.model, sim.data, self.state[i], SPEC)
                mujoco.mj_forward(sim.model, sim.data)
        self.sims = [self.sims[i] for i in idx]
        self.pushing = [self.pushing[i] for i in idx]
        self.state, self.pose = self.state[idx], self.pose[idx]
