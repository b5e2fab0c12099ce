"""recording.rrd of a real run, read back with Rerun's own reader, equals signals.parquet:
series paths, every tick, the values — also when the run is stopped with Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import REPO, run_cli
from viz.rrd_read import read_scalars

CHECKED = {  # signals.parquet column -> series path
    "w": "/speed/true",
    "i_q": "/currents/i_q",
    "iq_ref": "/currents/iq_ref",
    "u_q": "/voltages/u_q",
    "T_L": "/load/T_L",
    "w_ref": "/speed/reference",
    "overruns": "/timing/misses/plant/overruns",
}


def _check(run_dir, *, complete: bool) -> int:
    sig = pq.read_table(run_dir / "signals.parquet").to_pydict()
    n = len(sig["k"])
    scalars = read_scalars(run_dir / "recording.rrd", timeline="tick")
    for col, ent in CHECKED.items():
        assert ent in scalars, (ent, sorted(scalars)[:20])
        ticks, vals = scalars[ent]
        want = np.asarray(sig[col], dtype=float)
        have = np.nonzero(np.isfinite(want))[0]  # a controller column: the samples it processed
        # one stored row for each tick of the ring, in order, the very same float64 values
        np.testing.assert_array_equal(ticks, have[: len(ticks)])
        np.testing.assert_array_equal(vals.view(np.uint64), want[ticks].view(np.uint64))
        if complete:
            assert len(ticks) == len(have)
        else:
            assert len(ticks) >= 0.99 * len(have)  # Ctrl-C: all the viz had before the signal
    return n


def test_recording_equals_signals(tmp_path):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "0.5", "--channel", f"rec-{uuid.uuid4().hex[:6]}",
                               "--interface", "unixcan")  # fmt: skip
    assert rc == 0, out
    assert _check(run_dir, complete=True) == 5000
    assert os.path.getsize(run_dir / "recording.rrd") < 2 * os.path.getsize(run_dir / "signals.parquet")


def test_recording_after_ctrl_c(tmp_path):
    out_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--duration", "30", "--out", str(out_dir),
           "--quiet", "--interface", "unixcan", "--channel", f"rec-{uuid.uuid4().hex[:6]}"]  # fmt: skip
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    end = time.time() + 60
    while time.time() < end:
        logs = list(out_dir.glob("*/plant.log"))
        if logs and "plant: running" in logs[0].read_text():
            break
        time.sleep(0.05)
    time.sleep(1.0)
    run_dir = logs[0].parent
    # while the pair runs, the recording grows on tmpfs, not in the run folder (no disk writeback)
    spool = Path((run_dir / "viz.log").read_text().split("-> ", 1)[1].split()[0])
    assert spool.parent == Path("/dev/shm") and spool.stat().st_size > 0
    assert not (run_dir / "recording.rrd").exists()
    os.killpg(p.pid, signal.SIGINT)
    p.communicate(timeout=120)
    assert p.returncode == 130
    assert not spool.exists()
    n = _check(run_dir, complete=False)
    assert n > 5000


def test_a_recording_too_big_for_the_tmpfs_is_written_straight_to_the_run_folder():
    from emulator.run.orchestrator import RECORDING_BYTES_PER_TICK, SPOOL_DIR, SPOOL_SHARE, recording_spool
    from emulator.run.scenario import load_scenario

    st = os.statvfs(SPOOL_DIR)
    budget = SPOOL_SHARE * st.f_bavail * st.f_frsize
    fits = load_scenario("paper_dist", {"duration": 1.0})
    assert recording_spool(fits, "t").parent == SPOOL_DIR
    seconds = min(3600.0, budget / RECORDING_BYTES_PER_TICK / 1e4 * 1.5)  # 1.5x the budget
    if seconds >= 3600.0:
        pytest.skip("this tmpfs holds the longest allowed run's recording: nothing to refuse")
    assert recording_spool(load_scenario("paper_dist", {"duration": seconds}), "t") is None
