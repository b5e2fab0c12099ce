"""`pmsm-hil run`: start the plant, the controller and the viz as OS processes and collect the run.

The orchestrator is the run's host. It owns every shared-memory block (the rings, the start time,
the plant's bus trace), so whatever a child wrote before it stopped, crashed or was killed is still
there to be written to the run folder. It talks to the nodes over the run's bus only
(emulator/run/host.py): it waits for both nodes' ready heartbeats, writes T0 and sends
RunControl Start, re-enables a tripped drive when the scenario says so (Enable), and sends Stop
when the plant says it has finished, on Ctrl-C or SIGTERM; a child that has not left 1 s after
the Stop is killed. Exit statuses: 0 run completed, 2 bad input, 3 a process of the pair died
(named in the message), 130 interrupted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import secrets
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from canbus.auth import new_run_key
from canbus.claim import ChannelBusyError, ChannelClaim, PrivateFolderError
from emulator.run import adapt
from emulator.run.host import Host
from emulator.run.leftovers import clean_leftovers
from emulator.run.node_process import node_spec_json
from emulator.run.outdir import OutputError
from emulator.run.runfolder import discard_run_dir, make_run_dir, write_scenario
from emulator.run.scenario import Scenario
from emulator.run.supervise import (
    VIZ_DRAIN_S,
    Interrupt,
    said_done,
    stop_children,
    supervise,
    viz_report,
    wait_viz,
)
from emulator.run.verdict import EXIT_COMPLETED, EXIT_INTERRUPTED, EXIT_OUTPUT
from emulator.runtime import knobs
from emulator.runtime.cpu_claim import CpuBusyError, CpuClaim, claim_cpus, release_cpus
from emulator.runtime.isolation import Isolation, format_cpu_list, isolate_cpu, restore
from emulator.runtime.lifeline import die_with_parent
from emulator.runtime.realtime import NODE_FIFO_PRIORITY, pick_ctrl_cpu, pick_rt_cpu
from emulator.runtime.runner import NodeSpec
from emulator.runtime.shm import FRAME_RECORD, FrameLog, StartTime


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
    controller: str = "controller"  # "scripted": the scripted source answers instead (plant-alone runs)
    fail_on_faults: str = "auto"  # auto | always | never (emulator/run/verdict.py)
    wait: bool = False  # a real-time run whose CPUs another run holds waits for it (else: refused)


@dataclass
class RunOutcome:
    run_dir: Path
    status: int
    message: str
    summary: dict[str, Any] = field(default_factory=dict)


def _spawn(kind: str, spec_json: str, log_path: Path) -> subprocess.Popen:
    """A node process; its spec goes through a file beside its log (argv is bounded: E2BIG)."""
    spec_path = log_path.with_name(f".{log_path.stem}.spec.json")
    fd = os.open(spec_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)  # it holds the run key
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(spec_json)
    log = open(log_path, "w")  # noqa: SIM115 - handed to the child
    return subprocess.Popen(
        [sys.executable, "-m", "emulator.run.node_process", kind, "--spec", str(spec_path)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=die_with_parent(),
    )


@dataclass
class _Shared:
    """The run's shared memory, owned here: the rings, the start time, the plant's bus trace."""

    plant_ring: Any
    ctrl_ring: Any
    start: StartTime
    trace: FrameLog

    @classmethod
    def create(cls, tag: str, sc: Scenario, ctrl_columns: list[str]) -> _Shared:
        from telemetry.ring import TelemetryRing
        from telemetry.signals import PLANT_COLUMNS

        rows, frames = cls.capacities(sc)
        return cls(
            TelemetryRing.create(f"{tag}-plant", PLANT_COLUMNS, rows),
            TelemetryRing.create(f"{tag}-ctrl", ctrl_columns, rows),
            StartTime.create(f"{tag}-start"),
            FrameLog.create(f"{tag}-frames", frames),
        )

    @staticmethod
    def capacities(sc: Scenario) -> tuple[int, int]:
        """(rows of each telemetry ring, frames of the bus trace) for the whole run: a row per
        tick, and room for four frames a tick plus the heartbeats."""
        n = sc.n_ticks
        return n + 16, 4 * n + 64 + 3 * int(sc.duration * 10 + 10)

    def close(self) -> None:
        for r in (self.plant_ring, self.ctrl_ring):
            r.unlink()
        self.start.close()
        self.trace.close()


def _controller_columns(sc: Scenario, opts: RunOptions) -> list[str]:
    from firmware_model.qformats import TELEMETRY_FIELDS  # every law's, one constant
    from telemetry.signals import controller_columns

    if opts.controller == "scripted" and not opts.lockstep:
        return controller_columns()
    return controller_columns(TELEMETRY_FIELDS)


SHM_SHARE = 0.8  # of the memory available (and of /dev/shm's free space) a run's shared memory may take


def shared_bytes(sc: Scenario, opts: RunOptions) -> int:
    """Bytes of shared memory a run keeps for its length: both telemetry rings (float64 per
    column and tick) and the plant's bus trace (:data:`FRAME_RECORD` bytes a frame)."""
    from telemetry.signals import PLANT_COLUMNS

    rows, frames = _Shared.capacities(sc)
    cols = len(PLANT_COLUMNS) + len(_controller_columns(sc, opts))
    return 8 * cols * rows + FRAME_RECORD.size * frames


