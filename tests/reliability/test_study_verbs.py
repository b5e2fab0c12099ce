"""The study verbs (bench, tune, sweep, timing) keep run's contract: an output folder that cannot be
written is status 4 with one line and nothing written, a full disk leaves nothing partial, a
storage that is not Optuna's is refused untouched, a scheduler that does not answer is refused in
seconds, contradictory flags are refused, and a diverging case is a row, not a crash."""

from __future__ import annotations

import hashlib
import os
import socket
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.conftest import assert_refused, cli
from tests.pair.test_pair import channel

#: the cheapest invocation of each verb (its output folder is appended)
VERBS = {
    "bench": ("bench", "--quick", "--controllers", "conventional", "--duration", "0.05", "--workers", "1", "--quiet"),
    "tune": ("tune", "conventional", "--params", "eps", "--scenarios", "paper_nodist", "--duration", "0.05",
             "--trials", "2", "--workers", "1", "--quiet"),
    "sweep": ("sweep", "paper_nodist", "--controllers", "conventional", "--vary", "motor.J=2e-4:3e-4:2",
              "--duration", "0.05", "--workers", "1", "--quiet"),
    "timing": ("timing", "--seconds", "1", "--interface", "unixcan", "--channel", "CHANNEL", "--quiet"),
}  # fmt: skip


def _argv(verb: str, out: Path) -> list[str]:
    return [channel() if a == "CHANNEL" else a for a in VERBS[verb]] + ["--out", str(out)]


def _status_4(p: subprocess.CompletedProcess, word: str) -> str:
    assert p.returncode == 4, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert lines and "Traceback" not in p.stderr, p.stderr
    assert word in lines[-1], p.stderr
    return lines[-1]


