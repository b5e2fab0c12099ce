"""Kernel knobs held for a run (emulator/runtime/knobs.py), on a file of their own: set for the
run, put back by the last hold, and put back from the record when the holder was SIGKILLed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from emulator.runtime import knobs
from tests.conftest import REPO

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="the knobs' records live in /run/pmsm-hil (root)")


def _knob(tmp_path: Path, value: str = "950000") -> knobs.Knob:
    f = tmp_path / "knob"
    f.write_text(value + "\n")
    return knobs.Knob(f"test-{uuid.uuid4().hex[:8]}", f)


def test_a_hold_sets_the_value_and_its_release_puts_the_old_one_back(tmp_path) -> None:
    k = _knob(tmp_path)
    h = knobs.hold(k, -1)
    assert h.held and h.in_force and k.path.read_text().strip() == "-1"
    assert knobs.state_file(h).exists()  # recorded while in force
    knobs.release(h)
    assert k.path.read_text().strip() == "950000" and not knobs.state_file(h).exists()
    assert h.report()["put_back"] is True


def test_the_value_goes_back_with_the_last_of_two_holds(tmp_path) -> None:
    """A benchmark holds the knob over its runs, and each run holds it again in the same process."""
    k = _knob(tmp_path)
    outer = knobs.hold(k, -1)
    inner = knobs.hold(k, -1)
    assert inner.old == 950000  # what was there before both
    knobs.release(inner)
    assert k.path.read_text().strip() == "-1"
    knobs.release(outer)
    assert k.path.read_text().strip() == "950000"


def test_a_value_already_there_is_neither_held_nor_put_back(tmp_path) -> None:
    k = _knob(tmp_path, "-1")
    h = knobs.hold(k, -1)
    assert not h.held and h.in_force and not knobs.state_file(h).exists()
    knobs.release(h)
    assert k.path.read_text().strip() == "-1"


def test_a_missing_knob_is_reported_not_raised(tmp_path) -> None:
    h = knobs.hold(knobs.Knob("test-missing", tmp_path / "absent"), 200000)
    assert not h.in_force and "not there" in h.reason


def test_a_killed_holder_is_put_back_by_the_leftovers_and_a_live_one_is_not(tmp_path) -> None:
    k = _knob(tmp_path)
    code = ("import sys, time\nfrom pathlib import Path\nfrom emulator.runtime import knobs\n"
            f"h = knobs.hold(knobs.Knob({k.name!r}, Path({str(k.path)!r})), -1)\n"
            "print(h.held, flush=True)\ntime.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "True"
        assert k.path.read_text().strip() == "-1"
        assert knobs.release_leftovers((k,)) == []  # its owner lives: left alone
        assert k.path.read_text().strip() == "-1"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    done = knobs.release_leftovers((k,))
    assert [(h.owner, h.old) for h in done] == [(p.pid, 950000)]
    assert k.path.read_text().strip() == "950000"
    assert not list(knobs.isolation.STATE_DIR.glob(f"knob-{k.name}-*"))


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="the spinning plant needs a CPU of its own")
def test_a_real_run_spins_its_plant_and_puts_the_knobs_back(tmp_path) -> None:
    import json

    from tests.conftest import run_cli

    files = [k.path for k in knobs.KNOBS if k.path.exists()]
    before = {f: f.read_text() for f in files}
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--duration", "0.3", "--viz", "off", "--interface", "unixcan",
                               "--channel", f"knob-{uuid.uuid4().hex[:6]}", "--fail-on-faults", "never")  # fmt: skip
    assert rc == 0, out
    timing = json.loads((run_dir / "timing.json").read_text())
    assert timing["plant_shape"] == {"asked": "spin", "shape": "spin", "spin_us": 100.0}
    rt = timing["kernel_knobs"]["rt-runtime"]
    assert rt["in_force"] and rt["set_to"] == -1
    assert rt["put_back"] == (rt["before"] != -1)
    if knobs.HALT_POLL.path.exists():
        assert timing["kernel_knobs"]["halt-poll"]["set_to"] == 200000
    assert {f: f.read_text() for f in files} == before  # every knob as it was


def test_a_holder_is_its_pid_and_its_start_time_so_a_reused_pid_does_not_keep_a_knob(tmp_path) -> None:
    """The record of a killed holder whose pid now belongs to another process (here: this test's
    parent, alive, started at another time) is a leftover; with the right start time it is live."""
    import json

    from emulator.runtime.lifeline import process_start

    k = _knob(tmp_path)
    h = knobs.hold(k, -1)
    f = knobs.state_file(h)
    rec = json.loads(f.read_text())
    assert rec["owner"] == os.getpid() and rec["owner_start"] == process_start(os.getpid())
    other = os.getppid()
    f.write_text(json.dumps({**rec, "owner": other, "owner_start": process_start(other)}))
    assert knobs.release_leftovers((k,)) == []  # that process, alive: its hold stands
    f.write_text(json.dumps({**rec, "owner": other, "owner_start": process_start(other) + 1}))
    done = knobs.release_leftovers((k,))  # the pid lives, but it is another process now
    assert [(d.owner, d.old) for d in done] == [(other, 950000)]
    assert k.path.read_text().strip() == "950000" and not f.exists()
