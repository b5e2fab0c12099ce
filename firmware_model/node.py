"""The controller as a bus node: receive y_k, compute u_k, publish it with sequence k.

This is the firmware's "scheduler": the speed-loop task is triggered by the arrival of the
SpeedFeedback frame of sample k (the CurrentFeedback frame of the same sample is sent first by
the plant; if it is missing the last one is held and counted). Its deadline is t_(k+1). The
runtime (emulator/runtime/serve.py) feeds it frames; lockstep feeds it the same way. Only
integers cross into the controller (``ctrl.step`` takes raw Q16 values).

It knows of the plant only what the bus says: the samples, and PlantStatus (the plant's state:
a silence after the plant said "stopped" is the end of the run, not a feedback timeout; its
heartbeat is supervised). The bus scales are checked against the firmware's Q formats at
construction, and the status cycle time is the DBC's.

Controller states (ControllerStatus.State, canbus.frames.NodeState): ready (no feedback yet),
running, safe (feedback timeout: nothing to answer), stopped.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from operator import mul as _mul
from typing import Any

import can

from canbus import frames
from canbus.auth import RunControlGuard, StatusGuard, pack_command, sign
from canbus.e2e import SequenceWindow
from canbus.frames import FaultBit, NodeState, RunCommand
from firmware_model.factory import make_controller
from firmware_model.qformats import Q_I, Q_W
from firmware_model.reference import ReferenceGenerator
from telemetry.signals import controller_columns

HEARTBEAT_TIMEOUT_PERIODS = 3.5  # the plant's heartbeat is lost after 3.5 of its cycle times
WARM_UP_STEPS = 200  # steps of a throw-away controller before the run (allocations, caches)
_MALFORMED = int(FaultBit.MALFORMED_FRAME)
_RUNNING = int(NodeState.RUNNING)
_INV_Q16 = 2.0**-16  # Q16 raw -> SI: a power of two, so the product equals raw / 65536 exactly


@dataclass(frozen=True)
class ControllerNodeConfig:
    """The controller node's parameters (emulator.run.adapt builds them from a scenario)."""

    controller: str  # one of firmware_model.CONTROLLER_NAMES
    controller_cfg: dict[str, Any]  # {"gains": {...}, "eso": {...}} (make_controller's controller_cfg)
    motor: dict[str, float]  # the controller's model of the motor: R, L, psi_f, p, J, B [SI]
    Ts: float  # sample period [s]
    i_max: float  # iq* clamp [A]
    reference: tuple[tuple[float, float], ...]  # (t [s], ω* [rad/s]) steps
    reference_rate: float | None = None  # ramp slope [rad/s²]; None: steps
    stall: tuple[float, float] | None = None  # injected fault: at t [s] the firmware hangs for [s]


def build_controller(config: ControllerNodeConfig) -> Any:
    """The fixed-point controller the configuration asks for."""
    return make_controller(config.controller, config.controller_cfg, config.motor, config.Ts, config.i_max)


def _bus_shift(spec: frames.FrameSpec, signal: str, q: int) -> int:
    """Left shift from a bus signal's counts to the firmware's Q``q`` (refuses a non-power-of-two scale)."""
    scale = spec.scales[spec.index(signal)]
    shift = q + math.log2(scale)
    if shift != int(shift) or shift < 0:
        raise frames.DbcLayoutError(f"{spec.name}.{signal}: factor {scale!r} is not 2^-n with n <= {q} (Q{q})")
    return int(shift)


