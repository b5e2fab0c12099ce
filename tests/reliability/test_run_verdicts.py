"""A run's verdict tells the truth (emulator/run/verdict.py): a viz killed, a plant stopped, a
controller hung past the end, injected faults — each run says what happened, in its exit status
and its files, and its folder stays complete and readable by the ecosystem's own readers."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import can
import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import run_cli
from tests.pair.test_pair import _child_pids, _start, _wait_running, channel


def _verdict(run_dir: Path) -> dict:
    timing = json.loads((run_dir / "timing.json").read_text())["verdict"]
    faults = json.loads((run_dir / "faults.json").read_text())["status"]
    assert timing == faults  # one verdict, in both files
    head = (run_dir / "summary.md").read_text().splitlines()[2]
    assert f"status {timing['status']}" in head, head  # and in the summary's first line
    return timing


def _readable(run_dir: Path, ticks: int) -> None:
    """The files a user opens with the ecosystem's tools open, whole."""
    from viz.rrd_read import read_scalars

    assert pq.read_table(run_dir / "signals.parquet").num_rows == ticks
    with can.BLFReader(str(run_dir / "bus.blf")) as blf:
        assert sum(1 for _ in blf) > 0
    if (run_dir / "recording.rrd").exists():
        series = read_scalars(run_dir / "recording.rrd")
        ks, _ = series[next(p for p in series if p.endswith("/w") or "speed" in p)]
        assert ks.max() == ticks - 1  # the recording reaches the last tick


def _run_and_signal_a_child(tmp_path, match: str, sig: int, *args: str) -> tuple[int, str, Path]:
    """A real-time paper_dist run; 0.5 s into it the child whose argv holds ``match`` gets ``sig``.
    Returns (exit status, stderr, run folder)."""
    p, out_dir = _start(tmp_path, "paper_dist", "--channel", channel(), "--interface", "unixcan", *args)
    run_dir = _wait_running(out_dir)
    time.sleep(0.5)
    child = next((pid for pid in _child_pids(p.pid) if match in Path(f"/proc/{pid}/cmdline").read_text().split("\0")),
                 None)  # fmt: skip
    assert child is not None, f"no child {match}"
    os.kill(child, sig)
    _out, err = p.communicate(timeout=300)
    return p.returncode, err, run_dir


def test_a_viz_killed_mid_run_has_its_recording_rebuilt_and_said(tmp_path):
    rc, err, run_dir = _run_and_signal_a_child(tmp_path, "viz.process", signal.SIGKILL, "--duration", "2",
                                               "--viz", "save", "--fail-on-faults", "never")  # fmt: skip
    assert rc == 0, err
    v = _verdict(run_dir)
    assert v["status"] == "completed-with-faults"
    assert any("recording.rrd rebuilt from the rings" in r for r in v["reasons"]), v
    _readable(run_dir, 20000)


def test_a_plant_stopped_mid_run_is_a_failed_run(tmp_path):
    rc, err, run_dir = _run_and_signal_a_child(tmp_path, "plant", signal.SIGTERM, "--duration", "3", "--viz", "off")
    assert rc == 3, err
    v = _verdict(run_dir)
    assert v["status"] == "failed" and "the plant stopped at tick" in v["reasons"][0] and "of 30000" in v["reasons"][0]
    assert "pmsm-hil: failed: the plant stopped at tick" in err


