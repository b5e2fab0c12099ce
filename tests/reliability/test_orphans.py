"""No orphan, ever: a SIGKILLed or hung-up host takes its nodes and viz with it, and what it left
moved (CPU isolation) or allocated (shared memory) is undone by ``pmsm-hil doctor`` and the next run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from emulator.runtime import isolation as iso_mod
from emulator.runtime import knobs
from tests.pair.test_pair import REPO, _child_pids, _start, _wait_running, channel
from tests.plant.test_isolation import CPUS, _same_where_both_exist, _snapshot

needs_root_and_two_cpus = pytest.mark.skipif(
    os.geteuid() != 0 or len(CPUS) < 2, reason="CPU isolation needs root and two CPUs"
)


def _gone_within(pids: list[int], seconds: float) -> list[int]:
    """The pids still alive (not zombies reaped by init) after ``seconds``."""
    end = time.monotonic() + seconds
    alive = list(pids)
    while alive and time.monotonic() < end:
        alive = [p for p in alive if Path(f"/proc/{p}").exists() and _state(p) != "Z"]
        time.sleep(0.02)
    return alive


def _argv(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text().split("\0")
    except OSError:
        return []


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "Z"


def _doctor() -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "emulator.cli", "doctor"], cwd=REPO, capture_output=True,
                          text=True, timeout=60)  # fmt: skip


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGHUP])
def test_the_nodes_and_the_viz_die_with_their_host(tmp_path, how):
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "30", "--viz", "save", "--channel", channel(),
                        "--interface", "unixcan", "--set", "realtime.isolate=false")  # fmt: skip
    run_dir = _wait_running(out_dir)
    children = _child_pids(p.pid)
    nodes = [pid for pid in children if "emulator.run.node_process" in _argv(pid)]
    viz = [pid for pid in children if "viz.process" in _argv(pid)]
    assert len(nodes) == 2 and len(viz) == 1
    t_kill = time.monotonic()
    os.kill(p.pid, how)  # the host only: not its process group
    left = _gone_within(nodes, 1.0 if how == signal.SIGKILL else 10.0)
    print(f"nodes gone {time.monotonic() - t_kill:.2f} s after {how.name}")
    assert not left, f"nodes still running after the host got {how.name}: {left}"
    assert not _gone_within(children, 10.0)  # the viz too, once it has closed its recording
    p.communicate(timeout=30)
    print(f"host reaped {time.monotonic() - t_kill:.2f} s after {how.name}")
    if how == signal.SIGKILL:
        assert p.returncode == -signal.SIGKILL
        assert _doctor().returncode == 0  # whatever shared memory the killed run left goes
        assert not any(s.name.startswith(f"pmsmhil-{p.pid}-") for s in Path("/dev/shm").iterdir())
    else:  # a hang-up stops the run like Ctrl-C: the folder is written
        assert p.returncode == 130
        assert (run_dir / "signals.parquet").exists() and (run_dir / "summary.md").exists()


@needs_root_and_two_cpus
def test_isolation_left_by_a_killed_host_is_restored_by_the_doctor(tmp_path, kthreadd_on_every_cpu):
    """The isolation and the kernel knobs (the plant spins: RT throttling lifted; halt-polling where
    the kernel has it) that a SIGKILLed host leaves are put back by the doctor."""
    before = _snapshot()
    knob_files = [k.path for k in knobs.KNOBS if k.path.exists()]
    knobs_before = {f: f.read_text() for f in knob_files}
    if knobs.RT_RUNTIME.path.read_text().strip() == "-1":
        pytest.skip("RT throttling is off on this machine already: nothing to put back")
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "30", "--viz", "off", "--channel", channel(),
                        "--interface", "unixcan", "--set", "realtime.halt_poll_us=150")  # fmt: skip
    _wait_running(out_dir)
    plant_cpu = CPUS[-1]
    assert plant_cpu not in os.sched_getaffinity(kthreadd_on_every_cpu)  # moved for the run
    assert iso_mod.state_file(plant_cpu).exists()
    assert knobs.RT_RUNTIME.path.read_text().strip() == "-1"  # held for the spinning plant
    if knobs.HALT_POLL.path.exists():
        assert knobs.HALT_POLL.path.read_text().strip() == "150000"
    children = _child_pids(p.pid)
    os.kill(p.pid, signal.SIGKILL)
    assert not _gone_within(children, 1.0)
    p.communicate(timeout=30)
    assert plant_cpu not in os.sched_getaffinity(kthreadd_on_every_cpu)  # nobody put it back
    out = _doctor()
    assert out.returncode == 0 and f"restored the isolation of CPU {plant_cpu}" in out.stdout, out.stdout
    assert plant_cpu in os.sched_getaffinity(kthreadd_on_every_cpu)
    assert not iso_mod.state_file(plant_cpu).exists()
    _same_where_both_exist(before, _snapshot())
    assert "dropped the hold of run process" in out.stdout, out.stdout
    assert {f: f.read_text() for f in knob_files} == knobs_before


def test_the_doctor_removes_the_sockets_of_killed_nodes_and_spares_live_ones():
    import can

    from canbus.unixcan import channel_folder

    ch = channel()
    code = f"import can, time\nb = can.Bus(interface='unixcan', channel={ch!r})\nprint(b.path, flush=True)\ntime.sleep(60)\n"
    node = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, text=True)
    dead_path = node.stdout.readline().strip()
    node.kill()  # SIGKILL: its socket file stays, nobody bound to it
    node.wait()
    with can.Bus(interface="unixcan", channel=ch + "-live") as live:
        assert Path(dead_path).exists()
        out = _doctor()
        assert out.returncode == 0 and f"removed the unixcan channel {ch} (1 stale sockets)" in out.stdout, out.stdout
        assert not channel_folder(ch).exists()
        assert Path(live.path).exists()  # a live node's socket stays


def test_the_doctor_removes_shared_memory_of_dead_runs_only():
    """Segments named for a dead host pid go; those of a live process (this one) stay."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = Path(f"/dev/shm/pmsmhil-{dead.pid}-abc123-plant")
    stale_rehearsal = Path(f"/dev/shm/pmsmhil-{dead.pid}-rehearsal-abc123")  # a killed node's scratch ring
    live = Path(f"/dev/shm/pmsmhil-{os.getpid()}-abc123-plant")
    for seg in (stale, stale_rehearsal, live):
        seg.write_bytes(b"\0" * 4096)
    try:
        out = _doctor()
        assert out.returncode == 0 and f"removed {stale}" in out.stdout, out.stdout
        assert not stale.exists() and not stale_rehearsal.exists() and live.exists()
    finally:
        for seg in (stale, stale_rehearsal, live):
            seg.unlink(missing_ok=True)


