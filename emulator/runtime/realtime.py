"""Real-time process set-up and absolute-deadline pacing on CLOCK_MONOTONIC.

* :func:`configure_process` — CPU affinity, SCHED_FIFO when permitted (says when not), mlockall, GC
  disabled and frozen, timer slack 1 ns; returns what it got (:func:`current_sched_info`), for timing.json.
* :class:`Pacer` — waits for absolute deadlines T0 + n·Ts: sleeps most of the wait, spins the
  last ``spin_ns`` (optionally doing early work there); missed periods are skipped, not queued
  (as cyclictest does), and counted.
"""

from __future__ import annotations

import ctypes
import gc
import os
import time
from collections.abc import Callable
from typing import Any

monotonic_ns = time.monotonic_ns
PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4  # mlockall flags (sys/mman.h; ONFAULT: Linux ≥ 4.4)
SLEEP_MIN_NS = 0  # sleep whenever the wait is longer than the spin stretch
YIELD_GUARD_NS = 8_000  # stop yielding this close to the deadline
EARLY_GUARD_NS = 15_000  # stop calling the early work this close to the deadline (it may take ~15 µs)
sched_yield = os.sched_yield


def pick_rt_cpu(requested: int = -1) -> int | None:
    """The CPU the real-time pair shares: ``requested``, or the last allowed CPU; None if unknown."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    if requested >= 0:
        return requested if requested in allowed else None
    return allowed[-1] if allowed else None


NODE_FIFO_PRIORITY = 80  # SCHED_FIFO priority of both nodes (the kernel's softirq threads of their CPUs run one above)


def pick_ctrl_cpu(rt_cpu: int | None) -> int | None:
    """The controller's CPU: another one than the plant's (the plant then has a CPU to itself and
    never has to yield to its peer); the plant's own CPU on a single-CPU machine."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    others = [c for c in allowed if c != rt_cpu]
    return others[-1] if others else rt_cpu


def configure_process(
    *, cpu: int | None, fifo_priority: int | None, freeze_gc: bool = True, lock_memory: bool = True
) -> dict[str, Any]:
    """Apply affinity, scheduling policy, memory locking and GC settings to this process; report
    the result. ``lock_memory``: mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) — this VM runs a
    DAMON pageout scheme (kdamond), so an unlocked page of a real-time process may be reclaimed mid-run."""
    info: dict[str, Any] = {"pid": os.getpid()}
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError as exc:
            info["affinity_error"] = exc.strerror
    try:
        info["cpu_affinity"] = sorted(os.sched_getaffinity(0))
    except OSError:
        info["cpu_affinity"] = None
    info["sched_policy"] = "SCHED_OTHER"
    if fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            info["sched_policy"] = "SCHED_FIFO"
            info["sched_priority"] = fifo_priority
        except (OSError, AttributeError) as exc:
            info["sched_fifo_refused"] = getattr(exc, "strerror", str(exc))
    try:
        with open("/proc/sys/kernel/sched_rt_runtime_us") as f:
            info["sched_rt_runtime_us"] = int(f.read())
    except OSError:
        pass
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        libc = None
    try:  # 1 ns timer slack: sleeps end when asked, not up to 50 µs later (SCHED_OTHER default)
        libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)
        info["timer_slack_ns"] = 1
    except AttributeError:  # no libc, or no prctl in it
        pass
    if lock_memory:  # as cyclictest -m, but ONFAULT: the pages in use (warmed up) stay, none is read in
        try:  # (locking every mapped page of numba/LLVM reads ~300 MB of libraries at start-up)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
                info["mlockall"] = True
            else:
                info["mlockall_refused"] = os.strerror(ctypes.get_errno())
        except AttributeError:
            info["mlockall_refused"] = "no mlockall in this C library"
    if freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
    info["gc"] = "disabled+frozen" if freeze_gc else ("enabled" if gc.isenabled() else "disabled")
    info.pop("sched_policy", None)
    info.pop("sched_priority", None)
    info.update(current_sched_info())
    return info


class Pacer:
    """Absolute-deadline pacing: tick n is due at ``t0_ns + (n + skipped)·period_ns``."""

    def __init__(self, t0_ns: int, period_ns: int, spin_ns: int) -> None:
        self.t0_ns = t0_ns
        self.period_ns = period_ns
        self.spin_ns = spin_ns
        self.skipped = 0  # whole periods skipped so far (the schedule moved past them)

    def deadline(self, k: int) -> int:
        """Start time of executed tick k on the current schedule [ns, CLOCK_MONOTONIC]."""
        return self.t0_ns + (k + self.skipped) * self.period_ns

    def wait(self, deadline_ns: int, early: Callable[[int], bool] | None = None, k: int = 0) -> int:
        """Sleep, then spin-yield, until ``deadline_ns``; returns the time it returned [ns].

        Sleeps only when more than ``SLEEP_MIN_NS`` is left (a wake-up from sleep costs tens of µs
        on this VM and lets a same-CPU peer starve); otherwise spins, yielding the CPU to a
        same-priority peer (the controller) while more than ``YIELD_GUARD_NS`` is left.

        ``early``, when given, is work that may be done before tick ``k`` starts: ``early(k)`` is
        called in the spin, instead of yielding, until it returns True or less than
        ``EARLY_GUARD_NS`` is left (the plant polls there for the command it will need at the deadline).
        """
        now = monotonic_ns()
        remaining = deadline_ns - now - self.spin_ns
        if remaining > SLEEP_MIN_NS:
            time.sleep(remaining * 1e-9)
            now = monotonic_ns()
        if early is not None:
            stop_early = deadline_ns - EARLY_GUARD_NS
            while now < stop_early and not early(k):
                now = monotonic_ns()
        while now < deadline_ns:
            if deadline_ns - now > YIELD_GUARD_NS:
                sched_yield()
            now = monotonic_ns()
        return now

    def start_tick(self, k: int, early: Callable[[int], bool] | None = None) -> tuple[int, int, int]:
        """Wait for tick k (see :meth:`wait` for ``early``); returns (start ns, lateness ns,
        periods skipped now).

        Lateness is measured against the deadline the tick was scheduled for. A tick that starts
        one or more whole periods late moves the schedule on by those periods (skipped, counted).
        """
        due = self.deadline(k)
        start = self.wait(due, early, k)
        late = start - due
        skip = 0
        if late >= self.period_ns:
            skip = late // self.period_ns
            self.skipped += skip
        return start, late, skip


_POLICIES = {
    getattr(os, n): n
    for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
    if hasattr(os, n)
}


def current_sched_info() -> dict[str, Any]:
    """How the calling process is scheduled: policy, RT priority, nice, CPU affinity, GC state."""
    info: dict[str, Any] = {"pid": os.getpid()}
    try:
        pol = os.sched_getscheduler(0)
        info["policy"] = _POLICIES.get(pol, str(pol))
        info["priority"] = os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        info["policy"], info["priority"] = "unknown", None
    try:
        info["nice"] = os.getpriority(os.PRIO_PROCESS, 0)
    except (AttributeError, OSError):
        info["nice"] = None
    try:
        info["cpu_affinity"] = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        info["cpu_affinity"] = None
    info["gc_enabled"] = gc.isenabled()
    info["gc_frozen_objects"] = gc.get_freeze_count()
    try:
        with open("/proc/sys/kernel/sched_rt_runtime_us") as fh:
            info["sched_rt_runtime_us"] = int(fh.read().strip())
    except (OSError, ValueError):
        info["sched_rt_runtime_us"] = None
    return info
