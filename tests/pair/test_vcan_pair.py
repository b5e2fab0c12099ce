"""The pair on real SocketCAN vcan0, picked by default because vcan0 is up (a qemu guest here:
``bash ../shared/tools/vcan-vm.sh run .venv/bin/python -m pytest -m vcan -q``; .ci/run does it).
The guest runs ~15× slower than the host, so the speed loop runs at 1 kHz."""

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
    rc, out, run_dir = run_cli(tmp_path, "speed_loop_1ms", "--duration", "0.5", "--viz", "off",
                               "--set", "realtime.ready_timeout_s=600", timeout=900)  # fmt: skip
    assert rc == 0, out
    faults = json.loads((run_dir / "faults.json").read_text())
    assert faults["bus"]["choice"]["interface"] == "socketcan"
    assert faults["bus"]["choice"]["channel"] == "vcan0"
    sig = pq.read_table(run_dir / "signals.parquet", columns=["k", "ctrl_processed", "speed_raw"]).to_pydict()
    assert len(sig["k"]) == 500
    assert sum(sig["ctrl_processed"]) > 400  # the controller answered over vcan0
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
