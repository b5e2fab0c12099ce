"""The rehearsal before T0 (emulator/runtime/rehearsal.py): a scratch copy of each node, built by
the node's own builder, runs the run's own loop at the run's period against a scratch peer; it
takes the normal path (commands answered, not the watchdog's), stops on time and leaves nothing
behind. Timing is only sanity-bounded: the counts asserted hold however noisy the machine is."""

from __future__ import annotations

import dataclasses
import glob
import json
import time
import uuid

import pytest

from canbus.unixcan import channel_folder
from emulator.physics import kernel
from emulator.run import adapt
from emulator.run.node_process import builder
from emulator.run.scenario import load_scenario
from emulator.runtime.realtime import monotonic_ns
from emulator.runtime.rehearsal import Rehearsal
from tests.conftest import run_cli


def _leftovers() -> set[str]:
    return set(glob.glob("/dev/shm/*")) | set(glob.glob(str(channel_folder("pmsmhil-*-rehearsal-*"))))


def _scratch(kind: str, sc, interface: str) -> Rehearsal:
    config = adapt.plant_node_config(sc) if kind == "plant" else adapt.controller_node_config(sc)
    build = builder(kind, dataclasses.asdict(config), None)
    return Rehearsal(lambda bus: build(bus, rehearsal=True), interface)


@pytest.mark.parametrize("interface", ["virtual", "unixcan"])
def test_plant_rehearsal_steps_the_tick_at_the_period_and_takes_its_commands(interface):
    sc = load_scenario("paper_dist", {"duration": 1.0})
    kernel.warm_up()  # as the plant process does before it builds the rehearsal
    before = _leftovers()
    with _scratch("plant", sc, interface) as scratch:
        t0 = monotonic_ns()
        res = scratch.run(t0 + 30_000_000, spin_us=25.0)
        elapsed = monotonic_ns() - t0
        node = scratch.node
        assert node.events == []  # never the watchdog's path
    assert elapsed < 30_000_000 + 1_000_000_000  # it stops (a stall of the machine may delay it)
    # paced at 100 µs: at most 300 ticks in 30 ms (missed periods are skipped, never added)
    assert 1 <= res["ticks"] <= 300
    assert res["late_commands"] == 0  # the scratch controller answers each tick before the next
    assert _leftovers() == before  # its ring is unlinked, its unixcan channel folder removed


@pytest.mark.parametrize("interface", ["virtual", "unixcan"])
def test_controller_rehearsal_answers_every_sample_and_never_stalls(interface):
    # the scenario injects a 200 ms controller stall at sample 10: that fault belongs to the run only
    sc = load_scenario("paper_dist", {"duration": 1.0, "faults": {"controller_stall": {"at_s": 1e-3, "duration_ms": 200}}})
    before = _leftovers()
    with _scratch("controller", sc, interface) as scratch:
        node = scratch.node
        real, calls = node.on_frame, [0]

        def on_frame_with_a_hiccup(msg, t_ns):  # the process loses the CPU for 30 ms once
            calls[0] += 1
            if calls[0] == 40:
                time.sleep(0.03)
            return real(msg, t_ns)

        node.on_frame = on_frame_with_a_hiccup
        t0 = monotonic_ns()
        res = scratch.run(t0 + 60_000_000)
        elapsed = monotonic_ns() - t0
        del node.on_frame  # no reference cycle node -> shim -> node left for the GC
        assert node.samples == res["samples"]  # every feedback pair reached the compute path once
        assert node.missing_current == 0 and node.stale_samples == 0 and node.rx_bad == 0
        assert node.events == []  # no injected stall
    # it skips the periods the hiccup cost instead of answering them all afterwards, and the
    # injected 200 ms stall is not rehearsed: it ends about on time
    assert elapsed < 60_000_000 + 1_000_000_000
    assert 1 <= res["samples"] <= 600 - 250  # at most ~600 periods in 60 ms, less the ~300 of the hiccup
    assert res["answered"] == res["samples"]  # one CurrentCommand back for every sample
    assert _leftovers() == before


def test_a_run_rehearses_and_none_of_the_scratch_frames_reach_the_other_node(tmp_path):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "0.5", "--viz", "off",
                               "--interface", "unixcan", "--channel", f"reh-{uuid.uuid4().hex[:6]}")  # fmt: skip
    assert rc == 0, out
    timing = json.loads((run_dir / "timing.json").read_text())
    faults = json.loads((run_dir / "faults.json").read_text())
    ticks = timing["ticks"]
    reh_p = timing["plant"]["rehearsal"]
    # it rehearses whenever it had two periods for it (a loaded machine may deliver it late to its window)
    assert reh_p["late_commands"] == 0 and (reh_p["ticks"] >= 1 or reh_p["window_us"] < 200), reh_p
    reh = timing["controller"]["rehearsal"]
    assert reh["samples"] >= 1 and reh["answered"] == reh["samples"]
    # the plant's run sends one SpeedFeedback per tick: anything more the controller received would
    # be a scratch node's (hundreds of samples)
    by_id = faults["controller"]["rx_frames_by_id"]
    assert by_id["0x110"] <= ticks and by_id["0x120"] <= ticks
    assert faults["plant"]["rx_frames"] <= ticks + faults["plant"]["rx_run_control"] + ticks // 1000 + 2


def test_rehearsal_never_uses_the_runs_own_kind_of_bus():
    with pytest.raises(ValueError, match="virtual or unixcan"):
        _scratch("plant", load_scenario("paper_dist", {"duration": 1.0}), "socketcan")