def _available_bytes() -> int | None:
    """What the rings can have: the lesser of MemAvailable (/proc/meminfo) and /dev/shm's free space."""
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        st = os.statvfs("/dev/shm")
        found.append(st.f_bavail * st.f_frsize)
    except OSError:
        pass
    return min(found) if found else None


def _check_memory(sc: Scenario, opts: RunOptions) -> None:
    """A run whose rings would not fit in memory is refused before anything is made."""
    need, have = shared_bytes(sc, opts), _available_bytes()
    if have is not None and need > SHM_SHARE * have:
        raise BadInputError(
            f"duration: {sc.duration:g} s at a {sc.control_period * 1e6:g} µs period is {sc.n_ticks:,} ticks, whose "
            f"telemetry needs {need / 1e9:.3g} GB of shared memory; this machine has {have / 1e9:.3g} GB "
            f"available (a run takes at most {SHM_SHARE:.0%}): shorten the run or lengthen control_period"
        )


def _open_bus_choice(sc: Scenario, opts: RunOptions) -> tuple[str, str | None, dict[str, Any], ChannelClaim | None]:
    """The run's bus, opened once and claimed for the run (canbus/claim.py): one that cannot be
    opened, or that another run holds, is bad input, refused before any file exists. Where
    nothing chose a unixcan channel, the run takes its own (``pmsm-<pid>``): two runs started
    at once never share one by accident."""
    from canbus.bus import BusOpenError, open_bus, resolve_bus

    if opts.lockstep:
        return "virtual", "lockstep", {"interface": "virtual", "channel": "lockstep", "source": "lockstep"}, None
    allowed = sorted(os.sched_getaffinity(0))
    if sc.realtime.cpu >= 0 and sc.realtime.cpu not in allowed:
        raise BadInputError(f"realtime.cpu: CPU {sc.realtime.cpu} is not one this process may run on "
                            f"(allowed: {format_cpu_list(allowed)}, or -1 for the last)")  # fmt: skip
    sb = {"interface": sc.bus.interface, "channel": sc.bus.channel}
    try:
        choice = resolve_bus(opts.interface, opts.channel, scenario_bus=sb)
        if choice.interface == "virtual":
            raise BusOpenError(f"interface virtual ({choice.describe()}): python-can's virtual bus does not "
                               "cross processes, and a real-time pair is three; use unixcan or socketcan, or --lockstep")  # fmt: skip
        if choice.interface == "unixcan" and choice.channel_source.startswith("default"):
            choice = dataclasses.replace(choice, channel=f"pmsm-{os.getpid()}", channel_source="this run's own")
        claim = ChannelClaim(choice.interface, choice.channel)
    except (BusOpenError, ChannelBusyError, PrivateFolderError) as exc:
        raise BadInputError(str(exc)) from None
    try:
        probe = open_bus(choice.interface, choice.channel)
    except BusOpenError as exc:
        claim.release()
        raise BadInputError(str(exc)) from None
    probe.shutdown()
    source = {"interface": choice.interface, "channel": choice.channel, "source": choice.describe()}
    return choice.interface, choice.channel, source, claim


