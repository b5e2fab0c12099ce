"""The plant as a bus node: the tick contract of DESIGN.md §2 around :class:`~emulator.plant.Plant`.

:class:`PlantNode` holds everything that happens in one tick except waiting for it — publish
y_k, take the command answering y_(k-1), integrate, record — so that the paced process
(:func:`run_paced`, ``python -m emulator.plant_node``) and lockstep (emulator/lockstep.py) run
the same code. Drive states (PlantStatus.State): 2 running, 3 safe (watchdog tripped: current
command 0), 4 disabled (gates off after ``disable_after_ticks`` in safe), 5 stopped. Leaving
3/4 needs an explicit re-enable (RunControl Command = 3) and then a fresh command.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import can

from canbus import frames
from emulator.config import Scenario
from emulator.kernel import PHYS_COLUMNS
from emulator.plant import Plant
from emulator.realtime import Pacer, configure_process, monotonic_ns
from emulator.shm import FrameLog, RunClock

STATE_RUNNING, STATE_SAFE, STATE_DISABLED, STATE_STOPPED = 2, 3, 4, 5
FAULT_CMD_TIMEOUT, FAULT_HEARTBEAT_LOST, FAULT_MALFORMED, FAULT_OVERRUN = 0x01, 0x04, 0x08, 0x10
FLAG_VLIMIT, FLAG_CLAMP, FLAG_WATCHDOG = 0x01, 0x02, 0x04
RC_ENABLE, RC_STOP = 3, 2
CMD_MEMORY = 32  # received commands kept, in ticks (a command older than this is never applied)

PLANT_COLUMNS = [
    "k", "t", *PHYS_COLUMNS,  # x_k, the voltages and torque over tick k, the sample y_k (the kernel's)
    "iq_cmd", "u_limit", "T_L", "cmd_seq", "late",
    "drive_state", "lateness_us", "exec_us", "missed_periods", "overruns", "rx_frames", "rx_bad",
    "tx_dropped", "faults_injected", "t_start_us", "fb_status",
    "tx_0x110", "tx_0x120", "tx_0x701", "rx_0x100", "rx_0x702",  # cumulative frames per CAN ID
]  # fmt: skip


def injected_total(inj: Any) -> int:
    """Faults a FaultInjector has injected so far (drops, delays, stalls, corruptions)."""
    return sum(v for key, v in inj.counters.items() if key not in ("offered", "sent"))


class PlantNode:
    """One plant on one bus; call :meth:`tick_io` then :meth:`advance` once per tick."""

    columns = PLANT_COLUMNS  # of its telemetry ring (as ControllerNode.columns)

    def __init__(
        self,
        sc: Scenario,
        bus: can.BusABC,
        *,
        ring: Any = None,
        frame_log: FrameLog | None = None,
        injector: Any = None,
        replay_cmd_seq: list[int] | None = None,
        replay_reenable: set[int] | None = None,
    ) -> None:
        self.sc = sc
        self.bus = bus
        self.plant = Plant(sc)
        self.Ts = sc.control_period
        self.ring = ring
        self.log = frame_log
        self.injector = injector
        self.replay = replay_cmd_seq
        self.replay_reenable = replay_reenable or set()
        self.status_every = max(1, round(0.1 / self.Ts))  # 10 Hz heartbeat
        self.heartbeat_timeout_ticks = max(1, round(0.35 / self.Ts))
        self.watchdog_ticks = sc.drive.watchdog_ticks
        self.disable_after = sc.drive.disable_after_ticks
        self.iq_scale = 1.0 / 65536.0  # CurrentCommand.IqRef: Q16 A

        self._speed = frames.SPEED_FEEDBACK
        self._cur = frames.CURRENT_FEEDBACK
        self._cmd = frames.CURRENT_COMMAND
        self._pst = frames.PLANT_STATUS
        self.msg_speed = self._speed.new_message()
        self.msg_cur = self._cur.new_message()
        self.msg_status = self._pst.new_message()

        # command handling
        self.cmds: dict[int, int] = {}  # received commands: k answered -> IqRef raw (Q16)
        self.cmd_seq = -1  # k of the command applied now (-1: none yet)
        self.cmd_raw = 0
        self.newest_seq = -1
        self.ticks_without_cmd = 0
        # drive state machine
        self.state = STATE_RUNNING
        self.safe_since = -1
        self.reenable_requested = False
        self.faults = 0
        self.events: list[tuple[int, str]] = []  # (tick, text): watchdog trips, re-enables, ...
        self.last_ctrl_status_k = 0
        # counters
        self.late_commands = 0
        self.rx_cmd_frames = 0
        self.rx_status_frames = 0
        self.tx_status_frames = 0
        self.rx_frames = 0
        self.rx_bad = 0
        self.rx_unknown = 0
        self.rx_stale = 0
        self.status_counter = 0
        self.tx_errors = 0
        self.missed_periods = 0
        self.overruns = 0
        self.stop_requested = False
        self.t0_ns = 0
        # per-tick values kept between tick_io and record
        self._late = 0
        self._flags = 0  # kernel flags of the last tick: 1 voltage-limited, 2 command clamped
        self._fb_status = 0
        self.v_limit = self.plant.v_limit
        self.T_L = self.plant.T_L
        self.feedback_rebuilt = injector is None  # the rule of emulator.collect: see faults_active()
        dropped = getattr(bus, "tx_dropped", None)
        self.bus_tx_dropped = (lambda: bus.tx_dropped) if dropped is not None else (lambda: 0)

    # -- bus helpers -----------------------------------------------------------------------------
    def _send(self, msg: can.Message, k: int, t_s: float, rebuilt: bool = False) -> None:
        """Send (through the fault injector, if any) and log the frames that went out.

        ``rebuilt``: bus.blf gets this frame from the telemetry after the run (the feedback frames
        when no fault is injected: see emulator/collect.py), so it is not logged here.
        """
        inj = self.injector
        log = None if rebuilt else self.log
        for m in inj.on_send(msg, k) if inj is not None else (msg,):
            try:
                self.bus.send(m)
            except can.CanError:
                self.tx_errors += 1
                continue
            if log is not None:
                log.append(t_s, m.arbitration_id, m.data[: m.dlc], 0)

    # -- DESIGN.md §2 steps 1 and 2 ---------------------------------------------------------------
    def tick_io(self, k: int, t_s: float) -> None:
        """Publish y_k, then take the command answering y_(k-1) (hold it and count if late)."""
        self.publish(k, t_s)
        self.take_command(k, t_s)

    def publish(self, k: int, t_s: float) -> None:
        """DESIGN.md §2 step 1: send the sample y_k (current feedback, then speed feedback)."""
        y = self.plant.sample(k)
        seq = k & 0xFFFF
        f = self._flags
        flags = (FLAG_VLIMIT if f & 1 else 0) | (FLAG_CLAMP if f & 2 else 0)
        state = self.state
        if state != STATE_RUNNING:
            flags |= FLAG_WATCHDOG
        self._fb_status = (state << 8) | flags
        self._cur.struct.pack_into(self.msg_cur.data, 0, seq, y[2], y[3], state, flags)
        self._speed.struct.pack_into(self.msg_speed.data, 0, seq, y[0], y[1])
        # current feedback first: the controller computes when the speed frame of k arrives
        self._send(self.msg_cur, k, t_s, self.feedback_rebuilt)
        self._send(self.msg_speed, k, t_s, self.feedback_rebuilt)

    def take_command(self, k: int, t_s: float) -> None:
        """DESIGN.md §2 step 2: take what arrived, choose the command answering y_(k-1) (or hold
        the last one and count a late command); the 10 Hz status frame goes out here.

        When :meth:`receive_early` already took that command, nothing is left to receive: frames
        queued behind it are taken in the next tick's early phase.
        """
        if self.newest_seq < k - 1:
            self._drain(k, t_s)
        self._choose_command(k)
        if k % self.status_every == 0:
            self._send_status(k, t_s)

    def receive_early(self, k: int) -> bool:
        """Take the frames that arrived before tick k starts (polled while waiting for t_k);
        True once the command answering y_(k-1) is in.

        The same receive path as :meth:`take_command`, only earlier: the command is still chosen
        at t_k from everything that arrived by then, so lockstep replays the run unchanged; the
        tick itself is left no frame to decode in the normal case.
        """
        self._drain(k, (monotonic_ns() - self.t0_ns) * 1e-9)
        return self.newest_seq >= k - 1

    def _drain(self, k: int, t_s: float) -> None:
        """Take the queued frames until the command answering y_(k-1) or an empty queue.

        Frames queued behind that command (heartbeats, run control) are taken at the next tick:
        one receive poll less per tick in the normal case.
        """
        recv = self.bus.recv
        cmd_id = self._cmd.frame_id
        unpack = self._cmd.struct.unpack_from
        log = self.log
        target = k - 1
        while True:
            msg = recv(0.0)
            if msg is None:
                return
            self.rx_frames += 1
            fid = msg.arbitration_id
            if log is not None:
                log.append(t_s, fid, msg.data, 1)
            if fid == cmd_id:
                self.rx_cmd_frames += 1
                if msg.dlc != 8 or msg.is_extended_id:
                    self.rx_bad += 1
                    self.faults |= FAULT_MALFORMED
                    continue
                seq, iq_raw, _flags, _sat = unpack(msg.data)
                kc = frames.seq_unwrap(target, seq)
                if kc > k or kc < 0 or kc <= k - CMD_MEMORY:  # future or ancient sample: corrupt counter
                    self.rx_bad += 1
                    self.faults |= FAULT_MALFORMED
                    continue
                if kc in self.cmds or kc <= self.cmd_seq:
                    self.rx_stale += 1  # duplicate, or older than the one applied
                    if kc in self.cmds:
                        continue
                self.cmds[kc] = iq_raw
                if kc > self.newest_seq:
                    self.newest_seq = kc
                if kc == target:
                    return
            else:
                self._other_frame(k, fid, msg)

    def _other_frame(self, k: int, fid: int, msg: can.Message) -> None:
        """A received frame that is not a current command: heartbeat, run control or foreign."""
        if fid == frames.CONTROLLER_STATUS.frame_id:
            self.rx_status_frames += 1
            self.last_ctrl_status_k = k
        elif fid == frames.RUN_CONTROL.frame_id:
            if msg.dlc >= 1:
                cmd = msg.data[0]
                if cmd == RC_ENABLE:
                    self.reenable_requested = True
                elif cmd == RC_STOP:
                    self.stop_requested = True
        elif fid in (frames.SPEED_FEEDBACK.frame_id, frames.CURRENT_FEEDBACK.frame_id, self._pst.frame_id):
            self.rx_bad += 1  # another node speaking with the plant's IDs
        else:
            self.rx_unknown += 1
            self.rx_bad += 1

    def _choose_command(self, k: int) -> None:
        target = k - 1
        before = self.cmd_seq
        if self.replay_reenable and k in self.replay_reenable:  # the host's re-enable, at the tick it took effect
            self.reenable_requested = True
        newest = self.newest_seq
        if self.replay is not None:  # lockstep replay of a real-time run: the recorded choice
            seq = self.replay[k]
            if seq > before and seq in self.cmds:
                self._apply(seq)
        elif newest > before:
            # the newest command answering a published sample: normally exactly y_(k-1)
            if newest <= target:
                self._apply(newest)
            else:
                older = [s for s in self.cmds if before < s <= target]
                if older:
                    self._apply(max(older))
        now = self.cmd_seq
        self._late = late = 0 if (now == target or k == 0) else 1
        if late:
            self.late_commands += 1
        self._watchdog(k, now != before)
        self.cmds.pop(k - CMD_MEMORY, None)  # O(1) pruning: commands older than this are useless

    def _apply(self, seq: int) -> None:
        self.cmd_seq = seq
        self.cmd_raw = self.cmds[seq]

    def _watchdog(self, k: int, new_command: bool) -> None:
        """Command timeout → safe → disabled; heartbeat supervision of the controller."""
        if k == 0:
            return
        if new_command:
            self.ticks_without_cmd = 0
        else:
            self.ticks_without_cmd += 1
        if self.state != STATE_RUNNING or not new_command:  # the common case skips all of this
            self._drive_state_machine(k, new_command)
        if k - self.last_ctrl_status_k > self.heartbeat_timeout_ticks:
            self.faults |= FAULT_HEARTBEAT_LOST
        elif self.faults & FAULT_HEARTBEAT_LOST:
            self.faults &= ~FAULT_HEARTBEAT_LOST

    def _drive_state_machine(self, k: int, new_command: bool) -> None:
        if self.state == STATE_RUNNING and self.ticks_without_cmd >= self.watchdog_ticks:
            self.state = STATE_SAFE
            self.safe_since = k
            self.faults |= FAULT_CMD_TIMEOUT
            self.events.append(
                (k, f"watchdog: no valid command for {self.ticks_without_cmd} ticks -> safe (iq*=0)")
            )
        elif self.state == STATE_SAFE and k - self.safe_since >= self.disable_after:
            self.state = STATE_DISABLED
            self.events.append((k, "watchdog: still no command -> drive disabled (gates off)"))
        if self.state in (STATE_SAFE, STATE_DISABLED) and self.reenable_requested and new_command:
            self.state = STATE_RUNNING
            self.reenable_requested = False
            self.faults &= ~FAULT_CMD_TIMEOUT
            self.events.append((k, "re-enabled by host"))

    def _send_status(self, k: int, t_s: float) -> None:
        self.status_counter = (self.status_counter + 1) & 0xFF
        sat = min(self.plant.clamp_count + self.plant.sensors.clips, 0xFFFF)
        miss = min(self.late_commands + self.overruns, 0xFFFF)
        faults = self.faults | (FAULT_OVERRUN if self.overruns else 0)
        self._pst.struct.pack_into(
            self.msg_status.data, 0, self.state, faults, self.status_counter, 0, sat, miss
        )
        self._send(self.msg_status, k, t_s)
        self.tx_status_frames += 1

    # -- DESIGN.md §2 steps 3 and 4 ---------------------------------------------------------------
    def advance(self, k: int) -> None:
        """Integrate x_k → x_(k+1) with the chosen command held (0 in safe state)."""
        state = self.state
        iq = self.cmd_raw * self.iq_scale if state == STATE_RUNNING else 0.0
        self._flags = self.plant.advance(k, iq, state != STATE_DISABLED)

    def record(self, k: int, t_s: float, lateness_us: float, exec_us: float, t_start_us: float) -> None:
        """Write tick k's telemetry row (state x_k, inputs held over the tick, raw frames, timing)."""
        if self.ring is None:
            return
        inj = self.injector
        state = self.state
        self.ring.write_row(
            k,
            (
                t_s, *self.plant.phys.tolist(),
                self.cmd_raw * self.iq_scale if state == STATE_RUNNING else 0.0, self.v_limit, self.T_L[k],
                self.cmd_seq, self._late, state, lateness_us, exec_us, self.missed_periods,
                self.overruns, self.rx_frames, self.rx_bad,
                self.bus_tx_dropped() + self.tx_errors,
                injected_total(inj) if inj is not None else 0,
                t_start_us, self._fb_status,
                k + 1, k + 1, self.tx_status_frames, self.rx_cmd_frames, self.rx_status_frames,
            ),
        )  # fmt: skip

    def counters(self) -> dict[str, Any]:
        inj = self.injector
        return {
            "late_commands": self.late_commands,
            "rx_frames": self.rx_frames,
            "rx_bad": self.rx_bad,
            "rx_unknown_id": self.rx_unknown,
            "rx_stale_or_duplicate": self.rx_stale,
            "tx_errors": self.tx_errors,
            "tx_dropped": getattr(self.bus, "tx_dropped", 0),
            "current_cmd_clamped_ticks": self.plant.clamp_count,
            "voltage_limited_ticks": self.plant.vlimit_count,
            "adc_clips": self.plant.sensors.clips,
            "faults_injected": dict(inj.counters) if inj is not None else {},
            "final_state": self.state,
            "events": [{"tick": k, "t": k * self.Ts, "text": s} for k, s in self.events],
        }


