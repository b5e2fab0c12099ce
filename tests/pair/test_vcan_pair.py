"""The pair on real SocketCAN vcan0, picked by default because vcan0 is up (a qemu guest here:
``bash scripts/vcan-guest.sh run .venv/bin/python -m pytest -m vcan -q``; .ci/run does it).

The guest is software-emulated (TCG), 15–40× slower than the host, so the test runs
speed_loop_1ms at a 4 ms period and checks behaviour, not the guest's speed: the run chose
vcan0, the kernel delivered every frame (no drop in /proc/net/softnet_stat), the controller
answered the samples it was sent, and bus.blf decodes with the DBC and agrees with the
telemetry. The drop check is what failed when a spinning SCHED_FIFO node starved its CPU's
ksoftirqd (emulator/runtime/isolation.py): 610 frames were dropped at a 1 ms period and the
controller's feedback stopped for good; how many samples it answered then depended on the CI
machine."""

from __future__ import annotations

import json
from pathlib import Path

import can
import cantools
import pyarrow.parquet as pq
import pytest

from tests.conftest import REPO, run_cli

pytestmark = [
    pytest.mark.vcan,
    pytest.mark.skipif(not Path("/sys/class/net/vcan0").exists(), reason="needs SocketCAN vcan0"),
]


def _softnet_dropped() -> int:
    """Frames the kernel dropped for a full per-CPU backlog since boot (column 2 of
    /proc/net/softnet_stat, hex, one row per CPU)."""
    rows = Path("/proc/net/softnet_stat").read_text().split("\n")
    return sum(int(r.split()[1], 16) for r in rows if r.strip())


def test_pair_on_vcan0_by_default(tmp_path):
    dropped_before = _softnet_dropped()
    # start-up in the emulated (TCG) guest, over 9p, has taken 100-130 s: the default 120 s limit is too tight
    rc, out, run_dir = run_cli(tmp_path, "speed_loop_1ms", "--duration", "2.0", "--viz", "off",
                               "--set", "control_period=0.004",
                               "--set", "realtime.ready_timeout_s=600", timeout=900)  # fmt: skip
    assert rc == 0, out
    faults = json.loads((run_dir / "faults.json").read_text())
    assert faults["bus"]["choice"]["interface"] == "socketcan"
    assert faults["bus"]["choice"]["channel"] == "vcan0"
    sig = pq.read_table(run_dir / "signals.parquet", columns=["k", "ctrl_processed", "speed_raw"]).to_pydict()
    assert len(sig["k"]) == 500
    unanswered = [k for k, p in zip(sig["k"], sig["ctrl_processed"], strict=True) if not p]
    assert _softnet_dropped() == dropped_before, f"the kernel dropped frames\n{out}"
    # the controller answered over vcan0 (a sample goes unanswered when the guest stalls so long
    # that the run ends before its frame is taken; what it missed, and why, is in the message)
    assert len(unanswered) < 125, f"unanswered samples {unanswered[:10]}…{unanswered[-10:]}\n{out}"
    assert faults["controller"]["samples"] == 500 - len(unanswered)
    db = cantools.database.load_file(str(REPO / "canbus" / "pmsm_hil.dbc"))
    seen = set()
    with can.LogReader(str(run_dir / "bus.blf")) as reader:
        for msg in reader:
            raw = db.decode_message(msg.arbitration_id, msg.data, scaling=False)
            name = db.get_message_by_frame_id(msg.arbitration_id).name
            seen.add(name)
            if name == "SpeedFeedback" and raw["Seq"] == 100:
                assert raw["Speed"] == sig["speed_raw"][100]
    assert {"SpeedFeedback", "CurrentFeedback", "CurrentCommand"} <= seen
