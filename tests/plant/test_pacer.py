"""Absolute-deadline pacing (emulator.runtime.realtime.Pacer) on a virtual clock, where what it
does is exact whatever the machine's noise (an oversleep included), plus sanity on the real clock;
and the plant's early receive phase against the plain tick (lockstep's)."""

from __future__ import annotations

import can
import numpy as np
import pytest

from emulator.nodes.plant import PlantNode
from emulator.run import adapt
from emulator.run.lockstep import RowCollector
from emulator.run.scenario import parse_scenario
from emulator.runtime import realtime
from emulator.runtime.realtime import EARLY_GUARD_NS, Pacer, monotonic_ns
from emulator.runtime.ticks import VirtualClock, run_ticks
from firmware_model.node import ControllerNode
from telemetry.signals import PLANT_COLUMNS

PERIOD = 2_000_000  # [ns]
SPIN = 1_000_000  # [ns]
READ_NS = 1_000  # the virtual clock advances this much per read


class FakeClock:
    """CLOCK_MONOTONIC as the pacer sees it: each read takes READ_NS, a sleep ends ``oversleep`` late."""

    def __init__(self, oversleep_ns: int = 0) -> None:
        self.now = 10_000_000
        self.oversleep_ns = oversleep_ns
        self.sleeps: list[int] = []

    def read(self) -> int:
        self.now += READ_NS
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(round(s * 1e9))
        self.now += round(s * 1e9) + self.oversleep_ns


@pytest.fixture
def fake(monkeypatch):
    def install(oversleep_ns: int = 0) -> FakeClock:
        clock = FakeClock(oversleep_ns)
        monkeypatch.setattr(realtime, "monotonic_ns", clock.read)
        monkeypatch.setattr(realtime.time, "sleep", clock.sleep)
        monkeypatch.setattr(realtime, "sched_yield", lambda: None)
        return clock

    return install


def test_early_work_runs_in_the_spin_until_it_is_done(fake):
    clock = fake()
    calls: list[int] = []

    def early(k: int) -> bool:
        calls.append(clock.now)
        return len(calls) == 3  # done on the third poll

    pacer = Pacer(clock.now, PERIOD, SPIN)
    due = pacer.deadline(1)
    start = pacer.wait(due, early, 1)
    assert start >= due and len(clock.sleeps) == 1  # slept most of the wait, then spun
    assert len(calls) == 3 and all(due - SPIN <= t < due - EARLY_GUARD_NS for t in calls)


def test_early_work_that_never_finishes_stops_at_the_guard(fake):
    clock = fake()
    calls: list[int] = []
    pacer = Pacer(clock.now, PERIOD, SPIN)
    due = pacer.deadline(1)
    start = pacer.wait(due, lambda k: calls.append(clock.now) is not None, 1)  # always False
    assert start >= due
    # one call per clock read from the end of the sleep to the guard, none after it
    assert len(calls) == pytest.approx((SPIN - EARLY_GUARD_NS) / READ_NS, abs=2)
    assert max(calls) < due - EARLY_GUARD_NS


def test_an_oversleep_past_the_guard_skips_the_early_work_and_still_starts_on_time(fake):
    clock = fake(oversleep_ns=SPIN)  # the wake-up came only at the deadline's guard or later
    calls: list[int] = []
    pacer = Pacer(clock.now, PERIOD, SPIN)
    due = pacer.deadline(1)
    start = pacer.wait(due, lambda k: calls.append(k) is None, 1)
    assert calls == [] and start >= due


def test_no_early_work_when_the_deadline_has_passed(fake):
    clock = fake()
    calls: list[int] = []
    pacer = Pacer(clock.now - 5 * PERIOD, PERIOD, SPIN)
    _start, late, skip = pacer.start_tick(1, lambda k: calls.append(k) is None)
    assert calls == []
    assert late >= PERIOD and skip >= 4 and pacer.skipped == skip  # the schedule moves on, counted


def test_on_the_real_clock_a_tick_never_starts_early_and_early_work_ends_before_it():
    calls: list[int] = []
    pacer = Pacer(monotonic_ns(), PERIOD, SPIN)
    for k in range(1, 4):
        start, late, _ = pacer.start_tick(k, lambda k: calls.append(monotonic_ns()) is not None)
        assert late >= 0  # measured against the deadline it was scheduled for
        assert all(t < start for t in calls)


class EarlyVirtualClock(VirtualClock):
    """Lockstep's clock, but the node takes its frames before each tick (as in real time)."""

    early_receive = True

    def __init__(self, period_ns: int) -> None:
        super().__init__(period_ns)
        self.taken_early = 0

    def start_tick(self, k, early=None):
        if early is not None:
            self.taken_early += early(k)
        return super().start_tick(k)


def _rows(clock: VirtualClock) -> np.ndarray:
    """The plant's telemetry of a short lockstep run on ``clock``."""
    sc = parse_scenario({"duration": 0.03, "load": {"steps": [{"t": 0.01, "torque": 1.2}]}})
    ch = f"early-{type(clock).__name__}-{id(sc)}"
    bus_p, bus_c = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    try:
        rows = RowCollector(PLANT_COLUMNS)
        plant = PlantNode(adapt.plant_node_config(sc), bus_p, ring=rows)
        ctrl = ControllerNode(adapt.controller_node_config(sc), bus_c)
        plant.start(0)

        def answer(k: int) -> None:
            while (msg := bus_c.recv(0.0)) is not None:
                ctrl.on_frame(msg, 0)

        assert run_ticks(plant, clock, sc.n_ticks, after=answer) == sc.n_ticks
        assert plant.late_commands == 0
        return rows.array()
    finally:
        bus_p.shutdown()
        bus_c.shutdown()


def test_commands_taken_early_give_the_same_run_as_taken_at_the_tick():
    early = EarlyVirtualClock(100_000)
    a, b = _rows(VirtualClock(100_000)), _rows(early)
    assert early.taken_early == 300 - 1  # every command was in before its tick
    np.testing.assert_array_equal(a, b)
    assert np.ptp(a[:, PLANT_COLUMNS.index("iq_cmd")]) > 1.0  # the controller really drove the plant
