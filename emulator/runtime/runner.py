"""One runner for every node process: start-up, readiness, rehearsal, pace or serve, report, shutdown.

The life of a node process (the plant, the controller, the scripted source alike):

1. attach what the host made for it (the start time, its telemetry ring, the plant's bus trace)
   and open the bus; build the node; let it warm up; build its rehearsal; take its CPU and
   scheduling policy (emulator/runtime/realtime.py);
2. *ready*: send its heartbeat with State = ready at the frame's cycle time until the host's
   RunControl Start arrives (the host starts the run once every node is ready);
3. read T0 from the shared start time, rehearse until just before it, then run: pace a
   :class:`~emulator.runtime.node.TickedNode` (:func:`~emulator.runtime.ticks.run_ticks`) or serve
   a :class:`~emulator.runtime.node.ServedNode` (:func:`~emulator.runtime.serve.serve`);
4. *finish*: the node says it stopped; a paced node then waits for the host's Stop (logging what
   arrives), a served one counts the frames still queued;
5. write its report (JSON) and close everything, whatever happened before (signal, crash of a
   peer, exception).

Frames received before T0 (the other node's ready heartbeats, Start) are counted in the report's
``startup`` block, never handed to the node: the node's counters cover the run.
"""

from __future__ import annotations

import json
import os
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can

from canbus.auth import CommandGuard, RunControlGuard, StatusGuard, sign
from canbus.bus import open_bus, refresh_peers
from canbus.frames import RUN_CONTROL, NodeState, RunCommand
from emulator.runtime.exit_status import EXIT_COMPLETED, EXIT_HOST_LOST, EXIT_INTERRUPTED
from emulator.runtime.lifeline import STOP_SIGNALS
from emulator.runtime.node import Node, period_ns
from emulator.runtime.realtime import NODE_FIFO_PRIORITY, configure_process, monotonic_ns
from emulator.runtime.rehearsal import GUARD_NS, Rehearsal, close_rehearsal, scratch_interface
from emulator.runtime.serve import serve
from emulator.runtime.shm import FrameLog, StartTime
from emulator.runtime.ticks import PacedClock, run_ticks

FEEDBACK_TIMEOUT_MIN_S = 0.002  # a served node goes safe after max(10 periods, this) without a sample
STOP_WAIT_S = 2.0  # a paced node that has finished waits this long for the host's Stop
NODE_EXIT = {"completed": EXIT_COMPLETED, "stopped": EXIT_COMPLETED, "interrupted": EXIT_INTERRUPTED,
             "host lost": EXIT_HOST_LOST}  # fmt: skip


@dataclass(frozen=True)
class NodeSpec:
    """What the host hands one node process (its ``--spec``)."""

    role: str  # "plant" or "controller"
    interface: str  # python-can interface of the run's bus
    channel: str | None
    start: str  # shared-memory name of the start time
    ring: str  # shared-memory name of this node's telemetry ring
    report: str  # path of the JSON report this process writes at its end
    cpu: int | None = None  # CPU to pin to (None: leave the affinity alone)
    sched_fifo: bool = True  # ask for SCHED_FIFO NODE_FIFO_PRIORITY
    rehearse: bool = True  # rehearse before T0 (emulator/runtime/rehearsal.py)
    spin_us: float = 25.0  # a paced node busy-waits this last stretch before each tick; a served one polls it before each sample
    trace: str | None = None  # shared-memory name of the bus trace this node keeps (the plant's)
    run_key: str | None = None  # hex key of the run's frame MACs (canbus/auth.py); None: accept any


Build = Callable[..., Node]
"""``build(bus, ring=None, trace=None, rehearsal=False) -> Node``: the node of this process."""

_signalled = False


def _on_signal(signum: int, _frame: Any) -> None:
    global _signalled
    _signalled = True


def signalled() -> bool:
    """True once SIGINT, SIGTERM or SIGHUP reached this process."""
    return _signalled


def run_node(spec: NodeSpec, build: Build) -> int:
    """The whole life of one node process; returns its exit status (:data:`NODE_EXIT`)."""
    for s in STOP_SIGNALS:  # SIGTERM also comes from the kernel when the host dies (lifeline.py)
        signal.signal(s, _on_signal)
    from telemetry.ring import TelemetryRing

    start = StartTime.attach(spec.start)
    ring = TelemetryRing.attach(spec.ring)
    trace = FrameLog.attach(spec.trace) if spec.trace else None
    bus = open_bus(spec.interface, spec.channel, realtime=True)
    node = build(bus, ring=ring, trace=trace)
    node.run_control = RunControlGuard(spec.run_key)
    node.run_key = bytes.fromhex(spec.run_key) if spec.run_key else None  # signs its status frames and commands
    node.peer_status = StatusGuard(node.peer_status.frame_id, spec.run_key)  # checks its peer's
    if hasattr(node, "command_guard"):  # the plant: applies only the run's controller's commands
        node.command_guard = CommandGuard(spec.run_key)
    if hasattr(node, "abort"):
        node.abort = signalled  # long waits inside the node (an injected stall) end on a stop signal
    scratch: Rehearsal | None = None
    report: dict[str, Any] = {"reason": "interrupted", "sched": {}, "rehearsal": {}, "startup": {}}
    try:
        node.prepare()
        if spec.rehearse:  # built now: T0 is ~50 ms after the Start
            scratch = Rehearsal(lambda b: build(b, rehearsal=True), scratch_interface(bus))
        ring.prefault()  # buffers preallocated *and* mapped: no page fault in the loop
        if trace is not None:
            trace.prefault()
        report["sched"] = configure_process(cpu=spec.cpu, fifo_priority=NODE_FIFO_PRIORITY if spec.sched_fifo else None)
        t0, report["startup"] = await_start(node, start, trace)
        if t0:
            print(f"{spec.role}: running at {node.Ts * 1e6:g} us periods, sched {report['sched']}", flush=True)
            node.start(t0)
            if scratch is not None:
                report["rehearsal"] = scratch.run(t0 - GUARD_NS, spin_us=spec.spin_us)
            report["startup"]["frames_before_t0"] = drain(bus)
            refresh_peers(bus)  # unixcan: scan the peer folder now, not in the first send
            report["reason"] = _run(node, spec, t0)
            node.finish()
            if node.paced and report["reason"] == "completed":
                report["after_stop"] = await_stop(node, trace)
            elif not node.paced:
                node.rx_left_by_id = drain(bus)
                node.rx_left_at_stop = sum(node.rx_left_by_id.values())
        elif not signalled():
            report["reason"] = "stopped"  # the host stopped the run before it started
    finally:
        ring.close_writer()
        report["counters"] = node.counters()
        if trace is not None:
            report["frame_log_overflow"] = trace.overflow
        with open(spec.report, "w") as f:
            json.dump(report, f)
        bus.shutdown()
        close_rehearsal(scratch, spec.role)
    return NODE_EXIT.get(report["reason"], EXIT_INTERRUPTED)