def run(sc: Scenario, opts: RunOptions) -> RunOutcome:
    """Run one scenario (paced pair, or lockstep) and write its run folder."""
    _check_memory(sc, opts)
    interface, channel, bus_choice, claim = _open_bus_choice(sc, opts)
    cpus: list[CpuClaim] = []
    try:
        cpus = _claim_cpus(sc, opts)
        return _run_claimed(sc, opts, interface, channel, bus_choice)
    finally:
        release_cpus(cpus)
        if claim is not None:
            claim.release()


def _claim_cpus(sc: Scenario, opts: RunOptions) -> list[CpuClaim]:
    """The CPUs the real-time pair paces on, claimed for the run (emulator/runtime/cpu_claim.py):
    held by another run, they are refused as bad input (before any file exists), or waited for
    with ``opts.wait``. A lockstep run claims none."""
    if opts.lockstep:
        return []
    rt_cpu = pick_rt_cpu(sc.realtime.cpu)

    def waiting(cpu: int, pid: str) -> None:
        print(f"waiting for CPU {cpu}: another pmsm-hil real-time run (pid {pid}) holds it", file=sys.stderr, flush=True)

    try:
        return claim_cpus((rt_cpu, pick_ctrl_cpu(rt_cpu)), wait=opts.wait, on_wait=waiting)
    except (CpuBusyError, PrivateFolderError) as exc:
        raise BadInputError(str(exc)) from None


@dataclass
class _Held:
    """What one run holds while it runs; each release reads it at exit (None/empty: not taken)."""

    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    host: Host | None = None
    spool: Path | None = None
    isolation: Isolation | None = None
    holds: list[knobs.Hold] = field(default_factory=list)
    reports: dict[str, Any] = field(default_factory=dict)
    status: tuple[int, str] = (EXIT_COMPLETED, "completed")
    not_moved: list[str] = field(default_factory=list)
    summary: dict[str, Any] | None = None


def _kill_children(held: _Held) -> None:
    """Kill and reap every child still running (idempotent: the normal path has stopped them)."""
    for p in held.procs.values():
        if p.poll() is None:
            p.kill()
            p.wait()


