"""After a run: rings + bus trace + node reports → signals.parquet, metrics.json, timing.json,
bus.blf, faults.json and summary.md (docs/design.md, "The run folder"). Runs in the host, also
after a crash or Ctrl-C: each file is written from what was recorded, whatever is missing.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from emulator.run.adapt import faults_active, load_steps
from emulator.run.runfolder import artifact, controller_timing, merge_signals, write_json, write_signals
from emulator.run.scenario import Scenario


def _clean(o: Any) -> Any:
    """JSON-safe: non-finite floats → None, numpy scalars → Python."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def collect_run(
    run_dir: Path,
    sc: Scenario,
    plant_ring: Any,
    ctrl_ring: Any,
    flog: Any,
    *,
    reports: dict[str, Any],
    bus_choice: dict[str, Any],
    lockstep: bool,
    status: tuple[int, str],
    wall_s: float,
    bus_logs: tuple[str, ...] = ("blf",),
    t0_wall: float = 0.0,
    fail_on_faults: str = "auto",
) -> dict[str, Any]:
    """Write every file of the run folder from what was recorded; returns the summary data
    (``verdict``: the run's :class:`~emulator.run.verdict.Verdict`)."""
    from emulator.analysis.report import format_console_summary, format_summary_md
    from emulator.run.verdict import judge

    _, p_rows, _ = plant_ring.read_since(0)
    _, c_rows, _ = ctrl_ring.read_since(0)
    sig = merge_signals(list(plant_ring.columns), np.asarray(p_rows), list(ctrl_ring.columns), np.asarray(c_rows))
    n = len(p_rows)
    verdict = judge(status, sig, reports, n_expected=sc.n_ticks, faults_injected=faults_active(sc), lockstep=lockstep,
                    policy=fail_on_faults)  # fmt: skip
    problems: list[str] = []  # files that could not be written (a full disk): the run says so
    with artifact(run_dir / "signals.parquet", problems):
        write_signals(run_dir / "signals.parquet", sig)
    metrics = _metrics(sig, sc, n)
    with artifact(run_dir / "metrics.json", problems):
        write_json(run_dir / "metrics.json", _clean(metrics))
    timing = _timing(sig, sc, n, lockstep, reports)
    timing["verdict"] = verdict.as_dict()
    with artifact(run_dir / "timing.json", problems):
        write_json(run_dir / "timing.json", _clean(timing))
    frames = flog.read()
    if not faults_active(sc) and n:
        frames = _with_feedback_frames(frames, sig, sc.control_period, lockstep)
    bus = _bus_traffic(run_dir, sc, frames, n, bus_choice, bus_logs, t0_wall, problems)
    faults = {
        "plant": reports.get("plant", {}).get("counters", {}),
        "controller": reports.get("ctrl", {}).get("counters", {}),
        "exit_codes": reports.get("exit_codes", {}),
        "host": reports.get("host", {}),
        "status": verdict.as_dict(),
    }
    with artifact(run_dir / "faults.json", problems):
        write_json(run_dir / "faults.json", _clean({**faults, "bus": bus}))
    extra = {"bus": bus, "wall_s": wall_s, "lockstep": lockstep, "ticks": n, "status": verdict.message}
    if problems:
        extra["status"] = f"failed: not written: {'; '.join(problems)}; {verdict.message}"
    args = (sc.name, sc.controller.name, _clean(metrics), _clean(_timing_only(timing)), _clean(faults), _clean(extra))
    with artifact(run_dir / "summary.md", problems):
        (run_dir / "summary.md").write_text(format_summary_md(*args), encoding="utf-8")
    notes = _console_notes(sc, reports, bus)
    console = format_console_summary(*args) + notes
    verbose = format_console_summary(*args, verbose=True) + notes
    return {"console": console, "console_verbose": verbose, "metrics": metrics, "timing": timing, "faults": faults, "bus": bus,
            "not_written": problems, "verdict": verdict}  # fmt: skip


def _metrics(sig: dict[str, np.ndarray], sc: Scenario, n: int) -> dict[str, Any]:
    """metrics.json: the benchmark indices of the run and their physical bounds."""
    from emulator.analysis.metrics import record_metrics

    if n < 3:
        return {"error": f"only {n} ticks recorded"}
    try:
        return record_metrics(sig, load_steps=load_steps(sc), motor=sc.motor.model_dump(), i_max=sc.drive.i_max,
                              drive=sc.drive.model_dump())  # fmt: skip
    except ValueError as exc:
        return {"error": str(exc)}