def _run(node: Node, spec: NodeSpec, t0: int) -> str:
    """Pace or serve the node from T0; why it ended."""
    if node.paced:
        clock = PacedClock(t0, period_ns(node), int(spec.spin_us * 1000))
        done = run_ticks(node, clock, node.n_ticks, stop=signalled)
        if done == node.n_ticks:
            return "completed"
        return "interrupted" if signalled() else "stopped"
    timeout = max(10 * node.Ts, FEEDBACK_TIMEOUT_MIN_S)
    return serve(node, t0, feedback_timeout_s=timeout, stop=signalled, guard_ns=int(spec.spin_us * 1000))


def await_start(node: Node, start: StartTime, trace: FrameLog | None) -> tuple[int, dict[str, Any]]:
    """Send the ready heartbeat until the host's Start; returns (T0 ns, start-up counts).

    T0 is 0 when the run ends before it starts: the host's Stop, a signal, or the host gone.
    """
    bus = node.bus
    spec = node.status_frame
    beat = spec.new_message()
    fields = dict.fromkeys(spec.signal_names, 0)
    period_ns = int(spec.period_s * 1e9)
    ppid = os.getppid()
    received: Counter[str] = Counter()
    beats = 0
    next_beat = monotonic_ns()
    while not _signalled and os.getppid() == ppid:
        now = monotonic_ns()
        if now >= next_beat:
            fields.update(State=NodeState.READY, Counter=beats & 0xFF)
            spec.struct.pack_into(beat.data, 0, *fields.values())
            sign(beat.data, node.run_key, spec.frame_id)
            node.status_counter = beats & 0xFF  # its running heartbeats go on from here: still fresh
            try:
                bus.send(beat)
            except can.CanError:
                pass  # counted by the bus; the next heartbeat follows
            beats += 1
            next_beat = now + period_ns
        msg = bus.recv(max(0.0, (next_beat - monotonic_ns()) * 1e-9))
        if msg is None:
            continue
        received[f"0x{msg.arbitration_id:03x}"] += 1
        if msg.arbitration_id != RUN_CONTROL.frame_id or not node.run_control.accept(msg.data, msg.dlc):
            continue
        if msg.data[0] == RunCommand.START and start.t0_ns:
            t0 = start.t0_ns
            if trace is not None:
                trace.append((monotonic_ns() - t0) * 1e-9, msg.arbitration_id, msg.data, 1)
            return t0, {"ready_heartbeats": beats, "frames": dict(received)}
        if msg.data[0] == RunCommand.STOP:
            break
    return 0, {"ready_heartbeats": beats, "frames": dict(received)}


def await_stop(node: Node, trace: FrameLog | None) -> dict[str, Any]:
    """After the last tick: take frames (into the bus trace) until the host's Stop, a signal, the
    host gone or ``STOP_WAIT_S``; returns what arrived."""
    bus = node.bus
    t0 = node.t0_ns
    ppid = os.getppid()
    received: Counter[str] = Counter()
    end = time.monotonic() + STOP_WAIT_S
    stopped = False
    while not stopped and not _signalled and os.getppid() == ppid and time.monotonic() < end:
        msg = bus.recv(0.05)
        if msg is None:
            continue
        received[f"0x{msg.arbitration_id:03x}"] += 1
        if trace is not None:
            trace.append((monotonic_ns() - t0) * 1e-9, msg.arbitration_id, msg.data, 1)
        stopped = (msg.arbitration_id == RUN_CONTROL.frame_id and node.run_control.accept(msg.data, msg.dlc)
                   and msg.data[0] == RunCommand.STOP)  # fmt: skip
    return {"stop_received": stopped, "frames": dict(received)}


def drain(bus: can.BusABC, limit: int = 100_000) -> dict[str, int]:
    """Read and count (by CAN ID) the frames still queued on ``bus``, at most ``limit``, unprocessed."""
    left: Counter[str] = Counter()
    n = 0
    while n < limit and (msg := bus.recv(0.0)) is not None:
        left[f"0x{msg.arbitration_id:03x}"] += 1
        n += 1
    return dict(left)
