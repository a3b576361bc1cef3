"""The arithmetic of one robot or of a batch of robots, written once.

The robot-side computations (kinematics, state estimate, FRC, the joint torque controller, equation 4)
are sums and products of a few dozen numbers. For one robot (the real-time tick) plain Python floats are
several times faster than NumPy; for B robots advanced in lockstep (the batched evaluation) the same
expressions on (B,) arrays cost about as much as for one. So each computation is written once over
"columns" - a float each, or a (B,) array each - with the few operations that differ taken from one of
the two namespaces below. IEEE arithmetic is the same either way (and ``math.cos`` and ``np.cos`` agree
bit for bit on this platform, a test checks), so a robot of a batch computes what it computes alone.
"""

from __future__ import annotations

import copy
import math

import numpy as np


class ScalarOps:
    """One robot: floats."""
    batched = False
    cos = staticmethod(math.cos)
    sin = staticmethod(math.sin)
    maximum = staticmethod(max)
    minimum = staticmethod(min)

    @staticmethod
    def logical_not(x):
        return not x

    @staticmethod
    def clip(x, lo, hi):
        return min(max(x, lo), hi)

    @staticmethod
    def pack(columns) -> np.ndarray:
        """Columns -> one (n,) array."""
        return np.array(columns)

    @staticmethod
    def columns(a: np.ndarray) -> list:
        """One (n,) array -> its n floats."""
        return a.tolist()


class ArrayOps:
    """B robots: (B,) arrays."""
    batched = True
    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)
    maximum = staticmethod(np.maximum)
    minimum = staticmethod(np.minimum)
    logical_not = staticmethod(np.logical_not)

    @staticmethod
    def clip(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)

    @staticmethod
    def pack(columns) -> np.ndarray:
        """Columns -> one (B, n) array."""
        return np.stack(columns, axis=-1)

    @staticmethod
    def columns(a: np.ndarray) -> list:
        """One (B, n) array -> its n columns, each (B,)."""
        return list(a.T)


SCALAR = ScalarOps()
ARRAY = ArrayOps()


def ops_for(batch: int | None):
    """SCALAR for one robot (``batch`` None), ARRAY for a batch."""
    return SCALAR if batch is None else ARRAY


def rows_of(items: list, idx) -> list:
    """``items[i]`` for i in ``idx`` (a per-robot list: generators, event lists). A robot that appears again (a
    batch replicated from its leaders' shared start, :func:`bipedbc.rollout.batch.run_batch`) gets a deep copy of
    its own, so that the copies draw and record independently from there on."""
    out, seen = [], set()
    for i in idx:
        i = int(i)
        out.append(copy.deepcopy(items[i]) if i in seen else items[i])
        seen.add(i)
    return out


def take(obj, idx, names: tuple[str, ...]) -> None:
    """Keep rows ``idx`` of the per-robot arrays ``names`` of ``obj`` (the robots of a batch still running; a row
    repeated in ``idx`` is copied). A value that is still a scalar (a state no tick has set yet) is the same for
    every robot and stays."""
    for n in names:
        v = getattr(obj, n)
        if v is not None and np.ndim(v):
            setattr(obj, n, v[idx])


def join(obj, other, idx, names: tuple[str, ...]) -> None:
    """Append copies of rows ``idx`` of ``other``'s per-robot arrays ``names`` to ``obj``'s (episodes that join a
    running batch from a snapshot of their shared start, :mod:`bipedbc.rollout.stream`; ``other`` is a batch of the
    same kind, left as it is). A value that is still a scalar on one side (a state no tick has set yet) is that
    value for each of its rows; a value None on both sides stays None."""
    idx = np.asarray(idx, dtype=int)
    for n in names:
        a, b = getattr(obj, n), getattr(other, n)
        if a is None and b is None:
            continue
        if a is None or b is None:
            raise ValueError(f"cannot join batches where {type(obj).__name__}.{n} is set in one only")
        if not np.ndim(a) and not np.ndim(b) and a == b:
            continue
        b = np.asarray(b)[idx] if np.ndim(b) else np.full(len(idx), b)
        if not np.ndim(a):
            raise ValueError(f"cannot join batches where {type(obj).__name__}.{n} has not started")
        setattr(obj, n, np.concatenate([a, b.astype(np.asarray(a).dtype, copy=False)]))


def joined(items: list, other: list, idx) -> list:
    """``items`` with deep copies of ``other[i]`` for i in ``idx`` appended (per-robot lists: generators, event
    lists; :func:`join`)."""
    return list(items) + [copy.deepcopy(other[int(i)]) for i in idx]


class SlotBlocks:
    """Large per-robot blocks of a batch (a chunk of pre-drawn noise: 65-260 kB a robot) kept by slot. Robot ``i``'s
    block is ``blocks[k][slot[i]]``. When robots leave the batch (:meth:`keep`) the others' blocks stay where they
    are and only ``slot`` changes; a block is copied only when a robot joins (:meth:`join`) or is kept twice. A
    stream keeps and joins rows on most ticks, and copying every robot's block each time cost milliseconds."""

    def __init__(self, blocks: list[np.ndarray]):
        self.blocks = list(blocks)
        self.slot = np.arange(len(self.blocks[0]))

    def keep(self, idx) -> None:
        """Keep robots ``idx``; one that appears again gets a slot of its own with a copy of its block."""
        new = self.slot[np.asarray(idx, dtype=int)]
        _, first = np.unique(new, return_index=True)
        again = np.setdiff1d(np.arange(len(new)), first)
        self.slot = new
        if len(again):
            dst = self._free(len(again))
            for b in self.blocks:
                b[dst] = b[new[again]]
            self.slot[again] = dst

    def join(self, other: SlotBlocks, idx) -> None:
        """Append copies of robots ``idx`` of ``other``'s blocks."""
        src = other.slot[np.asarray(idx, dtype=int)]
        dst = self._free(len(src))
        for b, o in zip(self.blocks, other.blocks, strict=True):
            b[dst] = o[src]
        self.slot = np.concatenate([self.slot, dst])

    def _free(self, k: int) -> np.ndarray:
        """``k`` slots no robot uses, the blocks grown if there are fewer."""
        cap = len(self.blocks[0])
        free = np.setdiff1d(np.arange(cap), self.slot)
        if len(free) < k:
            grow = max(cap, k - len(free))
            self.blocks = [np.concatenate([b, np.zeros((grow, *b.shape[1:]), b.dtype)]) for b in self.blocks]
            free = np.concatenate([free, np.arange(cap, cap + grow)])
        return free[:k]