def test_a_live_owner_keeps_its_isolation_record_and_a_dead_one_loses_it(tmp_path, monkeypatch):
    """A record whose process lives (this one included: a benchmark that holds the isolation over
    the runs it starts) is left alone; a dead owner's is restored and removed."""
    import json as _json

    monkeypatch.setattr(iso_mod, "STATE_DIR", tmp_path)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for cpu, owner in ((0, os.getpid()), (1, dead.pid)):
        (tmp_path / f"isolation-cpu{cpu}.json").write_text(_json.dumps(
            {"cpu": cpu, "housekeeping": [], "owner": owner, "threads": [], "irqs": []}))  # fmt: skip
    done = iso_mod.restore_leftovers()
    assert [i.owner for i in done] == [dead.pid]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["isolation-cpu0.json"]


def test_an_isolation_record_of_a_reused_pid_is_a_leftover(tmp_path, monkeypatch):
    """The owner is its pid and its start time: a live process that got the dead owner's pid
    (here this test's parent, with another start time) does not keep the isolation in force."""
    import json as _json

    from emulator.runtime.lifeline import process_start

    monkeypatch.setattr(iso_mod, "STATE_DIR", tmp_path)
    other = os.getppid()
    for cpu, start in ((0, process_start(other)), (1, process_start(other) + 1)):
        (tmp_path / f"isolation-cpu{cpu}.json").write_text(_json.dumps(
            {"cpu": cpu, "housekeeping": [], "owner": other, "owner_start": start, "threads": [], "irqs": []}))  # fmt: skip
    done = iso_mod.restore_leftovers()
    assert [i.cpu for i in done] == [1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["isolation-cpu0.json"]


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to make root's record folder and to drop to another user")
def test_the_doctor_as_another_user_says_what_it_cannot_see():
    """Root's records (/run/pmsm-hil, 0700) are invisible to another user: the doctor says so
    instead of "no kernel knob held"."""
    iso_mod.STATE_DIR.mkdir(mode=0o700, parents=True, exist_ok=True)
    code = ("import os, sys\n"
            "import emulator.cli as c, emulator.run.leftovers, emulator.runtime.isolation, canbus.claim\n"
            "import canbus.unixcan, canbus.unixcan.peers\n"
            "os.environ.pop('XDG_RUNTIME_DIR', None)\n"
            "os.setgid(65534); os.setuid(65534)\n"
            "sys.exit(c.main(['doctor']))\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=Path(__file__).resolve().parents[2])  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert f"cannot see {iso_mod.STATE_DIR}" in out.stdout
    assert "no kernel knob held" not in out.stdout
