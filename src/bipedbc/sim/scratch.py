"""Many simulators' physics stepped through one scratch ``MjData`` per compiled model.

Why: a MuJoCo step of this robot touches about 28 kB of its ``MjData`` (its arrays and the arena's stack). A batch
of 128-256 episodes, each with its own ``MjData``, cycles 4-7 MB through a 1 MB L2 cache every tick, so every step
starts from cold memory; measured on the 2-core machine of docs/scaling.md, a step of 256 distinct ``MjData`` costs
more than a step of 32 of them. Stepped instead through one scratch ``MjData`` that takes each episode's integration
state before its step and gives it back after, 256 episodes cost what a few do.

How: the integration states live in a ``mujoco.batch.Batch`` (MuJoCo's own loop of load, step and save over such
states, in C, bit-identical to one ``MjData`` per simulation), one slot per episode. A tick's quiet rows (no push
acts, no jerk samples to record) step in one call of it, with their sensors and the trunk's pose copied out by the
batch; the rest step one by one through a scratch ``MjData`` of the model, as a push reads the data between
substeps. (The loop in Python, three MuJoCo calls per row, cost more than the batch's call: measured in
docs/scaling.md with ``experiments/scratch_speedup.py`` and ``bipedbc bench``.)

Exactness: ``mjSTATE_INTEGRATION`` (time, qpos, qvel, controls, applied forces, the solver's warm start) is
everything ``mj_step`` reads from the past, so the scratch computes the numbers the episode's own ``MjData`` would.
What a step leaves behind besides that state (positions and sensors of its last forward pass) is read right after
the step, while the scratch still holds it, except the trunk's pose that a push reads before the next step
(:meth:`~bipedbc.sim.simulator.Simulator.push_pose`): that is kept per episode when the next tick has a push.
``tests/test_batch.py`` compares batched episodes with episodes run alone, number for number.
"""

from __future__ import annotations

import os
import sys

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from bipedbc.core.errors import ConfigError
from bipedbc.sim.simulator import LAST_WARNING, POSE_FIELDS

SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def _columns(m: mujoco.MjModel, part: mujoco.mjtState) -> slice:
    """Where ``part`` lies in an ``SPEC`` state: its fields come in the order of their bits."""
    start = mujoco.mj_stateSize(m, SPEC & (int(part) - 1))
    return slice(start, start + mujoco.mj_stateSize(m, part))


def _min_batch() -> int:
    """The default 64, or ``BIPEDBC_SCRATCH_MIN_BATCH`` (a number of robots; 0: never). Whether the scratch pays
    depends on the machine's caches (docs/scaling.md): measure with ``experiments/scratch_speedup.py``."""
    env = os.environ.get("BIPEDBC_SCRATCH_MIN_BATCH")
    if env is None:
        return 64
    try:
        value = int(env)
    except ValueError:
        value = -1
    if value < 0:
        raise ConfigError(f"BIPEDBC_SCRATCH_MIN_BATCH must be a number of robots (0: never), not {env!r}")
    return value if value > 0 else sys.maxsize


MIN_BATCH = _min_batch()
"""Batches from this size step through the scratch. Measured (``python experiments/scratch_speedup.py``, frc, docs/
scaling.md) on two machines: one gained 1.28x at 64 robots, 1.34x at 128 and 1.40x at 256
(``docs/results/scratch_speedup_frc.json``); one with a 32 MB L3 cache lost 11-21 % at 64-128 robots and broke even at
256 (``docs/results/scratch_speedup_frc_20261223.json``)."""