def _run_claimed(sc: Scenario, opts: RunOptions, interface: str, channel: str | None,
                 bus_choice: dict[str, Any]) -> RunOutcome:  # fmt: skip
    """:func:`run` once its bus is claimed. A run context: each acquisition registers its release
    on one ExitStack, so whatever ends the run (the end, a fault, a signal, an exception) gives
    everything back in reverse order — the children before the plant CPU's isolation and the
    kernel knobs, the recording moved once the viz is gone — and the run folder is collected from
    what was measured before the shared memory goes."""
    from emulator.run.collect import collect_run

    cleaned = clean_leftovers()  # a killed run's isolation and shared memory, before this run takes its own
    for line in cleaned:  # information, not an error: stdout, with the run's other output
        print(f"note: {line}")
    run_dir = make_run_dir(opts.out, sc)
    try:
        write_scenario(run_dir / "scenario.yaml", sc)
    except OSError as exc:
        discard_run_dir(run_dir)
        raise OutputError(f"{run_dir}: cannot write the run folder: {exc.strerror}") from None
    tag = f"pmsmhil-{os.getpid()}-{secrets.token_hex(3)}"
    rt_cpu = pick_rt_cpu(sc.realtime.cpu)
    t_start = time.time()
    own_affinity = os.sched_getaffinity(0)
    # the CPUs the plant does not use: the viz runs there, and so does this process while it waits
    others = sorted(own_affinity - {rt_cpu}) if rt_cpu is not None else []
    held = _Held()
    reports = held.reports

    with contextlib.ExitStack() as stack:
        shared = _Shared.create(tag, sc, _controller_columns(sc, opts))
        stack.callback(shared.close)
        intr = stack.enter_context(Interrupt())  # a stop signal from here to the end is a flag, not an exception

        def collect() -> None:
            """Last before the shared memory goes: the run folder from the rings and the reports."""
            held.summary = collect_run(
                run_dir, sc, shared.plant_ring, shared.ctrl_ring, shared.trace, reports=reports, bus_choice=bus_choice,
                lockstep=opts.lockstep, status=held.status, wall_s=time.time() - t_start, bus_logs=opts.bus_logs,
                t0_wall=_t0_wall(shared.start) or t_start, fail_on_faults=opts.fail_on_faults,
            )  # fmt: skip

        def settle_recording() -> None:
            """Once the viz is gone: a spool it could not move is dropped (/dev/shm keeps nothing),
            a recording it did not finish is rebuilt from the rings."""
            if held.spool is not None and held.spool.exists():
                held.spool.unlink()
                held.not_moved.append("recording.rrd: could not be moved from the spool (see viz.log)")
            viz = reports.get("viz")
            if viz is not None and not viz["said_done"] and not intr.hit:  # killed mid-run: the rings hold it all
                _rebuild_recording(sc, run_dir, shared, viz)

        stack.callback(collect)
        stack.callback(settle_recording)
        if opts.viz != "off":
            held.spool = recording_spool(sc, tag) if not opts.lockstep else None
            if held.spool is not None:
                stack.callback(_move_spool, held.spool, run_dir)  # after the viz is killed (below)
            held.procs["viz"] = _spawn_viz(sc, opts, run_dir, shared, others, held.spool)
            stack.callback(_kill_children, held)
        if others:
            os.sched_setaffinity(0, set(others))
            stack.callback(os.sched_setaffinity, 0, own_affinity)  # the caller (a benchmark, a test) gets its CPUs back

        def isolate() -> None:
            """Once both nodes are ready (start-up runs with the machine as it was): the plant's CPU
            for the paced part only; given back after the children are gone."""
            if sc.realtime.isolate and rt_cpu is not None and others:
                ctrl_cpu = pick_ctrl_cpu(rt_cpu)
                softirq_cpus = sorted({rt_cpu} | ({ctrl_cpu} if ctrl_cpu is not None else set()))
                held.isolation = isolate_cpu(rt_cpu, others, softirq_cpus=softirq_cpus,
                                             softirq_priority=NODE_FIFO_PRIORITY + 1 if sc.realtime.sched_fifo else None)
                stack.callback(_restore_isolation, held)
                stack.callback(_kill_children, held)  # first: nothing of the run is left on the plant's CPU

        if opts.lockstep:
            code, message, lockstep_reports = _run_lockstep(sc, shared, intr, opts)
            held.status = (code, message)
            reports.update(lockstep_reports)
        else:
            run_key = new_run_key()  # RunControl is accepted only from this host (canbus/auth.py)
            held.host = host = stack.enter_context(contextlib.closing(Host(interface, channel, run_key)))
            held.holds, plant_spin_us, reports["plant_shape"] = _plant_shape(sc, rt_cpu, others)
            stack.callback(_release_knobs, held)
            stack.callback(_kill_children, held)
            _spawn_pair(sc, opts, run_dir, shared, interface, channel, rt_cpu, held.procs, run_key, plant_spin_us)
            held.status = supervise(sc, held.procs, host, shared, intr, opts, viz_log=run_dir / "viz.log"
                                     if "viz" in held.procs else None, on_ready=isolate)  # fmt: skip
        shared.plant_ring.close_writer()  # for a killed writer; harmless after a clean close
        shared.ctrl_ring.close_writer()
        reports["stopped_by"] = {}
        codes = stop_children({k: v for k, v in held.procs.items() if k != "viz"}, held.host, reports["stopped_by"])
        if "viz" in held.procs:
            wait_viz(held.procs["viz"], intr)
            reports["viz"] = viz_report(held.procs["viz"], run_dir)
        if intr.hit and held.status[0] == EXIT_COMPLETED:
            held.status = (EXIT_INTERRUPTED, "stopped by Ctrl-C, SIGTERM or SIGHUP")
        for spec in run_dir.glob(".*.spec.json"):
            spec.unlink()
        for name in ("plant", "ctrl"):
            p = run_dir / f".{name}.json"
            if p.exists():
                reports[name] = json.loads(p.read_text())
                p.unlink()
        reports["exit_codes"] = codes
        if held.host is not None:
            reports["host"] = held.host.report()
    summary = held.summary
    assert summary is not None  # collect() ran, or its exception propagated
    verdict = summary["verdict"]
    status, message = verdict.exit_code, verdict.message
    problems = held.not_moved + summary.get("not_written", [])
    if problems:
        status, message = EXIT_OUTPUT, f"failed: run folder {run_dir} incomplete: {'; '.join(problems)}"
    return RunOutcome(run_dir=run_dir, status=status, message=message, summary=summary)


