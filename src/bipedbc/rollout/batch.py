"""Many independent episodes advanced together, tick by tick: the batched rollout engine.

An evaluation runs hundreds of short, independent episodes. Run one at a time, most of a tick's cost is
Python around the physics: sensors, estimator, controller, QP, balance checks, each a few dozen floats.
Here B episodes advance in lockstep and each of those stages runs once per tick on (B, ...) arrays: the
sensors (:class:`~bipedbc.sim.sensing.SensorArray`), the controller built for B robots (its
``batch_of`` form: estimator, FRC, equation 4, one network call, the GRF QP for all B at once), the
actuator limits and the balance monitors (:class:`~bipedbc.rollout.balance.BalanceMonitors`). Only the
physics stays per robot: each episode has its own ``MjData`` (one ``MjModel`` shared) and ``mj_step``
runs in a pool of native threads (MuJoCo releases the GIL while it steps).

Controllers without a batched form together (a recorded operator, mixed kinds) are stepped one instance per
robot inside the same engine. Each robot computes what :func:`~bipedbc.rollout.episode.run_episode` computes
for it alone: the same sensor draws and the same arithmetic (one source for floats and arrays,
:mod:`bipedbc.core.ops`; the GRF QP solves a batch row by row as it solves one problem). Only the networks'
batched product may round differently from a single one in ONNX Runtime. ``tests/test_batch.py`` checks that
the summaries are equal, number for number, for every controller, and for batches of any size.
"""

from __future__ import annotations

import copy
import os
import time
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from bipedbc.control.safety import SafetyGuard
from bipedbc.core.errors import ConfigError
from bipedbc.core.features import FEATURE_NAMES
from bipedbc.robot.model import load_model
from bipedbc.rollout.balance import EVENTS, BalanceMonitors
from bipedbc.rollout.controllers import make_controller
from bipedbc.rollout.episode import STOP_AFTER_LOSS, STOP_ON, episode_summary, fault_report, run_episode
from bipedbc.rollout.jerk import jerk_costs
from bipedbc.sim import scratch as physics_scratch
from bipedbc.sim.mismatch import parse_mismatch, robot_for
from bipedbc.sim.sensing import SensorArray
from bipedbc.sim.simulator import Simulator, balance_readings, saturate_batch

_POOLS: dict[int, ThreadPoolExecutor] = {}


def _pool(threads: int) -> ThreadPoolExecutor:
    """A persistent pool of ``threads`` threads for the physics (started once per process)."""
    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="bipedbc-physics")
    return _POOLS[threads]


def default_threads() -> int:
    """Physics threads per process: 1 unless ``BIPEDBC_PHYSICS_THREADS`` says otherwise. Measured on the 2-core
    machine of docs/scaling.md, a thread pool around ``mj_step`` (or ``mujoco.rollout``) is at best 1.3x faster
    than one thread for 64 episodes and slower for a few (waking a thread costs more than a step), while two
    worker processes are 1.7x faster: parallelism comes from processes, the batch from lockstep."""
    env = os.environ.get("BIPEDBC_PHYSICS_THREADS", "1")
    try:
        return max(1, int(env))
    except ValueError:
        raise ConfigError(f"BIPEDBC_PHYSICS_THREADS must be an integer, not {env!r}") from None


def per_episode(value, n: int) -> list:
    """``value`` as one entry per episode: a list as it is (one per episode already), anything else ``n`` times."""
    return value if isinstance(value, list) else [value] * n


