"""The plant as a bus node: the tick contract of docs/design.md around :class:`~emulator.physics.plant.Plant`.

:class:`PlantNode` holds everything that happens in one tick except waiting for it — publish y_k,
take the command answering y_(k-1), integrate, record — so that the real-time run, its rehearsal
and lockstep step the same code (:func:`emulator.runtime.ticks.run_ticks`).

Its drive's state is PlantStatus.State (canbus.frames.NodeState, the DBC's value table): ready
until T0, running, safe (the watchdog tripped: iq* = 0), fault (gates off, after
``disable_after_ticks`` in safe or on the host's Disable), stopped after the last tick. Leaving
safe or fault needs the host's RunControl Enable and then a fresh command. PlantStatus goes out
at its cycle time and at once when the state changes, so the host sees a trip within a tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import can

from canbus import frames
from canbus.auth import CommandGuard, RunControlGuard, StatusGuard, pack_command, sign
from canbus.faults import injected_count
from canbus.frames import DriveFlag, FaultBit, NodeState, RunCommand
from emulator.physics import kernel
from emulator.physics.kernel import PHYS_COLUMNS
from emulator.physics.params import PlantParams
from emulator.physics.plant import Plant
from emulator.runtime.realtime import monotonic_ns
from telemetry.signals import PLANT_COLUMNS

# plain ints of the DBC's flags for the per-tick code (an IntFlag operator runs Python code)
_VOLTAGE_LIMITED, _CURRENT_CLAMPED, _WATCHDOG_TRIPPED = (
    int(DriveFlag.VOLTAGE_LIMITED), int(DriveFlag.CURRENT_CLAMPED), int(DriveFlag.WATCHDOG_TRIPPED))
_HEARTBEAT_LOST, _MALFORMED = int(FaultBit.HEARTBEAT_LOST), int(FaultBit.MALFORMED_FRAME)
_RUNNING, _FAULT = int(NodeState.RUNNING), int(NodeState.FAULT)
CMD_MEMORY = 32  # received commands kept, in ticks (a command older than this is never applied)
HEARTBEAT_TIMEOUT_PERIODS = 3.5  # the controller's heartbeat is lost after 3.5 of its cycle times
PHYS_SLICE = slice(PLANT_COLUMNS.index(PHYS_COLUMNS[0]), PLANT_COLUMNS.index(PHYS_COLUMNS[-1]) + 1)
if tuple(PLANT_COLUMNS[PHYS_SLICE]) != PHYS_COLUMNS:
    raise ImportError("telemetry.signals.PLANT_SIGNALS must hold the kernel's PHYS_COLUMNS as one block, in order")


@dataclass(frozen=True, slots=True)
class PlantNodeConfig:
    """The plant node's parameters (emulator.run.adapt builds them from a scenario)."""

    plant: PlantParams
    watchdog_ticks: int  # ticks without a valid command → safe (iq* = 0)
    disable_after_ticks: int  # ticks in safe → fault (gates off)


def injected_total(inj: Any) -> int:
    """Faults a FaultInjector has injected so far (drops, delays, stalls, corruptions)."""
    return injected_count(inj.counters)


