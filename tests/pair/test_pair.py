"""The emulator pair as real OS processes over a real python-can bus (unixcan here: no kernel CAN):
run folder, traffic log decoded with the DBC, RunControl on the bus, lockstep replay bit for bit,
what each process maps, dead peers, Ctrl-C. What is asserted holds however noisy the machine:
counts that must balance, bit-exact replays, the watchdog's tick arithmetic; never a timing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import cantools
import numpy as np
import pyarrow.parquet as pq
import pytest

from emulator.run.lockstep import compare_runs
from emulator.run.replay import COMPARED, replay_signals
from tests.conftest import REPO, noise_proof, run_cli

RUN_FILES = ("scenario.yaml", "signals.parquet", "metrics.json", "timing.json", "bus.blf", "summary.md")


def channel() -> str:
    return f"test-{uuid.uuid4().hex[:8]}"


@pytest.fixture(scope="module")
def rt_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rt")
    rc, out, run_dir = run_cli(tmp, "paper_dist", "--duration", "0.6", "--viz", "off", "--channel", channel(),
                               "--interface", "unixcan")  # fmt: skip
    assert rc == 0, out
    return run_dir, out


def test_run_folder_is_complete(rt_run):
    run_dir, out = rt_run
    for f in RUN_FILES:
        assert (run_dir / f).stat().st_size > 0, f
    sig = pq.read_table(run_dir / "signals.parquet").to_pydict()
    assert len(sig["k"]) == 6000
    assert sig["k"] == list(range(6000))
    timing = json.loads((run_dir / "timing.json").read_text())
    assert timing["plant"]["sched"]["cpu_affinity"]
    assert "steady" in timing["plant"]
    assert "late_commands" in timing
    assert "ISE" in out or "ise" in out.lower()
    # the controller answered samples, and its own count agrees with the plant's record of them
    faults = json.loads((run_dir / "faults.json").read_text())
    assert 0 < sum(sig["ctrl_processed"]) == faults["controller"]["samples"] <= 6000


def test_traffic_log_decodes_with_the_dbc(rt_run):
    run_dir, _ = rt_run
    db = cantools.database.load_file(str(REPO / "canbus" / "pmsm_hil.dbc"))
    sig = pq.read_table(run_dir / "signals.parquet", columns=["speed_raw", "iqref_raw"]).to_pydict()
    speeds, cmds, run_control, plant_states = {}, {}, [], []
    with can.LogReader(str(run_dir / "bus.blf")) as reader:
        for msg in reader:
            name = db.get_message_by_frame_id(msg.arbitration_id).name
            raw = db.decode_message(msg.arbitration_id, msg.data, scaling=False)
            if name == "SpeedFeedback":
                speeds.setdefault(raw["Seq"], raw["Speed"])
            elif name == "CurrentCommand":
                cmds.setdefault(raw["Seq"], raw["IqRef"])
            elif name == "PlantStatus":
                plant_states.append(str(db.decode_message(msg.arbitration_id, msg.data)["State"]))
            elif name == "RunControl":
                assert msg.is_rx  # the plant received it from the host
                run_control.append(str(db.decode_message(msg.arbitration_id, msg.data)["Command"]))
    assert len(speeds) == 6000  # every sample (rebuilt bit-exactly from the telemetry)
    # the plant's heartbeat (10 Hz and on every change of state: all of them), its last one says
    # stopped; the host started and stopped the run over the bus
    faults = json.loads((run_dir / "faults.json").read_text())
    assert len(plant_states) == faults["plant"]["tx_status_frames"] >= 6
    assert plant_states[0] == "running" and plant_states[-1] == "stopped"
    assert run_control[0] == "start" and run_control[-1] == "stop"
    assert set(run_control) <= {"start", "enable", "stop"}
    for k in (0, 100, 2500, 5999):
        assert speeds[k] == sig["speed_raw"][k]
    answered = [k for k in range(1, 6000) if not np.isnan(sig["iqref_raw"][k])]
    for k in answered[:: max(1, len(answered) // 50)]:
        assert cmds[k] == int(sig["iqref_raw"][k])


def test_lockstep_replays_the_real_time_run_bit_for_bit(rt_run):
    run_dir, _ = rt_run
    recorded, replayed = replay_signals(run_dir)
    diff = compare_runs(recorded, replayed, COMPARED)
    assert diff == {c: 0 for c in COMPARED}
    late = int(np.sum(np.asarray(recorded["late"]) > 0))
    print(f"replayed {late} late ticks exactly")


def test_lockstep_run_reaches_the_reference(tmp_path):
    rc, out, run_dir = run_cli(tmp_path, "paper_nodist", "--lockstep", "--viz", "off", "--duration", "0.1")
    assert rc == 0, out
    sig = pq.read_table(run_dir / "signals.parquet", columns=["w", "late"]).to_pydict()
    assert sig["w"][-1] == pytest.approx(700 * 2 * np.pi / 60, rel=0.01)
    assert sum(sig["late"]) == 0
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["step"]


def _start(tmp_path, *args):
    out_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "emulator.cli", "run", *noise_proof(args), "--out", str(out_dir), "--quiet"]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)  # fmt: skip
    return p, out_dir


def _wait_running(out_dir, timeout=60):
    end = time.time() + timeout
    while time.time() < end:
        logs = list(out_dir.glob("*/plant.log"))
        if logs and "plant: running" in logs[0].read_text():
            return logs[0].parent
        time.sleep(0.05)
    raise AssertionError("run did not start")


def _child_pids(parent: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(parent)], capture_output=True, text=True).stdout.split()
    return [int(x) for x in out]


def _node_pid(parent: int, kind: str) -> int:
    """The pid of the orchestrator's node process of ``kind`` (plant, controller)."""
    for pid in _child_pids(parent):
        argv = Path(f"/proc/{pid}/cmdline").read_text().split("\0")
        if "emulator.run.node_process" in argv and kind in argv:
            return pid
    raise AssertionError(f"no {kind} process")


