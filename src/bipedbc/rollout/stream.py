"""Continuous batching: episodes join a running lockstep batch as soon as they are asked for, and leave it when they
end.

Why: a threshold search is sequential (its next amplitude waits for its last outcome). Run in rounds, with every
search's next episode in one batch, a round lasts as long as its longest episode (a ramp-and-hold runs twice as long
as a pulse, and a survived push longer than a lost one), and its last ticks step a handful of robots at the batch's
whole fixed cost per tick; then the next round starts by simulating its standing start again. In a stream each
search's next episode joins at the next tick, so the batch holds about as many robots as there are searches under
way, and nothing is simulated twice.

How an episode starts: not from the beginning. Episodes with the same key (the same controller, evaluation seed and
robot) are the same until their first push acts; that start is run once, by a leader with no push, to the tick
before the first push of the key's first episode, and kept as a snapshot (:class:`_Snapshot`). A new episode joins
as a copy of its leader's row: its simulator takes the leader's MuJoCo state, and its sensors (with their random
generators), balance monitors, safety guard and controller take copies of the leader's rows
(:meth:`~bipedbc.rollout.batch.Lockstep.join` and the ``join`` of each of them; a row's ring buffers are laid out on
the batch's own ring position). So every episode computes what it computes alone, number for number
(``tests/test_stream.py``). An episode whose push acts before every snapshot of its key gets an earlier snapshot of
its own. One that no snapshot can serve (its push acts from the first tick, or its leader fell while standing) runs
alone through :func:`~bipedbc.rollout.episode.run_episode`.
"""

from __future__ import annotations

import copy
import time
from collections import deque
from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass

import numpy as np

from bipedbc.control.safety import SafetyGuard
from bipedbc.rollout.batch import Lockstep, default_threads, run_alone, torques
from bipedbc.sim.simulator import Simulator


@dataclass
class _Episode:
    tag: Hashable
    make: Callable
    """A zero-argument factory of the episode's controller (called only for a key's leader)."""
    key: Hashable
    pushes: list
    duration: float
    seed: int
    jerk: bool
    log: bool
    mismatch: str | None


@dataclass
class _Snapshot:
    """Leaders of some keys at ``tick``, the tick before the first push of their first episodes (one row each).
    ``dead``: keys whose leader ended before it (fell or diverged while standing)."""

    run: Lockstep
    guard: SafetyGuard
    ctl: object
    tick: int
    row_of: dict
    log: dict
    dead: set


def streamable(controller) -> bool:
    """Whether episodes of ``controller`` (one built controller) can stream: it has a batched form whose batches
    take rows of others (:meth:`~bipedbc.control.base.BalanceController.join`)."""
    batched = controller.batch_of([controller])
    return batched is not None and batched.can_join


def _clone(obj, rows: list[int]):
    """A batch of rows ``rows`` of ``obj`` (a controller or a guard), ``obj`` left as it is."""
    out = copy.deepcopy(obj)
    out.keep(np.asarray(rows, dtype=int))
    return out


