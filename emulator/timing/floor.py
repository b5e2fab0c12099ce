"""The machine's timing floor: a bare paced busy-wait loop that does no work (docs/design.md, "The floor").

Every timing figure of the project is quoted as a ratio to this floor measured in the same run:
the loop waits, spinning on ``time.monotonic_ns()`` (CLOCK_MONOTONIC), for absolute deadlines
``T0 + k·period``. Tick k's lateness = time the loop saw the deadline pass - the deadline. A
period is *missed* when the loop finds itself already past the NEXT deadline (it lost a whole
period: a preemption / hypervisor stall); the lost deadlines are skipped, not queued, as in
cyclictest, so miss_rate = missed / (ticks + missed) — the same measure as ``skipped_rate`` in
:mod:`emulator.analysis.timing_stats`. ``longest_stall_us`` is the longest interval between two
consecutive clock reads of the loop (the longest time the process did not run).

Run as ``python -m emulator.timing.floor --seconds 10 [--cpu N] [--json]``; benchmarks use
:func:`run_floor_in_subprocess` / :func:`start_floor_subprocess` to measure it beside other processes.
"""

from __future__ import annotations

import argparse
import gc
import heapq
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from emulator.analysis.timing_stats import histogram, summary
from emulator.runtime.lifeline import die_with_parent
from emulator.runtime.realtime import configure_process, current_sched_info

N_LISTED = 20  # first losses listed, and largest losses listed
_STARTED = "floor: started"


class FloorError(RuntimeError):
    """The floor measurement could not run (one line)."""


def _check_args(duration_s: float, period_us: float, cpu: int | None) -> None:
    if not (duration_s > 0):
        raise FloorError(f"floor: duration_s must be > 0, got {duration_s}")
    if not (period_us >= 1):
        raise FloorError(f"floor: period_us must be >= 1, got {period_us}")
    if cpu is not None:
        allowed = sorted(os.sched_getaffinity(0))
        if cpu not in allowed:
            raise FloorError(f"floor: cpu {cpu} is not available to this process (allowed: {allowed})")


