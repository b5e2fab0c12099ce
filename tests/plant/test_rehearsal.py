"""The rehearsal before T0 (emulator.rehearsal): it steps the plant's real tick code at the run's
period on scratch objects, takes the normal command path, and leaves nothing behind."""

from __future__ import annotations

import glob

import can
import pytest

from canbus.unixcan import channel_folder
from emulator import kernel
from emulator.config import load_scenario
from emulator.realtime import monotonic_ns
from emulator.rehearsal import Rehearsal


@pytest.mark.parametrize("interface", ["virtual", "unixcan"])
def test_rehearsal_steps_the_tick_at_the_period_and_takes_its_commands(interface):
    sc = load_scenario("paper_dist", {"duration": 1.0})
    kernel.warm_up()  # as the plant process does before it builds the rehearsal
    before = set(glob.glob("/dev/shm/*")) | set(glob.glob(str(channel_folder("pmsmhil-rehearsal-*"))))
    with Rehearsal(sc, interface) as scratch:
        t0 = monotonic_ns()
        res = scratch.run(t0 + 30_000_000, spin_us=25.0)
        elapsed = monotonic_ns() - t0
    assert elapsed < 30_000_000 + 5_000_000  # it stops on time
    # paced at 100 µs: ~300 ticks in 30 ms; a loaded machine skips some periods, never adds any
    assert 30 <= res["ticks"] <= 300
    assert res["late_commands"] <= 2 + res["ticks"] // 20  # the command path, not the watchdog path
    after = set(glob.glob("/dev/shm/*")) | set(glob.glob(str(channel_folder("pmsmhil-rehearsal-*"))))
    assert after == before  # its ring is unlinked, its unixcan channel folder removed


def test_rehearsal_sends_nothing_on_other_buses():
    sc = load_scenario("paper_dist", {"duration": 1.0})
    with can.Bus(interface="virtual", channel="pmsm-hil-bystander") as bystander:
        with Rehearsal(sc) as scratch:
            scratch.run(monotonic_ns() + 5_000_000, spin_us=25.0)
        assert bystander.recv(0.0) is None


def test_rehearsal_never_uses_the_runs_own_kind_of_bus():
    with pytest.raises(ValueError, match="virtual or unixcan"):
        Rehearsal(load_scenario("paper_dist", {"duration": 1.0}), "socketcan")
