"""A scripted current-command source: the plant's peer when the plant is run alone.

It answers the SpeedFeedback frame of every sample k with CurrentCommand(seq k) whose iq* comes
from a fixed script (a ±0.5 A square wave at 10 Hz: the speed swings ±47 rad/s, far from any
limit), so that the plant's timing can be measured without the firmware. The runtime serves it
as it serves the controller (emulator/runtime/serve.py), and it keeps the ControllerStatus
heartbeat the plant supervises. The host starts it in place of the controller
(``RunOptions.controller`` = "scripted").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import can

from canbus import frames
from canbus.auth import RunControlGuard, StatusGuard, pack_command, sign
from canbus.frames import NodeState, RunCommand
from telemetry.signals import controller_columns

AMPLITUDE_A = 0.5  # [A] of the square wave
HALF_PERIOD_S = 0.05  # [s]: +A for 50 ms, −A for 50 ms


@dataclass(frozen=True)
class ScriptedConfig:
    """The scripted source's parameters."""

    Ts: float  # sample period [s]


class ScriptedSource:
    """Answers every sample with the script's iq*; its ring (the controller's columns) stays empty."""

    role = "controller"
    paced = False
    status_frame = frames.CONTROLLER_STATUS
    columns = controller_columns()

    def __init__(self, config: ScriptedConfig, bus: can.BusABC, *, ring: Any = None) -> None:
        self.Ts = config.Ts
        self.bus = bus
        self.ring = ring
        self.t0_ns = 0
        self.last_k = -1
        self.samples = 0
        self.rx_left_at_stop = 0
        self.rx_left_by_id: dict[str, int] = {}
        self.status_counter = 0
        self.state = NodeState.READY
        self.stop_requested = False
        self.run_control = RunControlGuard()  # the runner gives these the run key (canbus/auth.py)
        self.peer_status = StatusGuard(frames.PLANT_STATUS.frame_id)
        self.run_key: bytes | None = None  # signs ControllerStatus and CurrentCommand
        self._cmd = frames.CURRENT_COMMAND
        self._speed = frames.SPEED_FEEDBACK
        self._status = frames.CONTROLLER_STATUS
        self.msg = self._cmd.new_message()
        self.msg_status = self._status.new_message()
        self.half = max(1, round(HALF_PERIOD_S / self.Ts))
        self.amplitude = round(AMPLITUDE_A / self._cmd.scales[self._cmd.index("IqRef")])
        self.status_every = max(1, round(self._status.period_s / self.Ts))

    def iq_raw(self, k: int) -> int:
        """iq* of sample k [counts of IqRef]: +0.5 A for the first half of each 100 ms, −0.5 A after."""
        return self.amplitude if (k // self.half) % 2 == 0 else -self.amplitude

    def prepare(self) -> None:
        """Nothing to warm up."""

    def start(self, t0_ns: int) -> None:
        self.t0_ns = t0_ns

    def finish(self) -> None:
        self.state = NodeState.STOPPED
        self.send_status()

    def rehearsal_peer_frames(self, k: int) -> list[can.Message]:
        msg = self._speed.new_message()
        self._speed.struct.pack_into(msg.data, 0, k & frames.SEQ_MASK, 0, 0)
        return [msg]

    def on_frame(self, msg: can.Message, t_recv_ns: int) -> bool:
        fid = msg.arbitration_id
        if fid == frames.RUN_CONTROL.frame_id:
            if self.run_control.accept(msg.data, msg.dlc) and msg.data[0] == RunCommand.STOP:
                self.stop_requested = True
            return False
        if fid != self._speed.frame_id or msg.dlc != self._speed.dlc:
            return False
        seq = self._speed.struct.unpack_from(msg.data)[0]
        k = frames.seq_unwrap(self.last_k, seq) if self.last_k >= 0 else seq
        if k <= self.last_k:
            return False
        pack_command(self.msg.data, self.run_key, k, self.iq_raw(k))
        self.bus.send(self.msg)
        self.last_k = k
        self.samples += 1
        self.state = NodeState.RUNNING
        if k % self.status_every == 0:
            self.send_status()
        return True

    def on_silence(self) -> None:
        self.state = NodeState.SAFE

    def send_status(self) -> None:
        self.status_counter = (self.status_counter + 1) & 0xFF
        self._status.struct.pack_into(self.msg_status.data, 0, self.state, 0, self.status_counter, 0, 0)
        sign(self.msg_status.data, self.run_key, self._status.frame_id)
        self.bus.send(self.msg_status)

    def counters(self) -> dict[str, Any]:
        return {"samples": self.samples, "rx_left_at_stop": self.rx_left_at_stop, "events": []}