class Stream:
    """Episodes submitted at any time (:meth:`submit`), advanced in one lockstep batch of at most ``batch`` robots;
    :meth:`results` yields each one's summary as it ends (the caller may submit more between two results). Every
    episode of a stream runs with the same sensing and stop rule."""

    def __init__(self, sensing: str, batch: int, stop_after_loss: float | None, stop_on: tuple[str, ...],
                 threads: int | None = None):
        self.sensing, self.batch = sensing, max(1, int(batch))
        self.stop_after_loss, self.stop_on = stop_after_loss, stop_on
        self.threads = default_threads() if threads is None else threads
        self.queue: deque[_Episode] = deque()
        self.snapshots: dict[Hashable, list[_Snapshot]] = {}  # key -> the snapshots holding a leader of it
        self._robots: dict = {}  # key -> its compiled robot (its episodes' and its leaders')
        self.run = Lockstep([], [], [], sensing, stop_after_loss, stop_on, [], self.threads, [])
        self.ctl = self.guard = None
        self.episodes: dict[int, _Episode] = {}  # the batch's episode id -> episode
        self.logs: dict[int, np.ndarray] = {}  # an episode that logs: (ticks, 2) of t, true_com_x
        self._ready: deque = deque()
        self._t0 = time.perf_counter()
        self.finished = 0
        self.ran_alone = 0
        """Episodes that no snapshot could serve (each simulated its standing start itself)."""

    def submit(self, tag: Hashable, make: Callable, key: Hashable, pushes: list, duration: float, seed: int,
               jerk: bool = False, log: bool = False, mismatch: str | None = None) -> None:
        """Queue one episode. ``key``: episodes with one key are the same until a push acts (the same controller,
        seed and robot). ``jerk`` adds ``summary["jerk"]``, ``log`` ``summary["log"]`` with ``t`` and
        ``true_com_x``, as :func:`~bipedbc.rollout.batch.run_batch` does."""
        self.queue.append(_Episode(tag, make, key, list(pushes), duration, seed, jerk, log, mismatch))

    def results(self) -> Iterator[tuple[Hashable, dict]]:
        """(tag, summary) of each episode as it ends, until none is queued or running."""
        while self.queue or len(self.run.sims):
            self._admit()
            while self._ready:
                yield self._ready.popleft()
            if len(self.run.sims):
                self._tick()
            while self._ready:
                yield self._ready.popleft()

    def _admit(self) -> None:
        room = self.batch - len(self.run.sims)
        if not self.queue or room <= 0:
            return
        new = [self.queue.popleft() for _ in range(min(room, len(self.queue)))]
        sims = [self._simulator(ep) for ep in new]
        self._snapshot([(ep, sim) for ep, sim in zip(new, sims, strict=True) if self._serving(ep, sim) is None])
        joining: dict[int, tuple[_Snapshot, list[tuple[_Episode, Simulator]]]] = {}
        for ep, sim in zip(new, sims, strict=True):
            snap = self._serving(ep, sim)
            if snap is None or ep.key in snap.dead:
                self._ready.append((ep.tag, self._alone(ep)))
                continue
            joining.setdefault(id(snap), (snap, []))[1].append((ep, sim))
        for snap, pairs in joining.values():
            self._join(snap, pairs)

    def _simulator(self, ep: _Episode) -> Simulator:
        """The episode's simulator, on its key's compiled robot (compiled by the key's first episode): a joining row
        takes its state from its leader's simulator, which must be of the same model."""
        sim = Simulator(ep.pushes, ep.duration, self._robots.get(ep.key), ep.mismatch)
        self._robots.setdefault(ep.key, sim.robot)
        return sim

    def _serving(self, ep: _Episode, sim: Simulator) -> _Snapshot | None:
        """The latest snapshot of the episode's key taken before its first push acts (None: none is)."""
        fits = [s for s in self.snapshots.get(ep.key, ()) if s.tick <= sim.first_push_tick() and s.tick < sim.n_ticks]
        return max(fits, key=lambda s: s.tick, default=None)

    def _alone(self, ep: _Episode) -> dict:
        s = run_alone(ep.make(), ep.pushes, ep.duration, ep.seed, self.sensing, None, self.stop_after_loss,
                      self.stop_on, ep.jerk, ("t", "true_com_x") if ep.log else (), ep.mismatch)
        self.finished += 1
        self.ran_alone += 1
        return s

    def _snapshot(self, pairs: list[tuple[_Episode, Simulator]]) -> None:
        """Run a leader (with no push) for each key of ``pairs`` to the tick before the earliest first push of the
        key's episodes among them, in batches of one such tick each. A key keeps every snapshot taken of it: an
        episode admitted later whose push acts earlier (an irregular push's first lobe comes 0-0.12 s after its
        start) gets an earlier one instead of running alone."""
        firsts: dict = {}
        for ep, sim in pairs:
            tick = min(sim.first_push_tick(), sim.n_ticks - 1)
            if ep.key not in firsts or tick < firsts[ep.key][1]:
                firsts[ep.key] = (ep, tick)
        by_tick: dict[int, list[_Episode]] = {}
        for ep, tick in firsts.values():
            by_tick.setdefault(tick, []).append(ep)
        for tick, leaders in by_tick.items():
            if tick < 1:  # a push from the first tick: nothing to share (its episodes run alone)
                continue
            ctls = [ep.make() for ep in leaders]
            ctl = ctls[0].batch_of(ctls)
            if ctl is None or not ctl.can_join:
                raise ValueError(f"{ctls[0].name} has no batched form that takes rows of others: it cannot stream")
            ctl.reset()
            run = Lockstep([[] for _ in leaders], [ep.duration for ep in leaders], [ep.seed for ep in leaders],
                           self.sensing, self.stop_after_loss, self.stop_on, [True] * len(leaders), 1,
                           [ep.mismatch for ep in leaders], scratch=False,
                           robots=[self._robots[ep.key] for ep in leaders])
            guard = SafetyGuard(batch=len(leaders))
            log = np.zeros((len(leaders), tick, 2))
            dt = run.sims[0].dt
            dead = set()
            for k in range(tick):
                tau = torques(run, guard, ctl, None)
                log[:, k, 0], log[:, k, 1] = k * dt, run.com_x()
                run.step(tau)
                for i in run.finished():
                    dead.add(leaders[i].key)
            snap = _Snapshot(run, guard, ctl, tick, {ep.key: i for i, ep in enumerate(leaders)},
                             {ep.key: log[i] for i, ep in enumerate(leaders)}, dead)
            for ep in leaders:
                self.snapshots.setdefault(ep.key, []).append(snap)

    def _join(self, snap: _Snapshot, pairs: list[tuple[_Episode, Simulator]]) -> None:
        eps = [ep for ep, _ in pairs]
        rows = [snap.row_of[ep.key] for ep in eps]
        if not len(self.run.sims):
            self.ctl, self.guard = _clone(snap.ctl, rows), _clone(snap.guard, rows)
        else:
            self.ctl.join(snap.ctl, np.asarray(rows))
            self.guard.join(snap.guard, np.asarray(rows))
        ids = self.run.join(snap.run, rows, [sim for _, sim in pairs], [ep.seed for ep in eps],
                            [ep.jerk for ep in eps])
        for e, (ep, sim) in zip(ids, pairs, strict=True):
            self.episodes[e] = ep
            if ep.log:
                rec = np.zeros((sim.n_ticks, 2))
                rec[:snap.tick] = snap.log[ep.key]
                self.logs[e] = rec
        self.run.keep_pose = bool(self.logs)

    def _tick(self) -> None:
        run = self.run
        tau = torques(run, self.guard, self.ctl, None)
        if self.logs:  # what the one-robot path logs: the time and CoM of the state before this step
            com = run.com_x()
            dt = run.sims[0].dt
            for i, e in enumerate(run.ids.tolist()):
                rec = self.logs.get(e)
                if rec is not None:
                    k = int(run.ticks[i])
                    rec[k] = k * dt, com[i]
        run.step(tau)
        ended = run.finished()
        if not len(ended):
            return
        wall = time.perf_counter() - self._t0
        for i in ended:
            i = int(i)
            e = int(run.ids[i])
            ep = self.episodes.pop(e)
            s = run.summary(i, self.ctl.row_name(i), self.ctl.episode_stats(i), 0.0, self.guard.stats(i))
            rec = self.logs.pop(e, None)
            if rec is not None:
                k = int(run.ticks[i])
                s["log"] = {"t": rec[:k, 0].copy(), "true_com_x": rec[:k, 1].copy()}
            self.finished += 1
            s["wall_time_s"] = wall / self.finished
            s["real_time_factor"] = s["simulated_s"] / s["wall_time_s"] if s["wall_time_s"] > 0 else None
            self._ready.append((ep.tag, s))
        keep = np.setdiff1d(np.arange(len(run.sims)), ended)
        run.keep(keep)
        self.guard.keep(keep)
        self.ctl.keep(keep)
        self.run.keep_pose = bool(self.logs)
