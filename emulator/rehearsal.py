"""Rehearse each node's per-sample code before T0 on a scratch node, so that sample 0 starts warm.

The first tick of a real-time run took 250–450 µs here, against ~22 µs in steady state. Its code
ran for the first time (CPython specializes bytecode per code object over its first executions,
python-can and the codecs set things up on first use), after ~50 ms of waiting with cold caches,
and its lateness cascaded into ~4 overruns. In the ~50 ms between the moment the plant learns T0
and T0, :class:`Rehearsal` steps a scratch :class:`~emulator.plant_node.PlantNode` at the run's
period, under the run's scheduling. The scratch node has its own Plant, a private python-can
bus (a private ``unixcan`` channel when the run is on unixcan, else ``virtual``) (a second endpoint of which answers every sample with a current command, as the
controller does) and a small telemetry ring of its own. So the very code objects of the run's
tick are warm, and nothing of the run is touched: not its state, its bus, its ring or its counters.

The controller's first answers were late the same way (y_k picked up 100–130 µs after the plant's
tick start instead of ~30 µs, late commands at samples 1, 3, 9): :class:`ControllerRehearsal`
feeds a scratch :class:`~firmware_model.node.ControllerNode` (its own fixed-point controller,
reference generator and ring) one feedback pair per period from a scratch plant end, through the
same receive, compute, send and telemetry code.
"""

from __future__ import annotations

import os
import secrets
import sys
import time
from collections.abc import Callable
from typing import Any, Self

import can

from canbus import frames
from emulator.config import Scenario
from emulator.realtime import Pacer, monotonic_ns

RING_ROWS = 256  # the scratch ring overwrites its oldest rows: a rehearsal is ~450 ticks


def scratch_interface(bus: can.BusABC) -> str:
    """The scratch bus for a run on ``bus``: a private unixcan channel when the run is on unixcan
    (so that its send and receive code is warm too), else ``virtual`` (never the run's own kind of
    bus: on socketcan the scratch frames would be on vcan0)."""
    from canbus.unixcan import UnixCanBus

    return "unixcan" if isinstance(bus, UnixCanBus) else "virtual"


def close_scratch(scratch: _Scratch | None, who: str) -> None:
    """Close a node's rehearsal at the very end of its process; a failure is one line on stderr
    (the run's report is written by then), never an exception that would hide the run's own."""
    if scratch is None:
        return
    try:
        scratch.close()
    except Exception as exc:  # reported, and the process is ending anyway
        print(f"{who}: closing the rehearsal failed: {exc}", file=sys.stderr)


class _Scratch:
    """A private bus with two ends (the rehearsed node's and its scratch peer's) and a ring."""

    def __init__(self, interface: str, make_node: Callable[[can.BusABC], Any]) -> None:
        """``make_node(bus)`` builds the rehearsed node on its end of the scratch bus (without a
        ring: the scratch ring, made to the node's ``columns``, is handed to it then)."""
        from canbus.bus import refresh_peers
        from viz.ring import TelemetryRing

        if interface not in ("virtual", "unixcan"):
            raise ValueError(f"rehearsal: interface must be virtual or unixcan, got {interface!r}")
        tag = f"pmsmhil-rehearsal-{os.getpid()}-{secrets.token_hex(3)}"
        self.bus: can.BusABC | None = None
        self.peer: can.BusABC | None = None
        self.ring: Any = None
        try:
            self.bus = can.Bus(interface=interface, channel=tag)  # the rehearsed node's end
            self.peer = can.Bus(interface=interface, channel=tag)  # the scratch peer's end
            refresh_peers(self.bus)  # unixcan: each end sees the other at once
            self.node = make_node(self.bus)
            self.ring = TelemetryRing.create(tag, list(self.node.columns), RING_ROWS)
            self.node.ring = self.ring
        except BaseException:
            self.close()  # nothing half-built is left behind (its names carry a random token)
            raise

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