@pytest.fixture
def tmpfs(tmp_path):
    """Mount a tmpfs of the given size and options at a fresh folder; unmounted afterwards."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mounted: list[Path] = []

    def mount(size: str, *opts: str) -> Path:
        d = tmp_path / f"mnt{len(mounted)}"
        d.mkdir()
        subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join([f"size={size}", *opts]), "tmpfs", str(d)], check=True)
        mounted.append(d)
        return d

    yield mount
    for d in mounted:
        subprocess.run(["umount", str(d)], check=False)


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_an_output_path_that_is_a_file_is_status_4_and_untouched(tmp_path, verb):
    out = tmp_path / "a-file"
    out.write_text("mine\n")
    _status_4(cli(*_argv(verb, out), timeout=120), "is a file, not a folder")
    assert out.read_text() == "mine\n"


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_an_output_path_under_proc_is_status_4(verb):
    _status_4(cli(*_argv(verb, Path("/proc/pmsm-hil-out")), timeout=120), "cannot write there")


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_a_read_only_output_folder_is_status_4_and_nothing_is_written(tmpfs, verb):
    ro = tmpfs("1m", "ro")
    _status_4(cli(*_argv(verb, ro / "out"), timeout=120), "Read-only file system")
    assert not list(ro.iterdir())


@pytest.mark.parametrize("verb", ["bench", "sweep", "tune"])
def test_a_full_disk_is_status_4_and_leaves_nothing_partial(tmpfs, verb):
    """A disk with room for the probe but not for the report: status 4 naming the reason, no
    half-written PNG or report left, the folder as it was (empty); a tune keeps its storage."""
    disk = tmpfs("200k" if verb == "tune" else "96k")  # a tune's study.db (~115 kB) fits, its figures do not
    line = _status_4(cli(*_argv(verb, disk), timeout=600), "No space left on device")
    assert "nothing partial is left" in line
    left = sorted(p.name for p in disk.rglob("*") if p.is_file())
    assert left == (["study.db"] if verb == "tune" else []), left


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_foreign_sqlite_file_is_refused_untouched(tmp_path):
    db = tmp_path / "theirs.db"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, amount REAL)")
    con.execute("INSERT INTO invoices (amount) VALUES (12.5)")
    con.commit()
    con.close()
    before = _sha(db)
    out = tmp_path / "out"
    assert_refused(cli(*VERBS["tune"], "--storage", f"sqlite:///{db}", "--out", str(out)),
                   "another program's SQLite database (tables invoices)", out)  # fmt: skip
    assert _sha(db) == before and sorted(p.name for p in tmp_path.iterdir()) == ["theirs.db"]


@pytest.mark.parametrize("kind", ["sqlite", "journal"])
def test_a_text_file_as_storage_is_refused_untouched(tmp_path, kind):
    notes = tmp_path / ("notes.db" if kind == "sqlite" else "notes.log")
    notes.write_text("my notes, not a study\n")
    url = f"sqlite:///{notes}" if kind == "sqlite" else f"journal:{notes}"
    out = tmp_path / "out"
    word = "is not an SQLite database" if kind == "sqlite" else "is not an Optuna journal"
    assert_refused(cli(*VERBS["tune"], "--storage", url, "--out", str(out)), word, out)
    assert notes.read_text() == "my notes, not a study\n"


def test_a_storage_another_tune_runs_is_refused(tmp_path):
    from canbus.claim import Claim

    journal = tmp_path / "study.log"
    url = f"journal:{journal}"
    held = Claim("study", url, "held")  # as a running tune holds it
    try:
        out = tmp_path / "out"
        assert_refused(cli(*VERBS["tune"], "--storage", url, "--out", str(out)),
                       f"another pmsm-hil tune (pid {os.getpid()}) is running this study", out)  # fmt: skip
        assert not journal.exists()
    finally:
        held.release()


def test_a_scheduler_that_does_not_answer_is_refused_in_seconds(tmp_path):
    """A TCP server that accepts and says nothing (not a Dask scheduler): refused within the
    stated timeout, not after minutes."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns: list[socket.socket] = []

    def accept() -> None:
        while True:
            try:
                conns.append(srv.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    address = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    try:
        for verb in ("sweep", "tune"):
            out = tmp_path / verb
            argv = [a for a in VERBS[verb] if a not in ("--workers", "1")]
            t0 = time.monotonic()
            p = cli(*argv, "--scheduler", address, "--out", str(out), timeout=120)
            assert_refused(p, "no answer as a Dask scheduler within 5 s", out)
            assert time.monotonic() - t0 < 60
    finally:
        srv.close()
        for c in conns:
            c.close()


def test_a_bad_merge_target_is_refused_before_the_first_trial(tmp_path):
    out = tmp_path / "out"
    assert_refused(cli(*VERBS["tune"], "--merge-into", "/nonexistent/g.yaml", "--out", str(out)),
                   "the folder /nonexistent does not exist", out)  # fmt: skip
    junk = tmp_path / "junk.yaml"
    junk.write_text("conventional: {eps: banana}\n")
    assert_refused(cli(*VERBS["tune"], "--merge-into", str(junk), "--out", str(out)), "not a gains file", out)


@pytest.mark.parametrize("argv, word", [
    (("tune", "conventional", "--fix", "eps=0.1", "--params", "eps,k"), "a fixed parameter is not searched"),
    (("tune", "conventional", "--params", "eps,eps"), "'eps' is named twice"),
    (("tune", "conventional", "--fix", "eps=0.1", "--fix", "eps=0.2"), "'eps' is fixed twice"),
    (("tune", "conventional", "--params", ""), "--params '': name at least one"),
    (("bench", "--controllers", "conventional,conventional"), "'conventional' is named twice"),
    (("sweep", "paper_nodist", "--controllers", "terminal,terminal", "--vary", "motor.J=1e-4:2e-4:2"), "named twice"),
    (("sweep", "paper_nodist", "--vary", "motor.J=1e-4:2e-4:3", "--monte-carlo", "4"), "a grid count N means nothing"),
    (("run", "paper_nodist", "--lockstep", "--gains", ""), "--gains '': name a gain set"),
    (("bench", "--gains", ""), "--gains '': name at least one"),
    (("sweep", "paper_nodist", "--gains", " ", "--vary", "motor.J=1e-4:2e-4:2"), "--gains ' ': name at least one"),
])  # fmt: skip
def test_contradictory_or_empty_flags_are_refused(tmp_path, argv, word):
    out = tmp_path / "out"
    assert_refused(cli(*argv, "--out", str(out)), word, out)


def test_a_diverging_case_is_recorded_and_the_sweep_finishes(tmp_path):
    """J = 1e-9 kg·m² makes the mechanical mode far too fast for the plant's step: that run's
    speed leaves the finite numbers. The sweep records it as diverged, with its reason, and
    finishes the other case."""
    out = tmp_path / "out"
    p = cli("sweep", "paper_nodist", "--controllers", "conventional", "--gains", "paper", "--vary",
            "motor.J=1e-9:2.8e-4:2", "--duration", "0.05", "--workers", "1", "--quiet", "--out", str(out),
            timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "1 diverged" in p.stdout
    rows = {r["motor.J"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    assert "NaN or inf" in rows[1e-9]["diverged"] and rows[1e-9]["finite"] is False
    assert rows[2.8e-4]["diverged"] is None and rows[2.8e-4]["full_run.IAE_rpm"] > 0
    report = (out / "report.md").read_text()
    assert "## Diverged runs" in report and "motor.J = 1e-09" in report