def test_killing_the_controller_trips_the_watchdog(tmp_path):
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "3", "--viz", "off", "--channel", channel(),
                        "--interface", "unixcan")  # fmt: skip
    run_dir = _wait_running(out_dir)
    time.sleep(1.0)  # the run is under way
    os.kill(_node_pid(p.pid, "controller"), signal.SIGKILL)
    _stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 3, stderr
    assert "controller process died" in stderr
    for f in RUN_FILES:
        assert (run_dir / f).exists(), f
    sig = pq.read_table(run_dir / "signals.parquet", columns=["cmd_seq", "drive_state", "k"]).to_pydict()
    assert len(sig["k"]) == 30000  # the plant kept running to the end
    state = np.asarray(sig["drive_state"])
    cmd = np.asarray(sig["cmd_seq"])
    fresh = np.nonzero(np.diff(cmd) > 0)[0] + 1  # ticks at which a new command was applied
    trips = np.nonzero((state[1:] == 3) & (state[:-1] == 2))[0] + 1
    assert len(trips) >= 1 and state[-1] >= 3  # tripped, and stayed safe (no re-enable)
    for trip in trips:  # every trip (the kill's, and any load-induced stall): exactly W ticks after
        last_new = fresh[fresh < trip].max()  # the last valid command before it
        assert trip - last_new == 10  # watchdog_ticks = 10 → 1 ms
    timing = json.loads((run_dir / "timing.json").read_text())
    assert timing["watchdog"]["trips"]


