"""TelemetryRing across real OS processes: order, exact loss accounting, lifetime, resource_tracker."""

from __future__ import annotations

import json
import time
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest
import synth
from conftest import popen_py, run_py

from telemetry.ring import RingError, TelemetryRing

TRACKER_NOISE = ("resource_tracker", "leaked shared_memory", "Traceback")


def _clean(stderr: str) -> None:
    for word in TRACKER_NOISE:
        assert word not in stderr, stderr


def test_every_row_arrives_in_order_between_two_processes(new_ring_name, tmp_path: Path) -> None:
    name = new_ring_name()
    n = 20000
    ring = TelemetryRing.create(name, synth.PLANT_COLUMNS, n + 10)
    try:
        out = tmp_path / "rows.npy"
        reader = popen_py("tests/viz/ring_reader.py", name, str(out), "--sleep-ms", "0.2")
        assert reader.stdout is not None and reader.stdout.readline().strip() == "attached"
        writer = run_py("tests/viz/synth.py", "--ring", name, "--kind", "plant", "--rows", str(n),
                        "--rate", "40000", "--close")
        assert writer.returncode == 0, writer.stderr
        r_out, r_err = reader.communicate(timeout=60)
        assert reader.returncode == 0, r_err
        _clean(writer.stderr)
        _clean(r_err)
        summary = json.loads(r_out)
        assert summary["lost"] == 0 and summary["rows"] == n and summary["closed"]
        assert summary["reads"] > 1  # it really read while the writer was writing
        got = np.load(out)
        np.testing.assert_array_equal(got, synth.expected("plant", n))  # bit-exact, in order
        # Neither attaching process unlinked the block when it exited.
        assert (Path("/dev/shm") / name).exists()
        assert ring.count == n and ring.closed
    finally:
        ring.unlink()
        ring.close()
    assert not (Path("/dev/shm") / name).exists()


def test_late_reader_after_close_counts_lost_rows_exactly(new_ring_name, tmp_path: Path) -> None:
    name = new_ring_name()
    cap, n = 1000, 5500
    ring = TelemetryRing.create(name, synth.CTRL_COLUMNS, cap)
    try:
        w = run_py("tests/viz/synth.py", "--ring", name, "--kind", "ctrl", "--rows", str(n), "--close")
        assert w.returncode == 0, w.stderr
        # The writer has exited; a new process attaches after close and gets the last `cap` rows.
        out = tmp_path / "rows.npy"
        r = run_py("tests/viz/ring_reader.py", name, str(out))
        assert r.returncode == 0, r.stderr
        _clean(w.stderr)
        _clean(r.stderr)
        summary = json.loads(r.stdout.splitlines()[-1])
        assert summary == {"rows": cap, "lost": n - cap, "reads": 1, "closed": True, "cursor": n}
        np.testing.assert_array_equal(np.load(out), synth.expected("ctrl", cap, start=n - cap))
        # Same accounting from a cursor in the middle, in this process.
        other = TelemetryRing.attach(name)
        try:
            assert other.closed and other.count == n and other.columns == tuple(synth.CTRL_COLUMNS)
            cursor, rows, lost = other.read_since(3000)
            assert (cursor, len(rows), lost) == (n, cap, n - cap - 3000)
            cursor, rows, lost = other.read_since(n - 10)
            assert (cursor, lost) == (n, 0)
            np.testing.assert_array_equal(rows, synth.expected("ctrl", 10, start=n - 10))
            assert other.read_since(n)[1].shape == (0, len(synth.CTRL_COLUMNS))
        finally:
            other.close()
    finally:
        ring.unlink()
        ring.close()


def test_reader_lapped_by_writer_gets_only_intact_rows(new_ring_name, tmp_path: Path) -> None:
    """Small ring, fast writer, slow reader: rows overwritten mid-copy must be dropped and counted."""
    name = new_ring_name("ctrl")
    cap, n = 64, 60000
    ring = TelemetryRing.create(name, synth.CTRL_COLUMNS, cap)
    try:
        out = tmp_path / "rows.npy"
        reader = popen_py("tests/viz/ring_reader.py", name, str(out), "--sleep-ms", "0.3")
        assert reader.stdout is not None and reader.stdout.readline().strip() == "attached"
        w = run_py("tests/viz/synth.py", "--ring", name, "--kind", "ctrl", "--rows", str(n), "--close")
        r_out, r_err = reader.communicate(timeout=60)
        assert w.returncode == 0 and reader.returncode == 0, w.stderr + r_err
        summary = json.loads(r_out)
        got = np.load(out)
        k = got[:, 0].astype(np.int64)
        assert summary["rows"] + summary["lost"] == n
        assert summary["lost"] > 0  # the reader really was lapped
        assert np.all(np.diff(k) > 0)  # in order, no duplicates
        assert n - len(np.unique(k)) == summary["lost"]  # missing ticks are exactly the lost count
        np.testing.assert_array_equal(got, np.array([(float(i), *synth.ctrl_row(int(i))) for i in k]))
    finally:
        ring.unlink()
        ring.close()


def test_bad_use_gives_one_clear_error(new_ring_name) -> None:
    name = new_ring_name()
    with pytest.raises(RingError, match="first column must be 'k'"):
        TelemetryRing.create(name, ["t", "k"], 10)
    with pytest.raises(RingError, match="duplicate column"):
        TelemetryRing.create(name, ["k", "a", "a"], 10)
    with pytest.raises(RingError, match="does not exist"):
        TelemetryRing.attach(name)
    ring = TelemetryRing.create(name, ["k", "t", "x"], 10)
    try:
        with pytest.raises(RingError, match="already exists"):
            TelemetryRing.create(name, ["k", "t", "x"], 10)
        with pytest.raises(RingError, match="needs 2 numbers after k"):
            ring.write_row(0, (1.0,))
        with pytest.raises(RingError, match="needs 2 numbers after k"):
            ring.write_row(0, np.zeros(3))
        assert ring.count == 0  # a refused row is not counted
        ring.write_row(0, np.array([0.5, 2.0]))
        ring.write_row(1, [0.6, 3.0])
        _, rows, _ = ring.read_since(0)
        np.testing.assert_array_equal(rows, [[0, 0.5, 2.0], [1, 0.6, 3.0]])
        with pytest.raises(RingError, match="cursor 5 outside"):
            ring.read_since(5)
    finally:
        ring.unlink()
        ring.close()
    other = new_ring_name()
    plain = shared_memory.SharedMemory(name=other, create=True, size=4096)
    try:
        with pytest.raises(RingError, match="not a telemetry ring"):
            TelemetryRing.attach(other)
    finally:
        plain.close()
        plain.unlink()


def test_write_row_is_microseconds(new_ring_name) -> None:
    """Loose bound (shared 2-core VM); the figure is printed for the report (run with -s)."""
    name = new_ring_name()
    ring = TelemetryRing.create(name, synth.PLANT_COLUMNS, 50000)
    try:
        vals = synth.plant_row(7)
        write = ring.write_row
        best = float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            for k in range(10000):
                write(k, vals)
            best = min(best, (time.perf_counter() - t0) / 10000 * 1e6)
        print(f"write_row: {best:.2f} µs per row ({len(synth.PLANT_COLUMNS)} columns)")
        assert best < 10.0
    finally:
        ring.unlink()
        ring.close()
