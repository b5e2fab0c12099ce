"""What the runtime asks of a bus node: the plant, the controller and the scripted source alike.

A node owns its state, its counters and what it does with a frame or a tick; the runtime owns
time (pacing, the serve loop, the rehearsal) and the process around it (emulator/runtime/runner.py).
Two kinds, by what drives them:

* :class:`TickedNode` — paced by the clock (the plant): :func:`emulator.runtime.ticks.run_ticks`
  steps it, in real time, in its rehearsal and in lockstep;
* :class:`ServedNode` — driven by the frames it receives (the controller, the scripted source):
  :func:`emulator.runtime.serve.serve` feeds it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import can

from canbus.frames import FrameSpec


class Node(Protocol):
    """What every node has."""

    role: str  # "plant" or "controller": names its report, its CPU and its status frame
    paced: bool  # True: a TickedNode, False: a ServedNode
    columns: Sequence[str]  # of its telemetry ring (column 0 is k)
    ring: Any  # its telemetry ring (telemetry.ring.TelemetryRing), or None
    bus: can.BusABC
    status_frame: FrameSpec  # its heartbeat (PlantStatus, ControllerStatus)
    Ts: float  # control period [s]
    t0_ns: int  # T0 [ns, CLOCK_MONOTONIC] once started
    stop_requested: bool  # set when the host's RunControl Stop arrives

    def prepare(self) -> None:
        """Before readiness: warm the per-sample code, fault in its own buffers."""

    def start(self, t0_ns: int) -> None:
        """At T0 [ns, CLOCK_MONOTONIC; 0 in lockstep]: the run begins."""

    def finish(self) -> None:
        """After the run's last tick or sample: announce it (state stopped)."""

    def rehearsal_peer_frames(self, k: int) -> list[can.Message]:
        """What this node's counterpart sends for sample k: a rehearsal's scratch peer sends it."""

    def counters(self) -> dict[str, Any]:
        """Everything counted, for the node's report (faults.json)."""


class TickedNode(Node, Protocol):
    """A node paced by the clock: the tick contract of docs/design.md, split in its steps."""

    n_ticks: int
    late_commands: int  # ticks that found no fresh command
    missed_periods: int  # whole periods the schedule skipped
    overruns: int  # ticks whose work ended after the next tick's start

    def receive_early(self, k: int) -> bool:
        """While waiting for tick k: take what arrived; True once nothing more is needed."""

    def publish(self, k: int, t_s: float) -> None:
        """Step 1: send y_k (t_s: since T0, for the bus trace)."""

    def take_command(self, k: int, t_s: float) -> None:
        """Step 2: choose the command answering y_(k-1)."""

    def advance(self, k: int) -> None:
        """Step 3: x_k → x_(k+1)."""

    def record(self, k: int, t_s: float, lateness_us: float, exec_us: float, t_start_us: float) -> None:
        """Step 4: tick k's telemetry row."""


class ServedNode(Node, Protocol):
    """A node driven by received frames."""

    last_k: int  # the newest sample it answered (-1: none yet)
    rx_left_at_stop: int  # frames still queued when it stopped (the runner counts them)
    rx_left_by_id: dict[str, int]  # the same, by CAN ID ("0x110": n)

    def on_frame(self, msg: can.Message, t_recv_ns: int) -> bool:
        """Handle one received frame; True when it answered a sample."""

    def on_silence(self) -> None:
        """No frame for longer than the feedback timeout."""

    def send_status(self) -> None:
        """Send its heartbeat now (the serve loop does while frames are missing)."""


def period_ns(node: Node) -> int:
    """The node's control period [ns], as every clock of the runtime counts it."""
    return int(round(node.Ts * 1e9))
