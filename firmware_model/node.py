"""The controller as a bus node: receive y_k, compute u_k, publish it with sequence k.

This is the firmware's "scheduler": the speed-loop task is triggered by the arrival of the
SpeedFeedback frame of sample k (the CurrentFeedback frame of the same sample is sent first by
the plant; if it is missing the last one is held and counted). Its deadline is t_(k+1).
:class:`ControllerNode` is shared by the paced process (``python -m firmware_model.node``) and
lockstep. Only integers cross into the controller (``ctrl.step`` takes raw Q16 values).

Controller states (ControllerStatus.State): 1 ready (no feedback yet), 2 running,
3 safe (feedback timeout: nothing to answer), 5 stopped.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import can

from canbus import frames
from emulator.config import Scenario

STATE_READY, STATE_RUNNING, STATE_SAFE, STATE_STOPPED = 1, 2, 3, 5
FAULT_FEEDBACK_TIMEOUT, FAULT_HEARTBEAT_LOST, FAULT_MALFORMED, FAULT_SAT, FAULT_STALLED = (
    0x02,
    0x04,
    0x08,
    0x20,
    0x40,
)
FLAG_CLAMPED, FLAG_SAFE, FLAG_ESO = 0x01, 0x02, 0x04
RC_STOP = 2

BASE_COLUMNS = ["k", "t", "w_ref", "iq_ref", "iqref_raw", "w_raw", "iq_raw_used", "iq_seq_used"]
TAIL_COLUMNS = ["sat_count", "t_recv_us", "t_send_us", "exec_us", "feedback_timeouts", "rx_bad"]


def controller_columns(ctrl: Any) -> list[str]:
    """Ring columns of the controller: base, the firmware's telemetry fields, timing."""
    return BASE_COLUMNS + [f for f in ctrl.TELEMETRY_FIELDS if f not in BASE_COLUMNS] + TAIL_COLUMNS


def build_controller(sc: Scenario) -> Any:
    """The fixed-point controller the scenario asks for."""
    from firmware_model import make_controller

    motor = sc.motor.model_dump()  # R, L, psi_f, p, J, B [SI]
    cfg = sc.controller.model_dump(mode="json")
    return make_controller(
        sc.controller.name, cfg, motor, sc.control_period, sc.drive.i_max, arithmetic="fixed"
    )


