"""A scripted current-command source: the plant's peer when the plant is run alone.

It answers the SpeedFeedback frame of every sample k with CurrentCommand(seq k) whose iq* comes
from a fixed script (a ±0.5 A square wave at 10 Hz: the speed swings ±47 rad/s, far from any
limit), so that the plant's timing can be measured without the firmware. It is served by the
same receive loop as the controller (:func:`firmware_model.node.serve`: sleep until the sample is
due, then poll), and started by the orchestrator in place of the controller
(``RunOptions.controller_module``).
"""

from __future__ import annotations

import json
import sys
import time

import can

from canbus import frames
from firmware_model import node as fw_node


def script_iq_q16(k: int, Ts: float) -> int:
    """iq* of sample k [Q16 A]: +0.5 A for the first half of each 100 ms, −0.5 A for the second."""
    half = max(1, round(0.05 / Ts))
    return 32768 if (k // half) % 2 == 0 else -32768


class ScriptedSource:
    """Duck-types the parts of ControllerNode that :func:`firmware_model.node.serve` uses."""

    def __init__(self, bus: can.BusABC, Ts: float, t0_ns: int) -> None:
        self.bus = bus
        self.Ts = Ts
        self.t0_ns = t0_ns
        self.last_k = -1
        self.samples = 0
        self.state = fw_node.STATE_READY
        self.stop_requested = False
        self._cmd = frames.CURRENT_COMMAND
        self._speed = frames.SPEED_FEEDBACK
        self.msg = self._cmd.new_message()

    def handle(self, msg: can.Message, t_recv_ns: int) -> None:
        if msg.arbitration_id != self._speed.frame_id or msg.dlc != 8:
            return
        seq = self._speed.struct.unpack_from(msg.data)[0]
        k = frames.seq_unwrap(self.last_k, seq) if self.last_k >= 0 else seq
        if k <= self.last_k:
            return
        self._cmd.struct.pack_into(self.msg.data, 0, seq, script_iq_q16(k, self.Ts), 0, 0)
        self.bus.send(self.msg)
        self.last_k = k
        self.samples += 1
        self.state = fw_node.STATE_RUNNING

    def feedback_timeout(self) -> None:
        self.state = fw_node.STATE_SAFE

    def send_status(self, k: int) -> None:
        """The scripted source sends no heartbeat."""


def main(argv: list[str] | None = None) -> int:
    from emulator.node_process import start_node
    from emulator.realtime import configure_process

    st = start_node(argv, "scripted current-command source (plant-alone runs)", "ctrl_ring", fw_node._on_signal)
    spec, clock, ring, bus = st.spec, st.clock, st.ring, st.bus
    sc = spec["scenario"]
    fifo = 80 if sc["realtime"]["sched_fifo"] else None
    sched = configure_process(cpu=spec.get("ctrl_cpu", spec.get("cpu")), fifo_priority=fifo)
    clock["ctrl_pid"] = sched["pid"]
    clock["ctrl_ready"] = 1
    src = ScriptedSource(bus, sc["control_period"], 0)
    reason = "stopped"
    try:
        while not clock["t0_ns"] and not clock["stop"] and not fw_node._signalled:
            time.sleep(0.001)
        src.t0_ns = clock["t0_ns"]
        if src.t0_ns:
            reason = fw_node.serve(src, clock, max(10 * src.Ts, 0.002), plant_lost_s=0.5)  # type: ignore[arg-type]
    finally:
        ring.close_writer()
        with open(spec["ctrl_report"], "w") as f:
            json.dump({"reason": reason, "sched": sched, "counters": {"samples": src.samples, "events": []}}, f)
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
