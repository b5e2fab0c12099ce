"""Shared by the timing benchmarks: run the pair (or the plant alone) between two floor
measurements on the same CPU, and pull the figures out of the run folder."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from emulator.run.orchestrator import RunOptions, run
from emulator.run.scenario import load_scenario
from emulator.runtime.realtime import pick_rt_cpu
from emulator.timing.floor import run_floor_in_subprocess


def floor(seconds: float, cpu: int | None) -> dict[str, Any]:
    """The machine's floor: miss rate of a bare 100 µs busy loop on the real-time CPU."""
    return run_floor_in_subprocess(seconds, cpu=cpu)


def loaded_floor(seconds: float, cpu: int | None, busy_cpu: int | None,
                 duty: tuple[float, float] | None = None) -> dict[str, Any]:  # fmt: skip
    """The floor of ``cpu`` while another process keeps ``busy_cpu`` busy, as the pair does.

    ``duty=None``: busy all the time (a 100 % hog). ``duty=(before_us, after_us)``: the pair's own
    duty on that CPU — on the same 100 µs grid it wakes ``before_us`` before each period boundary
    and stays busy until ``after_us`` after it, sleeping in between (SCHED_FIFO, 1 ns timer slack,
    like the pair's nodes). On this VM the two vCPUs are not independent: the hypervisor preempts
    one vCPU for ~0.6 or ~1.6 ms on a 100 ms grid only while the other is busy (traced: nothing
    runs in the guest meanwhile), so a bare loop misses ~0.005 % of its periods beside an idle
    CPU, ~0.1 % beside the controller's duty and ~0.25 % beside a hog.
    """
    import subprocess
    import sys
    import time

    from emulator.timing.floor import start_duty_subprocess

    if duty is None:
        code = f"import os,time\nos.sched_setaffinity(0,{{{busy_cpu}}})\nend=time.monotonic()+{seconds + 5}\n" \
               "while time.monotonic()<end: pass"  # fmt: skip
        busy = subprocess.Popen([sys.executable, "-c", code])
    else:
        busy = start_duty_subprocess(busy_cpu, seconds + 5, 100.0, *duty)
    try:
        time.sleep(0.2)
        return run_floor_in_subprocess(seconds, cpu=cpu)
    finally:
        busy.kill()
        busy.wait()


def timed_run(scenario: str, seconds: float, *, viz: str = "save", controller: str = "controller",
              sets: dict[str, Any] | None = None, out: Path = Path("runs/bench")) -> dict[str, Any]:  # fmt: skip
    """One paced run; returns the rates and percentiles the benchmarks print."""
    sc = load_scenario(scenario, {"duration": seconds, **(sets or {})})
    res = run(sc, RunOptions(viz=viz, out=out, progress=False, controller=controller))
    # the run folder (~16 MB/s of recording, copied in from the tmpfs spool at the end) would be
    # written back 30 s later, during the next block or floor: flush it now, so that every block
    # and every floor starts from a clean page cache, as a single run does
    os.sync()
    d = res.run_dir
    timing = json.loads((d / "timing.json").read_text())
    sig = pq.read_table(d / "signals.parquet", columns=["t_start_us", "ctrl_t_send_us", "late", "overruns",
                                                       "missed_periods"]).to_pydict()  # fmt: skip
    n = len(sig["late"])
    resp = np.asarray(sig["ctrl_t_send_us"], dtype=float) - np.asarray(sig["t_start_us"], dtype=float)
    resp = resp[np.isfinite(resp)]
    pct = {f"p{p}": float(np.percentile(resp, p)) for p in (50, 99, 99.9)} if len(resp) else {}
    if len(resp):
        pct["max"] = float(resp.max())
    return {
        "run_dir": str(d),
        "status": res.status,
        "ticks": n,
        "late_rate": sum(1 for v in sig["late"] if v > 0) / n if n else None,
        "overrun_rate": (sig["overruns"][-1] / n) if n else None,
        "skipped_rate": (sig["missed_periods"][-1] / (n + sig["missed_periods"][-1])) if n else None,
        "response_us": pct,
        "bus": res.summary.get("bus", {}).get("choice", {}),
        "plant_sched": timing.get("plant", {}).get("sched", {}),
        "plant_exec_p50_us": timing.get("plant", {}).get("steady", {}).get("exec_us", {}).get("p50"),
    }


def rt_cpu() -> int | None:
    return pick_rt_cpu(-1)


def ratio(x: float | None, floor_rate: float) -> str:
    if x is None:
        return "-"
    if floor_rate <= 0:
        return "inf" if x > 0 else "1.0"
    return f"{x / floor_rate:.2f}x"
