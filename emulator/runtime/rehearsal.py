"""Rehearse a node's per-sample code before T0 on a scratch copy, so that sample 0 starts warm.

Unrehearsed, the first tick of a real-time run takes 250–450 µs here, against ~22 µs in steady
state: its code runs for the first time (CPython specializes bytecode per code object over its
first executions, python-can and the codecs set things up on first use) after ~50 ms of waiting
with cold caches, and its lateness cascades into overruns; the controller's first answers are
late the same way (docs/performance.md). So in the ~50 ms between the host's Start and T0, :class:`Rehearsal` runs a scratch copy of the
node — built by the node's own builder, with its own state, ring and bus — through the very loop
the run will use (:func:`~emulator.runtime.ticks.run_ticks` or :func:`~emulator.runtime.serve.serve`)
at the run's period, against a scratch peer that answers as the real counterpart would
(``node.rehearsal_peer_frames``). Nothing of the run is touched: not its state, bus, ring or
counters. The scratch bus is a private ``unixcan`` channel when the run is on unixcan (so that its
send and receive code is warm too), else ``virtual`` (never the run's own kind of bus: on
socketcan the scratch frames would be on vcan0).
"""

from __future__ import annotations

import os
import secrets
import sys
from collections.abc import Callable
from typing import Any, Self

import can

from canbus.bus import realtime_options, refresh_peers
from emulator.runtime.node import Node, period_ns
from emulator.runtime.realtime import monotonic_ns
from emulator.runtime.serve import serve
from emulator.runtime.ticks import PacedClock, run_ticks

RING_ROWS = 256  # the scratch ring overwrites its oldest rows: a rehearsal is ~450 ticks
GUARD_NS = 300_000  # [ns] a rehearsal ends this long (3 periods at 10 kHz) before T0


def scratch_interface(bus: can.BusABC) -> str:
    """The scratch bus's interface for a run on ``bus``: unixcan on unixcan, else virtual."""
    from canbus.unixcan import UnixCanBus

    return "unixcan" if isinstance(bus, UnixCanBus) else "virtual"


class Rehearsal:
    """A scratch node on a private bus with a scratch peer end, and its ring (``with`` closes them)."""

    def __init__(self, build: Callable[[can.BusABC], Node], interface: str) -> None:
        """``build(bus)``: a scratch node of the run's kind on its end of the scratch bus (no ring,
        no fault injection: the scratch ring, made to the node's ``columns``, is handed to it)."""
        from telemetry.ring import TelemetryRing

        if interface not in ("virtual", "unixcan"):
            raise ValueError(f"rehearsal: interface must be virtual or unixcan, got {interface!r}")
        # named as the run's segments are (pmsmhil-<pid>-…), so the doctor finds it if this node is killed
        tag = f"pmsmhil-{os.getpid()}-rehearsal-{secrets.token_hex(3)}"
        self.bus: can.BusABC | None = None
        self.peer: can.BusABC | None = None
        self.ring: Any = None
        try:
            rt = realtime_options(interface)  # as the node's own bus: a send never waits
            self.bus = can.Bus(interface=interface, channel=tag, **rt)  # the rehearsed node's end
            self.peer = can.Bus(interface=interface, channel=tag, **rt)  # the scratch peer's end
            refresh_peers(self.bus)  # unixcan: each end sees the other at once
            self.node = build(self.bus)
            self.ring = TelemetryRing.create(tag, list(self.node.columns), RING_ROWS)
            self.node.ring = self.ring
        except BaseException:
            self.close()  # nothing half-built is left behind (its names carry a random token)
            raise

    def run(self, until_ns: int, *, spin_us: float = 0.0) -> dict[str, Any]:
        """Run the scratch node at the run's period until ``until_ns`` (CLOCK_MONOTONIC).

        A paced node: ``{"ticks": n, "late_commands": m, "window_us": the time it had}`` (m stays
        0: the peer answers each tick at once). A served node: ``{"samples": n, "answered": m}``, the samples fed and the frames
        it sent back other than its heartbeat (m < n only if its receive path lost a frame).
        """
        node, peer = self.node, self.peer
        send_back = node.rehearsal_peer_frames
        t0 = monotonic_ns()
        node.start(t0)
        if node.paced:
            def answer(k: int) -> None:
                while peer.recv(0.0) is not None:  # the scratch peer reads y_k ...
                    pass
                for msg in send_back(k):  # ... and answers it
                    peer.send(msg)

            # at most the run's own length: the scratch node's tables (load, reference) hold that many ticks
            ticks = run_ticks(node, PacedClock(t0, period_ns(node), int(spin_us * 1000)), node.n_ticks, after=answer,
                              until_ns=until_ns)  # fmt: skip
            # the time it had: a node that reached its rehearsal late (a loaded machine) has none
            return {"ticks": ticks, "late_commands": int(node.late_commands), "window_us": (until_ns - t0) / 1000}
        status_id = node.status_frame.frame_id
        counts = {"samples": 0, "answered": 0}

        def feed(k: int) -> None:
            while (msg := peer.recv(0.0)) is not None:
                counts["answered"] += msg.arbitration_id != status_id
            for msg in send_back(k):
                peer.send(msg)
            counts["samples"] += 1

        serve(node, t0, feedback_timeout_s=0.002, until_ns=until_ns, feed=feed, guard_ns=int(spin_us * 1000))
        while (msg := peer.recv(0.0)) is not None:  # the answer to the last sample fed
            counts["answered"] += msg.arbitration_id != status_id
        return counts

    def close(self) -> None:
        """Unlink the scratch ring and shut both ends of the scratch bus (whatever of them exists)."""
        if self.ring is not None:
            self.ring.close_writer()
            self.ring.unlink()
            self.ring.close()
            self.ring = None
        for end in (self.bus, self.peer):
            if end is not None:
                end.shutdown()
        self.bus = self.peer = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def close_rehearsal(scratch: Rehearsal | None, who: str) -> None:
    """Close a node's rehearsal at the very end of its process; a failure is one line on stderr
    (the run's report is written by then), never an exception that would hide the run's own."""
    if scratch is None:
        return
    try:
        scratch.close()
    except Exception as exc:  # reported, and the process is ending anyway
        print(f"{who}: closing the rehearsal failed: {exc}", file=sys.stderr)