# -------------------------------------------------------------------------------------------------
# The paced process
# -------------------------------------------------------------------------------------------------


def run_paced(node: PlantNode, clock: RunClock, n_ticks: int, spin_us: float) -> str:
    """Run the plant on wall-clock time until n_ticks, a stop request or a signal; returns why."""
    period_ns = int(round(node.Ts * 1e9))
    t0 = clock["t0_ns"]
    node.t0_ns = t0
    pacer = Pacer(t0, period_ns, int(spin_us * 1000))
    stop_slot = clock.a
    i_stop = RunClock.SLOTS["stop"]
    i_skip = RunClock.SLOTS["skipped"]
    i_k = RunClock.SLOTS["plant_k"]
    i_re = RunClock.SLOTS["reenable"]
    i_ds = RunClock.SLOTS["drive_state"]
    reenable_seen = 0
    receive_early = node.receive_early
    reason = "completed"
    for k in range(n_ticks):
        if stop_slot[i_stop] or node.stop_requested or _signalled:
            reason = "stopped" if not _signalled else "interrupted"
            break
        start, late, skip = pacer.start_tick(k, (lambda k=k: receive_early(k)) if k else None)
        if skip:
            node.missed_periods += skip
            stop_slot[i_skip] = pacer.skipped
        t_s = k * node.Ts
        t_rel = (start - t0) * 1e-9
        node.publish(k, t_rel)
        node.take_command(k, t_rel)
        node.advance(k)
        end = monotonic_ns()
        if end > pacer.deadline(k) + period_ns:
            node.overruns += 1
        node.record(k, t_s, late * 1e-3, (end - start) * 1e-3, (start - t0) * 1e-3)
        stop_slot[i_k] = k + 1
        if node.state != stop_slot[i_ds]:
            stop_slot[i_ds] = node.state
        if stop_slot[i_re] != reenable_seen:
            reenable_seen = int(stop_slot[i_re])
            node.reenable_requested = True
    return reason