class ControllerNode:
    """One controller on one bus; feed it every received frame with :meth:`handle`."""

    def __init__(
        self,
        sc: Scenario,
        bus: can.BusABC,
        *,
        ring: Any = None,
        injector: Any = None,
        replay: dict[int, int] | None = None,
    ) -> None:
        self.sc = sc
        self.bus = bus
        self.Ts = sc.control_period
        from firmware_model.reference import ReferenceGenerator

        self.ctrl = build_controller(sc)
        self.ref = ReferenceGenerator([(s.t, s.w) for s in sc.reference.steps], self.Ts, sc.reference.rate)
        self.ring = ring
        self.injector = injector
        self.replay = replay  # k -> k of the current frame used, for the samples to process
        self.columns = controller_columns(self.ctrl)
        fields = list(self.ctrl.TELEMETRY_FIELDS)
        scale = list(self.ctrl.TELEMETRY_SCALE)
        self._tele = [
            (fields.index(c), scale[fields.index(c)])
            for c in self.columns[len(BASE_COLUMNS) : -len(TAIL_COLUMNS)]
        ]
        self._cmd = frames.CURRENT_COMMAND
        self._speed = frames.SPEED_FEEDBACK
        self._cur = frames.CURRENT_FEEDBACK
        self._cst = frames.CONTROLLER_STATUS
        self.msg_cmd = self._cmd.new_message()
        self.msg_status = self._cst.new_message()
        self.i_max_q16 = int(round(sc.drive.i_max * 65536))
        self.eso_flag = FLAG_ESO if sc.controller.eso.enabled else 0
        self.status_every = max(1, round(0.1 / self.Ts))
        stall = sc.faults.controller_stall
        self.stall_at_k = round(stall.at_s / self.Ts) if stall else -1
        self.stall_s = stall.duration_ms * 1e-3 if stall else 0.0
        # state
        self.state = STATE_READY
        self.faults = 0
        self.last_k = -1  # newest sample processed
        self.cur_k = -1  # newest current-feedback sample
        self.iq_q16 = 0  # measured i_q, Q16 A (ADC Q11 << 5)
        self.cur_store: dict[int, int] = {}  # k -> iq Q16, for replay
        self.samples = 0
        self.missing_current = 0
        self.rx_bad = 0
        self.rx_frames = 0
        self.tx_errors = 0
        self.stale_samples = 0
        self.feedback_timeouts = 0
        self.rx_left_at_stop = 0  # frames still queued when the run stopped (never processed)
        self.status_counter = 0
        self.stop_requested = False
        self.t0_ns = 0
        self.events: list[tuple[int, str]] = []

    def handle(self, msg: can.Message, t_recv_ns: int) -> None:
        """Process one received frame; computes and publishes u_k on SpeedFeedback of sample k."""
        self.rx_frames += 1
        fid = msg.arbitration_id
        if fid == self._speed.frame_id:
            if msg.dlc != 8:
                self._bad()
                return
            seq, w_raw, _angle = self._speed.struct.unpack_from(msg.data)
            k = frames.seq_unwrap(self.last_k, seq) if self.last_k >= 0 else seq
            if k <= self.last_k:
                self.stale_samples += 1
                return
            self._compute(k, w_raw, t_recv_ns)
        elif fid == self._cur.frame_id:
            if msg.dlc != 8:
                self._bad()
                return
            seq, _id_raw, iq_raw, _state, _flags = self._cur.struct.unpack_from(msg.data)
            ref = self.cur_k if self.cur_k >= 0 else self.last_k
            k = frames.seq_unwrap(ref, seq) if ref >= 0 else seq
            if k > self.cur_k:
                self.cur_k = k
                self.iq_q16 = iq_raw << 5  # Q4.11 → Q16.16
                if self.replay is not None:
                    self.cur_store[k] = self.iq_q16
        elif fid == frames.RUN_CONTROL.frame_id:
            if msg.dlc >= 1 and msg.data[0] == RC_STOP:
                self.stop_requested = True
        elif fid == frames.PLANT_STATUS.frame_id:
            pass
        else:
            self._bad()

    def _bad(self) -> None:
        self.rx_bad += 1
        self.faults |= FAULT_MALFORMED

    def _compute(self, k: int, w_raw: int, t_recv_ns: int) -> None:
        if self.replay is not None:
            if k not in self.replay:  # the real-time run never processed this sample
                self.last_k = k
                return
            iq_k = self.replay[k]
            iq_q16 = self.cur_store.get(iq_k, 0) if iq_k >= 0 else 0
        else:
            iq_k = self.cur_k
            iq_q16 = self.iq_q16
            if self.cur_k != k:
                self.missing_current += 1
        if k == self.stall_at_k:  # injected fault: the firmware hangs (e.g. a flash erase)
            self.events.append((k, f"injected controller stall {self.stall_s * 1e3:g} ms"))
            self.faults |= FAULT_STALLED
            time.sleep(self.stall_s)
        self.state = STATE_RUNNING
        self.faults &= ~FAULT_FEEDBACK_TIMEOUT
        wref = self.ref.at(k)
        iqref = self.ctrl.step(wref, w_raw, iq_q16, self.ref.slope(k))
        flags = self.eso_flag | (FLAG_CLAMPED if iqref >= self.i_max_q16 or iqref <= -self.i_max_q16 else 0)
        sat = self.ctrl.sat_count
        self._cmd.struct.pack_into(self.msg_cmd.data, 0, k & 0xFFFF, iqref, flags, sat if sat < 255 else 255)
        self._send(self.msg_cmd, k)
        t_send = time.monotonic_ns() if self.t0_ns else 0
        self.last_k = k
        self.samples += 1
        if k % self.status_every == 0:
            self.send_status(k)
        if self.ring is not None:
            tel = self.ctrl.telemetry()
            t0 = self.t0_ns
            row = [k * self.Ts, wref / 65536.0, iqref / 65536.0, iqref, w_raw, iq_q16, iq_k]
            row += [tel[i] * s for i, s in self._tele]
            t_recv_us = (t_recv_ns - t0) * 1e-3 if t0 else 0.0
            t_send_us = (t_send - t0) * 1e-3 if t0 else 0.0
            row += [sat, t_recv_us, t_send_us, t_send_us - t_recv_us, self.feedback_timeouts, self.rx_bad]
            self.ring.write_row(k, row)

    def _send(self, msg: can.Message, k: int) -> None:
        inj = self.injector
        for m in inj.on_send(msg, k) if inj is not None else (msg,):
            try:
                self.bus.send(m)
            except can.CanError:
                self.tx_errors += 1

    def send_status(self, k: int) -> None:
        self.status_counter = (self.status_counter + 1) & 0xFF
        sat = self.ctrl.sat_count
        faults = self.faults | (FAULT_SAT if sat else 0)
        miss = min(self.missing_current + self.stale_samples + self.feedback_timeouts, 0xFFFF)
        self._cst.struct.pack_into(
            self.msg_status.data, 0, self.state, faults, self.status_counter, 0, min(sat, 0xFFFF), miss
        )
        self._send(self.msg_status, k)

    def feedback_timeout(self) -> None:
        """No feedback for longer than the timeout: safe state (nothing to answer), counted once."""
        if self.last_k >= self.sc.n_ticks - 1:
            return  # the run is over: silence is expected, not a fault
        if self.state == STATE_RUNNING:
            self.state = STATE_SAFE
            self.faults |= FAULT_FEEDBACK_TIMEOUT
            self.feedback_timeouts += 1
            self.events.append((self.last_k, "feedback timeout -> safe"))

    def counters(self) -> dict[str, Any]:
        inj = self.injector
        sat_counts = getattr(self.ctrl, "sat_counts", None)
        return {
            "samples": self.samples,
            "rx_frames": self.rx_frames,
            "rx_bad": self.rx_bad,
            "missing_current_feedback": self.missing_current,
            "stale_samples": self.stale_samples,
            "feedback_timeouts": self.feedback_timeouts,
            "rx_left_at_stop": self.rx_left_at_stop,
            "saturations": self.ctrl.sat_count,
            "saturations_by_site": dict(sat_counts) if sat_counts else {},
            "tx_dropped": getattr(self.bus, "tx_dropped", 0),
            "tx_errors": self.tx_errors,
            "faults_injected": dict(inj.counters) if inj is not None else {},
            "events": [{"tick": k, "t": k * self.Ts, "text": s} for k, s in self.events],
        }


