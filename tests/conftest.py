"""Shared test helpers: run the real CLI in a subprocess, find the run folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def noise_proof(args: tuple[str, ...] | list[str]) -> list[str]:
    """A test run's arguments with ``--fail-on-faults never`` unless the test chose a policy: a
    noisy machine may trip the drive's watchdog or make commands late (a fault the verdict names
    and a real-time run's exit status may carry), and a test of anything else must not depend on
    that. The tests of the verdict itself pass their policy."""
    return list(args) if "--fail-on-faults" in args else [*args, "--fail-on-faults", "never"]


def run_cli(tmp_path: Path, *args: str, timeout: float = 300) -> tuple[int, str, Path | None]:
    """`pmsm-hil run ...` as a real process (:func:`noise_proof`); returns (status,
    stdout+stderr, run folder or None)."""
    out_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "emulator.cli", "run", *noise_proof(args), "--out", str(out_dir), "--quiet"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO)
    dirs = sorted(out_dir.glob("*")) if out_dir.exists() else []
    return p.returncode, p.stdout + p.stderr, (dirs[-1] if dirs else None)


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "emulator.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def assert_refused(p: subprocess.CompletedProcess, word: str, out: Path | None = None) -> None:
    """Bad input's contract: exit 2, one line on stderr naming the problem (``word``), no
    traceback, and (``out``) nothing written there."""
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert word in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr, p.stderr
    if out is not None:
        assert not out.exists(), sorted(out.rglob("*"))


@pytest.fixture
def kthreadd_on_every_cpu():
    """kthreadd (pid 2) allowed on every CPU for the test, as on a machine booted without isolcpus,
    so there is a movable kernel thread to move even where the machine's own set-up (or a run that
    was killed before it could restore) left it elsewhere; its affinity is put back afterwards."""
    old = os.sched_getaffinity(2)
    os.sched_setaffinity(2, sorted(os.sched_getaffinity(0)))
    yield 2
    os.sched_setaffinity(2, old)