def _move_spool(spool: Path, run_dir: Path) -> None:
    """The viz was killed before it moved the recording out of the spool: move it now."""
    if spool.exists():
        from viz.process import move_recording

        move_recording(spool, run_dir / "recording.rrd")


def _restore_isolation(held: _Held) -> None:
    if held.isolation is not None:
        restore(held.isolation)
        held.reports["isolation"] = held.isolation.report()


def _release_knobs(held: _Held) -> None:
    for h in held.holds:
        knobs.release(h)
    if held.holds:
        held.reports["kernel_knobs"] = {h.knob.name: h.report() for h in held.holds}


def _spawn_viz(sc: Scenario, opts: RunOptions, run_dir: Path, shared: _Shared, others: list[int],
               spool: Path | None, log_name: str = "viz.log") -> subprocess.Popen:  # fmt: skip
    cmd = [sys.executable, "-m", "viz.process", "--run-dir", str(run_dir), "--mode", opts.viz,
           "--ring", shared.plant_ring.name, "--ring", shared.ctrl_ring.name,
           "--title", f"{sc.name} / {sc.controller.name}"]  # fmt: skip
    if others:
        cmd += ["--cpu", ",".join(map(str, others))]
    if spool is not None:
        cmd += ["--spool", str(spool)]
    return subprocess.Popen(
        cmd,
        stdout=open(run_dir / log_name, "w"),
        stderr=subprocess.STDOUT,
        preexec_fn=die_with_parent(),
    )


def _plant_shape(sc: Scenario, rt_cpu: int | None, others: list[int]) -> tuple[list[knobs.Hold], float, dict[str, Any]]:
    """The plant's loop shape for this run: (the kernel knobs held for it, its busy-wait before
    each deadline [µs], the report). ``spin`` busy-waits the whole period; it needs a CPU of its
    own, SCHED_FIFO and the RT throttling lifted, else the plant sleeps until ``spin_us`` before each
    deadline. Guest halt-polling is held at ``halt_poll_us`` where the kernel has it (the
    controller, which sleeps between samples, then wakes on a running vCPU); emulator/runtime/knobs.py."""
    rt = sc.realtime
    sleep = {"asked": rt.plant_shape, "shape": "sleep", "spin_us": rt.spin_us}
    if rt_cpu is None or not others:
        return [], rt.spin_us, {**sleep, "why": "no CPU of its own"} if rt.plant_shape == "spin" else sleep
    want_spin = rt.plant_shape == "spin" and rt.sched_fifo
    holds, spinning = knobs.hold_for_pair(spin=want_spin, halt_poll_us=rt.halt_poll_us)
    if spinning:
        period_us = sc.control_period * 1e6
        return holds, period_us, {"asked": "spin", "shape": "spin", "spin_us": period_us}
    if rt.plant_shape != "spin":
        return holds, rt.spin_us, sleep
    why = "realtime.sched_fifo is off" if not want_spin else f"RT throttling stays on: {holds[-1].reason}"
    return holds, rt.spin_us, {**sleep, "why": why}