# -------------------------------------------------------------------------------------------------
# The controller process
# -------------------------------------------------------------------------------------------------

_signalled = False


def _on_signal(signum: int, _frame: Any) -> None:
    global _signalled
    _signalled = True


POLL_GUARD_NS = 8_000  # wake this long before a sample is due, then poll for it (it arrives ~13 µs after)
SPIN_STATUS_EVERY_NS = 100_000_000


def serve(node: ControllerNode, clock: Any, feedback_timeout_s: float, plant_lost_s: float) -> str:
    """Receive and answer until stopped; returns why it ended.

    The controller knows when sample k is due (t_k = T0 + (k + skipped)·Ts, the plant's skipped
    periods being in the run clock), so it sleeps until just before t_k and then polls its socket:
    the frame is picked up within µs of its arrival without a cross-CPU wake-up (~70 µs on this
    VM). When nothing arrives for a whole period it falls back to a blocking receive with the
    feedback timeout (safe state, plant supervision).
    """
    import os

    recv = node.bus.recv
    handle = node.handle
    mono = time.monotonic_ns
    sleep = time.sleep
    last_rx = mono()
    last_status = last_rx
    i_stop = clock.SLOTS["stop"]
    i_skip = clock.SLOTS["skipped"]
    a = clock.a
    t0 = node.t0_ns
    Ts_ns = int(round(node.Ts * 1e9))
    while True:
        msg = recv(0.0)
        now = mono()
        if msg is not None:
            handle(msg, now)
            last_rx = now
            if a[i_stop] or _signalled or node.stop_requested:
                return "interrupted" if _signalled else "stopped"
            continue
        due = t0 + (node.last_k + 1 + int(a[i_skip])) * Ts_ns
        if due - now > POLL_GUARD_NS:
            sleep((due - now - POLL_GUARD_NS) * 1e-9)
        elif now - due < Ts_ns:
            pass  # poll: y_k is on its way
        else:
            msg = recv(feedback_timeout_s)
            now = mono()
            if msg is not None:
                handle(msg, now)
                last_rx = now
            else:
                if node.state == STATE_RUNNING:
                    node.feedback_timeout()
                if now - last_status > SPIN_STATUS_EVERY_NS:
                    node.send_status(node.last_k)
                    last_status = now
                if (now - last_rx) * 1e-9 > plant_lost_s:
                    pid = clock["plant_pid"]
                    alive = True
                    if pid:
                        try:
                            os.kill(pid, 0)
                        except ProcessLookupError:
                            alive = False
                    if not alive:
                        return "plant lost"
        if a[i_stop] or _signalled or node.stop_requested:
            return "interrupted" if _signalled else "stopped"