class PlantNode:
    """One plant on one bus; :func:`~emulator.runtime.ticks.run_ticks` steps it."""

    role = "plant"
    paced = True
    columns = PLANT_COLUMNS
    status_frame = frames.PLANT_STATUS

    def __init__(
        self,
        config: PlantNodeConfig,
        bus: can.BusABC,
        *,
        ring: Any = None,
        frame_log: Any = None,
        injector: Any = None,
        replay_cmd: list[tuple[int, int | None]] | None = None,
        replay_reenable: set[int] | None = None,
    ) -> None:
        self.config = config
        self.bus = bus
        self.plant = Plant(config.plant)
        self.Ts = config.plant.Ts
        self.n_ticks = config.plant.n_ticks
        self.ring = ring
        self.log = frame_log
        self.injector = injector
        self.replay = replay_cmd  # per tick: (k of the command applied, its IqRef while running)
        self.replay_reenable = replay_reenable or set()
        self.status_every = max(1, round(frames.PLANT_STATUS.period_s / self.Ts))
        self.heartbeat_timeout_ticks = max(1, round(HEARTBEAT_TIMEOUT_PERIODS * frames.CONTROLLER_STATUS.period_s / self.Ts))
        self.watchdog_ticks = config.watchdog_ticks
        self.disable_after = config.disable_after_ticks
        self._cmd = frames.CURRENT_COMMAND
        self.iq_scale = self._cmd.scales[self._cmd.index("IqRef")]  # [A] per count of IqRef
        self._speed = frames.SPEED_FEEDBACK
        self._cur = frames.CURRENT_FEEDBACK
        self._pst = frames.PLANT_STATUS
        self.msg_speed = self._speed.new_message()
        self.msg_cur = self._cur.new_message()
        self.msg_status = self._pst.new_message()

        # command handling
        self.cmds: dict[int, int] = {}  # received commands: k answered -> IqRef raw
        self.cmd_seq = -1  # k of the command applied now (-1: none yet)
        self.cmd_raw = 0
        self.newest_seq = -1
        self.ticks_without_cmd = 0
        # drive state machine
        self.state = NodeState.READY
        self.final_drive_state: int | None = None
        self.safe_since = -1
        self.reenable_requested = False
        self.run_control = RunControlGuard()  # the runner gives these the run key (canbus/auth.py)
        self.peer_status = StatusGuard(frames.CONTROLLER_STATUS.frame_id)
        self.command_guard = CommandGuard()  # applies only commands with the run key's MAC
        self.run_key: bytes | None = None  # signs PlantStatus
        self.faults = 0
        self._status_now = False  # the state changed: PlantStatus goes out this tick
        self.events: list[tuple[int, str]] = []  # (tick, text): watchdog trips, re-enables, ...
        self.last_ctrl_status_k = 0
        # counters
        self.late_commands = 0
        self.rx_cmd_frames = 0
        self.rx_status_frames = 0
        self.rx_run_control = 0
        self.tx_status_frames = 0
        self.rx_frames = 0
        self.rx_bad = 0  # every frame refused (the sum of the kinds below)
        self.rx_unknown = 0  # IDs no node of the run sends
        self.rx_malformed = 0  # CurrentCommand with a wrong length or an extended ID
        self.rx_cmd_future = 0  # CurrentCommand for a sample not yet published: no real controller sends it
        self.rx_cmd_ancient = 0  # CurrentCommand older than CMD_MEMORY ticks: too late to use
        self.rx_impostor = 0  # frames with the plant's own IDs: another node speaking as the plant
        self.rx_stale = 0
        self.status_counter = 0
        self.tx_errors = 0
        self.missed_periods = 0
        self.overruns = 0
        self.stop_requested = False
        self.t0_ns = 0
        # per-tick values kept between the steps of a tick
        self._late = 0
        self._flags = 0  # kernel flags of the last tick: 1 voltage-limited, 2 command clamped
        self._fb_status = 0
        self.v_limit = self.plant.v_limit
        self.T_L = self.plant.T_L
        self.feedback_rebuilt = injector is None  # the rule of emulator.run.collect: see adapt.faults_active
        dropped = getattr(bus, "tx_dropped", None)
        self.bus_tx_dropped = (lambda: bus.tx_dropped) if dropped is not None else (lambda: 0)

    # -- life of the node (emulator/runtime/runner.py) --------------------------------------------
    def prepare(self) -> None:
        """Load the compiled kernel and fault in the bus trace before the run."""
        kernel.warm_up()
        if self.log is not None:
            self.log.prefault()

    def start(self, t0_ns: int) -> None:
        """T0: the drive runs."""
        self.t0_ns = t0_ns
        self.state = NodeState.RUNNING

    def finish(self) -> None:
        """After the last tick: PlantStatus says stopped (the host then ends the run)."""
        self.final_drive_state = int(self.state)
        self.state = NodeState.STOPPED
        self._send_status(self.n_ticks, (monotonic_ns() - self.t0_ns) * 1e-9 if self.t0_ns else self.n_ticks * self.Ts)

    def rehearsal_peer_frames(self, k: int) -> list[can.Message]:
        """The scratch controller of a rehearsal answers y_k with iq* = 0, sequence k."""
        msg = self._cmd.new_message()
        pack_command(msg.data, None, k, 0)  # the rehearsal's scratch plant checks no MAC
        return [msg]

    # -- bus helpers -----------------------------------------------------------------------------
    def _send(self, msg: can.Message, k: int, t_s: float, rebuilt: bool = False) -> None:
        """Send (through the fault injector, if any) and log the frames that went out.

        ``rebuilt``: bus.blf gets this frame from the telemetry after the run (the feedback frames
        when no fault is injected: see emulator/run/collect.py), so it is not logged here.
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

    # -- the tick contract, steps 1 and 2 ---------------------------------------------------------
    def publish(self, k: int, t_s: float) -> None:
        """Step 1: send the sample y_k (current feedback, then speed feedback)."""
        y = self.plant.sample(k)
        seq = k & frames.SEQ_MASK
        f = self._flags
        flags = (_VOLTAGE_LIMITED if f & 1 else 0) | (_CURRENT_CLAMPED if f & 2 else 0)
        state = self.state
        if state != _RUNNING:
            flags |= _WATCHDOG_TRIPPED
        self._fb_status = (state << 8) | flags
        self._cur.struct.pack_into(self.msg_cur.data, 0, seq, y[2], y[3], state, flags)
        self._speed.struct.pack_into(self.msg_speed.data, 0, seq, y[0], y[1])
        # current feedback first: the controller computes when the speed frame of k arrives
        self._send(self.msg_cur, k, t_s, self.feedback_rebuilt)
        self._send(self.msg_speed, k, t_s, self.feedback_rebuilt)

    def take_command(self, k: int, t_s: float) -> None:
        """Step 2: take what arrived, choose the command answering y_(k-1) (or hold the last one
        and count a late command); PlantStatus goes out here, at its cycle time or on a change.

        When :meth:`receive_early` already took that command, nothing is left to receive: frames
        queued behind it are taken in the next tick's early phase.
        """
        if self.newest_seq < k - 1:
            self._drain(k, t_s)
        self._choose_command(k)
        if k % self.status_every == 0 or self._status_now:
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
        guard = self.command_guard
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
                if msg.dlc != self._cmd.dlc or msg.is_extended_id:
                    self.rx_bad += 1
                    self.rx_malformed += 1
                    self.faults |= _MALFORMED
                    continue
                data = msg.data
                seq, iq_lo, iq_hi, _, _ = unpack(data)
                kc = frames.seq_unwrap(target, seq)
                if kc > k or kc < 0 or kc <= k - CMD_MEMORY:  # future or ancient sample: corrupt counter
                    self.rx_bad += 1
                    if kc > k or kc < 0:
                        self.rx_cmd_future += 1
                    else:
                        self.rx_cmd_ancient += 1
                    self.faults |= _MALFORMED
                    continue
                if guard.key is not None and not guard.accept(data, kc):
                    self.rx_bad += 1  # not the run's controller: never applied, and it blocks no genuine one
                    self.faults |= _MALFORMED
                    continue
                iq_raw = iq_hi << 16 | iq_lo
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
            if self.peer_status.accept(msg.data, msg.dlc):
                self.rx_status_frames += 1
                self.last_ctrl_status_k = k
            else:
                self.rx_bad += 1  # not the run's controller (no run-key MAC) or a replay
        elif fid == frames.RUN_CONTROL.frame_id:
            self.rx_run_control += 1
            if self.run_control.accept(msg.data, msg.dlc):
                self._run_control(k, msg.data[0])
            else:
                self.rx_bad += 1  # not the host's: counted, and shown in the recording with the others
        elif fid in (frames.SPEED_FEEDBACK.frame_id, frames.CURRENT_FEEDBACK.frame_id, self._pst.frame_id):
            self.rx_bad += 1  # another node speaking with the plant's IDs
            self.rx_impostor += 1
        else:
            self.rx_unknown += 1
            self.rx_bad += 1

    def _run_control(self, k: int, command: int) -> None:
        """The host's RunControl: Stop, Enable (after a trip) or Disable (gates off)."""
        if command == RunCommand.ENABLE:
            self.reenable_requested = True
        elif command == RunCommand.STOP:
            self.stop_requested = True
        elif command == RunCommand.DISABLE and self.state in (NodeState.RUNNING, NodeState.SAFE):
            self._set_state(k, NodeState.FAULT, "disabled by host (gates off)")

    def _choose_command(self, k: int) -> None:
        target = k - 1
        before = self.cmd_seq
        if self.replay_reenable and k in self.replay_reenable:  # the host's re-enable, at the tick it took effect
            self.reenable_requested = True
        newest = self.newest_seq
        if self.replay is not None:  # lockstep replay of a real-time run: the recorded choice
            seq, raw = self.replay[k]
            if seq > before:
                self.cmd_seq = seq
                self.cmd_raw = raw if raw is not None else self.cmds.get(seq, self.cmd_raw)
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
        """Command timeout → safe → fault; heartbeat supervision of the controller."""
        if k == 0:
            return
        if new_command:
            self.ticks_without_cmd = 0
        else:
            self.ticks_without_cmd += 1
        if self.state != _RUNNING or not new_command:  # the common case skips all of this
            self._drive_state_machine(k, new_command)
        if k - self.last_ctrl_status_k > self.heartbeat_timeout_ticks:
            self.faults |= _HEARTBEAT_LOST
        elif self.faults & _HEARTBEAT_LOST:
            self.faults &= ~_HEARTBEAT_LOST

    def _drive_state_machine(self, k: int, new_command: bool) -> None:
        if self.state == NodeState.RUNNING and self.ticks_without_cmd >= self.watchdog_ticks:
            self.safe_since = k
            self.faults |= int(FaultBit.COMMAND_TIMEOUT)
            self._set_state(k, NodeState.SAFE, f"watchdog: no valid command for {self.ticks_without_cmd} ticks -> safe (iq*=0)")
        elif self.state == NodeState.SAFE and k - self.safe_since >= self.disable_after:
            self._set_state(k, NodeState.FAULT, "watchdog: still no command -> fault (gates off)")
        if self.state in (NodeState.SAFE, NodeState.FAULT) and self.reenable_requested and new_command:
            self.reenable_requested = False
            self.faults &= ~int(FaultBit.COMMAND_TIMEOUT)
            self._set_state(k, NodeState.RUNNING, "re-enabled by host")

    def _set_state(self, k: int, state: NodeState, why: str) -> None:
        self.state = state
        self._status_now = True
        self.events.append((k, why))

    def _send_status(self, k: int, t_s: float) -> None:
        self._status_now = False
        self.status_counter = (self.status_counter + 1) & 0xFF
        miss = min(self.late_commands + self.overruns, 0xFF)  # saturating: the report holds the count
        faults = self.faults | (int(FaultBit.OVERRUN) if self.overruns else 0)
        self._pst.struct.pack_into(self.msg_status.data, 0, self.state, faults, self.status_counter, miss, 0)
        sign(self.msg_status.data, self.run_key, self._pst.frame_id)
        self._send(self.msg_status, k, t_s)
        self.tx_status_frames += 1

    # -- the tick contract, steps 3 and 4 ---------------------------------------------------------
    def advance(self, k: int) -> None:
        """Step 3: integrate x_k → x_(k+1) with the chosen command held (0 unless running)."""
        state = self.state
        iq = self.cmd_raw * self.iq_scale if state == _RUNNING else 0.0
        self._flags = self.plant.advance(k, iq, state != _FAULT)

    def record(self, k: int, t_s: float, lateness_us: float, exec_us: float, t_start_us: float) -> None:
        """Step 4: tick k's telemetry row (state x_k, inputs held over the tick, raw frames, timing)."""
        if self.ring is None:
            return
        inj = self.injector
        state = self.state
        self.ring.write_row(
            k,
            (
                t_s, *self.plant.phys.tolist(),
                self.cmd_raw * self.iq_scale if state == _RUNNING else 0.0, self.v_limit, self.T_L[k],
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
            "rx_malformed": self.rx_malformed,
            "rx_cmd_future": self.rx_cmd_future,
            "rx_cmd_ancient": self.rx_cmd_ancient,
            "rx_impostor": self.rx_impostor,
            "rx_cmd_forged": self.command_guard.rejected,
            "rx_stale_or_duplicate": self.rx_stale,
            "rx_run_control": self.rx_run_control,
            "rx_run_control_rejected": self.run_control.rejected,
            "rx_status_rejected": self.peer_status.rejected,
            "tx_status_frames": self.tx_status_frames,
            "tx_errors": self.tx_errors,
            "tx_dropped": getattr(self.bus, "tx_dropped", 0),
            "current_cmd_clamped_ticks": self.plant.clamp_count,
            "voltage_limited_ticks": self.plant.vlimit_count,
            "adc_clips": self.plant.sensors.clips,
            "faults_injected": dict(inj.counters) if inj is not None else {},
            "final_state": self.final_drive_state if self.final_drive_state is not None else int(self.state),
            "events": [{"tick": k, "t": k * self.Ts, "text": s} for k, s in self.events],
        }