def _spawn_pair(sc: Scenario, opts: RunOptions, run_dir: Path, shared: _Shared, interface: str,
                channel: str | None, rt_cpu: int | None, procs: dict[str, subprocess.Popen], run_key: str,
                plant_spin_us: float) -> None:  # fmt: skip
    """The controller (or the scripted source), then the plant (busy-waiting `plant_spin_us` [µs]
    before each deadline), each with its spec."""
    rt = sc.realtime
    common = {"interface": interface, "channel": channel, "start": shared.start.shm.name, "run_key": run_key,
              "sched_fifo": rt.sched_fifo, "rehearse": rt.rehearse, "spin_us": rt.spin_us}  # fmt: skip
    ctrl_io = NodeSpec(role="controller", ring=shared.ctrl_ring.name, report=str(run_dir / ".ctrl.json"),
                       cpu=pick_ctrl_cpu(rt_cpu), **{**common, "spin_us": rt.controller_poll_us})  # fmt: skip
    plant_io = NodeSpec(role="plant", ring=shared.plant_ring.name, report=str(run_dir / ".plant.json"),
                        cpu=rt_cpu, trace=shared.trace.shm.name, **{**common, "spin_us": plant_spin_us})  # fmt: skip
    if opts.controller == "scripted":
        from emulator.nodes.scripted import ScriptedConfig

        ctrl_spec = node_spec_json("scripted", ctrl_io, ScriptedConfig(Ts=sc.control_period), None)
    else:
        ctrl_spec = node_spec_json("controller", ctrl_io, adapt.controller_node_config(sc),
                                   adapt.injector_config(sc, "controller"))  # fmt: skip
    procs["controller"] = _spawn("scripted" if opts.controller == "scripted" else "controller", ctrl_spec,
                                 run_dir / "controller.log")  # fmt: skip
    plant_spec = node_spec_json("plant", plant_io, adapt.plant_node_config(sc), adapt.injector_config(sc, "plant"))
    procs["plant"] = _spawn("plant", plant_spec, run_dir / "plant.log")


RECORDING_BYTES_PER_TICK = 600  # [B] upper bound: one struct row per ring per tick before LZ4 (~520 B); ~190 B stored (viz/layout.py)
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


def _t0_wall(start: StartTime) -> float:
    """Wall-clock time (Unix s) of T0, for the traffic log's timestamps (0 if never started)."""
    t0 = start.t0_ns
    return time.time() - (time.monotonic_ns() - t0) * 1e-9 if t0 else 0.0


class BadInputError(Exception):
    pass


BadInput = BadInputError


def _run_lockstep(sc: Scenario, shared: _Shared, intr: Interrupt, opts: RunOptions) -> tuple[int, str, dict[str, Any]]:
    from emulator.run.lockstep import run_lockstep

    res = run_lockstep(sc, plant_ring=shared.plant_ring, ctrl_ring=shared.ctrl_ring, frame_log=shared.trace,
                       progress=opts.progress, stop_flag=lambda: intr.hit)  # fmt: skip
    shared.plant_ring.close_writer()
    shared.ctrl_ring.close_writer()
    sched = {"policy": "lockstep (no pacing)", "pid": os.getpid()}
    reports = {
        "plant": {"reason": "completed", "sched": sched, "counters": res.plant.counters()},
        "ctrl": {"reason": "completed", "sched": sched, "counters": res.controller.counters()},
    }
    if res.ticks < sc.n_ticks:
        return EXIT_INTERRUPTED, f"interrupted at tick {res.ticks}", reports
    return EXIT_COMPLETED, "completed", reports


def _rebuild_recording(sc: Scenario, run_dir: Path, shared: _Shared, viz: dict[str, Any]) -> None:
    """The viz died before it finished: write recording.rrd again from the rings, which hold
    every tick of the run (after the real-time part: nothing is left to disturb)."""
    run_dir.joinpath("recording.rrd").unlink(missing_ok=True)
    p = _spawn_viz(sc, RunOptions(viz="save"), run_dir, shared, [], None, log_name="viz-rebuild.log")
    try:
        p.wait(timeout=VIZ_DRAIN_S)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    viz["rebuilt"] = p.returncode == 0 and said_done(run_dir / "viz-rebuild.log")

