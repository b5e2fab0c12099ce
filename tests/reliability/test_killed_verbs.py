"""A study verb killed with any signal: its worker processes die with it (Dask's local cluster
included), SIGTERM and SIGHUP end it like Ctrl-C (one line, exit 130, no traceback), and a
killed `timing` has its kernel knobs put back by the next command."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import REPO


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (from /proc's parent links, read independently of psutil)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").glob("[0-9]*"):
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
        children.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for p in pids:
        try:
            if Path(f"/proc/{p}/stat").read_text().split(") ", 1)[1][0] != "Z":
                alive.add(p)
        except (OSError, IndexError):
            pass
    return alive


def _kill_and_reap(p: subprocess.Popen, sig: int, seen: set[int], timeout: float) -> str:
    """Send ``sig`` to the verb, wait ``timeout`` s for it, and assert that none of the processes seen below it
    outlives it by more than 10 s; returns its stderr."""
    os.kill(p.pid, sig)
    _out, err = p.communicate(timeout=timeout)
    deadline = time.monotonic() + 10
    while _alive(seen) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(seen), f"left behind: {_alive(seen)}"
    return err


VERBS = {
    "bench": ["bench", "--quick", "--workers", "2"],
    "tune": ["tune", "conventional", "--trials", "40", "--workers", "2", "--duration", "0.05"],
}


CASES = [("bench", signal.SIGTERM, "starting"), ("bench", signal.SIGKILL, "starting"),
         ("bench", signal.SIGTERM, "running"), ("bench", signal.SIGHUP, "running"),
         ("bench", signal.SIGKILL, "running"), ("tune", signal.SIGTERM, "running")]  # fmt: skip


@pytest.mark.parametrize(("verb", "sig", "moment"), CASES)
def test_a_killed_study_verb_leaves_no_process_and_says_so(tmp_path, verb, sig, moment):
    """``starting``: while Dask's local cluster starts its workers (the first child is there);
    ``running``: a second after the workers are up."""
    cmd = [sys.executable, "-m", "emulator.cli", *VERBS[verb], "--out", str(tmp_path / "out"), "--quiet"]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: set[int] = set()
    want = 1 if moment == "starting" else 3  # the workers and the resource tracker
    end = time.monotonic() + 120
    while time.monotonic() < end and p.poll() is None:
        seen |= _descendants(p.pid)
        if len(seen) >= want:
            if moment == "running":
                time.sleep(1.0)
                seen |= _descendants(p.pid)
            break
        time.sleep(0.02)
    assert p.poll() is None and len(seen) >= want, f"the workers never started: {seen}"
    err = _kill_and_reap(p, sig, seen, timeout=60)
    if sig == signal.SIGKILL:
        assert p.returncode == -signal.SIGKILL
        return
    assert p.returncode == 130, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("pmsm-hil:")]
    assert len(lines) == 1 and "interrupted" in lines[0], err


def _handles(pid: int, sig: int) -> bool:
    """Whether ``pid`` has a handler installed for ``sig`` (SigCgt of /proc/PID/status)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("after_s", [0.0, 0.05, 0.15, 0.3])
