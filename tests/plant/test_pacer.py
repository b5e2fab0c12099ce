"""Absolute-deadline pacing (emulator.realtime.Pacer) on the real clock, and the plant's early
receive phase against the plain tick (lockstep's)."""

from __future__ import annotations

import can
import numpy as np

from emulator.config import parse_scenario
from emulator.lockstep import RowCollector
from emulator.plant_node import PLANT_COLUMNS, PlantNode
from emulator.realtime import EARLY_GUARD_NS, Pacer, monotonic_ns
from firmware_model.node import ControllerNode

PERIOD = 2_000_000  # 2 ms: loose enough for a noisy CI machine
SPIN = 1_000_000


def test_early_work_runs_in_the_spin_until_it_is_done_and_the_deadline_holds():
    calls: list[int] = []

    def early() -> bool:
        calls.append(monotonic_ns())
        return len(calls) == 3  # done on the third poll

    pacer = Pacer(monotonic_ns(), PERIOD, SPIN)
    due = pacer.deadline(1)
    start = pacer.wait(due, early)
    assert start >= due
    assert len(calls) == 3
    assert all(due - SPIN - 200_000 <= t < due - EARLY_GUARD_NS for t in calls)  # after the sleep


def test_early_work_that_never_finishes_stops_at_the_guard():
    calls: list[int] = []
    pacer = Pacer(monotonic_ns(), PERIOD, SPIN)
    due = pacer.deadline(1)
    start = pacer.wait(due, lambda: calls.append(monotonic_ns()) is not None)  # always False
    assert start >= due
    assert len(calls) > 1
    assert calls[-1] < due
    assert sum(t >= due - EARLY_GUARD_NS for t in calls) <= 1  # a call may begin as the guard passes


def test_no_early_work_when_the_deadline_has_passed():
    calls: list[int] = []
    pacer = Pacer(monotonic_ns() - 5 * PERIOD, PERIOD, SPIN)
    _start, late, skip = pacer.start_tick(1, lambda: calls.append(1) is None)
    assert calls == []
    assert late >= PERIOD and skip >= 1  # the schedule moves on, the lost periods are counted


def _rows(early: bool) -> np.ndarray:
    """The plant's telemetry of a short lockstep run, taking commands in the early phase or not."""
    sc = parse_scenario({"duration": 0.03, "load": {"steps": [{"t": 0.01, "torque": 1.2}]}})
    ch = f"early-{early}-{id(sc)}"
    bus_p, bus_c = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    try:
        rows = RowCollector(PLANT_COLUMNS)
        plant, ctrl = PlantNode(sc, bus_p, ring=rows), ControllerNode(sc, bus_c)
        taken_early = 0
        for k in range(sc.n_ticks):
            t = k * sc.control_period
            if early and k:
                taken_early += plant.receive_early(k)
            plant.publish(k, t)
            plant.take_command(k, t)
            plant.advance(k)
            plant.record(k, t, 0.0, 0.0, t * 1e6)
            while (msg := bus_c.recv(0.0)) is not None:
                ctrl.handle(msg, 0)
        assert taken_early == (sc.n_ticks - 1 if early else 0)  # every command was in before its tick
        assert plant.late_commands == 0
        return rows.array()
    finally:
        bus_p.shutdown()
        bus_c.shutdown()


def test_commands_taken_early_give_the_same_run_as_taken_at_the_tick():
    a, b = _rows(early=False), _rows(early=True)
    np.testing.assert_array_equal(a, b)
    assert np.ptp(a[:, PLANT_COLUMNS.index("iq_cmd")]) > 1.0  # the controller really drove the plant
