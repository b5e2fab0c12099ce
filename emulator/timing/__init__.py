"""``pmsm-hil timing``: is this machine and this bus fit for a 100 µs loop?

Four stages, each with a progress bar and a one-line verdict against a stated limit:

1. **machine** — what the kernel and the machine say (emulator/timing/machine_check.py);
2. **floor** — a cyclictest-like pinned loop on each CPU (emulator/timing/floor.py), as the
   bare ``spin`` (busy-wait throughout at SCHED_OTHER, the project's floor) and in the shape of the
   pair node that runs there: ``plant`` (busy-wait through every period at SCHED_FIFO 80) on the
   plant's CPU, ``controller`` (sleep until ``realtime.controller_poll_us`` before each boundary,
   then poll, SCHED_FIFO 80) on the others; with the other CPUs idle and with the other node's
   duty on them (``duty``: the plant's spin beside the controller's CPU, the controller's
   wake-poll-work beside the plant's). The kernel knobs the pair holds (emulator/runtime/knobs.py:
   RT throttling lifted, guest halt-polling) are held for this stage and the pair's, so the floors
   are the machine the pair runs on;
3. **bus** — a two-process ping-pong on the chosen python-can channel at the loop's rate and at
   full rate (emulator/timing/bus_timing.py);
4. **pair** (``--pair SCENARIO``) — the real pair for the same time, its late-command and overrun
   rates as ratios to the floors of stage 2.

Output: timing-report.md, timing.json and PNG histograms in the cyclictest/OSADL style (log-scale
counts against latency). Exit status 0 when every stage is within its limit, 1 when one is not.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SCHEMA = "pmsm-hil/timing-check/1"
FIFO_PRIORITY = 80  # the plant's own priority
DUTY = (8.0, 45.0)  # the controller's duty [µs before each boundary, µs busy after it]
#: the stated limits of each stage
FLOOR_LIMIT_PCT = 1.0  # a CPU whose bare loop misses more than this, beside the duty, cannot hold 100 µs
BUS_LOST_LIMIT_PCT = 0.1  # pings never answered at the loop's rate
BUS_LATE_LIMIT_PCT = 1.0  # answers later than one period at the loop's rate
PAIR_RATIO_LIMIT = 2.5  # the pair's overruns / late commands against the floor of its CPU (spin beside the duty)


class TimingCheckError(Exception):
    """Bad input to ``pmsm-hil timing``; ``str()`` is one line."""


@dataclass
class TimingOptions:
    seconds: float = 10.0  # each measurement [s]
    period_us: float = 100.0
    interface: str | None = None
    channel: str | None = None
    cpus: tuple[int, ...] = ()  # () = every CPU this process may use
    pair: str | None = None  # a scenario to run as the pair
    out: Path = Path("runs/timing")
    progress: bool = True
    command: str = "pmsm-hil timing"
    stages: dict[str, Any] = field(default_factory=dict)


def check_options(opts: TimingOptions) -> None:
    """Refuse bad input before anything runs (TimingCheckError, one line)."""
    if not 0.1 <= opts.seconds <= 3600:
        raise TimingCheckError(f"--seconds {opts.seconds:g}: must be in [0.1, 3600]")
    if not 10 <= opts.period_us <= 100_000:
        raise TimingCheckError(f"--period-us {opts.period_us:g}: must be in [10, 100000]")
    allowed = sorted(os.sched_getaffinity(0))
    bad = [c for c in opts.cpus if c not in allowed]
    if bad:
        raise TimingCheckError(f"--cpus: CPU {bad[0]} is not available to this process (allowed: {allowed})")
    if (opts.interface is None) != (opts.channel is None):
        raise TimingCheckError("--interface and --channel go together (e.g. --interface socketcan --channel vcan0)")
    if opts.pair is not None:
        from emulator.run.scenario import ScenarioError, load_scenario

        try:
            load_scenario(opts.pair, pair_overrides(opts))
        except ScenarioError as exc:
            raise TimingCheckError(f"--pair {opts.pair}: {exc}") from None
    if opts.interface is not None:
        import can

        try:
            can.Bus(interface=opts.interface, channel=opts.channel).shutdown()
        except Exception as exc:  # python-can raises many kinds for a bus it cannot open
            raise TimingCheckError(f"--interface {opts.interface} --channel {opts.channel}: could not open the bus "
                                   f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None  # fmt: skip


def _bar(total: int, desc: str, progress: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", disable=not progress, leave=False)


def stage_machine(opts: TimingOptions) -> dict[str, Any]:
    from emulator.timing.machine_check import as_json, check_machine, verdict

    with _bar(1, "machine", opts.progress) as bar:
        findings = check_machine(sample_s=min(1.0, opts.seconds))
        bar.update()
    fit, line = verdict(findings)
    return {"ok": fit, "verdict": line, "findings": as_json(findings)}


def node_cpus(cpus: list[int]) -> tuple[int, int | None]:
    """(the plant's CPU, the controller's) among `cpus`, as the pair places them (the last for the
    plant; None for the controller's when there is only one CPU)."""
    plant = cpus[-1]
    return plant, (cpus[0] if len(cpus) > 1 else None)


def _shape_of(cpu: int, cpus: list[int]) -> tuple[str, dict[str, Any]]:
    """The pair node's loop on `cpu`, and its floor.py shape arguments."""
    plant, _ = node_cpus(cpus)
    if cpu == plant and len(cpus) > 1:
        return "plant", {"shape": "spin", "fifo_priority": FIFO_PRIORITY}
    return "controller", {"shape": "sleep", "spin_us": DUTY[0], "fifo_priority": FIFO_PRIORITY}


def _duty_beside(cpu: int, cpus: list[int], period_us: float) -> tuple[float, float]:
    """What the pair's other node puts on the CPUs beside `cpu` [µs before each boundary, µs after]."""
    plant, _ = node_cpus(cpus)
    return DUTY if cpu == plant else (period_us, 0.0)  # beside the plant: the controller; else the plant's spin


def _floor_cases(cpus: list[int]) -> list[tuple[int, str, str]]:
    """(cpu, loop, load) of every floor measurement."""
    loads = ["idle", "duty"] if len(cpus) > 1 else ["idle"]
    return [(c, loop, load) for c in cpus for load in loads for loop in ("spin", _shape_of(c, cpus)[0])]


def _hold_knobs(cpus: list[int]) -> list[Any]:
    """Hold the kernel knobs the pair holds with its defaults (two CPUs and root; else nothing changes)."""
    from emulator.run.scenario import RealtimeConfig
    from emulator.runtime import knobs

    if len(cpus) < 2:
        return []
    return knobs.hold_for_pair(spin=True, halt_poll_us=RealtimeConfig().halt_poll_us)[0]


def stage_floor(opts: TimingOptions, cpus: list[int]) -> dict[str, Any]:
    from emulator.timing.floor import run_floor_in_subprocess, start_duty_subprocess

    rows = []
    with _bar(len(_floor_cases(cpus)), "floor", opts.progress) as bar:
        for cpu, loop, load in _floor_cases(cpus):
            before, after = _duty_beside(cpu, cpus, opts.period_us)
            duties = [start_duty_subprocess(o, opts.seconds + 10, opts.period_us, before, after)
                      for o in cpus if o != cpu] if load == "duty" else []  # fmt: skip
            try:
                time.sleep(0.2 if duties else 0.0)
                # the bare spin at SCHED_OTHER: at SCHED_FIFO it would measure RT throttling where it is on
                # (the machine check names it), not the machine
                shape = {"shape": "spin"} if loop == "spin" else _shape_of(cpu, cpus)[1]
                res = run_floor_in_subprocess(opts.seconds, cpu, opts.period_us, **shape)
            finally:
                for d in duties:
                    d.terminate()
                    d.wait()
            rows.append({**res, "loop_shape": res.get("shape"), "cpu": cpu, "shape": loop, "load": load,
                         "beside_us": [before, after] if duties else None})  # fmt: skip
            bar.update()
    judged = [r for r in rows if r["shape"] == "spin" and r["load"] == ("duty" if len(cpus) > 1 else "idle")]
    worst = max(judged, key=lambda r: r["miss_rate_pct"])
    ok = worst["miss_rate_pct"] <= FLOOR_LIMIT_PCT
    line = (f"{'fit' if ok else 'not fit'}: the bare spin loop misses at most {worst['miss_rate_pct']:.3g} % of its "
            f"{opts.period_us:g} µs periods (CPU {worst['cpu']}, {worst['load']}; limit {FLOOR_LIMIT_PCT:g} %)")  # fmt: skip
    return {"ok": ok, "verdict": line, "limit_pct": FLOOR_LIMIT_PCT, "duty_us": list(DUTY), "runs": rows}


def _bus_choice(opts: TimingOptions) -> tuple[str, str]:
    if opts.interface is not None:
        return opts.interface, str(opts.channel)
    from canbus.bus import vcan_up

    return ("socketcan", "vcan0") if vcan_up("vcan0") else ("unixcan", f"pmsm-timing-{os.getpid()}")


def stage_bus(opts: TimingOptions, cpus: list[int]) -> dict[str, Any]:
    from emulator.timing.bus_timing import ping_pong

    interface, channel = _bus_choice(opts)
    pinger, ponger = (cpus[-1], cpus[0]) if len(cpus) > 1 else (None, None)
    rows = []
    with _bar(2, "bus", opts.progress) as bar:
        for mode in ("paced", "flood"):
            rows.append(ping_pong(interface, channel, opts.seconds, opts.period_us, mode, cpu=pinger, peer_cpu=ponger))
            bar.update()
    if interface == "unixcan":
        from canbus.unixcan import channel_folder

        try:
            os.rmdir(channel_folder(channel))
        except OSError:
            pass
    paced = rows[0]
    sent = max(1, paced["sent"])
    lost, late = 100.0 * paced["lost"] / sent, 100.0 * paced["late"] / sent
    ok = lost <= BUS_LOST_LIMIT_PCT and late <= BUS_LATE_LIMIT_PCT
    line = (f"{'fit' if ok else 'not fit'}: {interface}/{channel} at {1e6 / opts.period_us:g} Hz: round trip p50 "
            f"{paced['rtt_us']['p50'] or 0:.1f} µs, p99 {paced['rtt_us']['p99'] or 0:.1f} µs; lost {lost:.3g} % "
            f"(limit {BUS_LOST_LIMIT_PCT:g} %), later than a period {late:.3g} % (limit {BUS_LATE_LIMIT_PCT:g} %); "
            f"full rate {rows[1]['frames_per_s']:.0f} frames/s")  # fmt: skip
    return {"ok": ok, "verdict": line, "interface": interface, "channel": channel, "runs": rows,
            "limits_pct": {"lost": BUS_LOST_LIMIT_PCT, "late": BUS_LATE_LIMIT_PCT}}  # fmt: skip


def pair_overrides(opts: TimingOptions) -> dict[str, Any]:
    """The pair's scenario overrides: the measurement's length, period and bus."""
    ov: dict[str, Any] = {"duration": opts.seconds, "control_period": opts.period_us / 1e6}
    if opts.interface is not None:
        ov.update({"bus.interface": opts.interface, "bus.channel": opts.channel})
    return ov


def stage_pair(opts: TimingOptions, floor: dict[str, Any]) -> dict[str, Any]:
    import json

    from emulator.run.orchestrator import RunOptions, run
    from emulator.run.scenario import ScenarioError, load_scenario

    ov = pair_overrides(opts)
    try:
        sc = load_scenario(opts.pair, ov)
    except ScenarioError as exc:
        raise TimingCheckError(f"--pair {opts.pair}: {exc}") from None
    with _bar(1, "pair", opts.progress) as bar:
        res = run(sc, RunOptions(out=opts.out / "pair", progress=False, quiet=True, fail_on_faults="never"))
        bar.update()
    t = json.loads((res.run_dir / "timing.json").read_text())
    ticks = t.get("ticks") or 1
    plant_cpu = (t.get("plant", {}).get("sched") or {}).get("cpu_affinity", [None])[0]
    ctrl_cpu = (t.get("controller", {}).get("sched") or {}).get("cpu_affinity", [None])[0]
    overrun = (t.get("plant", {}).get("overruns_total") or 0) / ticks
    late = t.get("late_command_rate") or 0.0
    from emulator.timing.report import floor_of

    f_plant, f_ctrl = floor_of(floor, plant_cpu), floor_of(floor, ctrl_cpu)
    s_plant, s_ctrl = floor_of(floor, plant_cpu, "plant"), floor_of(floor, ctrl_cpu, "controller")

    def ratio(x: float, f: float | None) -> float | None:
        if f is None:
            return None
        return x / f if f > 0 else (0.0 if x == 0 else float("inf"))

    r_over, r_late = ratio(overrun, f_plant), ratio(late, f_ctrl)
    ok = all(r is None or r <= PAIR_RATIO_LIMIT for r in (r_over, r_late))
    shape = t.get("plant_shape") or {}

    def shown(r: float | None) -> str:
        return "–" if r is None else f"{r:.2f}×"

    line = (f"{'within' if ok else 'beyond'} {PAIR_RATIO_LIMIT:g}× the floors: overruns {100 * overrun:.3g} % "
            f"({shown(r_over)} the spin floor of CPU {plant_cpu}), late commands {100 * late:.3g} % "
            f"({shown(r_late)} the spin floor of CPU {ctrl_cpu}); run {res.run_dir.name}: {res.message}")  # fmt: skip
    return {"ok": ok, "verdict": line, "run_dir": str(res.run_dir), "status": res.message, "ticks": ticks,
            "plant_cpu": plant_cpu, "controller_cpu": ctrl_cpu, "overrun_rate": overrun, "late_command_rate": late,
            "overrun_floor_ratio": r_over, "late_floor_ratio": r_late, "limit_ratio": PAIR_RATIO_LIMIT,
            "plant_shape": shape.get("shape"), "overrun_own_shape_ratio": ratio(overrun, s_plant),
            "late_own_shape_ratio": ratio(late, s_ctrl), "kernel_knobs": t.get("kernel_knobs")}  # fmt: skip


def run_timing(opts: TimingOptions) -> tuple[int, dict[str, Any]]:
    """Every stage; writes the report folder; returns (exit status, timing.json's data)."""
    from emulator.run.leftovers import clean_leftovers
    from emulator.timing.report import write_outputs

    check_options(opts)
    for line in clean_leftovers():  # a killed run's or timing's knobs and isolation, before this one measures
        print(f"note: {line}")
    cpus = list(opts.cpus) or sorted(os.sched_getaffinity(0))
    started = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    stages: dict[str, Any] = {}
    plan = [("machine", lambda: stage_machine(opts)), ("floor", lambda: stage_floor(opts, cpus)),
            ("bus", lambda: stage_bus(opts, cpus))]  # fmt: skip
    if opts.pair:
        plan.append(("pair", lambda: stage_pair(opts, stages["floor"])))
    data = {"schema": SCHEMA, "command": opts.command, "started": started, "seconds": opts.seconds,
            "period_us": opts.period_us, "cpus": cpus, "stages": stages}  # fmt: skip
    from emulator.runtime import knobs
    from emulator.runtime.cpu_claim import CpuBusyError, claim_cpus, release_cpus

    try:  # the floor and the bus stages spin on these CPUs: no real-time run may share them meanwhile
        claims = claim_cpus(cpus)
    except CpuBusyError as exc:
        raise TimingCheckError(str(exc)) from None
    holds: list[knobs.Hold] = []
    try:
        for name, stage in plan:
            if name == "pair":
                release_cpus(claims)  # the pair's run claims them itself
            if name == "floor":
                holds = _hold_knobs(cpus)
                data["kernel_knobs"] = {h.knob.name: h.report() for h in holds}
            stages[name] = stage()
            print(f"{name}: {stages[name]['verdict']}")
    except BaseException as exc:  # a stage that fails or is interrupted: what was measured is still written
        data["ok"] = False
        data["unfinished"] = f"{name}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        if stages:
            write_outputs(opts.out, data)
        raise
    finally:
        release_cpus(claims)
        for h in holds:
            knobs.release(h)
        if holds:
            data["kernel_knobs"] = {h.knob.name: h.report() for h in holds}
    data["ok"] = all(s["ok"] for s in stages.values())
    write_outputs(opts.out, data)
    return (0 if data["ok"] else 1), data
