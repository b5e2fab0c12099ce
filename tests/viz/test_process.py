"""viz.process as a real process against rings filled by writer processes; the recording is read
back with Rerun's own reader and compared with the rows the writers wrote."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import synth
from conftest import no_display_env, popen_py, run_py
from rerun.chunk import RrdReader

from telemetry.ring import TelemetryRing
from viz.derived import BusRates
from viz.entities import map_columns, ring_role
from viz.rrd_read import blueprint_count, latest_at, read_labels, read_scalars, read_texts

# Paths the brief names, written independently of viz/entities.py.
REQUIRED = {
    "/speed/reference", "/speed/measured", "/speed/true", "/speed/eso", "/currents/iq_ref", "/currents/i_q",
    "/currents/i_d", "/voltages/u_d", "/voltages/u_q", "/voltages/u_mag", "/voltages/u_limit", "/load/T_L",
    "/load/eso", "/controller/e", "/controller/s", "/controller/adaptive_gain", "/controller/super_twisting/u1",
    "/controller/mystery_gain", "/controller/saturation/sat_count",
    "/timing/plant/lateness_us", "/timing/plant/exec_us", "/timing/misses/plant/missed_periods",
    "/timing/misses/plant/overruns", "/timing/ctrl/exec_us", "/timing/ctrl/rx_after_tk_us",
    "/timing/ctrl/send_after_tk_us", "/timing/misses/ctrl/deadline_misses", "/bus/rate/plant/rx_frames",
    "/bus/load/plant", "/bus/dropped/tx_dropped",
}


class Viz:
    """A running viz process whose stdout is collected by a thread."""

    def __init__(self, *args: str, env: dict[str, str] | None = None) -> None:
        self.proc = popen_py("-m", "viz.process", *args, env=env)
        self.lines: list[str] = []
        self.ready = threading.Event()
        self._t = threading.Thread(target=self._pump, daemon=True)
        self._t.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("viz: ready"):
                self.ready.set()

    def wait_ready(self, timeout: float = 30.0) -> None:
        assert self.ready.wait(timeout), f"viz not ready: {self.lines} {self.proc.poll()}"

    def finish(self, timeout: float = 60.0) -> tuple[int, dict, str]:
        rc = self.proc.wait(timeout)
        self._t.join(5)
        err = self.proc.stderr.read() if self.proc.stderr else ""
        done = [json.loads(x[len("viz: done "):]) for x in self.lines if x.startswith("viz: done ")]
        return rc, (done[0] if done else {}), err


def _writer(name: str, kind: str, rows: int, rate: float, close: bool) -> subprocess.Popen:
    args = ["tests/viz/synth.py", "--ring", name, "--kind", kind, "--rows", str(rows), "--rate", str(rate)]
    return popen_py(*args, *(["--close"] if close else []))


def _check_rows(rrd: Path, rings: list[tuple[str, str]], n_min: int, n_exact: int | None,
                converted: bool = False) -> dict:
    """Every mapped column of every ring reads back at every tick 0..n-1, one stored row per tick,
    bit for bit the row written (viz/layout.py: one struct per ring row)."""
    scal = read_scalars(rrd)
    if len(rings) == 2:
        assert set(scal) >= REQUIRED, sorted(REQUIRED - set(scal))
    taken: set[str] = set()
    for name, kind in rings:
        cols = synth.columns(kind)
        series = map_columns(ring_role(name, cols), cols, taken, torque_from_eso=converted)
        n = max(int(scal[s.path][0][-1]) for s in series) + 1
        assert n >= n_min and (n_exact is None or n == n_exact)
        exp = synth.expected(kind, n)
        for s in series:
            ticks, vals = scal[s.path]
            np.testing.assert_array_equal(ticks, np.arange(n), err_msg=s.path)
            want = exp[:, cols.index(s.column)]
            np.testing.assert_array_equal(vals.view(np.uint64), want.view(np.uint64), err_msg=s.path)
    return scal


def test_save_mode_records_every_row(new_ring_name, tmp_path: Path) -> None:
    n = 20000  # 2 s at 10 kHz
    plant, ctrl = new_ring_name("plant"), new_ring_name("ctrl")
    rp = TelemetryRing.create(plant, synth.PLANT_COLUMNS, n + 100)
    rc_ = TelemetryRing.create(ctrl, synth.CTRL_COLUMNS, n + 100)
    run = tmp_path / "run"
    run.mkdir()  # with the scenario the orchestrator writes first: J turns the ESO's d̂ into N·m
    (run / "scenario.yaml").write_text(f"control_period: 1.0e-4\nmotor: {{J: {synth.J}}}\n")
    try:
        viz = Viz("--run-dir", str(run), "--ring", plant, "--ring", ctrl, "--mode", "save", "--cpu", "0",
                  "--title", "synthetic")
        viz.wait_ready()
        # Independent check of the scheduling it promises, thread by thread: nice 19, pinned to CPU 0.
        tids = [int(t) for t in os.listdir(f"/proc/{viz.proc.pid}/task")]
        assert len(tids) > 2  # Rerun's threads are up
        assert {os.getpriority(os.PRIO_PROCESS, t) for t in tids} == {19}
        assert all(os.sched_getaffinity(t) == {0} for t in tids)
        writers = [_writer(plant, "plant", n, 10000, True), _writer(ctrl, "ctrl", n, 10000, True)]
        for w in writers:
            assert w.wait(60) == 0, w.stderr.read() if w.stderr else ""
        rc, done, err = viz.finish()
        assert rc == 0, err
        assert "Traceback" not in err and "resource_tracker" not in err, err
        assert done["stopped_by"] == "rings closed"
        n_series = len(map_columns("plant", synth.PLANT_COLUMNS)) + len(BusRates(synth.PLANT_COLUMNS, "plant").series())
        assert done["rings"][plant] == {"role": "plant", "rows": n, "lost": 0, "series": n_series,
                                        "inexact_integers": 0}
        assert done["rings"][ctrl]["rows"] == n and done["rings"][ctrl]["lost"] == 0
        print(f"viz batches: {done['batches']}, rows/batch {done['rows_per_batch_mean']:.0f}, "
              f"send per batch {done['send_ms']} ms, cpu {done['cpu_s']} s")
    finally:
        for r in (rp, rc_):
            r.unlink()
            r.close()
    rrd = run / "recording.rrd"
    scal = _check_rows(rrd, [(plant, "plant"), (ctrl, "ctrl")], n, n, converted=True)
    # Derived per-row series, against values computed here from the written rows.
    k = np.arange(n)
    crow = synth.expected("ctrl", n)
    def at_every_tick(path: str) -> np.ndarray:
        return latest_at(*scal[path], k)

    np.testing.assert_array_equal(at_every_tick("/load/eso"), -synth.J * crow[:, synth.CTRL_COLUMNS.index("eso_d")])
    # measured from the plant's tick starts (its ring's t_start_us = 1e6·t + 3 + k % 13)
    np.testing.assert_allclose(at_every_tick("/timing/ctrl/rx_after_tk_us"), 5.0 + k % 17 - 3.0 - k % 13, atol=1e-6)
    np.testing.assert_array_equal(at_every_tick("/timing/misses/ctrl/deadline_misses"), np.cumsum(k % 251 == 0))
    assert all(len(scal[p][0]) == n for p in ("/load/eso", "/timing/ctrl/send_after_tk_us"))
    assert "/timing/plant/clock/t_start_us" not in scal and "/load/raw/eso_d" not in scal  # parquet only
    # sim_time is the duration timeline from t (ns).
    st_ticks, _ = read_scalars(rrd, timeline="sim_time")["/speed/measured"]
    np.testing.assert_array_equal(st_ticks, np.rint(np.arange(n) * synth.TS * 1e9).astype(np.int64))
    ticks, texts, levels = read_texts(rrd)["/events"]
    assert list(zip(ticks.tolist(), texts, strict=True)) == synth.expected_events(n)
    assert levels[texts.index("drive state: 2 running → 3 safe")] == "WARN"
    labels = read_labels(rrd)
    units = (("/speed/measured", "[rad/s]"), ("/currents/iq_ref", "[A]"), ("/voltages/u_mag", "[V]"),
             ("/load/T_L", "[N·m]"), ("/timing/plant/lateness_us", "[µs]"))
    for path, unit in units:
        assert unit in labels[path], (path, labels[path])
    assert blueprint_count(rrd) == 1
    RrdReader(rrd).store()  # needs the footer/manifest: the file was finalised properly


@contextlib.contextmanager
def _viz_streaming(new_ring_name, run: Path, rows: int):
    """A saving viz on a fresh plant ring that a writer fills; yields (viz, ring) once ``rows`` rows
    are in (with the ring's name), and stops the writer and frees the ring afterwards."""
    plant = new_ring_name("plant")
    rp = TelemetryRing.create(plant, synth.PLANT_COLUMNS, 40000)
    writer = None
    try:
        viz = Viz("--run-dir", str(run), "--ring", plant, "--mode", "save")
        viz.wait_ready()
        writer = _writer(plant, "plant", 30000, 10000, close=False)
        deadline = time.monotonic() + 20
        while rp.count < rows and time.monotonic() < deadline:
            time.sleep(0.01)
        yield viz, rp, plant
    finally:
        if writer is not None:
            writer.kill()
            writer.wait()
        rp.unlink()
        rp.close()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_stream_keeps_every_row_written_before_it(new_ring_name, tmp_path: Path, sig) -> None:
    run = tmp_path / "run"
    with _viz_streaming(new_ring_name, run, 6000) as (viz, rp, plant):
        before = rp.count
        assert before >= 6000
        viz.proc.send_signal(sig)
        rc, done, err = viz.finish()
        assert rc == 0, err
        assert done["stopped_by"] == sig.name
        assert done["rings"][plant]["rows"] >= before
    rrd = run / "recording.rrd"
    _check_rows(rrd, [(plant, "plant")], before, None)
    RrdReader(rrd).store()


def test_a_burst_of_stop_signals_still_ends_in_a_finished_recording(new_ring_name, tmp_path: Path) -> None:
    """A host killed outright sends its viz SIGTERM (PR_SET_PDEATHSIG) and more may follow (a
    hang-up, a second Ctrl-C). A handler that takes a lock can deadlock on a signal that lands
    inside the one before (seen in an orphaned viz: two nested handlers in Event.set); this burst
    stresses that window. The viz must end, having said done, with its recording finalised; a
    signal of the burst that lands after it said done, while the interpreter exits (the default
    handlers are back by then), may end the process by that signal."""
    run = tmp_path / "run"
    with _viz_streaming(new_ring_name, run, 3000) as (viz, _, _):
        for i in range(3000):  # spaced, so that some arrive inside the handling of the one before
            viz.proc.send_signal((signal.SIGTERM, signal.SIGHUP, signal.SIGINT)[i % 3])
            time.sleep(0.0001 * (i % 7))
        rc, done, err = viz.finish()  # raises after 60 s if it hangs
        assert rc == 0 or -rc in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT), err
        assert done["stopped_by"] in ("SIGTERM", "SIGHUP", "SIGINT"), err
    RrdReader(run / "recording.rrd").store()  # finalised: footer written