def drain(bus: can.BusABC, limit: int = 100_000) -> int:
    """Read and count the frames still queued on ``bus`` (at most ``limit``), without processing them.

    Called once the run has stopped: a controller that fell behind leaves its backlog there, and
    those samples are unanswered in signals.parquet; faults.json says how many frames that was.
    """
    n = 0
    while n < limit and bus.recv(0.0) is not None:
        n += 1
    return n


def main(argv: list[str] | None = None) -> int:
    """Entry of the controller process: ``python -m firmware_model.node --spec JSON``."""
    from canbus.bus import refresh_peers
    from emulator.node_process import start_node
    from emulator.plant_node import REHEARSAL_GUARD_NS, _make_injector
    from emulator.realtime import configure_process
    from emulator.rehearsal import ControllerRehearsal, close_scratch, scratch_interface

    st = start_node(argv, "pmsm-hil controller process (started by `pmsm-hil run`)", "ctrl_ring", _on_signal)
    spec, sc, clock, ring, bus = st.spec, st.scenario, st.clock, st.ring, st.bus
    node = ControllerNode(sc, bus, ring=ring, injector=_make_injector(sc, "controller"))
    # warm the hot path (allocations, caches) on a throw-away controller, not the run's one
    warm = build_controller(sc)
    for i in range(200):
        warm.step(i << 10, 0, 0)
    scratch: ControllerRehearsal | None = None
    sched: dict[str, Any] = {}
    reason = "stopped"
    rehearsal: dict[str, Any] = {}
    try:
        scratch = ControllerRehearsal(sc, scratch_interface(bus)) if sc.realtime.rehearse else None
        ring.prefault()
        sched = configure_process(cpu=spec.get("ctrl_cpu", spec.get("cpu")), fifo_priority=80 if sc.realtime.sched_fifo else None)
        clock["ctrl_pid"] = sched["pid"]
        clock["ctrl_ready"] = 1
        while clock["t0_ns"] == 0 and not clock["stop"] and not _signalled:
            time.sleep(0.001)
        node.t0_ns = clock["t0_ns"]
        if node.t0_ns:
            if scratch is not None:  # sample 0 is due at T0: stop a few periods before it
                rehearsal = scratch.run(node.t0_ns - REHEARSAL_GUARD_NS)
            refresh_peers(bus)  # unixcan: scan the peer folder now, not in sample 0's send
            timeout = max(10 * sc.control_period, 0.002)
            reason = serve(node, clock, timeout, plant_lost_s=0.5)
            node.rx_left_at_stop = drain(bus)
    finally:
        ring.close_writer()
        node.state = STATE_STOPPED
        report = {"reason": reason, "sched": sched, "rehearsal": rehearsal, "counters": node.counters()}
        with open(spec["ctrl_report"], "w") as f:
            json.dump(report, f)
        bus.shutdown()
        close_scratch(scratch, "controller")
    if reason == "plant lost":
        print(
            "controller: no feedback for 0.5 s and the plant process is gone; stopped cleanly",
            file=sys.stderr,
        )
        return 4
    return 0 if reason == "stopped" else 130


if __name__ == "__main__":
    sys.exit(main())
