"""The frame loop of a node driven by what it receives (the controller, the scripted source).

The node keeps its own period clock: it knows T0 (the shared start time) and Ts, and the plant
publishes each sample at the start of a period. After answering a sample the node sleeps until
just before the next period boundary and then polls its socket, so it picks the next frame up
within µs of its arrival without a cross-CPU wake-up (~70 µs on this VM). It sleeps only when
the sample it answered was on time — seen arriving (an empty poll less than ``PROMPT_NS``
before) in the first half of a period; after a sample found already queued, or late in its
period, the next one may be close behind, so it polls at once. A plant that skips a period costs
one period of polling; after ``SILENT_PERIODS`` without any frame the node blocks on its socket
with the feedback timeout, where it goes safe and keeps its heartbeat.

A rehearsal runs the same loop on a scratch bus: at each period boundary ``feed(k)`` (its scratch
peer) sends sample k, as the plant would, skipping the periods the loop missed; the loop ends
before a period that would end after ``until_ns``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from emulator.runtime.node import ServedNode, period_ns
from emulator.runtime.realtime import monotonic_ns

POLL_GUARD_NS = 8_000  # wake this long before a sample is due, then poll for it (it arrives ~13 µs after)
PROMPT_NS = 20_000  # a frame fetched this soon after an empty poll arrived then: its arrival time is known
SILENT_PERIODS = 3  # no frame for this long: stop polling, block on the socket


def serve(
    node: ServedNode,
    t0_ns: int,
    *,
    feedback_timeout_s: float,
    host_lost_s: float = 0.5,
    stop: Callable[[], bool] | None = None,
    until_ns: int | None = None,
    feed: Callable[[int], None] | None = None,
    guard_ns: int = POLL_GUARD_NS,
) -> str:
    """Receive and answer until stopped; returns why it ended.

    "stopped": the host's RunControl Stop; "interrupted": ``stop()`` (a signal); "host lost": no
    frame for ``host_lost_s`` and the parent process (the host) is gone; "rehearsed": ``until_ns``.
    ``guard_ns``: wake this long before a sample is due and poll; a whole period or more: poll
    all the time (the node never sleeps while samples come).
    """
    recv = node.bus.recv
    on_frame = node.on_frame
    mono = monotonic_ns
    sleep = time.sleep
    period = period_ns(node)
    half = period // 2
    silent = SILENT_PERIODS * period
    status_ns = int(node.status_frame.period_s * 1e9)
    ppid = os.getppid()
    served = -1  # the period whose sample was answered last
    fed = -1
    last_rx = last_status = last_empty = mono()

    def answered(t_ns: int) -> None:
        """Sample answered, fetched at t_ns: its period, if it was on time; else the one before."""
        nonlocal served
        since = t_ns - t0_ns
        on_time = t_ns - last_empty < PROMPT_NS and since % period < half
        served = since // period - (0 if on_time else 1)

    def ended() -> str | None:
        if node.stop_requested:
            return "stopped"
        if stop is not None and stop():
            return "interrupted"
        return None

    while True:
        msg = recv(0.0)
        now = mono()
        if msg is None:
            last_empty = now
        else:
            if on_frame(msg, now):
                answered(now)
            last_rx = now
            if (why := ended()) is not None:
                return why
            continue
        nxt = max(served + 1, (now + guard_ns - t0_ns) // period)
        due = t0_ns + nxt * period
        if until_ns is not None and due + period >= until_ns:
            return "rehearsed"
        if due - now > guard_ns:
            sleep((due - now - guard_ns) * 1e-9)
        elif feed is not None:
            if now >= due and fed < nxt:  # the scratch plant publishes sample k at this boundary
                fed = nxt
                feed(node.last_k + 1)
        elif now - last_rx >= silent:
            msg = recv(feedback_timeout_s)
            now = mono()
            if msg is not None:  # woken by it: when it arrived is not known to the µs
                on_frame(msg, now)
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