def test_missing_ring_fails_with_one_line_and_still_leaves_a_valid_recording(tmp_path: Path) -> None:
    run = tmp_path / "run"
    r = run_py("-m", "viz.process", "--run-dir", str(run), "--ring", "vizt-nonexistent-plant",
               "--attach-timeout", "0.3")
    assert r.returncode == 1
    errs = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(errs) == 1 and "does not exist" in errs[0], r.stderr
    _, texts, levels = read_texts(run / "recording.rrd")["/events"]
    assert levels == ["ERROR"] and "does not exist" in texts[0]


def test_mode_off_records_nothing(tmp_path: Path) -> None:
    r = run_py("-m", "viz.process", "--run-dir", str(tmp_path / "run"), "--ring", "x", "--mode", "off")
    assert r.returncode == 0 and "mode off" in r.stdout
    assert not (tmp_path / "run" / "recording.rrd").exists()


def test_live_mode_without_display_serves_grpc_and_saves(new_ring_name, tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    plant = new_ring_name("plant")
    rp = TelemetryRing.create(plant, synth.PLANT_COLUMNS, 5000)
    run = tmp_path / "run"
    try:
        viz = Viz("--run-dir", str(run), "--ring", plant, "--mode", "live", "--port", str(port),
                  env=no_display_env())
        viz.wait_ready()
        hint = f"viz: no display; connect a viewer with:  rerun rerun+http://127.0.0.1:{port}/proxy"
        assert hint in viz.lines
        # The server really listens there.
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
        w = _writer(plant, "plant", 3000, 0, True)
        assert w.wait(60) == 0
        rc, _, err = viz.finish()
        assert rc == 0, err
    finally:
        rp.unlink()
        rp.close()
    rrd = run / "recording.rrd"
    _check_rows(rrd, [(plant, "plant")], 3000, 3000)
    assert blueprint_count(rrd) == 2  # the live window layout, then the whole-run layout at the end


def test_live_mode_moves_to_a_free_port_when_the_default_is_taken(new_ring_name, tmp_path: Path) -> None:
    plant = new_ring_name("plant")
    rp = TelemetryRing.create(plant, synth.PLANT_COLUMNS, 100)
    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        try:
            viz = Viz("--run-dir", str(tmp_path / "run"), "--ring", plant, "--mode", "live",
                      "--port", str(taken), env=no_display_env())
            viz.wait_ready()
            hint = next(x for x in viz.lines if "connect a viewer with" in x)
            port = int(hint.rsplit(":", 1)[1].split("/")[0])
            assert port != taken
            with socket.create_connection(("127.0.0.1", port), timeout=5):
                pass
            rp.close_writer()
            rc, _, err = viz.finish()
            assert rc == 0, err
        finally:
            rp.unlink()
            rp.close()
