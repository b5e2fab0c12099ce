"""Lockstep: the same plant, firmware and codec stepped alternately in one process, no pacing.

``for k: y_k = S(x_k); u_k = C(y_k); x_(k+1) = F(x_k, u_(k-1))`` over python-can's in-process
``virtual`` bus (or ``loopback``): the plant runs the one tick loop (emulator/runtime/ticks.py)
on a virtual clock, and after each tick the controller answers y_k. With a :class:`ReplayRecord`
taken from a real-time run's signals.parquet (which command each tick applied, which current
sample each controller step used, which samples the controller processed, when the host's
re-enable took effect), lockstep reproduces every command and state of that run bit for bit;
the fault injectors run in the replay too (their decisions depend on (seed, frame, k) alone).
"""

from __future__ import annotations

import itertools
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from canbus import frames
from canbus.auth import pack_run_control
from canbus.frames import NodeState, RunCommand
from emulator.nodes.plant import PlantNode
from emulator.run import adapt
from emulator.run.node_process import make_injector
from emulator.run.scenario import Scenario
from emulator.runtime.node import period_ns
from emulator.runtime.ticks import VirtualClock, run_ticks
from firmware_model.node import ControllerNode

_channels = itertools.count()


@dataclass
class ReplayRecord:
    """What a real-time run decided that wall-clock time, not the code, chose, and the inputs it
    then took from the bus (a frame a fault corrupted may have claimed another sample's number)."""

    cmd: list[tuple[int, int | None]]  # per tick: k of the command applied (-1 none), its IqRef while running
    ctrl_inputs: dict[int, tuple[int, int, int]]  # per answered sample k: (speed, k of the current used, current)
    reenable_ticks: set[int] | None = None  # ticks at which a host re-enable took effect

    COLUMNS = ("cmd_seq", "iq_cmd", "drive_state", "ctrl_processed", "w_raw", "iq_seq_used", "iq_raw_used")

    @classmethod
    def from_signals(cls, path: str | Path) -> ReplayRecord:
        import pyarrow.parquet as pq

        tab = pq.read_table(path, columns=list(cls.COLUMNS)).to_pydict()
        ds = tab["drive_state"]
        tripped = (NodeState.SAFE, NodeState.FAULT)
        reenable = {k for k in range(1, len(ds)) if ds[k] == NodeState.RUNNING and ds[k - 1] in tripped}
        scale = frames.CURRENT_COMMAND.scales[frames.CURRENT_COMMAND.index("IqRef")]
        cmd = [
            (int(seq), round(iq / scale) if state == NodeState.RUNNING else None)
            for seq, iq, state in zip(tab["cmd_seq"], tab["iq_cmd"], ds, strict=True)
        ]
        inputs = zip(tab["ctrl_processed"], tab["w_raw"], tab["iq_seq_used"], tab["iq_raw_used"], strict=True)
        used = {k: (int(w), int(u), int(i)) for k, (p, w, u, i) in enumerate(inputs) if p}
        return cls(cmd=cmd, ctrl_inputs=used, reenable_ticks=reenable)


@dataclass
class LockstepResult:
    plant: PlantNode
    controller: ControllerNode
    ticks: int


def run_lockstep(
    sc: Scenario,
    *,
    plant_ring: Any = None,
    ctrl_ring: Any = None,
    frame_log: Any = None,
    replay: ReplayRecord | None = None,
    progress: bool = False,
    stop_flag: Any = None,
    interface: str = "virtual",
) -> LockstepResult:
    """Run the scenario in lockstep; telemetry goes to the rings when given.

    interface: python-can's ``virtual`` bus (``pmsm-hil run --lockstep``), or ``loopback``
    (canbus/loopback.py: the same frames without virtual's per-frame deepcopy; the benchmark's).
    """
    channel = f"pmsm-hil-lockstep-{os.getpid()}-{next(_channels)}"
    if interface == "loopback":
        from canbus.loopback import LoopbackBus

        bus_p, bus_c = LoopbackBus(channel), LoopbackBus(channel)
    elif interface == "virtual":
        bus_p = can.Bus(interface="virtual", channel=channel)
        bus_c = can.Bus(interface="virtual", channel=channel)
    else:
        raise ValueError(f"lockstep interface must be virtual or loopback, got {interface!r}")
    try:
        plant = PlantNode(
            adapt.plant_node_config(sc),
            bus_p,
            ring=plant_ring,
            frame_log=frame_log,
            injector=make_injector(adapt.injector_config(sc, "plant")),
            replay_cmd=replay.cmd if replay else None,
            replay_reenable=replay.reenable_ticks if replay else None,
        )
        ctrl = ControllerNode(
            adapt.controller_node_config(sc, with_stall=False),  # a stall is a wall-clock fault
            bus_c,
            ring=ctrl_ring,
            injector=make_injector(adapt.injector_config(sc, "controller")),
            replay=replay.ctrl_inputs if replay else None,
        )
        n = sc.n_ticks if replay is None else min(sc.n_ticks, len(replay.cmd))
        recv_c, on_frame = bus_c.recv, ctrl.on_frame
        bar = _progress_bar(n) if progress else None

        host = None if replay else LockstepHost(sc, bus_c)

        replay_sample = ctrl.replay_sample if replay else None

        def answer(k: int) -> None:  # the controller answers y_k before tick k+1
            while (msg := recv_c(0.0)) is not None:
                on_frame(msg, 0)
            if replay_sample is not None:  # a replay: the record says what it answered, with what
                replay_sample(k)
            if host is not None:
                host.after_tick(k, plant.state)
            if bar is not None and k % 1000 == 999:
                bar.update(1000)

        plant.start(0)
        ctrl.start(0)
        try:
            done = run_ticks(plant, VirtualClock(period_ns(plant)), n, after=answer, stop=stop_flag)
        finally:
            if bar is not None:
                bar.close()
        return LockstepResult(plant=plant, controller=ctrl, ticks=done)
    finally:
        bus_p.shutdown()
        bus_c.shutdown()


