"""The bus is the only link between the nodes: the controller maps no shared memory of the plant's
(only the start time and its own ring), and the host's RunControl — start, re-enable, stop —
goes over the bus, is acted on, and is in bus.blf, decoded with the DBC."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import cantools
import pyarrow.parquet as pq

from emulator.run.lockstep import compare_runs
from emulator.run.replay import COMPARED, replay_signals
from tests.conftest import REPO, run_cli


def _node_pid(parent: int, kind: str, timeout: float = 60.0) -> int:
    end = time.time() + timeout
    while time.time() < end:
        out = subprocess.run(["pgrep", "-P", str(parent)], capture_output=True, text=True).stdout.split()
        for pid in map(int, out):
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_text().split("\0")
            except OSError:
                continue
            if "emulator.run.node_process" in argv and kind in argv:
                return pid
        time.sleep(0.05)
    raise AssertionError(f"no {kind} process")


def _shm_mapped(pid: int) -> set[str]:
    """Names of the POSIX shared-memory segments a process has mapped."""
    text = Path(f"/proc/{pid}/maps").read_text()
    return set(re.findall(r"/dev/shm/(\S+)", text))


def test_each_node_maps_only_its_own_shared_memory_and_the_start_time(tmp_path):
    out_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--duration", "4", "--viz", "off",
           "--interface", "unixcan", "--channel", f"shm-{uuid.uuid4().hex[:6]}", "--out", str(out_dir), "--quiet",
           "--fail-on-faults", "never"]  # fmt: skip
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        plant, ctrl = _node_pid(p.pid, "plant"), _node_pid(p.pid, "controller")
        end = time.time() + 60
        while time.time() < end and not any("running" in f.read_text() for f in out_dir.glob("*/plant.log")):
            time.sleep(0.05)
        time.sleep(0.3)  # in the run: every segment a node uses is mapped by now
        plant_maps, ctrl_maps = _shm_mapped(plant), _shm_mapped(ctrl)
    finally:
        _stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    tag = next(iter(n for n in plant_maps if n.endswith("-start")))[: -len("-start")]
    run_segments = {f"{tag}-{s}" for s in ("plant", "ctrl", "start", "frames")}
    own_scratch = {n for n in ctrl_maps if n.startswith(f"pmsmhil-{ctrl}-rehearsal-")}  # its rehearsal's ring
    assert ctrl_maps - own_scratch == {f"{tag}-ctrl", f"{tag}-start"}
    assert plant_maps & run_segments == {f"{tag}-plant", f"{tag}-frames", f"{tag}-start"}


def test_run_control_start_enable_stop_over_the_bus(tmp_path):
    """A 5 ms controller stall trips the drive's watchdog (1 ms); 20 ms after the host sees the trip
    in PlantStatus it sends Enable; the drive runs again at the next command. Start, Enable and
    Stop are in bus.blf as the plant received them, and the replay is bit for bit."""
    # 1.2 s after the stall: a loaded machine has frozen this VM for ~0.3 s, and the Enable needs
    # the host to see the trip and the plant to tick again
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "1.5", "--viz", "off", "--interface", "unixcan",
                               "--channel", f"rc-{uuid.uuid4().hex[:6]}",
                               "--set", "faults.controller_stall={at_s: 0.3, duration_ms: 5}", "--fail-on-faults", "never")  # fmt: skip
    assert rc == 0, out
    assert out.startswith("status: completed-with-faults\n") and "\n  faults: drive safe or gated off" in out
    db = cantools.database.load_file(str(REPO / "canbus" / "pmsm_hil.dbc"))
    commands = []
    with can.LogReader(str(run_dir / "bus.blf")) as reader:
        for msg in reader:
            if msg.arbitration_id == db.get_message_by_name("RunControl").frame_id:
                assert msg.is_rx
                commands.append(str(db.decode_message(msg.arbitration_id, msg.data)["Command"]))
    assert commands[0] == "start" and "enable" in commands and commands[-1] == "stop"
    faults = json.loads((run_dir / "faults.json").read_text())
    sent = [c["command"] for c in faults["host"]["run_control_sent"]]
    assert sent[0] == "start" and "enable" in sent and "stop" in sent
    # every Enable the host sent reached the plant (bus.blf is what it received); one sent in the
    # run's last tick arrives after it, so the plant's in-run count may miss that one
    assert commands.count("enable") == sent.count("enable")
    assert 1 <= faults["plant"]["rx_run_control"] <= sent.count("enable")
    state = pq.read_table(run_dir / "signals.parquet", columns=["drive_state"]).to_pydict()["drive_state"]
    stall = 3000  # the stall's tick: the trip follows it, the re-enable follows the trip
    tripped = next(k for k in range(stall, len(state)) if state[k] in (3, 4))
    assert any(state[k] == 2 for k in range(tripped, len(state)))
    events = [e["text"] for e in json.loads((run_dir / "timing.json").read_text())["plant_events"]]
    assert "re-enabled by host" in events
    recorded, replayed = replay_signals(run_dir)
    assert compare_runs(recorded, replayed, [*COMPARED, "drive_state"]) == {c: 0 for c in [*COMPARED, "drive_state"]}


def test_lockstep_has_the_hosts_re_enable_policy_and_a_replay_has_the_records():
    """Corrupted sequence counters make the controller skip samples and trip the watchdog (deterministic
    in lockstep). With drive.host_reenable_ms the lockstep host sends Enable that long after the trip
    (rounded to ticks) and the drive runs again at its next command; without it, it stays tripped."""
    import numpy as np

    from emulator.run.lockstep import lockstep_signals
    from emulator.run.scenario import load_scenario

    faults = {"faults.corrupt_probability": 0.01, "faults.corrupt_kinds": ["bad_counter"], "duration": 0.3}
    with_host = lockstep_signals(load_scenario("paper_dist", {**faults, "drive.host_reenable_ms": 20.0}))
    alone = lockstep_signals(load_scenario("paper_dist", {**faults, "drive.host_reenable_ms": None}))
    for sig in (with_host, alone):
        ds = sig["drive_state"]
        trip = int(np.argmax(ds == 3))
        assert trip > 0 and ds[trip - 1] == 2
    trip = int(np.argmax(with_host["drive_state"] == 3))
    back = trip + int(np.argmax(with_host["drive_state"][trip:] == 2))
    assert 200 <= back - trip <= 200 + 3  # 20 ms = 200 ticks, then the Enable and a fresh command
    assert set(alone["drive_state"][trip:]) <= {3, 4}  # nobody re-enables it
    np.testing.assert_array_equal(with_host["w"][:trip], alone["w"][:trip])  # the same run until then
