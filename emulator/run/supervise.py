"""Supervision of a running pair: the host's loop over its bus and its children — readiness, the
Start, the watchdog's trips and re-enables, the end, the Stop — and the viz's drain; stop signals
become a flag the loops poll (:class:`Interrupt`). emulator/run/orchestrator.py builds the run
around it and passes its shared memory (``shared``: the start time and the rings) and its
RunOptions (``opts``)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from canbus.frames import NodeState, RunCommand
from emulator.run.host import Host
from emulator.run.scenario import Scenario
from emulator.run.verdict import EXIT_COMPLETED, EXIT_FAILED, EXIT_INTERRUPTED
from emulator.runtime.lifeline import STOP_SIGNALS

START_DELAY_MS = 50  # T0 is this long after the Start: the nodes rehearse meanwhile
STOP_GRACE_S = 1.0  # after the Stop: this long to leave, then killed
STOP_REPEAT_S = 0.1  # the Stop is sent again this often until every node has left
VIZ_READY_TIMEOUT_S = 30.0  # first run on a fresh machine compiles the numba kernel
SUPERVISE_PERIOD_S = 0.02  # the host polls its bus and its children this often
TRIPPED = (NodeState.SAFE, NodeState.FAULT)


class Interrupt:
    """SIGINT/SIGTERM/SIGHUP → a flag (the loops and waits poll it): closing the terminal stops the
    run like Ctrl-C, with its folder written."""

    def __init__(self) -> None:
        self.hit = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Interrupt:
        for s in STOP_SIGNALS:
            self._old[s] = signal.signal(s, self._on)
        return self

    def _on(self, signum: int, _frame: Any) -> None:
        self.hit = True

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def stop_children(procs: dict[str, subprocess.Popen], host: Host | None,
                   stopped_by: dict[str, str]) -> dict[str, int | None]:  # fmt: skip
    """Send Stop (again every 100 ms) and wait ≤ 1 s; then SIGTERM (a node writes its report on
    it) and ≤ 1 s more; then SIGKILL: no orphan survives this function. ``stopped_by`` gets how
    each node that ignored the Stop was ended."""
    deadline = time.monotonic() + STOP_GRACE_S
    next_stop = 0.0
    while any(p.poll() is None for p in procs.values()) and time.monotonic() < deadline:
        if host is not None:
            host.poll()  # the nodes' last heartbeats (stopped) are counted too
            if time.monotonic() >= next_stop:
                host.send(RunCommand.STOP)
                next_stop = time.monotonic() + STOP_REPEAT_S
        time.sleep(0.005)
    for name, p in procs.items():
        if p.poll() is None:
            p.terminate()
            stopped_by[name] = f"terminated {STOP_GRACE_S:g} s after the Stop"
    deadline = time.monotonic() + STOP_GRACE_S
    while any(p.poll() is None for p in procs.values()) and time.monotonic() < deadline:
        time.sleep(0.005)
    for name, p in procs.items():
        if p.poll() is None:
            p.kill()
            p.wait()
            stopped_by[name] = f"killed {2 * STOP_GRACE_S:g} s after the Stop: its counters are lost"
    return {name: p.returncode for name, p in procs.items()}


def _viz_ready(procs: dict[str, subprocess.Popen], viz_log: Path | None, t_viz: float) -> bool:
    """True once the viz says it is ready, or when it is absent, late or gone (the run does not wait)."""
    if viz_log is None or time.monotonic() > t_viz or procs["viz"].poll() is not None:
        return True
    try:
        return "viz: ready" in viz_log.read_text()
    except OSError:
        return False


def _await_ready(sc: Scenario, procs: dict[str, subprocess.Popen], host: Host, intr: Interrupt,
                 viz_log: Path | None) -> tuple[int, str] | None:  # fmt: skip
    """Wait for both nodes' ready heartbeats (and the viz, so that it shows the run from its
    start); None when they are ready, else the run's (status, message)."""
    t_wait = time.monotonic() + sc.realtime.ready_timeout_s
    t_viz = time.monotonic() + VIZ_READY_TIMEOUT_S
    while True:
        host.poll()
        if host.ready("plant") and host.ready("controller") and _viz_ready(procs, viz_log, t_viz):
            return None
        for name in ("plant", "controller"):
            rc = procs[name].poll()
            if rc is not None:
                return EXIT_FAILED, f"{name} process exited during start-up (status {rc}); see its log"
        if intr.hit:
            return EXIT_INTERRUPTED, "interrupted before the start"
        if time.monotonic() > t_wait:
            late = [n for n in ("plant", "controller") if not host.ready(n)]
            return EXIT_FAILED, (f"the pair was not ready within {sc.realtime.ready_timeout_s:g} s "
                                       f"(not ready: {', '.join(late) or 'viz'}; on a slow machine raise "
                                       "realtime.ready_timeout_s)")  # fmt: skip
        time.sleep(SUPERVISE_PERIOD_S)