class Lockstep:
    """B episodes' simulators, sensors and balance monitors, advanced one tick at a time together."""

    def __init__(self, pushes: list[list], durations: list[float], seeds: list[int], sensing: str,
                 stop_after_loss: float | None, stop_on: tuple[str, ...], record_jerk: list[bool],
                 threads: int, mismatch: list, scratch: bool = True, robots: list | None = None):
        n = len(pushes)
        # one robot per episode (the same for all, or one each in a randomised collection); episodes on the same robot
        # share its compiled model (a shared start needs that): the nominal one compiled here, the others cached by
        # robot_for, unless ``robots`` gives an episode's compiled robot (a stream's snapshots share their key's)
        mismatches = [parse_mismatch(m) for m in mismatch]
        nominal = load_model("planar")
        robots = [r if r is not None else nominal if m.nominal else robot_for(m)
                  for r, m in zip(robots or [None] * n, mismatches, strict=True)]
        self.sims = [Simulator(p, d, r, m) for p, d, r, m in zip(pushes, durations, robots, mismatches, strict=True)]
        # each simulator's own torque-speed line, latency, constant
        self.per_robot_motors = any(not m.nominal for m in mismatches)
        self.imu_offsets = np.array([s.imu_offset for s in self.sims])
        self._imu_offset = bool(np.any(self.imu_offsets))
        self.ids = np.arange(n)  # each live row's episode
        self.pushes, self.durations, self.seeds, self.sensing = pushes, durations, seeds, sensing
        self.sensors = SensorArray(sensing, seeds)
        self.monitors = BalanceMonitors(np.array([s.foot_positions() for s in self.sims]).reshape(n, 2, 3),
                                        np.array([s.foot_roll_angles() for s in self.sims]).reshape(n, 2))
        self.n_ticks = np.array([s.n_ticks for s in self.sims])
        self.stop_tick = self.n_ticks.copy()
        self.stop_after_loss, self.stop_on = stop_after_loss, stop_on
        self._stop_cols = [EVENTS.index(e) for e in stop_on]
        self.k = 0
        """Steps taken by this batch."""
        self.ticks = np.zeros(n, dtype=int)
        """Each row's tick: ``k`` for all but rows that joined from a snapshot of their start (:meth:`join`)."""
        self.aligned = True
        """Whether every row is at tick ``k`` (no row joined)."""
        r = nominal  # every variant has the nominal robot's joints and sensors
        self._jq, self._jd, self._rot = r.joint_qpos, r.joint_dofs, r.base_dofs[2]
        self.planar = r.base == "planar"
        self.qpos = np.empty((n, r.model.nq))
        self.qvel = np.empty((n, r.model.nv))
        self._bal = r.balance_sensors
        self.balance = np.empty((n, self._bal.stop - self._bal.start))  # the balance sensors' rows
        # per episode: the true motion the jerk cost needs (None: not recorded); None: no episode records it
        self.jerk = [np.zeros((s.n_ticks, 4)) if w else None for s, w in zip(self.sims, record_jerk, strict=True)] \
            if any(record_jerk) else None
        self.push_now = np.zeros(n)
        self.threads = max(1, min(threads, n))
        # live views of each episode's MjData arrays (reading them through the attributes costs more)
        self._views = [(s.data.qpos, s.data.qvel, s.data.sensordata[self._bal]) for s in self.sims]
        for i in range(n):
            self._read(i)
            self.balance[i] = self._views[i][2]
        self._readings = tuple(r.copy() for r in balance_readings(self.balance, self.truth()[0]))
        # a large batch on one thread steps through one scratch MjData per model (sim.scratch: the cache)
        self._scratch_allowed = scratch
        self.scratch = physics_scratch.ScratchPhysics(self.sims) \
            if scratch and self.threads == 1 and n >= physics_scratch.MIN_BATCH else None
        if self.scratch is not None:
            self._views = [(s.data.qpos, s.data.qvel, s.data.sensordata[self._bal]) for s in self.sims]
        self.keep_pose = False
        """Keep every row's trunk pose after each step (a log of the CoM reads it)."""
        self._unstable: list[int] = []
        """Rows whose physics diverged in the step under way (appended by :meth:`_advance`)."""

    def _read(self, i: int) -> None:
        """Robot i's state after its last step: what the sensors see next tick (and the jerk cost's velocities)."""
        qpos, qvel, _ = self._views[i]
        self.qpos[i] = qpos
        self.qvel[i] = qvel
        self._record_jerk(i)

    def _record_jerk(self, i: int) -> None:
        sim = self.sims[i]
        if self.jerk is not None and sim.tick < sim.n_ticks:
            rec = self.jerk[self.ids[i]]
            if rec is not None:
                rec[sim.tick] = (sim.time, *sim.jerk_sample())

    def _advance(self, rows: range, tau: np.ndarray) -> None:
        """Step ``rows`` and read what their sensors and monitors see next. Through :attr:`scratch`, what a step leaves
        in the scratch is read before the next row's step (:meth:`ScratchPhysics.step`), and the joint state comes
        from the integration states, for all rows at once."""
        scratch, sims, views = self.scratch, self.sims, self._views
        push_now, balance = self.push_now, self.balance
        record = self._record_jerk if self.jerk is not None else None
        if scratch is not None and not self.per_robot_motors:
            push_now[rows.start:rows.stop] = 0.0

            def pushed(i: int) -> None:
                push_now[i] = sims[i].push_force_now

            recording = None if self.jerk is None else [self.jerk[e] is not None for e in self.ids.tolist()]
            self._unstable += scratch.step(rows, tau, balance, self.keep_pose, record, pushed, recording)
        else:
            for i in rows:
                sim = sims[i]
                if scratch is not None:
                    scratch.enter(i)
                if self.per_robot_motors:
                    sim.step(tau[i])
                else:
                    sim.advance(tau[i])
                push_now[i] = sim.push_force_now
                balance[i] = views[i][2]
                if scratch is None:
                    self.qpos[i], self.qvel[i] = views[i][0], views[i][1]
                if record is not None:
                    record(i)
                if scratch is not None:
                    scratch.leave(i, self.keep_pose)
                if sim.unstable is not None:
                    self._unstable.append(i)
        if scratch is not None:
            cut = slice(rows.start, rows.stop)
            self.qpos[cut], self.qvel[cut] = scratch.qpos(cut), scratch.qvel(cut)

    def com_x(self) -> list[float]:
        """Each row's whole-body CoM x of its last forward pass (what ``true_com_x`` logs)."""
        if self.scratch is not None:
            return self.scratch.pose[:, 0].tolist()
        trunk = self.sims[0].robot.trunk_body
        return [sim.data.subtree_com[trunk][0] for sim in self.sims]

    def truth(self) -> tuple:
        """(angle (B,), rate (B,), q (B, 6), qd (B, 6)): the ground truth the sensors sample."""
        if self.planar:
            angle, rate = self.qpos[:, self._rot], self.qvel[:, self._rot]
        else:
            imu = np.array([s.imu_truth() for s in self.sims])
            angle, rate = imu[:, 0], imu[:, 1]
        return angle, rate, self.qpos[:, self._jq], self.qvel[:, self._jd]

    def imu(self) -> tuple:
        """(angle (B,), rate (B,), q (B, 6), qd (B, 6)): what the sensors sample (:meth:`truth` with the
        mismatch's IMU offset, as :meth:`Simulator.imu_reading`)."""
        angle, rate, q, qd = self.truth()
        return (angle + self.imu_offsets if self._imu_offset else angle), rate, q, qd

    def step(self, tau: np.ndarray) -> None:
        """Apply (B, 6) torques for one control period, check balance, apply the stop rule."""
        tau = np.asarray(tau, dtype=float)
        if not self.per_robot_motors:
            tau = saturate_batch(tau, self.qvel[:, self._jd])
        n = len(self.sims)
        self._unstable = []
        if self.threads == 1:
            self._advance(range(n), tau)
        else:
            cuts = np.linspace(0, n, self.threads + 1).astype(int)
            futures = [_pool(self.threads).submit(self._advance, range(a, b), tau)
                       for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
            for f in futures:
                f.result()
        self.k += 1
        self.ticks += 1
        angle = self.truth()[0]
        readings = balance_readings(self.balance, angle)
        if self._unstable:  # a diverged robot's state is MuJoCo's reset, not a reading: it ends before it
            unstable = np.zeros(n, dtype=bool)
            unstable[self._unstable] = True
            self.stop_tick[unstable] = self.ticks[unstable]
            readings = tuple(np.where(unstable.reshape((-1,) + (1,) * (r.ndim - 1)), last, r)
                             for r, last in zip(readings, self._readings, strict=True))
        self._readings = tuple(r.copy() for r in readings)
        dt = self.sims[0].dt
        self.monitors.update(self.k * dt if self.aligned else self.ticks * dt, *readings)
        if self.stop_after_loss is not None and self._stop_cols:
            lost = ~np.isnan(self.monitors.first[:, self._stop_cols]).all(axis=1)
            newly = lost & (self.stop_tick == self.n_ticks)
            self.stop_tick[newly] = self.ticks[newly] + int(round(self.stop_after_loss / dt))

    def finished(self) -> np.ndarray:
        """Rows whose episode has ended."""
        return np.flatnonzero(self.ticks >= np.minimum(self.n_ticks, self.stop_tick))

    def summary(self, i: int, name: str, stats: dict, wall: float, guard: dict) -> dict:
        e, sim = int(self.ids[i]), self.sims[i]
        self.monitors.close(sim.time, i)
        s = episode_summary(name, sim, self.monitors.summary(i), stats, self.pushes[e], self.durations[e],
                            self.seeds[e], self.sensing, wall, fault_report((), guard, 0))
        if self.jerk is not None and self.jerk[e] is not None:
            j = self.jerk[e][:sim.tick]
            log = {"t": j[:, 0], "true_com_vx": j[:, 1], "true_com_vz": j[:, 2], "true_trunk_rate": j[:, 3]}
            s["jerk"] = jerk_costs(log, self.pushes[e][0].start if self.pushes[e] else 0.0)
        return s

    def park(self, rows: np.ndarray) -> list[int]:
        """Keep only ``rows`` (the leaders of a shared start); returns the others' episodes, whose simulators wait
        for :meth:`fork`."""
        kept = {int(r) for r in rows}
        self._parked = {int(e): s for i, (e, s) in enumerate(zip(self.ids, self.sims, strict=True)) if i not in kept}
        self.keep(rows)
        return list(self._parked)

    def fork(self, episodes: list[int], rows: list[int]) -> np.ndarray:
        """Parked ``episodes`` join the batch as copies of the running ``rows`` (one each): their simulators take the
        row's state, and every per-robot array (sensors with their generators, balance monitors, recorded jerk
        samples) its row. Returns the selection of old rows (the live ones, then ``rows``) that the controller and
        the guard apply with ``keep``, so that their states replicate in the same order."""
        sel = np.concatenate([np.arange(len(self.sims)), np.asarray(rows, dtype=int)]).astype(int)
        sims = [self._parked.pop(e) for e in episodes]
        for e, sim, j in zip(episodes, sims, rows, strict=True):
            sim.take_state(self.sims[j])  # with a scratch, its MjData copy is stale: scratch.add below gives the state
            if self.jerk is not None and self.jerk[e] is not None:  # the samples recorded so far (ticks 0 .. tick)
                lead, mine = self.jerk[int(self.ids[j])], self.jerk[e]
                if lead is None:  # :func:`_shared_start` makes a recording episode the leader when one is
                    raise ValueError("a shared start's leader must record the jerk samples its copies need")
                _copy_start(lead, mine, sim.tick)
        src = sel[len(self.sims):]
        # a leader that already lost (or diverged) has its stop tick set: its copies stop with it
        lost = np.array([self.sims[j].unstable is not None for j in src], dtype=bool)
        if self.stop_after_loss is not None and self._stop_cols:
            lost |= ~np.isnan(self.monitors.first[src][:, self._stop_cols]).all(axis=1)
        own = np.array([s.n_ticks for s in sims])
        self.stop_tick = np.concatenate([self.stop_tick, np.where(lost, self.stop_tick[src], own)])
        self.n_ticks = np.concatenate([self.n_ticks, own])
        self.ids = np.concatenate([self.ids, np.asarray(episodes, dtype=int)])
        self.ticks = self.ticks[sel]
        self.sims = self.sims + sims
        if self.scratch is not None:
            self.scratch.add(sims, [int(j) for j in src])
        self._views += [(s.data.qpos, s.data.qvel, s.data.sensordata[self._bal]) for s in sims]
        for name in ("qpos", "qvel", "balance", "push_now", "imu_offsets"):
            setattr(self, name, getattr(self, name)[sel])
        self.sensors.keep(sel)
        self.monitors.keep(sel)
        self._readings = tuple(r[sel] for r in self._readings)
        return sel

    def join(self, res: Lockstep, rows, sims: list[Simulator], seeds: list[int], record_jerk: list[bool]) -> list[int]:
        """New episodes join as copies of rows ``rows`` of ``res`` (their leaders, stopped at their shared start
        before any of the new pushes acts; ``res`` stays as it is): ``sims`` (one per new episode, on its leader's
        compiled robot, with its own pushes and length) take the leader's state, and every per-robot array (sensors
        with their generators, balance monitors, recorded jerk samples) its row. Returns the new episodes' ids. The
        controller and the guard join the same rows of their own leaders' (:mod:`bipedbc.rollout.stream`)."""
        rows = [int(j) for j in rows]
        if not rows:
            return []
        if res.stop_after_loss != self.stop_after_loss or res.stop_on != self.stop_on or res.sensing != self.sensing:
            raise ValueError("a snapshot joins a batch with the same stop rule and sensing only")
        first = len(self.pushes)
        ids = list(range(first, first + len(rows)))
        self.pushes = self.pushes + [list(s.pushes) for s in sims]
        self.durations = self.durations + [s.duration for s in sims]
        self.seeds = self.seeds + list(seeds)
        for j, sim in zip(rows, sims, strict=True):
            lead = res.sims[j]
            if not res.aligned or res.scratch is not None or res.stop_tick[j] != res.n_ticks[j] \
                    or lead.unstable is not None or sim.first_push_tick() < lead.tick:
                raise ValueError("a snapshot of a shared start is taken before any push acts and before its leader "
                                 "ends, at one tick, from simulators with their own data")
            sim.take_state(lead)
        if self.jerk is None and any(record_jerk):
            self.jerk = [None] * first
        if self.jerk is not None:
            for j, sim, want in zip(rows, sims, record_jerk, strict=True):
                rec = np.zeros((sim.n_ticks, 4)) if want else None
                if want:
                    lead = res.jerk[int(res.ids[j])] if res.jerk is not None else None
                    if lead is None:
                        raise ValueError("a snapshot's leader must record the jerk samples its copies need")
                    _copy_start(lead, rec, sim.tick)
                self.jerk.append(rec)
        src = np.asarray(rows, dtype=int)
        empty = not self.sims
        if empty:  # the first rows (or the first since all left): the snapshot's sensors and monitors, those rows
            self.sensors, self.monitors = copy.deepcopy(res.sensors), copy.deepcopy(res.monitors)
            self.sensors.keep(src)
            self.monitors.keep(src)
            self._readings = tuple(r[src] for r in res._readings)
        else:
            self.sensors.join(res.sensors, src)
            self.monitors.join(res.monitors, src)
            self._readings = tuple(np.concatenate([a, b[src]]) for a, b in zip(self._readings, res._readings,
                                                                                strict=True))
        own = np.array([s.n_ticks for s in sims])
        self.n_ticks = np.concatenate([self.n_ticks, own])
        self.stop_tick = np.concatenate([self.stop_tick, own])
        self.ids = np.concatenate([self.ids, np.asarray(ids, dtype=int)])
        self.ticks = np.concatenate([self.ticks, res.ticks[src]])
        self.aligned = self.aligned and bool(np.all(self.ticks == self.k))
        for name in ("qpos", "qvel", "balance", "push_now", "imu_offsets"):
            setattr(self, name, np.concatenate([getattr(self, name), getattr(res, name)[src]]))
        self.per_robot_motors = self.per_robot_motors or res.per_robot_motors
        self._imu_offset = bool(np.any(self.imu_offsets))
        self.sims = self.sims + sims
        if self.scratch is not None:
            self.scratch.add(sims)
        elif self.threads == 1 and len(self.sims) >= physics_scratch.MIN_BATCH and self._scratch_allowed:
            self.scratch = physics_scratch.ScratchPhysics(self.sims)
            self._views = []
            sims = self.sims
        self._views += [(s.data.qpos, s.data.qvel, s.data.sensordata[self._bal]) for s in sims]
        return ids

    def keep(self, idx: np.ndarray) -> None:
        if self.scratch is not None:
            self.scratch.keep(idx)
        self.sims = [self.sims[i] for i in idx]
        self._views = [self._views[i] for i in idx]
        for name in ("ids", "n_ticks", "stop_tick", "ticks", "qpos", "qvel", "balance", "push_now", "imu_offsets"):
            setattr(self, name, getattr(self, name)[idx])
        self.sensors.keep(idx)
        self.monitors.keep(idx)
        self._readings = tuple(r[idx] for r in self._readings)


def _copy_start(lead: np.ndarray, mine: np.ndarray, tick: int) -> None:
    """A copy's jerk samples of ticks 0 .. ``tick`` (its start), from its leader's."""
    n = min(tick + 1, len(lead), len(mine))
    mine[:n] = lead[:n]


def torques(run: Lockstep, guard: SafetyGuard, ctl, ctls: list | None) -> np.ndarray:
    """This tick's torques of every row: the sensors sampled, the guard on the readings, the batched controller
    (``ctl``) or one controller per row (``ctls``), the guard on the commands."""
    angle, rate, q, qd = run.imu()
    meas = guard.measurement(run.sensors.measure(angle, rate, q, qd))
    if ctl is not None:
        tau = ctl.step(meas)
    else:
        tau = np.array([c.step(m) for m, c in zip(meas.robots(), ctls, strict=True)])
    return guard.torques(tau)


class _Fork(NamedTuple):
    """A shared start under way: at ``tick`` the ``parked`` episodes join as copies of their ``leaders``."""

    tick: int
    parked: list[int]
    leaders: list[int]


def _shared_start(run: Lockstep, guard: SafetyGuard, ctl, keys: list) -> _Fork | None:
    """Park every episode whose key an earlier one has (:func:`run_batch`'s ``shared_start``): the batch, its guard
    and its controller keep only the leaders. None when nothing would be saved."""
    first: dict = {}
    if run.jerk is not None:  # an episode that records the jerk samples leads (its copies may need them)
        for e, k in enumerate(keys):
            if run.jerk[e] is not None:
                first.setdefault(k, e)
    leader_of = [first.setdefault(k, e) for e, k in enumerate(keys)]
    tick = min(min(s.first_push_tick() for s in run.sims), int(run.n_ticks.min()))
    if len(first) == len(keys) or tick < 1:
        return None
    rows = np.array(sorted(first.values()))
    parked = run.park(rows)
    guard.keep(rows)
    ctl.keep(rows)
    return _Fork(tick, parked, [leader_of[e] for e in parked])


def _join(run: Lockstep, guard: SafetyGuard, ctl, logs, fork: _Fork) -> None:
    """The parked episodes join as copies of their leaders (now, before any push acts)."""
    row_of = {int(e): i for i, e in enumerate(run.ids)}
    sel = run.fork(fork.parked, [row_of[e] for e in fork.leaders])
    guard.keep(sel)
    ctl.keep(sel)
    if logs is not None:
        for e, lead in zip(fork.parked, fork.leaders, strict=True):
            logs.copy_start(e, lead, run.k)


def _controllers(controller, seeds: list[int], model_dir, given: list | None = None):
    """(batched controller, None) when the episodes' controllers have a batched form together, else (None, one
    instance per episode)."""
    if given is not None:
        ctls = given
    elif isinstance(controller, str):
        ctls = [make_controller(controller, model_dir=model_dir, seed=s) for s in seeds]
    else:
        ctls = [controller() for _ in seeds]
    batched = ctls[0].batch_of(ctls)
    for c in [batched] if batched is not None else ctls:
        c.reset()
    return (batched, None) if batched is not None else (None, ctls)


def run_alone(controller, pushes, duration, seed, sensing, model_dir, stop_after_loss, stop_on, record_jerk,
           log, mismatch=None, faults=()) -> dict:
    """One episode of :func:`run_batch` through :func:`~bipedbc.rollout.episode.run_episode` (``controller``: a
    name or a built controller)."""
    ctl = controller
    record = record_jerk or bool(log)
    ep = run_episode(ctl, pushes, duration, seed=seed, sensing=sensing, record=record, stop_after_loss=stop_after_loss,
                     stop_on=stop_on, model_dir=model_dir, mismatch=mismatch, faults=faults)
    s = ep.summary
    if record_jerk:
        s["jerk"] = jerk_costs(ep.log, pushes[0].start if pushes else 0.0)
    if log:
        s["log"] = {c: ep.log[c] for c in log}
    return s


class _TickLog:
    """Writes each tick's named values (see :func:`run_batch`'s ``log``) into one (episodes, ticks, columns) array:
    the columns' sources are resolved once, and a tick costs a few array assignments, not one per column and
    episode."""

    def __init__(self, names: tuple[str, ...], n_ticks: list[int]):
        self.names = names
        self.data = np.zeros((len(n_ticks), max(n_ticks, default=0), len(names)))
        est = [(j, FEATURE_NAMES.index(n[4:])) for j, n in enumerate(names) if n.startswith("est_")]
        wrench = [(j, ("wrench_fx", "wrench_fz", "wrench_my").index(n)) for j, n in enumerate(names)
                  if n.startswith("wrench_")]
        self.t = names.index("t") if "t" in names else None
        self.push = names.index("push_fx") if "push_fx" in names else None
        self.com = names.index("true_com_x") if "true_com_x" in names else None
        runner = {"t", "push_fx", "true_com_x"}  # filled by the runner (push: after the step; CoM: from the simulators)
        self.signals = [(j, n) for j, n in enumerate(names)
                        if n not in runner and not n.startswith(("est_", "wrench_"))]
        # the columns taken from the estimate's features and from the wrench, and where each comes from
        self._est_cols, self._est_src = (np.array([c[k] for c in est], dtype=int) for k in (0, 1))
        self._w_cols, self._w_src = (np.array([c[k] for c in wrench], dtype=int) for k in (0, 1))

    def record(self, n: int, ctl, ctls, t: float) -> np.ndarray:
        """This tick's values of the ``n`` live episodes, before the step, as a (B, columns) block; the push and CoM
        columns are 0 for the runner to fill before :meth:`put`."""
        if ctl is not None:
            est, wrench = ctl.last_estimate.features, ctl.last_wrench
            signals = ctl.log_signals() if self.signals else {}
        else:
            est = np.stack([c.last_estimate.features for c in ctls])
            wrench = np.stack([c.last_wrench for c in ctls])
            per = [c.log_signals() for c in ctls] if self.signals else [{}]
            signals = {k: np.array([p[k] for p in per]) for k in per[0]}
        rows = np.zeros((n, len(self.names)))
        if self.t is not None:
            rows[:, self.t] = t
        if len(self._est_cols):
            rows[:, self._est_cols] = est[:, self._est_src]
        if len(self._w_cols):
            rows[:, self._w_cols] = wrench[:, self._w_src]
        for j, name in self.signals:
            rows[:, j] = signals[name]
        return rows

    def put(self, ids: np.ndarray, k: int, rows: np.ndarray) -> None:
        self.data[ids, k] = rows

    def copy_start(self, episode: int, lead: int, k: int) -> None:
        """A shared start's copy takes its leader's first ``k`` ticks."""
        self.data[episode, :k] = self.data[lead, :k]

    def columns(self, e: int, k: int) -> dict:
        return {c: self.data[e, :k, j].copy() for j, c in enumerate(self.names)}


def run_batch(controller, pushes: list[list], duration: float | list[float], seeds: list[int],
              sensing: str = "realistic", model_dir=None, batch: int = 64,
              stop_after_loss: float | None = STOP_AFTER_LOSS, stop_on: tuple[str, ...] = STOP_ON,
              record_jerk: bool | list[bool] = False, threads: int | None = None, log: tuple[str, ...] = (),
              mismatch: str | None = None, faults: str | tuple = (), shared_start: list | None = None) -> list[dict]:
    """Episode summaries for ``pushes[i]`` (a list of pushes per episode) with ``seeds[i]``, run
    ``batch`` at a time, the physics on ``threads`` threads (default: :func:`default_threads`).
    ``controller`` is a name, a zero-argument factory of one controller, or a list of controllers (one per
    episode); their ``batch_of`` form runs the batch. ``record_jerk`` (for all, or one flag per episode) adds
    ``summary["jerk"]`` (J_L, J_A from
    the first push's start). ``log`` names per-tick columns to keep, as in ``timeseries.csv`` (``t``,
    ``push_fx``, ``true_com_x``, ``est_<feature>``, ``wrench_fx|fz|my``, and the controller's ``log_signals``),
    returned in
    ``summary["log"]`` (name -> array). ``mismatch`` applies to every episode (a list: one robot per episode); with
    ``faults`` every episode runs
    alone (through :func:`~bipedbc.rollout.episode.run_episode`: a fault is one robot's event).

    ``shared_start`` (one hashable key per episode) says which episodes are the same until their pushes begin: the
    same controller and seed, so the same sensor draws and the same motion. Of each key only the first episode
    (its leader) is simulated until the first tick at which any push of the batch acts (or any episode would
    end); then the others start there as copies of their leader's state, simulator, sensors, monitors, guard and
    controller. Every episode computes what it computes alone, without simulating the common start again: an
    evaluation's episodes stand still for a second before their push."""
    durations = per_episode(duration, len(pushes))
    jerk = per_episode(record_jerk, len(pushes))
    robots = per_episode(mismatch, len(pushes))
    threads = default_threads() if threads is None else threads
    out: list[dict | None] = [None] * len(pushes)
    for lo in range(0, len(pushes), batch):
        idx = list(range(lo, min(lo + batch, len(pushes))))
        if len(idx) == 1 or faults:  # the one-robot path (floats; the same numbers, several times faster for one)
            for i in idx:
                one = controller[i] if isinstance(controller, list) else controller
                out[i] = run_alone(one() if callable(one) else one, pushes[i], durations[i], seeds[i], sensing,
                                model_dir, stop_after_loss, stop_on, jerk[i], log, robots[i], faults)
            continue
        t0 = time.perf_counter()
        given = [controller[i] for i in idx] if isinstance(controller, list) else None
        ctl, ctls = _controllers(controller, [seeds[i] for i in idx], model_dir, given)
        run = Lockstep([pushes[i] for i in idx], [durations[i] for i in idx], [seeds[i] for i in idx], sensing,
                       stop_after_loss, stop_on, [jerk[i] for i in idx], threads, [robots[i] for i in idx])
        guard = SafetyGuard(batch=len(idx))
        logs = _TickLog(log, [s.n_ticks for s in run.sims]) if log else None
        run.keep_pose = logs is not None and logs.com is not None
        # only the leaders run until the fork tick
        fork = _shared_start(run, guard, ctl, [shared_start[i] for i in idx]) if shared_start and ctl is not None \
            else None
        while len(run.sims):
            tau = torques(run, guard, ctl, ctls)
            k = run.k
            rows = logs.record(len(run.sims), ctl, ctls, k * run.sims[0].dt) if log else None
            if log and logs.com is not None:  # what the one-robot path records: the CoM of the state before this step
                rows[:, logs.com] = run.com_x()
            run.step(tau)
            if log:
                if logs.push is not None:
                    rows[:, logs.push] = run.push_now
                logs.put(run.ids, k, rows)
            ended = run.finished()
            if fork is not None and (run.k >= fork.tick or len(ended)):  # the copies join before a push (or an end)
                _join(run, guard, ctl, logs, fork)
                fork = None
                ended = run.finished()
            if len(ended):
                for i in ended:
                    stats = ctl.episode_stats(int(i)) if ctl is not None else ctls[i].episode_stats()
                    name = ctl.row_name(int(i)) if ctl is not None else ctls[i].name
                    e = int(run.ids[i])
                    s = run.summary(int(i), name, stats, 0.0, guard.stats(int(i)))
                    if log:
                        s["log"] = logs.columns(e, run.k)
                    out[idx[e]] = s
                keep = np.setdiff1d(np.arange(len(run.sims)), ended)
                run.keep(keep)
                guard.keep(keep)
                if ctl is not None:
                    ctl.keep(keep)
                else:
                    ctls = [ctls[i] for i in keep]
        wall = (time.perf_counter() - t0) / len(idx)
        for i in idx:
            s = out[i]
            s["wall_time_s"] = wall
            s["real_time_factor"] = s["simulated_s"] / wall if wall > 0 else None
    return out
