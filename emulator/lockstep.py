"""Lockstep: the same plant, firmware and codec stepped alternately in one process, no pacing.

``for k: y_k = S(x_k); u_k = C(y_k); x_(k+1) = F(x_k, u_(k-1))`` over python-can's in-process
``virtual`` bus. With a :class:`ReplayRecord` taken from a real-time run's signals.parquet
(which command each tick applied, which current sample each controller step used, which samples
the controller processed), lockstep reproduces every command and state of that run bit for bit.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from emulator.config import Scenario
from emulator.plant_node import PlantNode, _make_injector
from firmware_model.node import ControllerNode

_channels = itertools.count()


@dataclass
class ReplayRecord:
    """What a real-time run decided that wall-clock time, not the code, chose."""

    cmd_seq: list[int]  # per tick k: k of the command the plant applied (-1: none yet)
    ctrl_inputs: dict[int, int]  # per processed sample k: k of the current frame the controller used
    reenable_ticks: set[int] | None = None  # ticks at which a host re-enable took effect

    @classmethod
    def from_signals(cls, path: str | Path) -> ReplayRecord:
        import pyarrow.parquet as pq

        tab = pq.read_table(path, columns=["cmd_seq", "ctrl_processed", "iq_seq_used", "drive_state"]).to_pydict()
        ds = tab["drive_state"]
        reenable = {k for k in range(1, len(ds)) if ds[k] == 2 and ds[k - 1] in (3, 4)}
        cmd = [int(v) for v in tab["cmd_seq"]]
        used = {
            k: int(u)
            for k, (p, u) in enumerate(zip(tab["ctrl_processed"], tab["iq_seq_used"], strict=True))
            if p
        }
        return cls(cmd_seq=cmd, ctrl_inputs=used, reenable_ticks=reenable)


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
            sc,
            bus_p,
            ring=plant_ring,
            frame_log=frame_log,
            injector=None if replay else _make_injector(sc, "plant"),
            replay_cmd_seq=replay.cmd_seq if replay else None,
            replay_reenable=replay.reenable_ticks if replay else None,
        )
        ctrl = ControllerNode(
            sc,
            bus_c,
            ring=ctrl_ring,
            injector=None if replay else _make_injector(sc, "controller"),
            replay=replay.ctrl_inputs if replay else None,
        )
        ctrl.stall_at_k = -1  # a stall is a wall-clock fault: nothing to wait for here
        Ts = sc.control_period
        n = sc.n_ticks if replay is None else min(sc.n_ticks, len(replay.cmd_seq))
        ticks = range(n)
        if progress:
            from tqdm import tqdm

            ticks = tqdm(ticks, desc="lockstep", unit="tick", mininterval=0.5, leave=False)
        recv_c = bus_c.recv
        done = 0
        for k in ticks:
            if stop_flag is not None and stop_flag():
                break
            t = k * Ts
            plant.tick_io(k, t)
            plant.advance(k)
            plant.record(k, t, 0.0, 0.0, t * 1e6)
            while (msg := recv_c(0.0)) is not None:
                ctrl.handle(msg, 0)
            done = k + 1
        return LockstepResult(plant=plant, controller=ctrl, ticks=done)
    finally:
        bus_p.shutdown()
        bus_c.shutdown()


class RowCollector:
    """A ring stand-in that keeps rows in memory (lockstep without shared memory). It keeps each
    row object as given: the nodes build a fresh one per tick."""

    def __init__(self, columns: list[str]) -> None:
        self.columns = columns
        self.ks: list[float] = []
        self.rows: list[object] = []

    def write_row(self, k: float, values: object) -> None:
        self.ks.append(k)
        self.rows.append(values)

    def array(self) -> np.ndarray:
        n = len(self.rows)
        out = np.empty((n, len(self.columns)), dtype=np.float64)
        out[:, 0] = self.ks
        if n:
            out[:, 1:] = self.rows
        return out


def lockstep_signals(
    sc: Scenario, replay: ReplayRecord | None = None, interface: str = "virtual"
) -> dict[str, np.ndarray]:
    """Run the scenario in lockstep in memory; the signals as signals.parquet holds them."""
    from emulator.plant_node import PLANT_COLUMNS
    from emulator.runfolder import merge_signals
    from firmware_model.node import build_controller, controller_columns

    pr = RowCollector(PLANT_COLUMNS)
    cr = RowCollector(controller_columns(build_controller(sc)))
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
