"""A real-time run claims the CPUs it paces on: a second one is refused with one line naming the
holder, or waits with --wait; lockstep runs claim nothing; the timing check claims its CPUs too."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from emulator.runtime.cpu_claim import CpuBusyError, CpuClaim, claim_cpus, release_cpus
from emulator.runtime.realtime import pick_rt_cpu
from tests.pair.test_pair import REPO, channel


def _run(out, *args):
    return subprocess.Popen([sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--viz", "off", "--out", str(out),
                             "--quiet", "--interface", "unixcan", "--channel", channel(), "--fail-on-faults", "never",
                             *args], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def test_a_cpu_held_by_a_run_is_refused_to_a_second_run(tmp_path):
    cpu = pick_rt_cpu()
    held = CpuClaim(cpu)  # as a real-time run holds it
    try:
        p = _run(tmp_path / "runs", "--duration", "0.3")
        _out, err = p.communicate(timeout=120)
        assert p.returncode == 2, err
        assert err.strip() == (f"pmsm-hil: CPU {cpu} is in use by another pmsm-hil real-time run (pid {os.getpid()}): "
                               "run this one after it, or pass --wait to wait for it")  # fmt: skip
        assert not (tmp_path / "runs").exists()  # nothing written
    finally:
        held.release()


def test_a_waiting_run_starts_when_the_holder_ends(tmp_path):
    cpu = pick_rt_cpu()
    held = CpuClaim(cpu)
    p = _run(tmp_path / "runs", "--duration", "0.3", "--wait")
    try:
        deadline = time.monotonic() + 60
        line = ""
        while time.monotonic() < deadline and "waiting for CPU" not in line:
            line = p.stderr.readline()
            assert line or p.poll() is None, "the run ended without waiting"
        assert f"waiting for CPU {cpu}: another pmsm-hil real-time run (pid {os.getpid()}) holds it" in line
        time.sleep(0.5)
        assert p.poll() is None and not (tmp_path / "runs").exists()  # still waiting, nothing started
    finally:
        held.release()
    _out, err = p.communicate(timeout=300)
    assert p.returncode in (0, 1), err
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert (run_dir / "timing.json").is_file()


def test_a_lockstep_run_is_never_blocked(tmp_path):
    held = CpuClaim(pick_rt_cpu())
    try:
        r = subprocess.run([sys.executable, "-m", "emulator.cli", "run", "paper_nodist", "--lockstep", "--viz", "off",
                            "--duration", "0.05", "--out", str(tmp_path / "runs"), "--quiet"],
                           cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert r.returncode == 0, r.stderr
    finally:
        held.release()


def test_claims_are_all_or_none_and_come_back(tmp_path):
    cpus = sorted(os.sched_getaffinity(0))
    other = CpuClaim(cpus[-1])
    try:
        with pytest.raises(CpuBusyError, match=f"CPU {cpus[-1]} is in use"):
            claim_cpus(cpus)
        if len(cpus) > 1:  # the CPUs below the busy one were claimed and given back
            release_cpus(claim_cpus(cpus[:-1]))
    finally:
        other.release()
    release_cpus(claim_cpus(cpus))  # all free once the holder released


def test_the_timing_check_is_refused_a_cpu_a_run_holds(tmp_path):
    cpu = pick_rt_cpu()
    held = CpuClaim(cpu)
    try:
        r = subprocess.run([sys.executable, "-m", "emulator.cli", "timing", "--seconds", "1", "--cpus", str(cpu),
                            "--interface", "unixcan", "--channel", channel(), "--out", str(tmp_path / "t"), "--quiet"],
                           cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert r.returncode == 2, r.stderr
        assert r.stderr.strip().splitlines()[-1].startswith(f"pmsm-hil: CPU {cpu} is in use by another pmsm-hil")
        assert not (tmp_path / "t").exists()
    finally:
        held.release()