class Rehearsal(_Scratch):
    """The plant's scratch node, its bus and its ring, built before the run starts (``with`` closes them)."""

    def __init__(self, sc: Scenario, interface: str = "virtual") -> None:
        """``interface``: "virtual" or "unixcan", see :func:`scratch_interface`."""
        from emulator.plant_node import PlantNode

        super().__init__(interface, lambda bus: PlantNode(sc, bus))
        self.sc = sc
        self.controller = self.peer  # the scratch controller's end
        self.spec = frames.CURRENT_COMMAND
        self.cmd = self.spec.new_message()

    def run(self, until_ns: int, *, spin_us: float) -> dict[str, Any]:
        """Step the scratch node at the run's period until ``until_ns`` (CLOCK_MONOTONIC).

        Returns ``{"ticks": n, "late_commands": m}``: the ticks rehearsed, and how many of them
        found no fresh command (a handful at most: the scratch controller answers at once).
        """
        node, controller, spec, cmd = self.node, self.controller, self.spec, self.cmd
        period_ns = int(round(self.sc.control_period * 1e9))
        t0 = monotonic_ns()
        pacer = Pacer(t0, period_ns, int(spin_us * 1000))
        k = 0
        while pacer.deadline(k) + period_ns < until_ns:
            start, late, _skip = pacer.start_tick(k, (lambda k=k: node.receive_early(k)) if k else None)
            t_rel = (start - t0) * 1e-9
            node.publish(k, t_rel)
            while controller.recv(0.0) is not None:  # the scratch controller reads y_k ...
                pass
            spec.struct.pack_into(cmd.data, 0, k & 0xFFFF, 0, 0, 0)  # ... and answers: iq* = 0, seq k
            controller.send(cmd)
            node.take_command(k, t_rel)
            node.advance(k)
            end = monotonic_ns()
            node.record(k, k * node.Ts, late * 1e-3, (end - start) * 1e-3, (start - t0) * 1e-3)
            k += 1
        return {"ticks": k, "late_commands": int(node.late_commands)}


class ControllerRehearsal(_Scratch):
    """The controller's scratch node, its bus and its ring (``with`` closes them)."""

    def __init__(self, sc: Scenario, interface: str = "virtual") -> None:
        """``interface``: "virtual" or "unixcan", see :func:`scratch_interface`."""
        from firmware_model.node import POLL_GUARD_NS, ControllerNode

        super().__init__(interface, lambda bus: ControllerNode(sc, bus))
        self.sc = sc
        self.poll_guard_ns = POLL_GUARD_NS  # as the serve loop: wake this long before a sample is due
        self.plant = self.peer  # the scratch plant's end
        self.node.stall_at_k = -1  # an injected stall belongs to the run, never to its rehearsal
        self.speed = frames.SPEED_FEEDBACK
        self.current = frames.CURRENT_FEEDBACK
        self.msg_speed = self.speed.new_message()
        self.msg_current = self.current.new_message()

    def run(self, until_ns: int) -> dict[str, Any]:
        """Feed the scratch controller one feedback pair per period until ``until_ns`` (CLOCK_MONOTONIC).

        Each period: sleep until just before it is due, send CurrentFeedback then SpeedFeedback of
        sample k (as the plant does; speed 0, i_q 0), let the node receive and answer them, and
        drain its answer. Periods missed (the process was not running) are skipped, as the plant's
        pacer skips them, so a stall never makes it run past ``until_ns``. Returns
        ``{"samples": n, "answered": m}``; m < n only if the node's receive path lost a frame.
        """
        node, plant, bus = self.node, self.plant, self.bus
        recv, handle, mono = bus.recv, node.handle, monotonic_ns
        period_ns = int(round(self.sc.control_period * 1e9))
        t0 = mono()
        node.t0_ns = t0  # so the send-time bookkeeping of the run is rehearsed too
        answered = samples = 0
        k = 0
        while True:
            now = mono()
            due = t0 + k * period_ns
            if now - due >= period_ns:  # behind: skip the periods missed
                k = (now - t0) // period_ns
                due = t0 + k * period_ns
            if due + period_ns >= until_ns:
                break
            if due - now > self.poll_guard_ns:
                time.sleep((due - now - self.poll_guard_ns) * 1e-9)
            while recv(0.0) is not None:  # the node polls for y_k until it is there
                pass
            self.current.struct.pack_into(self.msg_current.data, 0, k & 0xFFFF, 0, 0, 2, 0)
            self.speed.struct.pack_into(self.msg_speed.data, 0, k & 0xFFFF, 0, 0)
            plant.send(self.msg_current)
            plant.send(self.msg_speed)
            while (msg := recv(0.0)) is not None:
                handle(msg, mono())
            while (msg := plant.recv(0.0)) is not None:
                answered += msg.arbitration_id == frames.CURRENT_COMMAND.frame_id
            samples += 1
            k += 1
        return {"samples": samples, "answered": answered}