def test_ctrl_c_stops_everything_and_keeps_what_was_measured(tmp_path):
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "30", "--viz", "off", "--channel", channel(),
                        "--interface", "unixcan")  # fmt: skip
    run_dir = _wait_running(out_dir)
    time.sleep(1.0)
    kids = _child_pids(p.pid)
    names = {pid: Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")[:120] for pid in kids}
    os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
    t0 = time.time()
    p.communicate(timeout=60)
    assert p.returncode == 130
    def alive(pid: int) -> bool:
        status = Path(f"/proc/{pid}/status")
        try:
            return status.exists() and "zombie" not in status.read_text().lower()
        except OSError:
            return False

    # every child (plant, controller, viz, Python's resource tracker) is gone within 1 s
    end = time.time() + 1.0
    while any(alive(pid) for pid in kids) and time.time() < end:
        time.sleep(0.02)
    for pid in kids:
        assert not alive(pid), names[pid]
    for f in RUN_FILES:
        assert (run_dir / f).exists(), f
    n = pq.read_metadata(run_dir / "signals.parquet").num_rows
    assert 1000 < n < 300000
    assert time.time() - t0 < 30


def test_injected_faults_are_counted_and_never_crash(tmp_path):
    """Drops, delays, corrupt frames (bad counter, wrong DLC, unknown ID) and a 5 ms controller stall:
    the run completes, every injected fault is counted, the plant detects the malformed ones, and
    lockstep replays the run bit for bit (the injector decides from (seed, frame, k) alone)."""
    rc, out, run_dir = run_cli(
        tmp_path, "paper_dist", "--duration", "0.6", "--viz", "off", "--interface", "unixcan", "--channel", channel(),
        *FAULTS, "--set", "faults.controller_stall={at_s: 0.3, duration_ms: 5}", "--fail-on-faults", "never",
    )  # fmt: skip
    assert rc == 0, out
    faults = json.loads((run_dir / "faults.json").read_text())
    assert faults["status"]["status"] == "completed-with-faults"  # and says why:
    named = next(r for r in faults["status"]["reasons"] if "frame faults injected" in r)
    kinds = ("dropped", "delayed", "stalled", "corrupt_bad_counter", "corrupt_wrong_dlc", "corrupt_unknown_id")
    each = sum(faults[who]["faults_injected"].get(kind, 0) for who in ("plant", "controller") for kind in kinds)
    assert named.startswith(f"{each} frame faults injected"), (named, each)  # each fault once, no frame counted
    inj = faults["controller"]["faults_injected"]
    assert inj["dropped"] > 10 and inj["delayed"] > 10, inj
    assert sum(v for k, v in inj.items() if k.startswith("corrupt_")) > 10, inj
    assert faults["plant"]["rx_bad"] > 0, faults["plant"]  # malformed commands seen and refused, not applied
    ev = [e["text"] for e in faults["controller"]["events"]]
    assert any("stall" in t for t in ev), ev
    sig = pq.read_table(run_dir / "signals.parquet", columns=["late", "k"]).to_pydict()
    assert len(sig["k"]) == 6000
    assert sum(sig["late"]) >= 50, out  # the stall (50 ticks) alone holds stale commands
    recorded, replayed = replay_signals(run_dir)
    assert compare_runs(recorded, replayed, COMPARED) == {c: 0 for c in COMPARED}


FAULTS = ("--set", "faults.drop_probability=0.01", "--set", "faults.corrupt_probability=0.01",
          "--set", "faults.extra_delay_ticks=2", "--set", "faults.delay_probability=0.01")  # fmt: skip


def test_the_loop_holds_the_speed_through_the_injected_bus_faults(tmp_path):
    """Drops, delays and corruptions that a receiver refuses (wrong DLC, unknown ID) in lockstep,
    where nothing else disturbs the loop: it still holds 700 r/min under the load. (A corrupt
    counter that jumps makes the controller skip samples: that trips the watchdog, as above.)"""
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--lockstep", "--viz", "off", "--duration", "0.6", *FAULTS,
                               "--set", "faults.corrupt_kinds=[wrong_dlc, unknown_id]")  # fmt: skip
    assert rc == 0, out
    sig = pq.read_table(run_dir / "signals.parquet", columns=["late", "w", "drive_state"]).to_pydict()
    assert 0 < sum(sig["late"]) < 6000 * 0.10  # ~1 % each of drops, delays, corruptions, both ways
    assert set(sig["drive_state"]) == {2}  # never long enough without a command to trip the watchdog
    assert max(abs(w - 73.3) for w in sig["w"][3000:]) < 2.0  # from 0.3 s on, under 1.2 N·m


