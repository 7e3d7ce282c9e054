"""The tick grid and the synchronisation of a node's inputs on it (no rclpy).

Time: tick k is stamped ``k * round(1e9 / rates.control)`` nanoseconds; the time a node
computes with is ``k * (1.0 / rates.control)`` (the batch loop's ``t = k * tc``), the tick
index being recovered from the stamp, so no float time is ever accumulated or rounded.
"""

from __future__ import annotations

import json
import time
from typing import Callable, Iterable

import numpy as np

from . import cdr

_unpack_stamp = cdr._STAMP.unpack_from  # builtin_interfaces/Time at offset 4


def period_ns(rate: float) -> int:
    """Return the nanoseconds per tick at `rate` [Hz]: tick k is stamped k times this.

    :param rate: the tick rate [Hz].
    :return: the period [ns].
    """
    return int(round(1e9 / rate))


def tick_of_ns(ns: int, per_ns: int) -> int | None:
    """Return the tick index of stamp `ns` [ns], None off the grid or before t = 0.

    :param ns: the stamp [ns].
    :param per_ns: nanoseconds per tick.
    :return: the tick index, or None.
    """
    k, rem = divmod(ns, per_ns)
    return k if rem == 0 and k >= 0 else None


def tick_of_bytes(data: bytes, per_ns: int) -> int | None:
    """Return the tick index of a serialized stamped message, None if off the grid.

    :param data: CDR bytes with a header stamp (or a Clock) at offset 4.
    :param per_ns: nanoseconds per tick.
    :return: the tick index, or None.
    :raises ValueError: if the bytes are not a little-endian CDR message with a stamp.
    """
    # (cdr.stamp_ns and tick_of_ns in one: the plant reads every command's stamp)
    if len(data) < 12 or data[0] != 0 or data[1] != 1:
        raise ValueError('not a little-endian CDR message')
    sec, nsec = _unpack_stamp(data, 4)
    k, rem = divmod(sec * 1_000_000_000 + nsec, per_ns)
    return k if rem == 0 and k >= 0 else None


# Tick synchronisation: compute tick k once the ROS clock reached t_k and every input
# stamped t_k is here. Never blocks: a callback only files its message and checks.

