"""The pair on real SocketCAN vcan0, picked by default because vcan0 is up (a qemu guest here:
``bash ../shared/tools/vcan-vm.sh run .venv/bin/python -m pytest -m vcan -q``; .ci/run does it).
The guest is software-emulated (TCG), 15–40× slower than the host: there the plant's tick took
1.2 ms (p50) at a 1 ms period and 1.5 ms (p99 2.0–2.2 ms) at 2 ms, so at 1 kHz the pair was over
its capacity and how many samples the controller answered depended on the CI machine (fresh-clone
CI runs: 149 and 362 of 500). This test checks behaviour on vcan0, not the guest's speed, so it
runs speed_loop_1ms at a 4 ms period. There, in the guest, the plant's tick took 1.66 ms p50 and
2.9–3.8 ms p99, the controller's 0.47 ms p50, and all 500 samples were answered in both runs; the
loop stays stable at 4 ms (lockstep: overshoot 49 %, load-step dip 216 r/min)."""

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


def test_pair_on_vcan0_by_default(tmp_path):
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
    # the controller answered over vcan0 (what it missed, and why, is in the message if not)
    assert len(unanswered) < 50, f"unanswered samples {unanswered[:10]}…{unanswered[-10:]}\n{out}"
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