def supervise(sc: Scenario, procs: dict[str, subprocess.Popen], host: Host, shared: Any, intr: Interrupt,
               opts: Any, viz_log: Path | None = None,
               on_ready: Callable[[], None] | None = None) -> tuple[int, str]:  # fmt: skip
    """Start the run once the pair is ready (``on_ready`` is called just before), then watch it
    until the plant has finished: re-enable a tripped drive (``drive.host_reenable_ms``), name a
    process that died. Past the start, what the host acts on is what it sees itself: its child
    processes and the plant's telemetry ring (the tick count and the drive's state), never a
    status frame, so a forged heartbeat cannot stop the run or make the host re-enable a drive."""
    failed = _await_ready(sc, procs, host, intr, viz_log)
    if failed is not None:
        return failed
    if on_ready is not None:
        on_ready()
    shared.start.t0_ns = time.monotonic_ns() + START_DELAY_MS * 1_000_000
    host.send(RunCommand.START, START_DELAY_MS)
    bar = None
    if opts.progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=sc.n_ticks, desc="run", unit="tick", unit_scale=True, mininterval=0.5, leave=False)
    status, message = EXIT_COMPLETED, "completed"
    ctrl_dead_reported = False
    last = 0
    reenable_ms = sc.drive.host_reenable_ms
    tripped_at: float | None = None
    drive_col = shared.plant_ring.column_index("drive_state")
    while True:
        host.poll()  # heartbeats: counted for the report, but what the host acts on it sees itself
        k = shared.plant_ring.count
        # the drive's state from the plant's own telemetry ring (shared memory, this host's child
        # writes it), not from a status frame anyone on the bus could send
        latest = shared.plant_ring.latest(drive_col)
        plant_state = None if latest is None else int(latest)
        if reenable_ms is not None:  # the host's supervision of the drive (see DriveConfig)
            if plant_state in TRIPPED:
                now = time.monotonic()
                if tripped_at is None:
                    tripped_at = now
                elif (now - tripped_at) * 1e3 >= reenable_ms:
                    host.send(RunCommand.ENABLE)
                    tripped_at = None
            else:
                tripped_at = None
        if bar is not None:
            bar.update(k - last)
            last = k
        rc_p = procs["plant"].poll()
        rc_c = procs["controller"].poll()
        if rc_p is not None:
            if rc_p not in (EXIT_COMPLETED, EXIT_INTERRUPTED) and not intr.hit:  # its own statuses (runner.NODE_EXIT)
                status, message = EXIT_FAILED, f"plant process died (status {rc_p}) at tick {k}"
            break
        if k >= sc.n_ticks:  # its last tick is in its ring (its STOPPED heartbeat may be lost, or forged)
            break
        if rc_c is not None and not ctrl_dead_reported and not intr.hit:
            ctrl_dead_reported = True
            status = EXIT_FAILED
            message = (f"controller process died (status {rc_c}) at t = {k * sc.control_period:.4f} s "
                       f"(tick {k}); the plant kept running on its watchdog")  # fmt: skip
        if intr.hit:
            break
        time.sleep(SUPERVISE_PERIOD_S)
    if bar is not None:
        bar.close()
    return status, message


VIZ_DRAIN_S = 120.0  # a viz that has not finished the recording by then is killed
VIZ_INTERRUPT_GRACE_S = 5.0  # after Ctrl-C: this long to finish on its own, then SIGINT ...
VIZ_SIGINT_GRACE_S = 10.0  # ... and this long to drain what is left, then it is killed


def said_done(log: Path) -> bool:
    """The viz writes ``viz: done`` to its log as its last act, once its recording is closed."""
    try:
        return "viz: done" in log.read_text(errors="replace")
    except OSError:
        return False


def viz_report(p: subprocess.Popen, run_dir: Path) -> dict[str, Any]:
    """Whether the viz finished its recording."""
    done = said_done(run_dir / "viz.log")
    return {"exit_code": p.returncode, "finished": bool(done and p.returncode == 0), "said_done": done}


def wait_viz(p: subprocess.Popen, intr: Interrupt) -> None:
    """The viz drains the closed rings and finishes the recording; give it time, then stop it."""
    start = time.monotonic()
    limit = start + VIZ_DRAIN_S
    asked = False
    while p.poll() is None and time.monotonic() < limit:
        if intr.hit and not asked and time.monotonic() > start + VIZ_INTERRUPT_GRACE_S:
            p.send_signal(signal.SIGINT)  # drains what is left, then leaves
            asked = True
            limit = min(limit, time.monotonic() + VIZ_SIGINT_GRACE_S)
        time.sleep(0.05)
    if p.poll() is None:
        p.kill()
        p.wait()
