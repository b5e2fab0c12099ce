"""`pmsm-hil run`: start the plant, the controller and the viz as OS processes and collect the run.

The orchestrator owns every shared-memory block (rings, clock, frame log), so whatever a child
wrote before it stopped, crashed or was killed is still there to be written to the run folder.
On SIGINT/SIGTERM it asks every child to stop (clock stop flag; they also see the signal), gives
them 1 s, kills what is left, and writes the folder. Exit statuses: 0 run completed, 2 bad input,
3 a process of the pair died (named in the message), 130 interrupted.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from emulator.config import Scenario
from emulator.isolation import Isolation, isolate_cpu, restore
from emulator.realtime import pick_ctrl_cpu, pick_rt_cpu
from emulator.runfolder import make_run_dir, write_scenario
from emulator.shm import FrameLog, RunClock

EXIT_OK, EXIT_BAD_INPUT, EXIT_PROCESS_DIED, EXIT_INTERRUPTED = 0, 2, 3, 130
STOP_GRACE_S = 1.0
VIZ_READY_TIMEOUT_S = 30.0  # first run on a fresh machine compiles the numba kernel


@dataclass
class RunOptions:
    interface: str | None = None
    channel: str | None = None
    lockstep: bool = False
    viz: str = "save"  # save | live | off
    out: Path = Path("runs")
    progress: bool = True
    quiet: bool = False
    bus_logs: tuple[str, ...] = ("blf",)  # traffic log formats: blf, asc (Vector), log (candump -l)
    controller_module: str = "firmware_model.node"  # emulator.scripted_source: plant-alone runs


@dataclass
class RunOutcome:
    run_dir: Path
    status: int
    message: str
    summary: dict[str, Any] = field(default_factory=dict)


class _Interrupt:
    """SIGINT/SIGTERM → a flag (the loops and waits poll it)."""

    def __init__(self) -> None:
        self.hit = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Interrupt:
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._on)
        return self

    def _on(self, signum: int, _frame: Any) -> None:
        self.hit = True

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def _spawn(module: str, spec: dict[str, Any], log_path: Path) -> subprocess.Popen:
    log = open(log_path, "w")  # noqa: SIM115 - handed to the child
    return subprocess.Popen(
        [sys.executable, "-m", module, "--spec", json.dumps(spec)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _stop_children(procs: dict[str, subprocess.Popen], clock: RunClock) -> dict[str, int | None]:
    """Ask, wait ≤ 1 s, then kill: no orphan survives this function."""
    clock["stop"] = 1
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs.values():
        if p.poll() is None:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for p in procs.values():
        if p.poll() is None:
            p.kill()
            p.wait()
    return {name: p.returncode for name, p in procs.items()}


def run(sc: Scenario, opts: RunOptions) -> RunOutcome:
    """Run one scenario (paced pair, or lockstep) and write its run folder."""
    from canbus.bus import BusOpenError, open_bus, resolve_bus
    from emulator.collect import collect_run
    from emulator.plant_node import PLANT_COLUMNS
    from firmware_model.node import build_controller, controller_columns
    from viz.ring import TelemetryRing

    interface, channel = opts.interface, opts.channel
    bus_choice: dict[str, Any] = {"interface": "virtual", "channel": "lockstep", "source": "lockstep"}
    if not opts.lockstep:
        # open once here: a bus that cannot be opened is bad input, refused before any file exists
        sb = {"interface": sc.bus.interface, "channel": sc.bus.channel}
        try:
            choice = resolve_bus(interface, channel, scenario_bus=sb)
            probe = open_bus(choice.interface, choice.channel)
        except BusOpenError as exc:
            raise BadInputError(str(exc)) from None
        probe.shutdown()
        interface, channel = choice.interface, choice.channel
        bus_choice = {"interface": interface, "channel": channel, "source": choice.describe()}

    run_dir = make_run_dir(opts.out, sc)
    write_scenario(run_dir / "scenario.yaml", sc)
    tag = f"pmsmhil-{os.getpid()}-{secrets.token_hex(3)}"
    n = sc.n_ticks
    if opts.controller_module == "firmware_model.node" or opts.lockstep:
        ctrl_cols = controller_columns(build_controller(sc))
    else:
        from firmware_model.node import BASE_COLUMNS, TAIL_COLUMNS

        ctrl_cols = BASE_COLUMNS + TAIL_COLUMNS
    plant_ring = TelemetryRing.create(f"{tag}-plant", PLANT_COLUMNS, n + 16)
    ctrl_ring = TelemetryRing.create(f"{tag}-ctrl", ctrl_cols, n + 16)
    clock = RunClock.create(f"{tag}-clock")
    flog = FrameLog.create(f"{tag}-frames", 4 * n + 64 + 3 * int(sc.duration * 10 + 10))
    rt_cpu = pick_rt_cpu(sc.realtime.cpu)
    ctrl_cpu = pick_ctrl_cpu(rt_cpu)
    procs: dict[str, subprocess.Popen] = {}
    status, message = EXIT_OK, "completed"
    reports: dict[str, Any] = {}
    host_events: list[dict[str, Any]] = []
    t_start = time.time()
    own_affinity = os.sched_getaffinity(0)
    # the CPUs the plant does not use: the viz runs there, and so does this process while it waits
    others = sorted(own_affinity - {rt_cpu}) if rt_cpu is not None else []
    isolation: Isolation | None = None
    spool: Path | None = None

    def isolate() -> None:
        """Once both nodes are ready (start-up runs with the machine as it was): the plant's CPU
        for the paced part only."""
        nonlocal isolation
        if sc.realtime.isolate and rt_cpu is not None and others:
            isolation = isolate_cpu(rt_cpu, others)

    try:
        with _Interrupt() as intr:
            if opts.viz != "off":
                viz_cmd = [sys.executable, "-m", "viz.process", "--run-dir", str(run_dir), "--mode", opts.viz,
                           "--ring", plant_ring.name, "--ring", ctrl_ring.name,
                           "--title", f"{sc.name} / {sc.controller.name}"]  # fmt: skip
                if others:
                    viz_cmd += ["--cpu", ",".join(map(str, others))]
                spool = recording_spool(sc, tag) if not opts.lockstep else None
                if spool is not None:
                    viz_cmd += ["--spool", str(spool)]
                procs["viz"] = subprocess.Popen(
                    viz_cmd,
                    stdout=open(run_dir / "viz.log", "w"),  # noqa: SIM115 - handed to the child
                    stderr=subprocess.STDOUT,
                )
            if others:
                os.sched_setaffinity(0, set(others))
            if opts.lockstep:
                status, message, reports = _run_lockstep(sc, plant_ring, ctrl_ring, flog, intr, opts)
            else:
                spec = {
                    "scenario": sc.resolved_dict(),
                    "clock": clock.shm.name,
                    "plant_ring": plant_ring.name,
                    "ctrl_ring": ctrl_ring.name,
                    "frame_log": flog.shm.name,
                    "interface": interface,
                    "channel": channel,
                    "cpu": rt_cpu,
                    "ctrl_cpu": ctrl_cpu,
                    "plant_report": str(run_dir / ".plant.json"),
                    "ctrl_report": str(run_dir / ".ctrl.json"),
                }
                procs["controller"] = _spawn(opts.controller_module, spec, run_dir / "controller.log")
                procs["plant"] = _spawn("emulator.plant_node", spec, run_dir / "plant.log")
                status, message = _supervise(sc, procs, clock, intr, opts, host_events,
                                              viz_log=run_dir / "viz.log" if "viz" in procs else None,
                                              on_ready=isolate)
            plant_ring.close_writer()  # for a killed writer; harmless after a clean close
            ctrl_ring.close_writer()
            codes = _stop_children({k: v for k, v in procs.items() if k != "viz"}, clock)
            if "viz" in procs:
                _wait_viz(procs["viz"], intr)
            if intr.hit and status == EXIT_OK:
                status, message = (
                    EXIT_INTERRUPTED,
                    "interrupted (Ctrl-C): run folder written with what was measured",
                )
            for name in ("plant", "ctrl"):
                p = run_dir / f".{name}.json"
                if p.exists():
                    reports[name] = json.loads(p.read_text())
                    p.unlink()
            reports["exit_codes"] = codes
            reports["host_events"] = host_events
    finally:
        os.sched_setaffinity(0, own_affinity)  # the caller (a benchmark, a test) gets its CPUs back
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        if spool is not None and spool.exists():  # the viz was killed before it moved it
            from viz.process import move_recording

            move_recording(spool, run_dir / "recording.rrd")
        if isolation is not None:  # after the children: nothing of the run is left on the plant's CPU
            restore(isolation)
            reports["isolation"] = isolation.report()
        summary = collect_run(
            run_dir, sc, plant_ring, ctrl_ring, flog, reports=reports, bus_choice=bus_choice,
            lockstep=opts.lockstep, status=(status, message), wall_s=time.time() - t_start,
            bus_logs=opts.bus_logs, t0_wall=_t0_wall(clock) or t_start,
        )  # fmt: skip
        for r in (plant_ring, ctrl_ring):
            r.unlink()
        clock.close()
        flog.close()
    return RunOutcome(run_dir=run_dir, status=status, message=message, summary=summary)


RECORDING_BYTES_PER_TICK = 1400  # [B] upper bound: ~1280 B per tick if every series changed every tick (128 MB per 10 s before thinning); ~940 B thinned (viz.send)
SPOOL_DIR = Path("/dev/shm")
SPOOL_SHARE = 0.25  # spool only if the whole recording fits in this share of the tmpfs's free space


def recording_spool(sc: Scenario, tag: str) -> Path | None:
    """Where the viz writes the recording during a real-time run: a file on tmpfs, moved into the
    run folder when the viz is done; None (write straight to the run folder) when there is no
    /dev/shm or the run's recording would not fit in a quarter of its free space.

    Why: the recording is ~14 MB/s. The kernel writes dirty pages back 30 s after they were
    written, so from 30 s into a run the disk writes of its own recording ran beside the pair.
    Measured here (8 s blocks back to back): a block with ~220 MB of the previous blocks' recordings
    dirty skipped 0.41-0.50 % of its periods, against 0.03-0.09 % after a sync.
    """
    try:
        st = os.statvfs(SPOOL_DIR)
    except OSError:
        return None
    need = sc.n_ticks * RECORDING_BYTES_PER_TICK
    if need > SPOOL_SHARE * st.f_bavail * st.f_frsize or not os.access(SPOOL_DIR, os.W_OK):
        return None
    return SPOOL_DIR / f"{tag}-recording.rrd"


def _t0_wall(clock: RunClock) -> float:
    """Wall-clock time (Unix s) of T0, for the traffic log's timestamps (0 if never started)."""
    t0 = clock["t0_ns"]
    return time.time() - (time.monotonic_ns() - t0) * 1e-9 if t0 else 0.0