class TickSync:
    """Inputs by tick; ``compute(k, msgs)`` runs once per tick, in order, never blocking.

    Inputs are serialized messages (raw subscriptions); only the stamp is read here, the
    rest is decoded by ``compute`` for the one tick that is computed.

    A tick is ready when all named inputs stamped t_k have arrived and the node's clock
    (ROS time) has reached t_k. The node's timer calls :meth:`poll` at each firing; each
    input callback calls :meth:`put`. If a newer tick is complete, older incomplete ticks
    are dropped (real-time mode; in lockstep they never occur). A repeated first input
    for the last computed tick (the plant re-sends a tick it is still waiting on) calls
    ``resend(k)`` so the node re-publishes its outputs instead of computing twice.

    :param clock: the node's clock (ROS time).
    :param per_ns: nanoseconds per tick.
    :param inputs: the names of the inputs a tick needs.
    :param compute: called as ``compute(k, msgs)`` once per ready tick.
    :param resend: called as ``resend(k)`` for a repeated first input of tick k (None: none).
    :param record_timing: keep each tick's wall times (:func:`save_timing`).
    """

    def __init__(self, clock, per_ns: int, inputs: Iterable[str],
                 compute: Callable[[int, dict], None], resend: Callable[[int], None] | None,
                 record_timing: bool = False):
        self.clock = clock
        self.per_ns = per_ns
        self.inputs = tuple(inputs)
        self.compute = compute
        self.resend = resend
        self.buf: dict[int, dict] = {}
        self.done = -1
        self.dropped = 0
        self.off_grid = 0
        self.unreadable = 0
        self.timing: list[tuple[int, float, float]] | None = [] if record_timing else None
        # The clock's time in ns when the process sets it by direct call (composed: the
        # clock() of rclpy costs ~5 us and this is read at every input); None: ask the clock.
        self.clock_ns: int | None = None

    def put(self, name: str, data: bytes) -> None:
        """File one input; compute the tick it completes if the clock has reached it.

        A raw subscription's callback is ``functools.partial(sync.put, name)``.

        :param name: one of the inputs named at construction.
        :param data: the CDR bytes; one without a readable stamp is counted as malformed,
            one stamped off the tick grid as off grid.
        """
        # (cdr.stamp_ns and tick_of_ns, inline: this runs for every input of every tick)
        if len(data) < 12 or data[0] != 0 or data[1] != 1:  # no readable stamp: malformed
            self.unreadable += 1
            return
        sec, nsec = _unpack_stamp(data, 4)
        k, rem = divmod(sec * 1_000_000_000 + nsec, self.per_ns)
        if rem or k < 0:
            self.off_grid += 1
            return
        if k <= self.done:
            # The plant re-sent a tick already computed: answer once, on its first input
            # (every input of the tick comes again, and would each trigger an answer).
            if k == self.done and name == self.inputs[0] and self.resend is not None:
                self.resend(k)
            return
        d = self.buf.setdefault(k, {})
        d[name] = data
        if len(d) == len(self.inputs):  # (otherwise nothing can be ready; the timer polls too)
            self.poll()

    def counts(self, malformed: int) -> dict[str, int]:
        """Return the inputs that were not computed (the node's diagnostics report them).

        dropped: ticks overtaken by a newer complete one (real-time mode only); off_grid:
        messages whose stamp is not a tick of this rate; malformed: messages without a
        readable stamp, and the node's `malformed` ticks whose messages did not decode.

        :param malformed: the node's own count of ticks whose messages did not decode.
        :return: {'dropped', 'off_grid', 'malformed'} counts.
        """
        return {'dropped_ticks': self.dropped, 'off_grid': self.off_grid,
                'malformed': self.unreadable + malformed}

    def poll(self) -> None:
        """Compute the newest complete tick the clock has reached, if any.

        The /clock reader (or the node's timer) calls this, :meth:`put` too when an input
        completes a tick.
        """
        if not self.buf:
            return
        now_ns = self.clock_ns
        if now_ns is None:
            now_ns = self.clock.now().nanoseconds
        now_k = now_ns // self.per_ns
        n = len(self.inputs)
        best = -1
        for k, d in self.buf.items():
            if k <= now_k and len(d) == n and k > best:
                best = k
        if best < 0:
            return
        msgs = self.buf.pop(best)
        for k in [k for k in self.buf if k < best]:
            del self.buf[k]
            self.dropped += 1
        self.done = best
        t0 = time.monotonic()
        self.compute(best, msgs)
        if self.timing is not None:
            self.timing.append((best, t0, time.monotonic()))


def save_trace(path: str, rows: list[tuple], columns: tuple[tuple[str, int], ...],
               inputs: dict) -> None:
    """A node's trace to an .npz: ``k`` (int64) and one float64 array per column.

    :param rows: (k, value of each column) of every computed tick.
    :param columns: (name, width) of each column; width -1: as many as a row gives.
    :param inputs: what the node did not compute (TickSync.counts), stored as JSON.
    :param path: the .npz file written.
    """
    n = len(rows)
    arrays = {name: np.array([r[i] for r in rows], dtype=float).reshape(n, width)
              for i, (name, width) in enumerate(columns, 1)}
    np.savez(path, k=np.array([r[0] for r in rows], dtype=np.int64), **arrays,
             inputs=json.dumps(inputs))


def save_timing(path: str, rows: list[tuple], names: tuple[str, ...]) -> None:
    """Per-tick wall times (CLOCK_MONOTONIC, comparable across processes) to an .npz.

    :param path: the .npz file written.
    :param rows: one tuple of wall times [s] per tick.
    :param names: the name of each time in a row.
    """
    if not path:
        return
    a = np.array(rows, dtype=float).reshape(-1, len(names))
    np.savez(path, **{n: a[:, i] for i, n in enumerate(names)})