def test_an_interrupt_while_the_command_line_loads_is_one_line(tmp_path, sig, after_s):
    """From the console script's first line on (seen as its SIGHUP handler: Python installs none
    of its own), an interrupt while numpy, pydantic and the firmware load ends the command with
    one line and status 130, never a KeyboardInterrupt traceback from the middle of an import."""
    script = Path(sys.executable).with_name("pmsm-hil")
    if not script.is_file():
        pytest.skip("the pmsm-hil console script is not installed next to this interpreter")
    p = subprocess.Popen([str(script), "tune", "conventional", "--out", str(tmp_path / "out"), "--quiet"],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    end = time.monotonic() + 30
    while not _handles(p.pid, signal.SIGHUP) and p.poll() is None and time.monotonic() < end:
        time.sleep(0.0005)
    assert p.poll() is None, "the command ended before it could be interrupted"
    time.sleep(after_s)
    p.send_signal(sig)
    _out, err = p.communicate(timeout=120)
    assert "Traceback" not in err, err
    assert p.returncode == 130, (p.returncode, err)
    assert [ln for ln in err.strip().splitlines() if ln.startswith("pmsm-hil:")] == ["pmsm-hil: interrupted"], err


def _knob_values() -> dict[str, str | None]:
    from emulator.runtime.knobs import KNOBS

    out = {}
    for k in KNOBS:
        try:
            out[k.name] = k.path.read_text().strip()
        except OSError:
            out[k.name] = None
    return out


def _state_records() -> list[str]:
    from emulator.runtime.isolation import STATE_DIR

    try:
        return sorted(p.name for p in STATE_DIR.iterdir())
    except OSError:
        return []


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory) -> Path:
    """A 2 s real-time run to replay (a replay of it takes seconds)."""
    from tests.pair.test_pair import channel

    out = tmp_path_factory.mktemp("replay") / "runs"
    r = subprocess.run([sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--duration", "2", "--viz", "off",
                        "--interface", "unixcan", "--channel", channel(), "--out", str(out), "--quiet",
                        "--fail-on-faults", "never"], cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    (run_dir,) = out.iterdir()
    return run_dir


def _walk_argv(verb: str, tmp_path: Path, recorded: Path | None) -> list[str]:
    from tests.pair.test_pair import channel

    if verb == "sweep":
        return ["sweep", "paper_nodist", "--vary", "motor.J=1e-4:3e-4:8", "--controllers", "all", "--workers", "2",
                "--duration", "0.1", "--out", str(tmp_path / "out"), "--quiet"]  # fmt: skip
    if verb == "timing":
        return ["timing", "--seconds", "20", "--interface", "unixcan", "--channel", channel(),
                "--out", str(tmp_path / "out"), "--quiet"]  # fmt: skip
    return ["replay", str(recorded)]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
@pytest.mark.parametrize("verb", ["sweep", "timing", "replay"])
def test_every_verb_killed_while_it_works_leaves_nothing_behind(tmp_path, verb, sig, request):
    """Killed a second into its work: no process of it, no shared memory, no CPU it claimed, and
    (after SIGKILL, once ``pmsm-hil doctor`` ran) the kernel knobs and CPU isolation as before."""
    from emulator.runtime.cpu_claim import claim_cpus, release_cpus

    recorded = request.getfixturevalue("recorded_run") if verb == "replay" else None
    knobs_before, records_before = _knob_values(), _state_records()
    p = subprocess.Popen([sys.executable, "-m", "emulator.cli", *_walk_argv(verb, tmp_path, recorded)], cwd=REPO,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    seen: set[int] = set()
    end = time.monotonic() + (2.5 if verb != "sweep" else 60)
    while time.monotonic() < end and p.poll() is None:
        seen |= _descendants(p.pid)
        if verb == "sweep" and len(seen) >= 3:  # the workers are up
            time.sleep(1.0)
            break
        time.sleep(0.05)
    seen |= _descendants(p.pid)
    assert p.poll() is None, f"{verb} ended before it could be killed: {p.communicate()}"
    err = _kill_and_reap(p, sig, seen, timeout=120)
    if sig == signal.SIGKILL:
        assert p.returncode == -signal.SIGKILL
        subprocess.run([sys.executable, "-m", "emulator.cli", "doctor"], cwd=REPO, capture_output=True, timeout=120)
    else:
        assert p.returncode == 130, err
        assert "Traceback" not in err, err
        assert [ln for ln in err.strip().splitlines() if ln.startswith("pmsm-hil:")][-1:] == ["pmsm-hil: interrupted"], err
    assert not [s for s in Path("/dev/shm").iterdir() if s.name.startswith(f"pmsmhil-{p.pid}-")]
    assert _knob_values() == knobs_before
    assert _state_records() == records_before
    release_cpus(claim_cpus(sorted(os.sched_getaffinity(0))))  # every CPU free again