def _timing(sig: dict[str, np.ndarray], sc: Scenario, n: int, lockstep: bool, reports: dict[str, Any]) -> dict[str, Any]:
    """timing.json: each node's deadline statistics, late commands, watchdog trips, events."""
    from emulator.analysis.timing_stats import timing_stats

    Ts = sc.control_period
    timing: dict[str, Any] = {"lockstep": lockstep, "period_us": Ts * 1e6, "ticks": n}
    pr = reports.get("plant", {})
    cr = reports.get("ctrl", {})
    if n and not lockstep:
        timing["plant"] = timing_stats(
            sig["lateness_us"], sig["exec_us"], period_us=Ts * 1e6, missed_periods=sig["missed_periods"],
            missed_cumulative=True, late_commands=sig["late"] > 0, startup_ticks=sc.realtime.startup_ticks,
            sched=pr.get("sched", {}),
        )  # fmt: skip
        timing["plant"]["overruns_total"] = int(sig["overruns"][-1])
        if pr.get("rehearsal"):
            timing["plant"]["rehearsal"] = pr["rehearsal"]  # scratch ticks stepped before T0
        ct = controller_timing(sig, Ts)
        if len(ct["lateness_us"]):
            ks = np.nonzero(sig["ctrl_processed"] & np.isfinite(sig["ctrl_t_recv_us"]))[0]
            timing["controller"] = timing_stats(
                ct["lateness_us"], ct["exec_us"], period_us=Ts * 1e6, late_commands=ct["deadline_miss"],
                startup_ticks=int(np.searchsorted(ks, sc.realtime.startup_ticks)), sched=cr.get("sched", {}),
                ticks=ks,
            )  # fmt: skip
            timing["controller"]["deadline_misses"] = int(ct["deadline_miss"].sum())
            if cr.get("rehearsal"):
                timing["controller"]["rehearsal"] = cr["rehearsal"]  # scratch samples answered before T0
            timing["controller"]["definition"] = (
                "lateness = reception of y_k minus the plant's start of tick k; "
                "deadline miss = u_k sent after the plant's start of tick k+1"
            )
    late = int((sig["late"] > 0).sum()) if n else 0
    timing["late_commands"] = late
    timing["late_command_rate"] = late / n if n else None
    timing["plant_events"] = pr.get("counters", {}).get("events", [])
    timing["watchdog"] = {
        "watchdog_ticks": sc.drive.watchdog_ticks,
        "trips": [e for e in timing["plant_events"] if "watchdog" in e["text"]],
        "final_drive_state": pr.get("counters", {}).get("final_state"),
    }
    timing["controller_events"] = cr.get("counters", {}).get("events", [])
    timing["frame_log_overflow"] = pr.get("frame_log_overflow", 0)
    for who, rep in (("plant", pr), ("controller", cr)):
        if rep.get("startup") and who in timing:
            timing[who]["startup_frames"] = rep["startup"]  # ready heartbeats, frames before T0
    for key in ("isolation", "kernel_knobs", "plant_shape"):
        if key in reports:
            timing[key] = reports[key]
    return timing


def _bus_traffic(run_dir: Path, sc: Scenario, frames: np.ndarray, n: int, bus_choice: dict[str, Any],
                 bus_logs: tuple[str, ...], t0_wall: float, problems: list[str]) -> dict[str, Any]:  # fmt: skip
    """bus.blf (and .asc, .log) from the plant's bus trace; the bus load at the scenario's bitrate."""
    bus: dict[str, Any] = {"choice": bus_choice, "frames_logged": len(frames)}
    try:
        from canbus.busload import bus_load
        from canbus.traffic_log import write_traffic

        traffic = _to_traffic(frames)
        for fmt in bus_logs:
            channel = str(bus_choice.get("channel")) if fmt == "log" else 0
            with artifact(run_dir / f"bus.{fmt}", problems):
                write_traffic(run_dir / f"bus.{fmt}", traffic, t0_wall=t0_wall, channel=channel)
        ids, counts = np.unique(frames["id"], return_counts=True) if len(frames) else ([], [])
        dlc = {int(i): int(frames["dlc"][frames["id"] == i].max()) for i in ids}
        bus["load"] = bus_load(
            {int(i): int(c) for i, c in zip(ids, counts, strict=True)}, dlc, max(n * sc.control_period, sc.control_period),
            bitrate=sc.bus.bitrate, fd=sc.bus.fd,
        )  # fmt: skip
    except Exception as exc:  # the other files of the run are still written
        bus["error"] = f"{type(exc).__name__}: {exc}"
    return bus


