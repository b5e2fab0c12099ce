"""The frame loop of a node driven by what it receives (the controller, the scripted source).

The node knows only T0 (the shared start time) and its own period: the plant's samples come at
period boundaries T0 + n·Ts. So it sleeps until just before the next boundary whose sample it
has not answered, then polls its socket: the frame is picked up within µs of its arrival without
a cross-CPU wake-up (~70 µs on this VM). A sample that arrived in the second half of its period
was late, so the next one may be close behind: then it polls at once. After two periods without
any frame (the plant skipped periods, stalled or stopped) it falls back to a blocking receive
with the feedback timeout, where the node goes safe and keeps its heartbeat.

A rehearsal runs the same loop on a scratch bus: ``feed(n)`` (its scratch peer) sends the sample
of period n at its boundary, and the loop ends before a period that would end after ``until_ns``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from emulator.runtime.node import ServedNode
from emulator.runtime.realtime import monotonic_ns

POLL_GUARD_NS = 8_000  # wake this long before a sample is due, then poll for it (it arrives ~13 µs after)
SILENT_PERIODS = 2  # no frame for this many periods: stop polling, block on the socket


def serve(
    node: ServedNode,
    t0_ns: int,
    *,
    feedback_timeout_s: float,
    host_lost_s: float = 0.5,
    stop: Callable[[], bool] | None = None,
    until_ns: int | None = None,
    feed: Callable[[int], None] | None = None,
) -> str:
    """Receive and answer until stopped; returns why it ended.

    "stopped": the host's RunControl Stop; "interrupted": ``stop()`` (a signal); "host lost": no
    frame for ``host_lost_s`` and the parent process (the host) is gone; "rehearsed": ``until_ns``.
    """
    recv = node.bus.recv
    on_frame = node.on_frame
    mono = monotonic_ns
    sleep = time.sleep
    period = int(round(node.Ts * 1e9))
    half = period // 2
    status_ns = int(node.status_frame.period_s * 1e9)
    ppid = os.getppid()
    served = -1  # the period whose sample was answered last
    fed = -1
    last_rx = last_status = mono()

    def period_of(t_ns: int) -> int:
        """The period a sample received at t_ns answers: a late one (second half) the one before."""
        since = t_ns - t0_ns
        return since // period - (1 if since % period >= half else 0)

    def ended() -> str | None:
        if node.stop_requested:
            return "stopped"
        if stop is not None and stop():
            return "interrupted"
        return None

    while True:
        msg = recv(0.0)
        now = mono()
        if msg is not None:
            if on_frame(msg, now):
                served = period_of(now)
            last_rx = now
            if (why := ended()) is not None:
                return why
            continue
        nxt = max(served + 1, (now + POLL_GUARD_NS - t0_ns) // period)
        due = t0_ns + nxt * period
        if until_ns is not None and due + period >= until_ns:
            return "rehearsed"
        if due - now > POLL_GUARD_NS:
            sleep((due - now - POLL_GUARD_NS) * 1e-9)
        elif feed is not None and fed < nxt:
            if now >= due:
                feed(nxt)
                fed = nxt
        elif now - last_rx >= SILENT_PERIODS * period:
            msg = recv(feedback_timeout_s)
            now = mono()
            if msg is not None:
                if on_frame(msg, now):
                    served = period_of(now)
                last_rx = now
            else:
                node.on_silence()
                if now - last_status > status_ns:
                    node.send_status()
                    last_status = now
                if now - last_rx > host_lost_s * 1e9 and os.getppid() != ppid:
                    return "host lost"
        if (why := ended()) is not None:
            return why
