"""python-can's own tools on a running pair's unixcan bus, as they would be on vcan0: the logger
(``python -m can.logger``) joins mid-run and records the frames sent from then on, in order,
checked against the plant's own traffic log (bus.blf). A receiver's queue holds 10 datagrams
(net.unix.max_dgram_qlen) and the pair's nodes never wait for a slow peer, so a copy the logger
was too slow to take is lost, as on a real bus, and counted in its sender's tx_dropped: every
frame the plant sent after the logger joined is in the logger's file or in that count.

The pair runs at 1 kHz (speed_loop_1ms, ~3,000 frames/s): at 10 kHz it sends ~30,000 frames/s
with both CPUs of a 2-vCPU machine its own, more than a Python process can record there."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import can
import cantools

from tests.conftest import REPO
from tests.pair.test_pair import _start, _wait_running, channel


def _frames(reader) -> list[tuple[int, bytes, bool]]:
    return [(m.arbitration_id, bytes(m.data), bool(m.is_rx)) for m in reader]


def test_python_can_logger_joining_a_running_pair_records_every_frame_from_then_on(tmp_path):
    ch = channel()
    p, out_dir = _start(tmp_path, "speed_loop_1ms", "--duration", "5", "--viz", "off", "--channel", ch,
                        "--interface", "unixcan")  # fmt: skip
    run_dir = _wait_running(out_dir)
    time.sleep(0.5)  # the pair is under way
    log = tmp_path / "joined.asc"  # text: a SIGINT mid-write leaves it readable
    logger = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "unixcan", "-c", ch, "-f", str(log)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _out, err = p.communicate(timeout=180)
    finally:
        logger.send_signal(signal.SIGINT)
        _lout, lerr = logger.communicate(timeout=60)
    assert p.returncode == 0, err
    with can.ASCReader(str(log)) as r:
        logged = _frames(r)
    with can.BLFReader(str(run_dir / "bus.blf")) as r:
        plant = _frames(r)
    db = cantools.database.load_file(str(REPO / "canbus" / "pmsm_hil.dbc"))
    sent_by_plant = [(i, d) for i, d, rx in plant if not rx]
    received_by_plant = [(i, d) for i, d, rx in plant if rx]
    plant_ids = {i for i, _ in sent_by_plant}
    feedback = db.get_message_by_name("SpeedFeedback").frame_id  # its Seq is unique in a 5 s run
    seen_plant = [(i, d) for i, d, _ in logged if i in plant_ids]
    # it joined during the run (how many it recorded is the machine's: 279 to 4,000 seen here)
    assert sum(i == feedback for i, _ in seen_plant) > 0, lerr
    # from the first SpeedFeedback the logger got: the plant's frames, in the plant's order, each
    # one either recorded or counted as a lost copy
    j = next(j for j, (i, _) in enumerate(seen_plant) if i == feedback)
    first = sent_by_plant.index(seen_plant[j])
    assert first > 0  # it joined mid-run
    after = iter(sent_by_plant[first:])
    assert all(f in after for f in seen_plant[j:])  # a subsequence: nothing reordered, nothing made up
    faults = json.loads((run_dir / "faults.json").read_text())
    missed = len(sent_by_plant) - first - len(seen_plant[j:])
    assert 0 <= missed <= faults["plant"]["tx_dropped"]
    # the frames the plant received from its peers after the logger joined: recorded or lost
    others = [(i, d) for i, d, _ in logged if i not in plant_ids]
    first_rx = received_by_plant.index(others[0]) if others else len(received_by_plant)
    missed_rx = len(set(received_by_plant[first_rx:]) - set(others))
    assert missed_rx <= faults["controller"]["tx_dropped"] + faults["host"].get("tx_dropped", 0)