def _console_notes(sc: Scenario, reports: dict[str, Any], bus: dict[str, Any]) -> str:
    """Lines under the console summary: what the machine refused, and a bus that would not fit."""
    out = ""
    for who, rep in (("plant", reports.get("plant", {})), ("controller", reports.get("ctrl", {}))):
        refused = rep.get("sched", {}).get("sched_fifo_refused")
        if refused:
            out += f"\nnote: SCHED_FIFO was refused to the {who} ({refused}): it ran SCHED_OTHER"
        if rep.get("sched", {}).get("affinity_error"):
            out += f"\nnote: the {who} could not be pinned ({rep['sched']['affinity_error']})"
    iso = reports.get("isolation") or {}
    if iso.get("not_permitted"):
        out += (f"\nnote: kernel threads and IRQs could not be moved off the plant's CPU {iso['cpu']} "
                "(not permitted: run as root for that; see realtime.isolate)")  # fmt: skip
    load = bus.get("load") or {}
    if load.get("overloaded"):
        kind = "CAN FD" if sc.bus.fd else "classical CAN"
        out += (f"\nwarning: the bus traffic is {100 * load['load']:.0f} % of a {sc.bus.bitrate / 1e6:g} Mbit/s "
                f"{kind} bus (worst-case stuffing): it fits vcan, not that bus")  # fmt: skip
    return out


def _with_feedback_frames(logged: np.ndarray, sig: dict[str, np.ndarray], Ts: float, lockstep: bool) -> np.ndarray:
    """Add the plant's CurrentFeedback + SpeedFeedback of every tick, rebuilt bit-exactly from the
    raw integers in the telemetry (the real-time loop does not spend ~2 µs per frame logging them),
    at the tick's start time, before the frames the plant received in that tick."""
    from canbus import frames as fr

    n = len(sig["k"])
    t = (sig["t"] if lockstep else sig["t_start_us"] * 1e-6).astype(np.float64)
    out = np.zeros(2 * n, dtype=logged.dtype)
    seq = (sig["k"].astype(np.int64) & 0xFFFF).astype("<u2")
    st = sig["fb_status"].astype(np.int64)
    ids = (fr.CURRENT_FEEDBACK.frame_id, fr.SPEED_FEEDBACK.frame_id)
    # the DBC layouts (<HhhBB and <HiH), as numpy records: same bytes as the struct codecs
    assert fr.CURRENT_FEEDBACK.struct.format in ("<HhhBB", b"<HhhBB")
    assert fr.SPEED_FEEDBACK.struct.format in ("<HiH", b"<HiH")
    cur = np.zeros(n, dtype=[("s", "<u2"), ("d", "<i2"), ("q", "<i2"), ("st", "u1"), ("fl", "u1")])
    cur["s"], cur["d"], cur["q"] = seq, sig["id_raw"], sig["iq_raw"]
    cur["st"], cur["fl"] = st >> 8, st & 0xFF
    spd = np.zeros(n, dtype=[("s", "<u2"), ("w", "<i4"), ("a", "<u2")])
    spd["s"], spd["w"], spd["a"] = seq, sig["speed_raw"], sig["angle_raw"]
    data = np.empty((2 * n, 8), dtype=np.uint8)
    data[0::2] = cur.view(np.uint8).reshape(n, 8)
    data[1::2] = spd.view(np.uint8).reshape(n, 8)
    out["t"] = np.repeat(t, 2)
    out["id"] = np.tile(np.array(ids, dtype=np.uint32), n)
    out["dlc"] = 8
    out["rx"] = 0
    out["data"] = data
    both = np.concatenate([out, logged])
    order = np.argsort(both["t"], kind="stable")  # ties: the tick's own frames first
    return both[order]


def _timing_only(timing: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in timing.items() if k in ("plant", "controller")}


def _to_traffic(frames: np.ndarray) -> np.ndarray:
    from canbus.traffic_log import FRAME_DTYPE

    out = np.zeros(len(frames), dtype=FRAME_DTYPE)
    for name in ("t", "id", "dlc", "rx", "data"):
        if name in out.dtype.names:
            out[name] = frames[name]
    return out
