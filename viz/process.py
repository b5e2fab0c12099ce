"""The viz process: telemetry rings -> Rerun (live viewer and/or recording.rrd in the run folder).

    python -m viz.process --run-dir D --ring NAME [--ring NAME ...] --mode save|live|off
                          [--title T] [--cpu N[,M]] [--batch-ms MS] [--port 9876]

Every `--batch-ms` (40 ms live, 250 ms when only saving) it reads what each ring gained and sends it
with ``send_columns``: one entity per ring, every series a field of one struct per row, on the
timeline ``sim_time`` (from ``t``, s; see viz/layout.py). Every row goes into the recording, no
decimation. Derived, per row: controller rx/send times after the plant's tick start, deadline
misses, and T̂_L = −J·d̂ [N·m] when the run folder's scenario.yaml gives J (viz/derived.py
RowDerived); per batch: bus rates (/bus/rate, /bus/load); and the event log (/events: load
steps, drive-state changes, injected faults). The blueprint (viz/blueprint.py) is sent once the
rings are attached.

Modes: ``save`` writes D/recording.rrd. ``live`` also streams to a viewer: spawned when $DISPLAY is
set, otherwise a gRPC server is started and the command that connects a viewer is printed; the
recording is written as well. ``off`` exits at once.

Runs at nice 19; ``--cpu`` pins it (and the viewer it spawns) to the given CPU(s), i.e. away from
the real-time CPU. Stops when every ring is closed and drained, or on SIGINT/SIGTERM after
draining what has been written so far, then flushes and closes the file (footer written), so
recording.rrd is valid in every case. Prints ``viz: ready ...`` once the rings are attached and
``viz: done {json}`` (rows, lost rows, batch send times, CPU time) at the end.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import signal
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from telemetry.ring import RingError, TelemetryRing

if TYPE_CHECKING:
    import rerun as rr

    from viz.derived import BusRates, EventDetector, RowDerived
    from viz.entities import Series
    from viz.layout import RingLayout

RECORDING_NAME = "recording.rrd"
APPLICATION_ID = "pmsm-hil"
MAX_ROWS_PER_SEND = 8192  # bounds the chunk size after a stall (or a late start)
LIVE_BATCH_MS = 40.0  # a viewer follows within a frame or two
SAVE_BATCH_MS = 250.0  # ~2500 rows a chunk at 100 µs: LZ4 packs larger chunks tighter (docs/performance.md)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m viz.process", description=__doc__.split("\n")[0])
    p.add_argument("--run-dir", required=True, type=Path, help="run folder (recording.rrd goes here)")
    p.add_argument("--ring", action="append", required=True, help="telemetry ring name (repeatable)")
    p.add_argument("--mode", choices=("save", "live", "off"), default="save")
    p.add_argument("--title", default=None, help="recording name shown by the viewer")
    p.add_argument("--cpu", default=None, help="CPU(s) to run on, e.g. 0 or 0,2 (not the real-time CPU)")
    p.add_argument("--batch-ms", type=float, default=None,
                   help=f"send period [ms] (default {LIVE_BATCH_MS:g} live, {SAVE_BATCH_MS:g} save)")
    p.add_argument("--port", type=int, default=9876, help="gRPC port in live mode (default 9876)")
    p.add_argument("--window", type=float, default=0.5, help="live plot window [s] (default 0.5)")
    p.add_argument("--attach-timeout", type=float, default=10.0, help="wait this long for the rings [s]")
    p.add_argument("--spool", type=Path, default=None,
                   help="write the recording here (e.g. on /dev/shm) during the run and move it into the "
                        "run folder when done: no disk writeback while the pair runs")  # fmt: skip
    a = p.parse_args(argv)
    if a.batch_ms is None:
        a.batch_ms = LIVE_BATCH_MS if a.mode == "live" else SAVE_BATCH_MS
    if not 1.0 <= a.batch_ms <= 1000.0:
        p.error(f"--batch-ms {a.batch_ms} outside [1, 1000]")
    return a


def lower_priority(cpu: str | None) -> str:
    """nice 19 and, if `cpu` ("0" or "0,2"), CPU affinity, for every thread of this process.

    Linux applies both per thread and new threads inherit them from their creator, so this is
    applied to the threads that exist already (e.g. numpy's BLAS pool) and runs before Rerun
    starts its own. Returns a summary.
    """
    cpus: set[int] | None = None
    if cpu is not None:
        try:
            cpus = {int(c) for c in cpu.split(",") if c.strip() != ""}
            os.sched_setaffinity(0, cpus)
        except (ValueError, OSError) as exc:
            raise SystemExit(f"viz: cannot pin to CPU(s) {cpu!r}: {exc}") from None
    for tid in (int(t) for t in os.listdir("/proc/self/task")):
        with contextlib.suppress(OSError):  # a thread may have ended meanwhile
            os.setpriority(os.PRIO_PROCESS, tid, 19)
            if cpus is not None:
                os.sched_setaffinity(tid, cpus)
    where = f"CPU {sorted(cpus)}" if cpus is not None else "any CPU"
    return f"nice {os.getpriority(os.PRIO_PROCESS, 0)}, {where}"


@dataclass
class _RingFeed:
    """One attached ring and what the viz keeps about it."""

    ring: TelemetryRing
    name: str
    role: str
    series: list[Series]
    col: list[int]
    layout: RingLayout
    events: EventDetector
    bus: BusRates
    row_derived: RowDerived
    ik: int
    it: int
    cursor: int = 0
    rows: int = 0
    lost: int = 0
    pending: np.ndarray | None = None  # controller rows held until the plant's tick k+1 is known


class _PlantStarts:
    """The plant's tick start [µs since T0] by tick k, from its ring's ``t_start_us``."""

    def __init__(self) -> None:
        self.us = np.full(1 << 16, np.nan)
        self.k_max = -1  # the newest tick whose start is known

    def add(self, k: np.ndarray, start_us: np.ndarray) -> None:
        ki = k.astype(np.int64)
        ok = ki >= 0
        if not ok.any():
            return
        top = int(ki[ok].max())
        if top >= len(self.us):
            grown = np.full(max(2 * len(self.us), top + 1), np.nan)
            grown[: len(self.us)] = self.us
            self.us = grown
        self.us[ki[ok]] = start_us[ok]
        self.k_max = max(self.k_max, top)

    def at(self, k: np.ndarray) -> np.ndarray:
        """Start of each tick of `k` (NaN when not known)."""
        ki = k.astype(np.int64)
        out = np.full(len(ki), np.nan)
        ok = (ki >= 0) & (ki < len(self.us))
        out[ok] = self.us[ki[ok]]
        return out


class _Stop:
    """Set by SIGINT/SIGTERM/SIGHUP; the main loop checks it once per batch.

    The handler only stores two values: it runs between any two bytecodes of the main thread, so
    taking a lock there (``threading.Event.set``) deadlocks when a second signal arrives while the
    first one's handler, or the loop's own wait, holds that lock (a host killed outright sends
    its viz SIGTERM, and a hang-up may follow)."""

    def __init__(self) -> None:
        self.hit = False
        self.signal: str | None = None

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal = signal.Signals(signum).name
        self.hit = True


_STOP = _Stop()


def _attach_all(names: list[str], timeout: float, stop: _Stop) -> list[TelemetryRing]:
    """Attach every ring, retrying until `timeout` (the orchestrator may create them just after us)."""
    deadline = time.monotonic() + timeout
    rings: list[TelemetryRing] = []
    for name in names:
        while True:
            try:
                rings.append(TelemetryRing.attach(name))
                break
            except RingError as exc:
                if time.monotonic() >= deadline or stop.hit:
                    for r in rings:
                        r.close()
                    raise RingError(f"{exc} (waited {timeout:g} s)") from None
                time.sleep(0.02)
    return rings


class VizSession:
    """Sends ring rows to one RecordingStream; `pump()` once per batch period."""

    def __init__(self, rec: rr.RecordingStream, rings: list[TelemetryRing], *, inertia: float | None = None,
                 ts: float = 1e-4) -> None:
        """`inertia` J [kg·m²] turns the ESO's d̂ into T̂_L [N·m]; `ts` [s] is the control period."""
        from viz.derived import BusRates, EventDetector, RowDerived
        from viz.entities import map_columns, ring_role
        from viz.layout import RingLayout
        from viz.send import ColorPicker

        self.rec = rec
        self.feeds: list[_RingFeed] = []
        taken: set[str] = set()
        for ring in rings:
            if "t" not in ring.columns:
                raise RingError(f"ring {ring.name!r} has no column 't' (needed for the sim_time timeline)")
            role = ring_role(ring.name, ring.columns)
            series = map_columns(role, ring.columns, taken, torque_from_eso=inertia is not None)
            row_derived = RowDerived(role, ring.columns, inertia=inertia, ts=ts)
            bus = BusRates(ring.columns, role)
            layout = RingLayout(role, ring.name, series + [d for d, _ in row_derived.items], bus.series(), ts)
            layout.log_manifest(rec)
            self.feeds.append(_RingFeed(
                ring=ring, name=ring.name, role=role, series=series,
                col=[ring.columns.index(s.column) for s in series], layout=layout,
                events=EventDetector(ring.columns), bus=bus, row_derived=row_derived,
                ik=ring.columns.index("k"), it=ring.columns.index("t")))
        self.feeds.sort(key=lambda f: f.role != "plant")  # the plant first: its tick starts serve the others
        self.plant = next((f for f in self.feeds if f.role == "plant" and "t_start_us" in f.ring.columns), None)
        self.plant_start_col = self.plant.ring.columns.index("t_start_us") if self.plant is not None else -1
        self.starts = _PlantStarts()
        picker = ColorPicker()
        self.recorded = [rs for f in self.feeds for rs in f.layout.recorded()]
        self.colors = {rs.series.path: picker.pick(rs.series.path) for rs in self.recorded}
        self.send_ms: list[float] = []
        self.batch_rows: list[int] = []

    def all_closed(self) -> bool:
        return all(f.ring.closed for f in self.feeds)

    def drained(self) -> bool:
        return all(f.cursor == f.ring.count for f in self.feeds) and all(f.pending is None for f in self.feeds)

    def _plant_done(self) -> bool:
        return self.plant is None or (self.plant.ring.closed and self.plant.cursor == self.plant.ring.count)

    def pump(self, *, final: bool = False) -> int:
        """Read every ring once and send what it gained (`final`: rows held for the plant's tick
        starts too). Returns the number of rows sent."""
        from viz.send import index_columns, send_texts

        t0 = time.perf_counter()
        total = 0
        for f in self.feeds:
            f.cursor, rows, lost = f.ring.read_since(f.cursor)
            if lost:
                f.lost += lost
                k_first = rows[0, f.ik] if len(rows) else float(f.cursor)
                t_first = rows[0, f.it] if len(rows) else 0.0
                send_texts(self.rec, "/events", index_columns(np.array([k_first]), np.array([t_first])),
                           [f"viz lost {lost} rows of ring {f.name} (ring wrapped)"], ["ERROR"])
            if f is self.plant and len(rows):
                self.starts.add(rows[:, f.ik], rows[:, self.plant_start_col])
            rows = self._release(f, rows, final)
            if len(rows) == 0:
                continue
            for a in range(0, len(rows), MAX_ROWS_PER_SEND):
                cols = np.ascontiguousarray(rows[a : a + MAX_ROWS_PER_SEND].T)  # contiguous per column
                values = [cols[j] for j in f.col]
                if f.row_derived.items:
                    starts = nxt = None
                    if self.plant is not None and f.row_derived.needs_plant_starts:
                        starts, nxt = self.starts.at(cols[f.ik]), self.starts.at(cols[f.ik] + 1)
                    values += [v for _, v in f.row_derived.compute(cols, starts, nxt)]
                f.layout.send_signals(self.rec, cols[f.it], values)
            ev = f.events.feed(rows)
            if ev:
                index = index_columns(np.array([e.k for e in ev]), np.array([e.t for e in ev]))
                send_texts(self.rec, "/events", index, [e.text for e in ev], [e.level for e in ev])
            rates = f.bus.feed(rows)
            if rates:
                f.layout.send_rates(self.rec, rates[0].t, [r.value for r in rates])
            f.rows += len(rows)
            total += len(rows)
        if total:
            self.send_ms.append((time.perf_counter() - t0) * 1e3)
            self.batch_rows.append(total)
        return total

    def _release(self, f: _RingFeed, rows: np.ndarray, final: bool) -> np.ndarray:
        """The rows of `f` to send now. Rows whose derived timing needs the plant's start of tick k+1
        wait (in order) until the plant's ring has it, or has ended."""
        if f.pending is not None:
            rows = np.concatenate([f.pending, rows]) if len(rows) else f.pending
            f.pending = None
        if (final or self.plant is None or f is self.plant or not f.row_derived.needs_plant_starts
                or self._plant_done()):
            return rows
        ready = rows[:, f.ik] + 1 <= self.starts.k_max
        n = len(rows) if ready.all() else int(np.argmin(ready))
        if n < len(rows):
            f.pending = rows[n:].copy()
        return rows[:n]

    def stats(self) -> dict[str, object]:
        ms = np.array(self.send_ms) if self.send_ms else np.zeros(1)
        return {
            "rings": {f.name: {"role": f.role, "rows": f.rows, "lost": f.lost, "series": len(f.layout.recorded()),
                               "inexact_integers": f.layout.signals.inexact + f.layout.rates.inexact}
                      for f in self.feeds},
            "batches": len(self.send_ms),
            "rows_per_batch_mean": float(np.mean(self.batch_rows)) if self.batch_rows else 0.0,
            "send_ms": {"mean": float(ms.mean()), "p50": float(np.percentile(ms, 50)),
                        "p99": float(np.percentile(ms, 99)), "max": float(ms.max())},
        }


def scenario_constants(run_dir: Path) -> tuple[float | None, float]:
    """(J [kg·m²] or None, control period [s]) from the run folder's scenario.yaml, if there is one."""
    path = run_dir / "scenario.yaml"
    if not path.is_file():
        return None, 1e-4
    import yaml

    try:
        sc = yaml.safe_load(path.read_text()) or {}
        j = sc.get("motor", {}).get("J")
        ts = float(sc.get("control_period", 1e-4))
        return (float(j) if j is not None else None), ts
    except (yaml.YAMLError, AttributeError, TypeError, ValueError) as exc:
        print(f"viz: ignoring {path}: {exc}", file=sys.stderr, flush=True)
        return None, 1e-4


def _free_port(preferred: int) -> int:
    """`preferred` if nothing listens there, else a free port chosen by the OS."""
    import socket

    for port in (preferred, 0):
        with socket.socket() as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                continue
            return s.getsockname()[1]
    raise RuntimeError("no free TCP port for the gRPC server")


def _open_stream(args: argparse.Namespace, rrd: Path) -> tuple[rr.RecordingStream, str | None]:
    """The recording stream with its sinks; returns (stream, how to connect a viewer or None)."""
    import shutil

    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    sinks: list[object] = [rr.FileSink(str(rrd))]
    connect = None
    if args.mode == "live":
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
            rr.spawn(port=args.port, connect=False, executable_path=exe, recording=rec)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{args.port}/proxy"))
            connect = f"viewer spawned on port {args.port}"
        else:
            server = rr.GrpcServerSink(port=_free_port(args.port))
            sinks.append(server)
            connect = "rerun " + server.uri.replace("0.0.0.0", "127.0.0.1", 1)
    rec.set_sinks(*sinks)  # type: ignore[arg-type]
    rec.send_recording_name(args.title or args.run_dir.name)
    return rec, connect


def move_recording(src: Path, dst: Path) -> int:
    """Move the spooled recording into the run folder (a copy when they are on different file
    systems, then the spool is removed); 0 when done or when there was nothing to move."""
    import shutil

    if not src.exists():
        return 0
    try:
        shutil.move(str(src), str(dst))
    except OSError as exc:
        # a full disk: the partial copy goes, so that the run's smaller files still fit
        dst.unlink(missing_ok=True)
        print(f"viz: cannot move the recording {src} -> {dst}: {exc}", file=sys.stderr, flush=True)
        return 1
    return 0


def run(args: argparse.Namespace) -> int:
    """The viz loop (after `lower_priority`). Returns the exit code."""
    from viz.blueprint import run_blueprint
    from viz.send import index_columns, send_texts

    stop = _STOP
    run_dir: Path = args.run_dir
    rrd = run_dir / RECORDING_NAME
    written = args.spool or rrd  # where the file sink writes during the run
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        rec, connect = _open_stream(args, written)
    except (OSError, RuntimeError, ValueError) as exc:
        print(f"viz: cannot open {rrd}: {exc}", file=sys.stderr, flush=True)
        return 1
    code = 0
    session: VizSession | None = None
    rings: list[TelemetryRing] = []
    try:
        if connect and connect.startswith("rerun "):
            print(f"viz: no display; connect a viewer with:  {connect}", flush=True)
        try:
            rings = _attach_all(args.ring, args.attach_timeout, stop)
            inertia, ts = scenario_constants(run_dir)
            session = VizSession(rec, rings, inertia=inertia, ts=ts)
            rec.send_blueprint(run_blueprint(session.recorded, live=args.mode == "live", window_s=args.window,
                                             title=args.title, colors=session.colors))
        except RingError as exc:
            print(f"viz: {exc}", file=sys.stderr, flush=True)
            zero = index_columns(np.array([0]), np.array([0.0]))
            send_texts(rec, "/events", zero, [f"viz: {exc}"], ["ERROR"])
            return 1
        print(f"viz: ready, {len(rings)} ring(s) {[r.name for r in rings]} -> {written}", flush=True)
        period = args.batch_ms / 1e3
        next_t = time.monotonic()
        while True:
            stopping = stop.hit
            closed = session.all_closed()  # read before draining: a closed writer has written its last row
            session.pump()
            if stopping or (closed and session.drained()):
                session.pump(final=True)
                break
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)  # a signal's flag is read at the next batch, at most one period later
            else:
                next_t = time.monotonic()
        if args.mode == "live":
            rec.send_blueprint(run_blueprint(session.recorded, live=False, title=args.title, colors=session.colors))
    except Exception as exc:  # keep the recording valid whatever happens
        print(f"viz: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        code = 1
    finally:
        rec.flush(timeout_sec=60.0)
        rec.disconnect()  # closes the file sink: footer written, file complete
        for r in rings:
            r.close()
        if args.spool is not None:
            code = max(code, move_recording(args.spool, rrd))
        ru = resource.getrusage(resource.RUSAGE_SELF)
        stats: dict[str, object] = session.stats() if session else {}
        stats.update({"recording": str(rrd), "stopped_by": stop.signal or "rings closed",
                      "cpu_s": round(ru.ru_utime + ru.ru_stime, 3)})
        print("viz: done " + json.dumps(stats), flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m viz.process``."""
    # first thing: a Ctrl-C during the (slow) import of rerun must still end in a valid recording
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # SIGTERM also when the run's host dies
        signal.signal(s, _STOP)
    args = _parse(argv)
    where = lower_priority(args.cpu)
    if args.mode == "off":
        print("viz: mode off, nothing recorded", flush=True)
        return 0
    print(f"viz: {args.mode} mode, {where}", flush=True)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