class ScratchPhysics:
    """The physics of ``sims`` (simulators of the batched engine, one thread) through one ``MjData`` per compiled
    model. While they belong to it their ``data`` is that scratch: read it only between :meth:`enter` and
    :meth:`leave` of the same row.

    The quiet rows of a tick (no push acts, no jerk samples to record) step in one call of MuJoCo's own batch
    (``mujoco.batch.Batch``: the same load-step-save loop over the rows' integration states, in C, bit-identical to
    a loop over one ``MjData`` per row); the others one by one through the scratch, as a push reads and writes the
    data between substeps."""

    def __init__(self, sims: list):
        self._scratch: dict[int, mujoco.MjData] = {}
        m = sims[0].model
        self._model = m
        self._nstate = mujoco.mj_stateSize(m, SPEC)
        self._qpos, self._qvel = _columns(m, mujoco.mjtState.mjSTATE_QPOS), _columns(m, mujoco.mjtState.mjSTATE_QVEL)
        # the controls (in the order the simulator writes them) and the trunk's applied wrench, within the state
        ctrl = _columns(m, mujoco.mjtState.mjSTATE_CTRL)
        self._ctrl = np.arange(ctrl.start, ctrl.stop)[np.asarray(sims[0].robot.actuators)]
        xfrc = _columns(m, mujoco.mjtState.mjSTATE_XFRC_APPLIED).start + 6 * sims[0].robot.trunk_body
        self._trunk_xfrc = slice(xfrc, xfrc + 6)
        self._xfrc_cols = np.arange(xfrc, xfrc + 6)
        self._trunk, self._balance = sims[0].robot.trunk_body, sims[0].robot.balance_sensors
        self.sims: list = []
        self._rows: list[tuple] = []
        """Per row: its model, its scratch and the scratch's balance sensors (live views)."""
        self.pushing: list[bool] = []
        """Per row: whether a push acts during its next tick (its pose is kept for it)."""
        self.pose = np.empty((0, 18))
        self._slot = np.empty(0, dtype=np.int32)
        """Per row: its simulation in the MuJoCo batch, whose ``state`` row is the row's integration state."""
        self._free: list[int] = []
        self._batch: mjbatch.Batch | None = None
        self._states = np.empty((0, self._nstate))
        """The batch's live states (one per slot, used or free)."""
        self.add(sims)

    def add(self, sims: list, rows: list[int] | None = None) -> None:
        """Take ``sims`` in, as new rows at the end: from their own data, or (``rows``) as copies of those rows (a
        shared start's copies, whose episode state :meth:`Simulator.take_state` copied)."""
        state = np.empty((len(sims), self._nstate))
        pose = np.empty((len(sims), 18))
        pushing = [False] * len(sims)
        for j, sim in enumerate(sims):
            if rows is None:
                mujoco.mj_getState(sim.model, sim.data, state[j], SPEC)
                pose[j] = sim.push_pose()
                if not (np.array_equal(state[j, self._qpos], sim.data.qpos)
                        and np.array_equal(state[j, self._qvel], sim.data.qvel)
                        and np.array_equal(state[j, self._ctrl], sim.data.ctrl[sim.robot.actuators])
                        and np.array_equal(state[j, self._trunk_xfrc], sim.data.xfrc_applied[sim.robot.trunk_body])):
                    raise RuntimeError("mjSTATE_INTEGRATION is not laid out as MuJoCo's mjtState: update sim.scratch")
            else:
                state[j], pose[j] = self._states[self._slot[rows[j]]], self.pose[rows[j]]
            pushing[j] = sim.pushes_next_tick()
            if id(sim.model) not in self._scratch:
                d = mujoco.MjData(sim.model)
                self._scratch[id(sim.model)] = (d, d.sensordata[sim.robot.balance_sensors])
            d, balance = self._scratch[id(sim.model)]
            sim.use_data(d)
            self._rows.append((sim.model, d, balance))
        self.pose = np.concatenate([self.pose, pose])
        self.sims = self.sims + list(sims)
        self.pushing = self.pushing + pushing
        if self._batch is not None and any(sim.model is not self._model for sim in sims):
            self._batch, self._states = None, np.array(self._states)  # another model: every row one by one
        if len(self._free) < len(sims):
            self._grow(len(self._slot) + len(sims))
        slots = [self._free.pop() for _ in sims]
        self._states[slots] = state
        if self._batch is not None:
            self._batch.warning[slots] = 0  # a slot's counters are its last occupant's
        self._slot = np.concatenate([self._slot, np.asarray(slots, dtype=np.int32)])

    def _grow(self, need: int) -> None:
        """Room for ``need`` rows: a MuJoCo batch of twice as many simulations (or ``need``), holding the states of
        the rows so far in the same slots. The batch steps only rows on the first simulator's compiled model: with
        others among them (or a model whose state MuJoCo lays out otherwise) every row steps one by one."""
        size = max(need, 2 * len(self._states))
        old = self._states
        self._batch = None
        if all(row[0] is self._model for row in self._rows):
            b = mjbatch.Batch(self._model, size, nthread=1)
            if b.nstate == self._nstate:
                self._batch = b
        if self._batch is None:
            states = np.zeros((size, self._nstate))
        else:
            states = self._batch.state
            self._sensordata = self._batch.bind("sensordata")
            self._pose_fields = [self._batch.bind(name) for name in POSE_FIELDS]
        states[:len(old)] = old
        self._free = list(range(size - 1, len(old) - 1, -1)) + self._free
        self._states = states

    @property
    def state(self) -> np.ndarray:
        """The rows' integration states (a copy: the live ones are the batch's, by slot)."""
        return self._states[self._slot]

    def qpos(self, rows: slice) -> np.ndarray:
        """The rows' qpos after their last step (from their integration states; qvel alike)."""
        return self._states[self._slot[rows], self._qpos]

    def qvel(self, rows: slice) -> np.ndarray:
        return self._states[self._slot[rows], self._qvel]

    def set_state(self, i: int, columns, value) -> None:
        """Write ``value`` into ``columns`` of row ``i``'s integration state."""
        self._states[self._slot[i], columns] = value

    def step(self, rows: range, tau: np.ndarray, balance: np.ndarray, keep_pose: bool, record, pushed,
             recording: list[bool] | None = None) -> list[int]:
        """One tick of ``rows`` with torques ``tau`` (within the actuator limits): each row's balance sensors into
        ``balance``; ``record(i)`` after the step of each row that ``recording`` marks (its jerk samples; None: no
        row records); ``pushed(i)`` for a row that a push acts on, which steps through
        :meth:`~bipedbc.sim.simulator.Simulator.advance`. Returns the rows whose physics diverged.

        Why a loop of its own: most rows of most ticks are quiet (no push acts), and for them everything
        ``Simulator.advance`` does besides the step is array-wide here: their controls go into their integration
        states for all rows at once, their trunk's applied wrench is cleared there (the push of a previous tick
        is over), and they step in one call of the MuJoCo batch."""
        cut = slice(rows.start, rows.stop)
        states, slot, pushing, sims, table = self._states, self._slot, self.pushing, self.sims, self._rows
        states[np.ix_(slot[cut], self._ctrl)] = tau[cut]
        quiet = [i for i in rows if not pushing[i]]
        states[np.ix_(slot[quiet], self._xfrc_cols)] = 0.0
        unstable = []
        if self._batch is not None:
            alone = [i for i in rows if pushing[i] or (recording is not None and recording[i])]
            together = [i for i in quiet if recording is None or not recording[i]]
            unstable += self._step_together(together, tau, balance, keep_pose)
        else:
            alone = list(rows)
        set_state, step = mujoco.mj_setState, mujoco.mj_step
        for i in alone:
            sim = sims[i]
            m, d, sensors = table[i]
            if pushing[i]:
                self.enter(i)
                sim.advance(tau[i])
                pushed(i)
            else:
                set_state(m, d, states[slot[i]], SPEC)
                step(m, d, sim.substeps)
                sim.applied_torque = tau[i]
                sim.quiet_tick_stepped()
            balance[i] = sensors
            if record is not None:
                record(i)
            self.leave(i, keep_pose)
            if sim.unstable is not None:
                unstable.append(i)
        return sorted(unstable)

    def _step_together(self, rows: list[int], tau: np.ndarray, balance: np.ndarray, keep_pose: bool) -> list[int]:
        """Quiet ``rows`` in one call of the MuJoCo batch, then their bookkeeping: what they read (the balance
        sensors, the trunk's pose when the next tick pushes), and the divergence MuJoCo counts per row."""
        if not rows:
            return []
        sims, b = self.sims, self._batch
        slots = self._slot[rows]
        b.step(ids=np.sort(slots), nstep=sims[rows[0]].substeps)
        balance[rows] = self._sensordata[slots, self._balance]
        pushing = self.pushing
        for i in rows:
            pushing[i] = sims[i].stepped_quietly(tau[i])
        posed = np.asarray(rows if keep_pose else [i for i in rows if pushing[i]], dtype=int)
        if len(posed):
            t, at = self._trunk, self._slot[posed]
            self.pose[posed] = np.concatenate([field[at, t] for field in self._pose_fields], axis=1)
        unstable = []
        if LAST_WARNING:
            counts = b.warning[slots, :, 1]
            for j in np.flatnonzero(counts.any(axis=1)).tolist():
                sims[rows[j]].check_warnings(counts[j])
                if sims[rows[j]].unstable is not None:
                    unstable.append(rows[j])
        return unstable

    def enter(self, i: int) -> None:
        """Row ``i``'s state into its scratch, before its step."""
        sim = self.sims[i]
        mujoco.mj_setState(sim.model, sim.data, self._states[self._slot[i]], SPEC)
        if self.pushing[i]:
            sim.set_push_pose(self.pose[i])

    def leave(self, i: int, keep_pose: bool = False) -> None:
        """Row ``i``'s state back from its scratch, after its step (and its trunk's pose when the next tick pushes it,
        or always with ``keep_pose``)."""
        sim = self.sims[i]
        mujoco.mj_getState(sim.model, sim.data, self._states[self._slot[i]], SPEC)
        pushing = self.pushing[i] = sim.pushes_next_tick()
        if keep_pose or pushing:
            self.pose[i] = sim.push_pose()
        if sim.unstable is not None:  # the scratch's warning counters must not carry to the next row
            sim.data.warning.number[:] = 0

    def keep(self, idx) -> None:
        """Keep only rows ``idx``; the others step through their own data again, which takes their last state, and
        leave their slots to later rows."""
        kept = {int(i) for i in idx}
        if len(kept) != len(idx):
            raise ValueError("a row is kept once: its slot holds one state")
        for i, sim in enumerate(self.sims):
            if i not in kept:
                sim.use_data(None)
                mujoco.mj_setState(sim.model, sim.data, self._states[self._slot[i]], SPEC)
                mujoco.mj_forward(sim.model, sim.data)
                self._free.append(int(self._slot[i]))
        self.sims = [self.sims[i] for i in idx]
        self._rows = [self._rows[i] for i in idx]
        self.pushing = [self.pushing[i] for i in idx]
        self.pose = self.pose[idx]
        self._slot = self._slot[idx]