REHEARSAL_GUARD_NS = 300_000  # [ns] both nodes' rehearsals end this long (3 periods at 10 kHz) before T0

_signalled = False


def _on_signal(signum: int, _frame: Any) -> None:
    global _signalled
    _signalled = True


def main(argv: list[str] | None = None) -> int:
    """Entry of the plant process: ``python -m emulator.plant_node --spec JSON``."""
    from canbus.bus import refresh_peers
    from emulator import kernel
    from emulator.node_process import start_node
    from emulator.rehearsal import Rehearsal, close_scratch, scratch_interface

    st = start_node(argv, "pmsm-hil plant process (started by `pmsm-hil run`)", "plant_ring", _on_signal)
    spec, sc, clock, ring, bus = st.spec, st.scenario, st.clock, st.ring, st.bus
    flog = FrameLog.attach(spec["frame_log"])
    injector = _make_injector(sc, "plant")
    node = PlantNode(sc, bus, ring=ring, frame_log=flog, injector=injector)
    kernel.warm_up()
    scratch: Rehearsal | None = None
    sched: dict[str, Any] = {}
    reason = "stopped"
    rehearsal: dict[str, Any] = {}
    try:
        scratch = Rehearsal(sc, scratch_interface(bus)) if sc.realtime.rehearse else None  # built now: T0 is ~50 ms ahead
        ring.prefault()  # buffers preallocated *and* mapped: no page fault in the loop
        flog.prefault()
        sched = configure_process(cpu=spec.get("cpu"), fifo_priority=80 if sc.realtime.sched_fifo else None)
        clock["plant_pid"] = sched["pid"]
        clock["plant_ready"] = 1
        while clock["t0_ns"] == 0 and not clock["stop"] and not _signalled:
            import time

            time.sleep(0.001)
        if clock["t0_ns"]:
            print(
                f"plant: running {sc.n_ticks} ticks of {sc.control_period * 1e6:g} us, sched {sched}",
                flush=True,
            )
            if scratch is not None:
                rehearsal = scratch.run(clock["t0_ns"] - REHEARSAL_GUARD_NS, spin_us=sc.realtime.spin_us)
            refresh_peers(bus)  # unixcan: scan the peer folder now, not in tick 0's first send
            reason = run_paced(node, clock, sc.n_ticks, sc.realtime.spin_us)
    finally:
        ring.close_writer()
        node.state = STATE_STOPPED
        report = {
            "reason": reason,
            "sched": sched,
            "rehearsal": rehearsal,
            "counters": node.counters(),
            "frame_log_overflow": flog.overflow,
        }
        with open(spec["plant_report"], "w") as f:
            json.dump(report, f)
        bus.shutdown()
        close_scratch(scratch, "plant")
    return 0 if reason in ("completed", "stopped") else 130


def faults_active(sc: Scenario) -> bool:
    """True when the scenario injects bus faults (then every transmitted frame is logged as sent;
    otherwise the plant's feedback frames are rebuilt from the telemetry after the run)."""
    f = sc.faults
    return bool(f.drop_probability or f.corrupt_probability or (f.extra_delay_ticks and f.delay_probability))


def _make_injector(sc: Scenario, who: str) -> Any:
    """A FaultInjector for this node's transmissions, or None when no fault is configured."""
    f = sc.faults
    if not faults_active(sc):
        return None
    from canbus.faults import FaultInjector

    cfg = f.model_dump(mode="json")
    cfg.pop("controller_stall", None)  # a real stall of the controller process (firmware_model/node.py)
    cfg.pop("seed", None)
    if cfg.get("frames") is None:
        cfg.pop("frames", None)
    seed = f.seed + (0 if who == "plant" else 1)
    return FaultInjector(cfg, seed)


if __name__ == "__main__":
    sys.exit(main())