class ControllerNode:
    """One controller on one bus; feed it every received frame with :meth:`on_frame`."""

    role = "controller"
    paced = False
    status_frame = frames.CONTROLLER_STATUS

    def __init__(
        self,
        config: ControllerNodeConfig,
        bus: can.BusABC,
        *,
        ring: Any = None,
        injector: Any = None,
        replay: dict[int, tuple[int, int, int]] | None = None,
    ) -> None:
        self.config = config
        self.bus = bus
        self.Ts = config.Ts
        self.ctrl = build_controller(config)
        self.ref = ReferenceGenerator(list(config.reference), self.Ts, config.reference_rate)
        self.ring = ring
        self.injector = injector
        self.replay = replay  # sample k -> (its speed, k of the current used, that current) as recorded
        self.columns = controller_columns(self.ctrl.TELEMETRY_FIELDS)
        self._tele_scale = list(self.ctrl.TELEMETRY_SCALE)
        self._cmd = frames.CURRENT_COMMAND
        self._speed = frames.SPEED_FEEDBACK
        self._cur = frames.CURRENT_FEEDBACK
        self._cst = frames.CONTROLLER_STATUS
        if _bus_shift(self._speed, "Speed", Q_W) or _bus_shift(self._cmd, "IqRef", Q_I):
            raise frames.DbcLayoutError("SpeedFeedback.Speed and CurrentCommand.IqRef must be the firmware's Q16")
        self.iq_shift = _bus_shift(self._cur, "Iq", Q_I)  # CurrentFeedback.Iq counts → Q16 A
        self.msg_cmd = self._cmd.new_message()
        self.msg_status = self._cst.new_message()
        self.status_every = max(1, round(self._cst.period_s / self.Ts))
        self.plant_heartbeat_ns = int(HEARTBEAT_TIMEOUT_PERIODS * frames.PLANT_STATUS.period_s * 1e9)
        stall = config.stall
        self.stall_at_k = round(stall[0] / self.Ts) if stall else -1
        self.stall_s = stall[1] if stall else 0.0
        # the process's stop signal (the node runner sets it): an injected stall longer than the
        # run still ends when the host stops the process, and the report is written
        self.abort: Callable[[], bool] = lambda: False
        # state
        self.state = NodeState.READY
        self.plant_state: int | None = None  # PlantStatus.State, as last received
        self.last_plant_status_ns = 0
        self.faults = 0
        self.last_k = -1  # newest sample processed
        self.cur_k = -1  # newest current-feedback sample
        self.iq_q16 = 0  # measured i_q, Q16 A
        self.samples = 0
        self.missing_current = 0
        self.rx_bad = 0
        self.rx_frames = 0
        self.rx_by_id: dict[int, int] = {}
        self.tx_errors = 0
        # end-to-end checks of the two feedback streams' sequence (canbus/e2e.py)
        self.speed_seq = SequenceWindow()
        self.current_seq = SequenceWindow()
        self.feedback_timeouts = 0
        self.rx_left_at_stop = 0  # frames still queued when the run stopped (never processed)
        self.rx_left_by_id: dict[str, int] = {}  # the same, by CAN ID
        self.status_counter = 0
        self.stop_requested = False
        self.run_control = RunControlGuard()  # the runner gives these the run key (canbus/auth.py)
        self.peer_status = StatusGuard(frames.PLANT_STATUS.frame_id)
        self.run_key: bytes | None = None  # signs ControllerStatus and CurrentCommand
        self.t0_ns = 0
        self.events: list[tuple[int, str]] = []

    # -- life of the node (emulator/runtime/runner.py) --------------------------------------------
    def prepare(self) -> None:
        """Warm the hot path (allocations, caches) on a throw-away controller, not the run's one."""
        warm = build_controller(self.config)
        for i in range(WARM_UP_STEPS):
            warm.step(i << 10, 0, 0)

    def start(self, t0_ns: int) -> None:
        """T0 [ns]: the send-time bookkeeping counts from it (0 in lockstep: no clock)."""
        self.t0_ns = t0_ns

    def finish(self) -> None:
        """The run is over: ControllerStatus says stopped."""
        self.state = NodeState.STOPPED
        self.send_status()

    def rehearsal_peer_frames(self, k: int) -> list[can.Message]:
        """The scratch plant of a rehearsal: CurrentFeedback then SpeedFeedback of sample k (0 A, 0 rad/s)."""
        cur, speed = self._cur.new_message(), self._speed.new_message()
        self._cur.struct.pack_into(cur.data, 0, k & frames.SEQ_MASK, 0, 0, NodeState.RUNNING, 0)
        self._speed.struct.pack_into(speed.data, 0, k & frames.SEQ_MASK, 0, 0)
        return [cur, speed]

    # -- frames ----------------------------------------------------------------------------------
    def on_frame(self, msg: can.Message, t_recv_ns: int) -> bool:
        """Process one received frame; True when it computed and published u_k (on SpeedFeedback k)."""
        self.rx_frames += 1
        fid = msg.arbitration_id
        self.rx_by_id[fid] = self.rx_by_id.get(fid, 0) + 1
        if fid == self._speed.frame_id:
            if msg.dlc != self._speed.dlc:
                self._bad()
                return False
            if self.replay is not None:  # a replay takes its samples from the record (replay_sample)
                return False
            seq, w_raw, _angle = self._speed.struct.unpack_from(msg.data)
            k = self.speed_seq.accept(seq)  # -1: stale, or a jump no real stream makes (counted)
            if k < 0:
                return False
            if self.cur_k != k:
                self.missing_current += 1
            return self._compute(k, w_raw, self.cur_k, self.iq_q16, t_recv_ns)
        if fid == self._cur.frame_id:
            if msg.dlc != self._cur.dlc:
                self._bad()
                return False
            seq, _id_raw, iq_raw, _state, _flags = self._cur.struct.unpack_from(msg.data)
            k = self.current_seq.accept(seq)
            if k >= 0:
                self.cur_k = k
                self.iq_q16 = iq_raw << self.iq_shift
        elif fid == frames.PLANT_STATUS.frame_id:
            if self.peer_status.accept(msg.data, msg.dlc):
                self.plant_state = msg.data[0]
                self.last_plant_status_ns = t_recv_ns
            else:
                self.rx_bad += 1  # not the run's plant (no run-key MAC) or a replay
        elif fid == frames.RUN_CONTROL.frame_id:
            if self.run_control.accept(msg.data, msg.dlc) and msg.data[0] == RunCommand.STOP:
                self.stop_requested = True
        else:
            self._bad()
        return False

    def _bad(self) -> None:
        self.rx_bad += 1
        self.faults |= _MALFORMED

    def replay_sample(self, k: int) -> bool:
        """A replay's step for sample k: the run answered it with these inputs, or never had it.

        The record gives the samples the run answered, in the order it answered them, and the
        speed and current it took from the bus for each (under injected faults a frame may have
        claimed another sample's number, so the frames alone could not say)."""
        inputs = self.replay.get(k) if self.replay is not None else None
        if inputs is None:
            return False
        w_raw, iq_k, iq_q16 = inputs
        return self._compute(k, w_raw, iq_k, iq_q16, 0)

    def _compute(self, k: int, w_raw: int, iq_k: int, iq_q16: int, t_recv_ns: int) -> bool:
        """Sample k: u_k from its speed and the current feedback of sample iq_k, sent with sequence k."""
        if k == self.stall_at_k:  # injected fault: the firmware hangs (e.g. a flash erase)
            self.events.append((k, f"injected controller stall {self.stall_s * 1e3:g} ms"))
            self.faults |= int(FaultBit.STALLED)
            end = time.monotonic() + self.stall_s
            while time.monotonic() < end and not self.abort():  # a stop signal ends the hang
                time.sleep(min(0.01, max(0.0, end - time.monotonic())))
        if self.state != _RUNNING:
            self.state = NodeState.RUNNING
            self.faults &= ~int(FaultBit.FEEDBACK_TIMEOUT)
        wref = self.ref.at(k)
        iqref = self.ctrl.step(wref, w_raw, iq_q16, self.ref.slope(k))
        pack_command(self.msg_cmd.data, self.run_key, k, iqref)  # iqref is clamped to ±i_max ≤ 100 A: fits IqRef
        sat = self.ctrl.sat_count
        self._send(self.msg_cmd, k)
        t_send = time.monotonic_ns() if self.t0_ns else 0
        self.last_k = k
        self.samples += 1
        if k % self.status_every == 0:
            self.send_status()
        if self.ring is not None:
            self._record(k, wref, iqref, w_raw, iq_q16, iq_k, sat, t_recv_ns, t_send)
        return True

    def _record(self, k: int, wref: int, iqref: int, w_raw: int, iq_q16: int, iq_k: int, sat: int,
                t_recv_ns: int, t_send: int) -> None:  # fmt: skip
        """Sample k's telemetry row: inputs used (the replay record), the firmware's fields, timing.

        One tuple, built in one expression (the per-sample cost of the recording: ~3 µs)."""
        t0 = self.t0_ns
        if t0:
            t_recv_us = (t_recv_ns - t0) * 1e-3
            t_send_us = (t_send - t0) * 1e-3
        else:  # lockstep: no clock
            t_recv_us = t_send_us = 0.0
        rejected = self.rx_bad + self.speed_seq.out_of_window + self.current_seq.out_of_window + self.run_control.rejected
        self.ring.write_row(k, (
            k * self.Ts, wref * _INV_Q16, iqref * _INV_Q16, iqref, w_raw, iq_q16, iq_k,
            *map(_mul, self.ctrl.telemetry(), self._tele_scale),
            sat, t_recv_us, t_send_us, t_send_us - t_recv_us, self.feedback_timeouts, rejected,
        ))  # fmt: skip

    def _send(self, msg: can.Message, k: int) -> None:
        inj = self.injector
        for m in inj.on_send(msg, k) if inj is not None else (msg,):
            try:
                self.bus.send(m)
            except can.CanError:
                self.tx_errors += 1

    def send_status(self) -> None:
        """ControllerStatus now: state, faults (heartbeat of the plant supervised here), counters."""
        self.status_counter = (self.status_counter + 1) & 0xFF
        sat = self.ctrl.sat_count
        faults = self.faults | (int(FaultBit.SATURATION) if sat else 0)
        if self.last_plant_status_ns and time.monotonic_ns() - self.last_plant_status_ns > self.plant_heartbeat_ns:
            faults |= int(FaultBit.HEARTBEAT_LOST)
        miss = min(self.missing_current + self.stale_samples + self.feedback_timeouts, 0xFF)  # saturating
        self._cst.struct.pack_into(self.msg_status.data, 0, self.state, faults, self.status_counter, miss, 0)
        sign(self.msg_status.data, self.run_key, self._cst.frame_id)
        self._send(self.msg_status, max(self.last_k, 0))

    def on_silence(self) -> None:
        """No feedback for longer than the timeout: safe state (nothing to answer), counted once.

        Not a fault when the plant said it stopped: the run is over.
        """
        if self.plant_state == NodeState.STOPPED:
            return
        if self.state == _RUNNING:
            self.state = NodeState.SAFE
            self.faults |= int(FaultBit.FEEDBACK_TIMEOUT)
            self.feedback_timeouts += 1
            self.events.append((self.last_k, "feedback timeout -> safe"))

    @property
    def stale_samples(self) -> int:
        """SpeedFeedback frames at or behind the newest sample answered (duplicates, reordered)."""
        return self.speed_seq.stale

    def counters(self) -> dict[str, Any]:
        inj = self.injector
        sat_counts = getattr(self.ctrl, "sat_counts", None)
        return {
            "samples": self.samples,
            "rx_frames": self.rx_frames,
            "rx_frames_by_id": {f"0x{i:03x}": n for i, n in sorted(self.rx_by_id.items())},
            "rx_bad": self.rx_bad,
            "missing_current_feedback": self.missing_current,
            "stale_samples": self.stale_samples,
            "rx_run_control_rejected": self.run_control.rejected,
            "rx_status_rejected": self.peer_status.rejected,
            "sequence_checks": {"SpeedFeedback": self.speed_seq.counters(),
                                "CurrentFeedback": self.current_seq.counters()},
            "feedback_timeouts": self.feedback_timeouts,
            "rx_left_at_stop": self.rx_left_at_stop,
            "rx_left_at_stop_by_id": dict(self.rx_left_by_id),
            "saturations": self.ctrl.sat_count,
            "iq_clamped_samples": getattr(self.ctrl, "clamp_count", 0),  # iq* at ±i_max (a designed limit)
            "saturations_by_site": dict(sat_counts) if sat_counts else {},
            "tx_dropped": getattr(self.bus, "tx_dropped", 0),
            "tx_errors": self.tx_errors,
            "faults_injected": dict(inj.counters) if inj is not None else {},
            "final_plant_state": self.plant_state,
            "events": [{"tick": k, "t": k * self.Ts, "text": s} for k, s in self.events],
        }