class BadInputError(Exception):
    pass


BadInput = BadInputError


def _run_lockstep(sc: Scenario, plant_ring: Any, ctrl_ring: Any, flog: FrameLog, intr: _Interrupt,
                    opts: RunOptions) -> tuple[int, str, dict[str, Any]]:  # fmt: skip
    from emulator.lockstep import run_lockstep

    res = run_lockstep(sc, plant_ring=plant_ring, ctrl_ring=ctrl_ring, frame_log=flog,
                       progress=opts.progress, stop_flag=lambda: intr.hit)  # fmt: skip
    plant_ring.close_writer()
    ctrl_ring.close_writer()
    sched = {"policy": "lockstep (no pacing)", "pid": os.getpid()}
    reports = {
        "plant": {"reason": "completed", "sched": sched, "counters": res.plant.counters()},
        "ctrl": {"reason": "completed", "sched": sched, "counters": res.controller.counters()},
    }
    if res.ticks < sc.n_ticks:
        return EXIT_INTERRUPTED, f"interrupted at tick {res.ticks}", reports
    return EXIT_OK, "completed (lockstep)", reports


def _supervise(sc: Scenario, procs: dict[str, subprocess.Popen], clock: RunClock, intr: _Interrupt,
               opts: RunOptions, host_events: list[dict[str, Any]],
               viz_log: Path | None = None, on_ready: Callable[[], None] | None = None) -> tuple[int, str]:  # fmt: skip
    """Start the clock when both nodes (and the viz, so that it shows the run from its start) are
    ready (``on_ready`` is called just before), then watch until the plant is done."""
    t_wait = time.monotonic() + sc.realtime.ready_timeout_s
    t_viz = time.monotonic() + VIZ_READY_TIMEOUT_S

    def viz_ready() -> bool:
        if viz_log is None or time.monotonic() > t_viz or procs["viz"].poll() is not None:
            return True  # no viz, or it is late or gone: the run does not wait for it
        try:
            return "viz: ready" in viz_log.read_text()
        except OSError:
            return False

    while not (clock["plant_ready"] and clock["ctrl_ready"] and viz_ready()):
        for name in ("plant", "controller"):
            rc = procs[name].poll()
            if rc is not None:
                return EXIT_PROCESS_DIED, f"{name} process exited during start-up (status {rc}); see its log"
        if intr.hit:
            return EXIT_INTERRUPTED, "interrupted before the start"
        if time.monotonic() > t_wait:
            late = [n for n, slot in (("plant", "plant_ready"), ("controller", "ctrl_ready")) if not clock[slot]]
            return EXIT_PROCESS_DIED, (f"the pair was not ready within {sc.realtime.ready_timeout_s:g} s "
                                       f"(not ready: {', '.join(late) or 'viz'}; on a slow machine raise "
                                       "realtime.ready_timeout_s)")  # fmt: skip
        time.sleep(0.01)
    if on_ready is not None:
        on_ready()
    clock["t0_ns"] = time.monotonic_ns() + 50_000_000  # 50 ms from now, on CLOCK_MONOTONIC
    bar = None
    if opts.progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=sc.n_ticks, desc="run", unit="tick", unit_scale=True, mininterval=0.5, leave=False)
    status, message = EXIT_OK, "completed"
    ctrl_dead_reported = False
    last = 0
    reenable_ms = sc.drive.host_reenable_ms
    tripped_at: float | None = None
    while True:
        if reenable_ms is not None:  # the host's supervision of the drive (see DriveConfig)
            if clock["drive_state"] in (3, 4):
                now = time.monotonic()
                if tripped_at is None:
                    tripped_at = now
                elif (now - tripped_at) * 1e3 >= reenable_ms:
                    clock["reenable"] = clock["reenable"] + 1
                    tripped_at = None
                    host_events.append({"t_wall_s": now, "tick": clock["plant_k"], "text": "host: re-enable sent"})
            else:
                tripped_at = None
        rc_p = procs["plant"].poll()
        rc_c = procs["controller"].poll()
        k = clock["plant_k"]
        if bar is not None:
            bar.update(k - last)
            last = k
        if rc_p is not None:
            if rc_p not in (0, 130) and not intr.hit:
                status, message = EXIT_PROCESS_DIED, f"plant process died (status {rc_p}) at tick {k}"
            break
        if rc_c is not None and not ctrl_dead_reported and not intr.hit:
            ctrl_dead_reported = True
            status = EXIT_PROCESS_DIED
            message = (f"controller process died (status {rc_c}) at t = {k * sc.control_period:.4f} s "
                       f"(tick {k}); the plant kept running on its watchdog")  # fmt: skip
        if intr.hit:
            clock["stop"] = 1
            break
        time.sleep(0.02)
    if bar is not None:
        bar.close()
    return status, message


VIZ_DRAIN_S = 120.0  # a viz that has not finished the recording by then is killed
VIZ_INTERRUPT_GRACE_S = 5.0  # after Ctrl-C: this long to finish on its own, then SIGINT ...
VIZ_SIGINT_GRACE_S = 10.0  # ... and this long to drain what is left, then it is killed


def _wait_viz(p: subprocess.Popen, intr: _Interrupt) -> None:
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
