"""The tick loop: one copy, for the real-time run, its rehearsal, lockstep and the benchmark.

:func:`run_ticks` steps a :class:`~emulator.runtime.node.TickedNode` through the tick contract
of docs/design.md — wait for t_k, publish y_k, take the command answering y_(k-1), integrate,
record — on a clock that is either the wall clock (:class:`~emulator.runtime.realtime.Pacer`:
absolute deadlines, missed periods skipped and counted) or :class:`VirtualClock` (lockstep: tick k
starts at k·Ts, takes no time, is never late). What happens between two ticks in the same process
(lockstep's controller answering y_k, a rehearsal's scratch peer) is the ``after`` hook.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from emulator.runtime.node import TickedNode
from emulator.runtime.realtime import Pacer, monotonic_ns


class TickClock(Protocol):
    """When each tick starts (ns on its own time base)."""

    t0_ns: int
    period_ns: int
    early_receive: bool  # True: the node may take frames while the clock waits for a tick

    def start_tick(self, k: int, early: Callable[[int], bool] | None) -> tuple[int, int, int]:
        """Wait for tick k; (start, lateness, periods skipped now) [ns]."""

    def deadline(self, k: int) -> int:
        """Start time of tick k on the current schedule [ns]."""

    def now(self) -> int:
        """The time now [ns]."""


class VirtualClock:
    """Lockstep's clock: tick k starts at k·period, at once; its work takes no time."""

    early_receive = False

    def __init__(self, period_ns: int) -> None:
        self.t0_ns = 0
        self.period_ns = period_ns
        self._now = 0

    def start_tick(self, k: int, early: Callable[[int], bool] | None = None) -> tuple[int, int, int]:
        self._now = k * self.period_ns
        return self._now, 0, 0

    def deadline(self, k: int) -> int:
        return k * self.period_ns

    def now(self) -> int:
        return self._now


def run_ticks(
    node: TickedNode,
    clock: TickClock,
    n_ticks: int,
    *,
    after: Callable[[int], None] | None = None,
    stop: Callable[[], bool] | None = None,
    until_ns: int | None = None,
) -> int:
    """Step ``node`` through ticks 0…n_ticks−1; returns the ticks done.

    Ends early when the node's stop was requested (RunControl Stop), when ``stop()`` says so (a
    signal), or before a tick that would end after ``until_ns`` (a rehearsal's end). ``after(k)``
    runs once tick k is recorded.
    """
    Ts = node.Ts
    t0 = clock.t0_ns
    period = clock.period_ns
    early = node.receive_early if clock.early_receive else None
    publish, take, advance, record = node.publish, node.take_command, node.advance, node.record
    for k in range(n_ticks):
        if node.stop_requested or (stop is not None and stop()):
            return k
        if until_ns is not None and clock.deadline(k) + period >= until_ns:
            return k
        start, late, skip = clock.start_tick(k, early if k else None)
        if skip:
            node.missed_periods += skip
        t_rel = (start - t0) * 1e-9
        publish(k, t_rel)
        take(k, t_rel)
        advance(k)
        end = clock.now()
        if end > clock.deadline(k) + period:
            node.overruns += 1
        record(k, k * Ts, late * 1e-3, (end - start) * 1e-3, (start - t0) * 1e-3)
        if after is not None:
            after(k)
    return n_ticks


class PacedClock:
    """The wall clock of a real-time node: a :class:`~emulator.runtime.realtime.Pacer` from T0."""

    early_receive = True

    def __init__(self, t0_ns: int, period_ns: int, spin_ns: int) -> None:
        self.t0_ns = t0_ns
        self.period_ns = period_ns
        self.pacer = Pacer(t0_ns, period_ns, spin_ns)
        self.start_tick = self.pacer.start_tick
        self.deadline = self.pacer.deadline
        self.now = monotonic_ns
