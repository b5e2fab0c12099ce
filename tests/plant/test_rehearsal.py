"""The rehearsals before T0 (emulator.rehearsal): the plant's steps its real tick code, the
controller's feeds its real per-sample code, at the run's period on scratch objects; each takes
the normal path (commands answered, not the watchdog's) and leaves nothing behind."""

from __future__ import annotations

import glob
import json
import time
import uuid

import pytest

from canbus.unixcan import channel_folder
from emulator import kernel
from emulator.config import load_scenario
from emulator.realtime import monotonic_ns
from emulator.rehearsal import ControllerRehearsal, Rehearsal
from tests.conftest import run_cli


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


def _leftovers() -> set[str]:
    return set(glob.glob("/dev/shm/*")) | set(glob.glob(str(channel_folder("pmsmhil-rehearsal-*"))))


@pytest.mark.parametrize("interface", ["virtual", "unixcan"])
def test_controller_rehearsal_answers_every_sample_on_time_and_never_stalls(interface):
    # the scenario injects a 200 ms controller stall at sample 10: that fault belongs to the run only
    sc = load_scenario("paper_dist", {"duration": 1.0, "faults": {"controller_stall": {"at_s": 1e-3, "duration_ms": 200}}})
    before = _leftovers()
    with ControllerRehearsal(sc, interface) as scratch:
        real_handle, calls = scratch.node.handle, [0]

        def handle_with_a_hiccup(msg, t_ns):  # the process loses the CPU for 30 ms once
            calls[0] += 1
            if calls[0] == 40:
                time.sleep(0.03)
            real_handle(msg, t_ns)

        scratch.node.handle = handle_with_a_hiccup
        t0 = monotonic_ns()
        res = scratch.run(t0 + 60_000_000)
        elapsed = monotonic_ns() - t0
        del scratch.node.handle  # no reference cycle node -> shim -> node left for the GC
        node = scratch.node
        assert node.samples == res["samples"]  # every feedback pair reached the compute path once
        assert node.missing_current == 0 and node.stale_samples == 0 and node.rx_bad == 0
        assert node.events == []  # no injected stall
    # it stops about on time: it skips the periods the hiccup cost instead of answering them all
    # afterwards (which overran by half the hiccup), and the injected 200 ms stall is not rehearsed
    assert elapsed < 60_000_000 + 12_000_000
    assert 30 <= res["samples"] <= 600 - 250  # paced at 100 µs: ~600 in 60 ms less the ~300 skipped
    assert res["answered"] == res["samples"]  # one CurrentCommand back for every sample
    assert _leftovers() == before


def test_a_run_rehearses_and_none_of_the_scratch_frames_reach_the_controller(tmp_path):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "0.5", "--viz", "off",
                               "--interface", "unixcan", "--channel", f"reh-{uuid.uuid4().hex[:6]}")  # fmt: skip
    assert rc == 0, out
    timing = json.loads((run_dir / "timing.json").read_text())
    ticks = timing["ticks"]
    assert timing["plant"]["rehearsal"]["ticks"] > 50  # it ran, in the ~50 ms before T0
    # the plant sends two feedback frames per tick and a 10 Hz status frame: anything more that the
    # controller received would be the scratch node's (hundreds of ticks, two frames each)
    faults = json.loads((run_dir / "faults.json").read_text())
    assert faults["controller"]["rx_frames"] <= 2 * ticks + ticks // 1000 + 1
    # and the controller rehearsed too: the plant received only the run's commands and 10 Hz status
    assert timing["controller"]["rehearsal"]["samples"] > 50
    assert timing["controller"]["rehearsal"]["answered"] == timing["controller"]["rehearsal"]["samples"]
    assert faults["plant"]["rx_frames"] <= ticks + ticks // 1000 + 1


@pytest.mark.parametrize("kind", [Rehearsal, ControllerRehearsal])
def test_rehearsal_never_uses_the_runs_own_kind_of_bus(kind):
    with pytest.raises(ValueError, match="virtual or unixcan"):
        kind(load_scenario("paper_dist", {"duration": 1.0}), "socketcan")