def test_a_controller_behind_at_the_end_accounts_for_every_frame_the_plant_sent(tmp_path):
    """The controller hangs 400 ms from 30 ms before the end: the run stops while it is behind
    (the host sends Stop once the plant says it has finished, again every 100 ms; it kills a
    child after 1 s). Conservation on the bus: every frame the plant sent in the run was received by
    the controller, left in its queue when it stopped, or refused by a full queue (counted as
    dropped by the plant; a status frame lost on the way to the host shows as a gap in its Counter)."""
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "0.3", "--viz", "off", "--interface", "unixcan",
                               "--channel", channel(), "--set", "faults.controller_stall={at_s: 0.27, duration_ms: 400}",
                               "--fail-on-faults", "never")  # fmt: skip
    assert rc == 0, out
    faults = json.loads((run_dir / "faults.json").read_text())
    assert faults["status"]["status"] == "completed-with-faults"
    assert any("watchdog trip" in r for r in faults["status"]["reasons"]), faults["status"]
    sig = pq.read_table(run_dir / "signals.parquet", columns=["k", "ctrl_processed", "tx_0x110", "tx_0x120"]).to_pydict()
    ctrl, plant = faults["controller"], faults["plant"]
    assert int(sig["tx_0x110"][-1]) == int(sig["tx_0x120"][-1]) == 3000  # two feedback frames per tick
    sent = 2 * 3000 + plant["tx_status_frames"]  # and PlantStatus, 10 Hz, on changes, and the last one
    plant_ids = ("0x110", "0x120", "0x701")
    received = sum(ctrl["rx_frames_by_id"].get(i, 0) for i in plant_ids)
    left = sum(ctrl["rx_left_at_stop_by_id"].get(i, 0) for i in plant_ids)
    lost_to_host = faults["host"]["heartbeats"]["plant"]["missed"]
    assert plant["tx_dropped"] > 0  # it was behind, its queue full
    assert received + left + plant["tx_dropped"] - lost_to_host == sent
    assert sum(sig["ctrl_processed"]) == ctrl["samples"] < 3000 - 200  # the stalled samples stay unanswered


def test_killing_the_plant_stops_the_controller_cleanly(tmp_path):
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "5", "--viz", "off", "--channel", channel(),
                        "--interface", "unixcan")  # fmt: skip
    run_dir = _wait_running(out_dir)
    time.sleep(0.5)
    os.kill(_node_pid(p.pid, "plant"), signal.SIGKILL)
    _stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 3 and "plant process died" in stderr
    faults = json.loads((run_dir / "faults.json").read_text())
    assert faults["exit_codes"]["controller"] == 0  # the host's Stop over the bus: it left on its own
    for f in RUN_FILES:
        assert (run_dir / f).exists(), f
    assert 1000 < pq.read_metadata(run_dir / "signals.parquet").num_rows < 50000


def test_sigterm_to_the_orchestrator(tmp_path):
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "30", "--viz", "save", "--channel", channel(),
                        "--interface", "unixcan", "--bus-log", "blf,asc,log")  # fmt: skip
    run_dir = _wait_running(out_dir)
    time.sleep(0.5)
    kids = _child_pids(p.pid)
    t0 = time.time()
    p.send_signal(signal.SIGTERM)  # to the orchestrator only: it must stop its children itself
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, (p.returncode, stdout, stderr)
    assert time.time() - t0 < 20
    time.sleep(1.0)
    for pid in kids:
        st = Path(f"/proc/{pid}/status")
        assert not st.exists() or "zombie" in st.read_text().lower(), (pid, st.read_text())
    n = pq.read_metadata(run_dir / "signals.parquet").num_rows
    received = json.loads((run_dir / "faults.json").read_text())["plant"]["rx_frames"]
    for fmt in ("blf", "asc", "log"):
        with can.LogReader(str(run_dir / f"bus.{fmt}")) as reader:
            count = sum(1 for _ in reader)
        # the plant's two feedback frames per tick and every frame it received (a command per
        # answered tick: a loaded machine makes some late), in every format
        assert count >= 2 * n + received - 10, (fmt, count, n, received)


def test_a_pair_that_is_not_ready_in_time_is_stopped_and_named(tmp_path):
    # two Python processes importing numpy and python-can take far longer than 10 ms to be ready
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "1", "--viz", "off", "--channel", channel(),
                               "--interface", "unixcan", "--set", "realtime.ready_timeout_s=0.01")  # fmt: skip
    assert rc == 3, out
    assert "the pair was not ready within 0.01 s (not ready: plant" in out
    assert "realtime.ready_timeout_s" in out
    status = json.loads((run_dir / "faults.json").read_text())["status"]
    assert status["exit_code"] == 3 and status["status"] == "failed"
    leftovers = subprocess.run(["pgrep", "-f", str(run_dir)], capture_output=True, text=True).stdout.split()
    assert leftovers == []  # no node outlives the orchestrator
