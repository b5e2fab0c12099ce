"""Rehearse the plant's tick before T0 on a scratch node, so that tick 0 of the run starts warm.

The first tick of a real-time run took 250–450 µs here, against ~22 µs in steady state. Its code
ran for the first time (CPython specializes bytecode per code object over its first executions,
python-can and the codecs set things up on first use), after ~50 ms of waiting with cold caches,
and its lateness cascaded into ~4 overruns. In the ~50 ms between the moment the plant learns T0
and T0, :class:`Rehearsal` steps a scratch :class:`~emulator.plant_node.PlantNode` at the run's
period, under the run's scheduling. The scratch node has its own Plant, a private python-can
bus (a private ``unixcan`` channel when the run is on unixcan, else ``virtual``) (a second endpoint of which answers every sample with a current command, as the
controller does) and a small telemetry ring of its own. So the very code objects of the run's
tick are warm, and nothing of the run is touched: not its state, its bus, its ring or its counters.
"""

from __future__ import annotations

import os
import secrets
from typing import Any

import can

from canbus import frames
from emulator.config import Scenario
from emulator.realtime import Pacer, monotonic_ns

RING_ROWS = 256  # the scratch ring overwrites its oldest rows: a rehearsal is ~450 ticks


class Rehearsal:
    """The scratch node, its bus and its ring, built before the run starts (``with`` closes them)."""

    def __init__(self, sc: Scenario, interface: str = "virtual") -> None:
        """``interface``: "unixcan" when the run's bus is unixcan (a private channel of it, so
        that its send and receive code is warm too), else "virtual" (never the run's own bus:
        on socketcan the scratch frames would be on vcan0)."""
        from emulator.plant_node import PLANT_COLUMNS, PlantNode
        from viz.ring import TelemetryRing

        if interface not in ("virtual", "unixcan"):
            raise ValueError(f"rehearsal: interface must be virtual or unixcan, got {interface!r}")
        tag = f"pmsmhil-rehearsal-{os.getpid()}-{secrets.token_hex(3)}"
        self.sc = sc
        self.bus = can.Bus(interface=interface, channel=tag)
        self.controller = can.Bus(interface=interface, channel=tag)  # the scratch controller's end
        refresh = getattr(self.bus, "refresh_peers", None)
        if refresh is not None:
            refresh()  # unixcan: each end sees the other at once
        self.ring = TelemetryRing.create(tag, PLANT_COLUMNS, RING_ROWS)
        self.node = PlantNode(sc, self.bus, ring=self.ring)
        self.spec = frames.CURRENT_COMMAND
        self.cmd = can.Message(arbitration_id=self.spec.frame_id, is_extended_id=False,
                               data=bytearray(self.spec.dlc))  # fmt: skip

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

    def close(self) -> None:
        """Unlink the scratch ring and shut the scratch bus."""
        self.ring.close_writer()
        self.ring.unlink()
        self.bus.shutdown()
        self.controller.shutdown()

    def __enter__(self) -> Rehearsal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