def _spin(duration_s: float, period_us: float, sleep_spin_us: float | None = None) -> dict[str, Any]:
    """The loop itself (GC off and affinity already set by the caller). ``sleep_spin_us``: sleep
    until that long before each deadline, then spin (the plant's shape); None: spin throughout."""
    mono = time.monotonic_ns
    sleep = time.sleep
    spin_ns = None if sleep_spin_us is None else round(sleep_spin_us * 1000)
    P = round(period_us * 1000)
    n_max = int(duration_s * 1e9 / P) + 2
    lat = np.empty(n_max, dtype=np.int64)
    losses: list[list[int]] = []
    largest: list[tuple[int, int, int]] = []  # min-heap of (periods lost, k, lateness us)
    i = missed = n_loss_events = longest_loss = 0
    max_gap = 0
    t0 = mono()
    t_end = t0 + int(duration_s * 1e9)
    deadline = t0 + P
    k = 1  # period index of `deadline`
    prev = t0
    while deadline <= t_end:
        if spin_ns is not None:
            d = deadline - spin_ns - mono()
            if d > 0:
                sleep(d * 1e-9)
            prev = mono()  # a stall is a gap while spinning, not the sleep
        while True:  # spin to the deadline, noting the longest gap between two clock reads
            now = mono()
            g = now - prev
            if g > max_gap:
                max_gap = g
            prev = now
            if now >= deadline:
                break
        late = now - deadline
        lat[i] = late
        i += 1
        lost = late // P  # whole periods lost: we are past the next deadline(s)
        if lost:
            missed += lost
            n_loss_events += 1
            if lost > longest_loss:
                longest_loss = lost
            event = (int(lost), k, int(late // 1000))
            if len(losses) < N_LISTED:
                losses.append([k, event[0], event[2]])  # [k, periods lost, lateness us]
            if len(largest) < N_LISTED:
                heapq.heappush(largest, event)
            elif event > largest[0]:
                heapq.heapreplace(largest, event)
        deadline += (lost + 1) * P
        k += lost + 1
    lat_us = lat[:i] / 1000.0
    periods = i + missed
    return {
        "ticks": i,
        "periods": periods,
        "missed_periods": int(missed),
        "miss_rate": missed / periods if periods else None,
        "miss_rate_pct": 100.0 * missed / periods if periods else None,
        "loss_events": n_loss_events,
        "longest_loss_periods": int(longest_loss),
        "longest_stall_us": max_gap / 1000.0,
        "lateness_us": {**summary(lat_us), "histogram": histogram(lat_us, np.arange(i))},
        "ticks_late_over_us": {str(th): int(np.count_nonzero(lat_us >= th)) for th in (10, 100, 1000, 10000)},
        "first_losses": losses,  # [period index k, periods lost, lateness us]
        "largest_losses": [[k_, n_, us] for n_, k_, us in sorted(largest, reverse=True)],  # the same, largest first
        "elapsed_s": (mono() - t0) / 1e9,
    }


SHAPES = ("spin", "sleep")  # the loop shapes: busy-spin throughout; sleep, then spin the last stretch


def busy_loop_floor(
    duration_s: float,
    period_us: float = 100,
    cpu: int | None = None,
    *,
    on_start: Callable[[], None] | None = None,
    shape: str = "spin",
    spin_us: float = 25.0,
    fifo_priority: int | None = None,
) -> dict[str, Any]:
    """Measure the floor in this process for ``duration_s`` [s] at ``period_us`` [µs].

    ``cpu``: pin this process to that CPU for the measurement (its previous affinity is restored).
    ``shape``: ``spin`` (busy-wait throughout) or ``sleep`` (sleep until ``spin_us`` [µs] before each
    deadline, then spin: the plant's own shape). ``fifo_priority``: run the loop SCHED_FIFO at that
    priority (where allowed; the result's ``sched`` says what was granted; meant for a process of
    its own, :func:`start_floor_subprocess`). GC is disabled during the loop and restored.
    ``on_start`` is called just before the loop. Returns a JSON-serialisable dict (module doc).
    """
    _check_args(duration_s, period_us, cpu)
    if shape not in SHAPES:
        raise FloorError(f"floor: shape must be one of {', '.join(SHAPES)}, got {shape!r}")
    old_aff = os.sched_getaffinity(0)
    gc_was = gc.isenabled()
    try:
        if cpu is not None:
            os.sched_setaffinity(0, {cpu})
        if fifo_priority is not None:
            configure_process(cpu=cpu, fifo_priority=fifo_priority, freeze_gc=False, lock_memory=True)
        gc.disable()
        sched = current_sched_info()
        if on_start is not None:
            on_start()
        res = _spin(duration_s, period_us, spin_us if shape == "sleep" else None)
    finally:
        if gc_was:
            gc.enable()
        if cpu is not None:
            os.sched_setaffinity(0, old_aff)
    return {
        "what": "bare busy-wait loop on absolute CLOCK_MONOTONIC deadlines; a period is missed when "
        "the loop is already past the next deadline",
        "duration_s": float(duration_s),
        "period_us": float(period_us),
        "cpu": cpu,
        "shape": shape,
        "spin_us": spin_us if shape == "sleep" else None,
        **res,
        "sched": sched,
    }


def format_floor(res: dict) -> str:
    """One line: '0.52 % of 100 us periods missed (52 of 10000), longest stall 81.2 ms, ...'."""
    lat = res["lateness_us"]
    where = "unpinned" if res.get("cpu") is None else f"CPU {res['cpu']}"
    return (
        f"floor ({res['duration_s']:g} s, {where}): {res['miss_rate_pct']:.3g} % of "
        f"{res['period_us']:g} us periods missed ({res['missed_periods']} of {res['periods']}), "
        f"longest stall {res['longest_stall_us'] / 1000:.3g} ms, lateness p50 {_us(lat['p50'])} / "
        f"p99 {_us(lat['p99'])} / p99.9 {_us(lat['p99.9'])} us"
    )


def _us(x: float | None) -> str:
    """3 significant digits without exponent: 0.078, 8.56, 2780."""
    if x is None:
        return "-"
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def start_floor_subprocess(
    duration_s: float, cpu: int | None = None, period_us: float = 100, *, wait_started: bool = True,
    shape: str = "spin", spin_us: float = 25.0, fifo_priority: int | None = None,
) -> subprocess.Popen:
    """Start the floor loop in its own OS process; see :func:`collect_floor` for the result.

    With ``wait_started`` (default) it returns once the child has imported and is about to spin,
    so the measurement covers what the caller does next.
    """
    _check_args(duration_s, period_us, cpu)
    cmd = [
        sys.executable,
        "-m",
        "emulator.timing.floor",
        "--seconds",
        repr(float(duration_s)),
        "--period-us",
        repr(float(period_us)),
        "--json",
        "--announce",
    ]
    if cpu is not None:
        cmd += ["--cpu", str(cpu)]
    cmd += ["--shape", shape, "--spin-us", repr(float(spin_us))]
    if fifo_priority is not None:
        cmd += ["--fifo", str(fifo_priority)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=die_with_parent())  # a killed caller takes it along  # fmt: skip
    if wait_started:
        line = proc.stderr.readline() if proc.stderr else ""
        if line.strip() != _STARTED:
            _, err = proc.communicate()
            raise FloorError(f"floor: subprocess failed to start: {(line + err).strip()[:200]}")
    return proc


def collect_floor(proc: subprocess.Popen, timeout_s: float | None = None) -> dict[str, Any]:
    """Wait for a :func:`start_floor_subprocess` process and return its result dict."""
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise FloorError(f"floor: subprocess {proc.pid} did not finish within {timeout_s} s") from None
    except BaseException:  # interrupted: the measurement ends with its caller
        proc.kill()
        proc.wait()
        raise
    if proc.returncode != 0:
        last = (err.strip().splitlines() or ["(no message)"])[-1]
        raise FloorError(f"floor: subprocess exited with {proc.returncode}: {last}")
    try:
        res = json.loads(out)
    except json.JSONDecodeError:
        raise FloorError(f"floor: subprocess printed no JSON result: {out[:80]!r}") from None
    res["pid"] = proc.pid
    return res


def run_floor_in_subprocess(
    duration_s: float, cpu: int | None = None, period_us: float = 100, **shape: Any
) -> dict[str, Any]:
    """Measure the floor in a fresh OS process and return its result (blocks ``duration_s`` +
    start-up); ``shape``: :func:`busy_loop_floor`'s shape, spin_us and fifo_priority."""
    proc = start_floor_subprocess(duration_s, cpu, period_us, **shape)
    return collect_floor(proc, timeout_s=duration_s + 60.0)


def duty_loop(cpu: int | None, seconds: float, period_us: float, before_us: float, busy_us: float,
              fifo_priority: int | None = 70) -> None:  # fmt: skip
    """A controller-shaped duty on ``cpu``: on the period grid, wake ``before_us`` before each
    boundary and stay busy until ``busy_us`` after it, sleeping between (SCHED_FIFO where allowed):
    what the pair puts on the CPU beside the plant's."""
    configure_process(cpu=cpu, fifo_priority=fifo_priority, freeze_gc=False, lock_memory=False)
    ns = time.monotonic_ns
    P = round(period_us * 1000)
    before, after = round(before_us * 1000), round(busy_us * 1000)
    t = ns() // P * P
    stop = ns() + int(seconds * 1e9)
    while t < stop:
        t += P
        d = t - before - ns()
        if d > 0:
            time.sleep(d * 1e-9)
        end = t + after
        while ns() < end:
            pass


def start_duty_subprocess(cpu: int | None, seconds: float, period_us: float = 100, before_us: float = 8,
                          busy_us: float = 45) -> subprocess.Popen:  # fmt: skip
    """:func:`duty_loop` in its own process (terminate it when done; it ends by itself after ``seconds``)."""
    cmd = [sys.executable, "-m", "emulator.timing.floor", "--duty", "--seconds", repr(float(seconds)),
           "--period-us", repr(float(period_us)), "--duty-before-us", repr(float(before_us)),
           "--duty-busy-us", repr(float(busy_us))]  # fmt: skip
    if cpu is not None:
        cmd += ["--cpu", str(cpu)]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=die_with_parent())


def main(argv: list[str] | None = None) -> int:
    """CLI: measure the floor and print it (one line, or JSON with --json)."""
    ap = argparse.ArgumentParser(prog="python -m emulator.timing.floor", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="measurement length [s] (default 10)")
    ap.add_argument("--cpu", type=int, default=None, help="pin to this CPU (default: unpinned)")
    ap.add_argument("--period-us", type=float, default=100.0, help="period [us] (default 100)")
    ap.add_argument("--shape", choices=SHAPES, default="spin", help="spin throughout, or sleep then spin")
    ap.add_argument("--spin-us", type=float, default=25.0, help="with --shape sleep: spin this long before each deadline")
    ap.add_argument("--fifo", type=int, default=None, metavar="PRIO", help="run SCHED_FIFO at this priority")
    ap.add_argument("--json", action="store_true", help="print the full result as JSON")
    ap.add_argument(
        "--announce", action="store_true", help=f"print '{_STARTED}' to stderr just before the loop starts"
    )
    ap.add_argument("--duty", action="store_true", help="run the controller-shaped duty instead of measuring")
    ap.add_argument("--duty-before-us", type=float, default=8.0, help=argparse.SUPPRESS)
    ap.add_argument("--duty-busy-us", type=float, default=45.0, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.duty:
        duty_loop(a.cpu, a.seconds, a.period_us, a.duty_before_us, a.duty_busy_us)
        return 0
    try:
        res = busy_loop_floor(
            a.seconds,
            a.period_us,
            a.cpu,
            on_start=(lambda: print(_STARTED, file=sys.stderr, flush=True)) if a.announce else None,
            shape=a.shape, spin_us=a.spin_us, fifo_priority=a.fifo,
        )
    except FloorError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(json.dumps(res) if a.json else format_floor(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