@pytest.mark.parametrize("policy, rc", [("auto", 1), ("never", 0)])
def test_a_controller_stalled_past_the_end_is_stopped_counted_and_fails_the_run(tmp_path, policy, rc):
    """It hangs from 0.1 s for 3 s of a 0.5 s run: the drive is off 80 % of the run, the controller
    ignores the Stop and is terminated, and still writes its counters."""
    code, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "0.5", "--viz", "off", "--channel", channel(),
                                 "--interface", "unixcan", "--fail-on-faults", policy,
                                 "--set", "faults.controller_stall={at_s: 0.1, duration_ms: 3000}")  # fmt: skip
    assert code == rc, out
    v = _verdict(run_dir)
    assert v["status"] == "completed-with-faults"
    assert any(r.startswith("drive safe or gated off") for r in v["failing"]), v
    assert any("did not stop at the host's Stop (terminated" in r for r in v["failing"]), v
    faults = json.loads((run_dir / "faults.json").read_text())
    # its counters survived: the report counts every sample its ring recorded before the hang
    answered = pq.read_table(run_dir / "signals.parquet", columns=["ctrl_processed"]).to_pydict()["ctrl_processed"]
    assert faults["controller"]["samples"] == int(np.sum(np.asarray(answered, dtype=float) > 0)) > 0  # NaN: not answered
    _readable(run_dir, 5000)


def test_a_lockstep_run_is_judged_but_its_faults_do_not_fail_it_by_default(tmp_path):
    code, out, run_dir = run_cli(tmp_path, "paper_dist", "--lockstep", "--duration", "0.3", "--viz", "off",
                                 "--set", "faults.corrupt_probability=0.02", "--set", "faults.corrupt_kinds=[bad_counter]")  # fmt: skip
    assert code == 0, out
    v = _verdict(run_dir)
    assert v["status"] == "completed-with-faults" and v["exit_code"] == 0
    assert any("frames rejected (injected faults)" in r for r in v["reasons"]), v
    code, out, _ = run_cli(tmp_path, "paper_dist", "--lockstep", "--duration", "0.3", "--viz", "off",
                           "--set", "faults.corrupt_probability=0.02", "--set", "faults.corrupt_kinds=[bad_counter]",
                           "--fail-on-faults", "always")  # fmt: skip
    assert code == 1, out


def test_a_real_time_run_with_injected_bus_faults_has_a_whole_folder_and_says_so(tmp_path):
    from tests.pair.test_pair import FAULTS

    code, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "1", "--viz", "save", "--channel", channel(),
                                 "--interface", "unixcan", *FAULTS, "--fail-on-faults", "never")  # fmt: skip
    assert code == 0, out
    v = _verdict(run_dir)
    assert v["status"] == "completed-with-faults"
    assert any("frame faults injected" in r for r in v["reasons"]) and v["processes"]["viz"]["finished"], v
    _readable(run_dir, 10000)


def test_a_frozen_plant_has_its_skipped_periods_and_longest_freeze_named(tmp_path):
    """SIGSTOP the plant for 0.4 s (a real freeze: no tick runs) and SIGCONT it: the verdict names
    the skipped periods and the longest freeze, from the plant's own count, and fails the run
    (more than 5 % of its periods skipped)."""
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "2.0", "--viz", "off", "--channel", channel(),
                        "--interface", "unixcan", "--fail-on-faults", "auto")  # fmt: skip
    run_dir = _wait_running(out_dir)
    time.sleep(0.5)
    plant = next(pid for pid in _child_pids(p.pid) if "plant" in Path(f"/proc/{pid}/cmdline").read_text().split("\0"))
    os.kill(plant, signal.SIGSTOP)
    time.sleep(0.4)
    os.kill(plant, signal.SIGCONT)
    _out, err = p.communicate(timeout=120)
    verdict = _verdict(run_dir)
    named = [r for r in verdict["reasons"] if r.startswith("the plant skipped")]
    assert len(named) == 1, verdict
    sig = pq.read_table(run_dir / "signals.parquet", columns=["missed_periods"]).to_pydict()["missed_periods"]
    assert f"the plant skipped {int(sig[-1])} periods" in named[0]  # the plant's own count
    assert int(sig[-1]) >= 3000  # 0.4 s of 100 µs periods, less what the stop took to land
    longest_ms = float(named[0].split("the longest freeze ")[1].split(" ms")[0])
    assert 300 <= longest_ms <= 5000, named[0]
    assert named[0] in verdict["failing"] and p.returncode == 1, err
