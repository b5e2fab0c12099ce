"""The bare-loop floor: bookkeeping, a real stall (SIGSTOP of a real subprocess), pinning."""

from __future__ import annotations

import gc
import json
import os
import signal
import time

import pytest

from emulator.timing.floor import (
    FloorError,
    busy_loop_floor,
    collect_floor,
    format_floor,
    run_floor_in_subprocess,
    start_floor_subprocess,
)


def test_in_process_bookkeeping_and_restored_state():
    cpus = sorted(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    assert gc.isenabled()
    r = busy_loop_floor(0.2, 100, cpu=cpus[-1])
    assert os.sched_getaffinity(0) == before and gc.isenabled()  # caller's state is back
    assert r["sched"]["cpu_affinity"] == [cpus[-1]] and r["sched"]["gc_enabled"] is False
    assert r["ticks"] + r["missed_periods"] == r["periods"]
    # every deadline T0 + k·100 µs <= T0 + 0.2 s is either a tick or a missed period
    assert 2000 <= r["periods"] <= 2000 + r["longest_loss_periods"]
    assert r["miss_rate"] == pytest.approx(r["missed_periods"] / r["periods"])
    assert r["lateness_us"]["min"] >= 0 and r["lateness_us"]["n"] == r["ticks"]
    assert r["longest_stall_us"] >= r["lateness_us"]["max"]  # the late tick lies inside a gap
    assert sum(lost for _, lost, _ in r["first_losses"]) <= r["missed_periods"]
    assert sum(lost for _, lost, _ in r["largest_losses"]) <= r["missed_periods"]
    sizes = [lost for _, lost, _ in r["largest_losses"]]
    assert sizes == sorted(sizes, reverse=True) and (not sizes or sizes[0] == r["longest_loss_periods"])
    json.dumps(r, allow_nan=False)
    assert format_floor(r).startswith("floor (0.2 s, CPU ")


def test_a_real_100ms_stall_is_seen_as_lost_periods():
    """SIGSTOP the floor subprocess for 100 ms: ≥ ~1000 periods lost in one event, stall ≥ 100 ms.

    However many ordinary losses the machine adds (they fill ``first_losses`` first on a noisy
    one), the stall is the largest loss."""
    proc = start_floor_subprocess(1.2)  # returns once the child is about to spin
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(0.1)
    os.kill(proc.pid, signal.SIGCONT)
    r = collect_floor(proc, timeout_s=30)
    assert r["pid"] == proc.pid != os.getpid()
    assert r["longest_stall_us"] >= 95_000
    assert r["longest_loss_periods"] >= 950 and r["missed_periods"] >= 950
    assert r["lateness_us"]["max"] >= 95_000 and r["ticks_late_over_us"]["10000"] >= 1
    assert r["largest_losses"][0][1] >= 950
    assert 12000 <= r["periods"] <= 12000 + r["longest_loss_periods"]
    assert r["miss_rate"] > 0.07  # ≥ 950 of 12000


def test_pinned_subprocess_reports_its_own_affinity():
    cpu = sorted(os.sched_getaffinity(0))[0]
    r = run_floor_in_subprocess(0.1, cpu=cpu)
    assert r["cpu"] == cpu and r["sched"]["cpu_affinity"] == [cpu]
    assert r["pid"] != os.getpid() and r["ticks"] > 0


@pytest.mark.parametrize(
    "args, msg",
    [
        ((0.1, 100, 4096), "cpu 4096 is not available"),
        ((0.0, 100, None), "duration_s must be > 0"),
        ((0.1, 0.5, None), "period_us must be >= 1"),
    ],
)
def test_bad_arguments(args, msg):
    with pytest.raises(FloorError, match=msg) as ei:
        busy_loop_floor(*args)
    assert "\n" not in str(ei.value)
