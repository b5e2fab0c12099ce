"""The host on the run's bus: it sends RunControl and watches the nodes' heartbeats.

A real bench's host does this over CAN, and so does this one: it opens its own end of the run's
bus with a receive filter for the two status frames only (python-can's ``can_filters``: the kernel
applies it on socketcan, the senders on unixcan), so the 30,000 feedback and command frames a
second never reach it. From the heartbeats it learns which node is ready, the drive's state (the
plant sends PlantStatus at once when it changes) and when the plant has finished; with RunControl
it starts the run (after writing T0 to the shared start time), re-enables a tripped drive and
stops the nodes. Every RunControl it sent, and when, is kept for the run's report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from canbus import frames
from canbus.auth import StatusGuard, pack_run_control
from canbus.bus import open_bus
from canbus.frames import NodeState, RunCommand

STATUS_BY_ID = {frames.PLANT_STATUS.frame_id: "plant", frames.CONTROLLER_STATUS.frame_id: "controller"}
FILTERS = [{"can_id": fid, "can_mask": 0x7FF, "extended": False} for fid in STATUS_BY_ID]


@dataclass
class Heartbeats:
    """What the host knows of one node from its status frames."""

    state: int | None = None  # State of its last status frame
    frames: int = 0  # status frames received
    missed: int = 0  # status frames lost on the way (gaps of its Counter)
    _counter: int | None = field(default=None, repr=False)


class Host:
    """The host's end of the run's bus."""

    def __init__(self, interface: str, channel: str | None, run_key: str | None = None) -> None:
        self.bus = open_bus(interface, channel, can_filters=FILTERS, realtime=True)
        self.key = bytes.fromhex(run_key) if run_key else None  # signs every RunControl (canbus/auth.py)
        # a heartbeat counts only with the run key's MAC and a fresh Counter (canbus/auth.py)
        self.guards = {fid: StatusGuard(fid, run_key) for fid in STATUS_BY_ID}
        self.counter = 0
        self.sent: list[dict[str, Any]] = []  # RunControl frames sent: wall time, command, arg
        self.nodes = {role: Heartbeats() for role in STATUS_BY_ID.values()}
        self._spec = frames.RUN_CONTROL
        self._msg = self._spec.new_message()

    def send(self, command: RunCommand, arg: int = 0) -> None:
        """Send one RunControl frame (Counter +1 per frame)."""
        self.counter = (self.counter + 1) & 0xFF
        pack_run_control(self._msg.data, self.key, command, self.counter, arg)
        self.bus.send(self._msg)
        self.sent.append({"t_wall_s": time.time(), "command": command.name.lower(), "arg": arg})

    def poll(self) -> list[tuple[str, int | None, int]]:
        """Take the heartbeats that arrived; returns the state changes (role, before, after)."""
        changes = []
        while (msg := self.bus.recv(0.0)) is not None:
            role = STATUS_BY_ID.get(msg.arbitration_id)
            if role is None or not self.guards[msg.arbitration_id].accept(msg.data, msg.dlc):
                continue  # foreign: counted by its guard, never believed
            hb = self.nodes[role]
            state, counter = msg.data[0], msg.data[2]
            if hb._counter is not None and hb.state != NodeState.READY:  # ready beats count apart
                hb.missed += (counter - hb._counter - 1) & 0xFF
            hb._counter = counter
            hb.frames += 1
            if state != hb.state:
                changes.append((role, hb.state, state))
                hb.state = state
        return changes

    def ready(self, role: str) -> bool:
        """True once ``role`` has said it is ready (or anything after it)."""
        state = self.nodes[role].state
        return state is not None and state >= NodeState.READY

    def report(self) -> dict[str, Any]:
        return {
            "run_control_sent": self.sent,
            "heartbeats": {r: {"frames": h.frames, "missed": h.missed, "last_state": h.state,
                               "rejected": self.guards[fid].rejected} for fid, r in STATUS_BY_ID.items()
                           for h in (self.nodes[r],)},
        }

    def close(self) -> None:
        self.bus.shutdown()