class LockstepHost:
    """The host's re-enable policy in lockstep: ``drive.host_reenable_ms`` after the drive trips
    (rounded to ticks), a RunControl Enable on the bus, taken by the plant at its next tick as in
    a real-time run. It is sent from the controller's end of the bus (a CAN frame carries no
    sender). A replay takes its re-enables from the record instead."""

    def __init__(self, sc: Scenario, bus: can.BusABC) -> None:
        ms = sc.drive.host_reenable_ms
        self.after = None if ms is None else max(1, round(ms * 1e-3 / sc.control_period))
        self.bus = bus
        self.tripped_at: int | None = None
        self.counter = 0
        self.msg = frames.RUN_CONTROL.new_message()

    def after_tick(self, k: int, drive_state: int) -> None:
        if self.after is None:
            return
        if drive_state not in (NodeState.SAFE, NodeState.FAULT):
            self.tripped_at = None
        elif self.tripped_at is None:
            self.tripped_at = k
        elif k - self.tripped_at >= self.after:
            self.counter = (self.counter + 1) & 0xFF
            pack_run_control(self.msg.data, None, RunCommand.ENABLE, self.counter, 0)  # one process: no key
            self.bus.send(self.msg)
            self.tripped_at = None


def _progress_bar(n: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=n, desc="lockstep", unit="tick", mininterval=0.5, leave=False)


class RowCollector:
    """A ring stand-in that keeps rows in process memory (lockstep without shared memory).

    Rows are packed as float64 into one growing buffer as they come, the ring's layout (a
    row costs one ``struct.pack_into``, ~1 µs for 30 columns), so :meth:`array` is a view, not
    a conversion of Python objects."""

    def __init__(self, columns: list[str], capacity: int = 1024) -> None:
        self.columns = columns
        self._buf = bytearray(8 * len(columns) * max(1, capacity))
        pack = struct.Struct("<" + "d" * len(columns)).pack_into
        row_bytes = 8 * len(columns)
        end = len(self._buf)
        off = 0

        def write_row(k: float, values: object) -> None:
            nonlocal off, end
            if off == end:
                self._buf.extend(bytes(end))  # double: amortised O(1) per row
                end = len(self._buf)
            pack(self._buf, off, k, *values)  # type: ignore[misc]
            off += row_bytes

        self.write_row = write_row
        self._rows = lambda: off // row_bytes

    @property
    def n(self) -> int:
        """Rows written."""
        return self._rows()

    def array(self) -> np.ndarray:
        """The rows so far, (n, ncols) float64 (a copy: the buffer may grow after)."""
        return np.frombuffer(self._buf, dtype=np.float64, count=self.n * len(self.columns)).reshape(
            self.n, len(self.columns)
        ).copy()


def lockstep_signals(
    sc: Scenario, replay: ReplayRecord | None = None, interface: str = "virtual"
) -> dict[str, np.ndarray]:
    """Run the scenario in lockstep in memory; the signals as signals.parquet holds them."""
    from emulator.run.runfolder import merge_signals
    from firmware_model.qformats import TELEMETRY_FIELDS  # every law's, one constant
    from telemetry.signals import PLANT_COLUMNS, controller_columns

    pr = RowCollector(PLANT_COLUMNS, sc.n_ticks)
    cr = RowCollector(controller_columns(TELEMETRY_FIELDS), sc.n_ticks)
    run_lockstep(sc, plant_ring=pr, ctrl_ring=cr, replay=replay, interface=interface)
    return merge_signals(pr.columns, pr.array(), cr.columns, cr.array())


def compare_runs(a: dict[str, np.ndarray], b: dict[str, np.ndarray], columns: list[str]) -> dict[str, int]:
    """Number of ticks that differ (bitwise, NaN = NaN) per column of two signal tables."""
    out: dict[str, int] = {}
    for c in columns:
        x = np.asarray(a[c], dtype=np.float64)
        y = np.asarray(b[c], dtype=np.float64)
        n = min(len(x), len(y))
        same = (x[:n].view(np.int64) == y[:n].view(np.int64)) | (np.isnan(x[:n]) & np.isnan(y[:n]))
        out[c] = int((~same).sum()) + abs(len(x) - len(y))
    return out
