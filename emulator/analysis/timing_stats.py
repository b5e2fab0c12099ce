"""Deadline statistics of one paced process, cyclictest / HIL style (docs/design.md, "Timing statistics").

All times are microseconds [µs]; keys carry the unit (``lateness_us``, ``exec_us``, ``period_us``).

Definitions (also stored under ``"definitions"`` in the returned dict):

* lateness of tick k = start of its work - its deadline t_k = T0 + k·Ts;
* exec = work time of the tick;
* overrun: the work ended after the next deadline, ``lateness + exec > period``;
* skipped periods: periods in which no tick ran (the loop skipped them, it did not queue them),
  from ``missed_periods`` (per tick: periods skipped just before this tick);
* late command: the plant held a stale command at this tick (``late_commands``);
* longest miss run: the longest run of consecutive missed periods along the time line, where a
  period is missed when it was skipped or its tick overran;
* rates: overrun_rate = overruns / ticks; skipped_rate = skipped / (ticks + skipped). The
  bare-loop floor (:mod:`emulator.timing.floor`) measures lost periods of a loop that does no work, for
  which both coincide; the reports divide overrun_rate by the floor's miss_rate (``× floor``);
* histogram: 1 µs bins [b, b+1) for b = 0..999 stored as ``[[b, count], ...]`` (non-zero bins
  only), plus ``underflow`` (< 0 µs), ``overflow`` (>= 1000 µs) and the first overflow ticks as
  ``[[tick, value_us], ...]``; underflow + Σcount + overflow = number of valid samples;
* the first ``startup_ticks`` ticks are reported apart (``"startup"``) from the rest (``"steady"``).
Non-finite samples (NaN: tick without a measurement) are left out of their statistic and counted.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

HIST_BINS = 1000  # 1 µs bins up to 1000 µs
N_OVERFLOW_LISTED = 20
PERCENTILES = (("p50", 50.0), ("p99", 99.0), ("p99.9", 99.9))


class TimingStatsError(ValueError):
    """Bad input to :func:`timing_stats` (one line)."""


def _f(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def summary(x: np.ndarray) -> dict[str, Any]:
    """n, min, mean, p50, p99, p99.9, max of the finite values of x (numpy linear percentiles)."""
    x = x[np.isfinite(x)]
    out: dict[str, Any] = {"n": int(x.size)}
    if x.size == 0:
        out.update({"min": None, "mean": None, **{k: None for k, _ in PERCENTILES}, "max": None})
        return out
    pc = np.percentile(x, [p for _, p in PERCENTILES])
    out["min"] = _f(x.min())
    out["mean"] = _f(x.mean())
    for (k, _), val in zip(PERCENTILES, pc, strict=True):
        out[k] = _f(val)
    out["max"] = _f(x.max())
    return out


def histogram(x: np.ndarray, ticks: np.ndarray, n_listed: int = N_OVERFLOW_LISTED) -> dict[str, Any]:
    """1 µs-bin histogram on [0, 1000) µs, compact; first overflow ticks with their values."""
    ok = np.isfinite(x)
    xv, kv = x[ok], ticks[ok]
    under = xv < 0
    over = xv >= HIST_BINS
    inside = ~(under | over)
    counts = np.bincount(np.floor(xv[inside]).astype(np.int64), minlength=HIST_BINS)
    nz = np.flatnonzero(counts)
    first_over = np.flatnonzero(over)[:n_listed]
    return {
        "bin_us": 1,
        "range_us": [0, HIST_BINS],
        "bins": [[int(b), int(counts[b])] for b in nz],
        "underflow": int(np.count_nonzero(under)),
        "overflow": int(np.count_nonzero(over)),
        "overflow_ticks": [[int(kv[i]), float(xv[i])] for i in first_over],
    }


def longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of consecutive True values."""
    f = np.asarray(flags, dtype=bool)
    if f.size == 0 or not f.any():
        return 0
    d = np.diff(np.concatenate(([0], f.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return int((ends - starts).max())


def longest_miss_run(overrun: np.ndarray, skipped: np.ndarray) -> int:
    """Longest run of consecutive missed periods on the time line.

    Tick k is preceded by ``skipped[k]`` skipped periods (all missed) and is itself missed when
    ``overrun[k]``; a tick that did not overrun ends the run.
    """
    best = run = 0
    sk = skipped.astype(np.int64)
    # only ticks that touch a miss matter: walk those (fast for the usual sparse case)
    touch = np.flatnonzero(overrun | (sk > 0))
    prev = -2
    for i in touch:
        if i != prev + 1:  # a clean tick in between ended the previous run
            run = 0
        run += int(sk[i])
        if overrun[i]:
            run += 1
            best = max(best, run)
        else:
            best = max(best, run)
            run = 0
        prev = int(i) if overrun[i] else -2
    return best


def _section(
    lat: np.ndarray,
    ex: np.ndarray,
    skipped: np.ndarray,
    late: np.ndarray | None,
    ticks: np.ndarray,
    period_us: float,
) -> dict[str, Any]:
    n = int(lat.size)
    with np.errstate(invalid="ignore"):
        overrun = np.nan_to_num(lat + ex, nan=-np.inf) > period_us
    n_over = int(np.count_nonzero(overrun))
    n_skip = int(skipped.sum())
    periods = n + n_skip
    out: dict[str, Any] = {
        "ticks": n,
        "periods": periods,
        "lateness_us": {**summary(lat), "histogram": histogram(lat, ticks)},
        "exec_us": {**summary(ex), "histogram": histogram(ex, ticks)},
        "overruns": n_over,
        "overrun_rate": n_over / n if n else None,
        "skipped_periods": n_skip,
        "skipped_rate": n_skip / periods if periods else None,
        "longest_miss_run": longest_miss_run(overrun, skipped),
        "invalid_samples": {
            "lateness": int(np.count_nonzero(~np.isfinite(lat))),
            "exec": int(np.count_nonzero(~np.isfinite(ex))),
        },
    }
    if late is not None:
        n_late = int(np.count_nonzero(late))
        out["late_commands"] = n_late
        out["late_command_rate"] = n_late / n if n else None
        out["longest_late_command_run"] = longest_run(late)
    else:
        out["late_commands"] = None
        out["late_command_rate"] = None
        out["longest_late_command_run"] = None
    return out


def json_safe(obj: Any) -> Any:
    """Plain JSON data: NaN and ±inf → None, numpy scalars → Python, sets → sorted lists, keys →
    str, anything else → its str, recursively."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        items = sorted(obj) if isinstance(obj, (set, frozenset)) else obj
        return [json_safe(v) for v in items]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _f(obj)
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def timing_stats(
    lateness_us: np.ndarray,
    exec_us: np.ndarray,
    *,
    period_us: float,
    missed_periods: np.ndarray | None = None,
    late_commands: np.ndarray | None = None,
    startup_ticks: int = 0,
    sched: dict | None = None,
    missed_cumulative: bool = False,
    ticks: np.ndarray | None = None,
) -> dict[str, Any]:
    """Deadline statistics of one process (definitions in the module docstring).

    Args:
        lateness_us: per tick, start of work - deadline [µs].
        exec_us: per tick, work time [µs].
        period_us: the period Ts [µs].
        missed_periods: per tick, periods skipped just before it; with ``missed_cumulative=True``
            the running total instead (the rings' ``missed_periods`` column).
        late_commands: per tick, True when a stale command was held (plant only).
        startup_ticks: the first ticks reported apart as the start-up window.
        sched: how the process was scheduled (see :func:`emulator.runtime.realtime.current_sched_info`), passed through.
        ticks: tick numbers k of the rows (default 0..N-1), used to list overflow ticks.

    Returns:
        JSON-serialisable dict with "startup" and "steady" sections.
    """
    lat = np.asarray(lateness_us, dtype=float).ravel()
    ex = np.asarray(exec_us, dtype=float).ravel()
    n = lat.size
    if ex.size != n:
        raise TimingStatsError(f"timing_stats: exec_us has {ex.size} ticks, lateness_us has {n}")
    if not (period_us > 0):
        raise TimingStatsError(f"timing_stats: period_us must be > 0, got {period_us}")
    if startup_ticks < 0:
        raise TimingStatsError(f"timing_stats: startup_ticks must be >= 0, got {startup_ticks}")
    if missed_periods is None:
        skipped = np.zeros(n, dtype=np.int64)
    else:
        mp = np.asarray(missed_periods).ravel()
        if mp.size != n:
            raise TimingStatsError(f"timing_stats: missed_periods has {mp.size} ticks, expected {n}")
        mp = mp.astype(np.int64)
        skipped = np.diff(mp, prepend=0) if missed_cumulative else mp
        if np.any(skipped < 0):
            what = "decreases" if missed_cumulative else "has negative counts"
            raise TimingStatsError(f"timing_stats: missed_periods {what}")
    late = None
    if late_commands is not None:
        late = np.asarray(late_commands).ravel().astype(bool)
        if late.size != n:
            raise TimingStatsError(f"timing_stats: late_commands has {late.size} ticks, expected {n}")
    k = np.arange(n, dtype=np.int64) if ticks is None else np.asarray(ticks).ravel().astype(np.int64)
    if k.size != n:
        raise TimingStatsError(f"timing_stats: ticks has {k.size} entries, expected {n}")

    s = min(int(startup_ticks), n)
    parts = {}
    for name, sl in (("startup", slice(0, s)), ("steady", slice(s, n))):
        parts[name] = _section(
            lat[sl], ex[sl], skipped[sl], None if late is None else late[sl], k[sl], float(period_us)
        )
    return {
        "schema": "pmsm-hil/timing/1",
        "period_us": float(period_us),
        "ticks": int(n),
        "startup_ticks": s,
        "definitions": {
            "lateness": "start of the tick's work - its deadline T0 + k*Ts [us]",
            "exec": "work time of the tick [us]",
            "overrun": "lateness + exec > period (work ended after the next deadline)",
            "skipped": "periods in which no tick ran (skipped, not queued)",
            "longest_miss_run": "longest run of consecutive periods that were skipped or overran",
            "overrun_rate": "overruns / ticks (compared with the floor's miss_rate)",
            "skipped_rate": "skipped / (ticks + skipped)",
            "histogram": "1 us bins [b, b+1), b = 0..999, [[bin, count]] non-zero only",
        },
        "sched": json_safe(sched if sched is not None else {}),
        **parts,
    }


# ---------------------------------------------------------------------------------------------


def _fmt(x: float | None, w: int = 8) -> str:
    if x is None:
        return f"{'-':>{w}}"
    if abs(x) >= 1e5:
        return f"{x:>{w}.3g}"
    return f"{x:>{w}.1f}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.3g} %"


def _sched_line(sc: dict) -> str:
    if not sc:
        return "sched: not recorded"
    bits = [f"{sc.get('policy', '?')}"]
    if sc.get("priority"):
        bits[-1] += f" prio {sc['priority']}"
    if sc.get("cpu_affinity") is not None:
        bits.append("CPU " + ",".join(str(c) for c in sc["cpu_affinity"]))
    if "gc_enabled" in sc:
        gcs = "on" if sc["gc_enabled"] else "off"
        if sc.get("gc_frozen_objects"):
            gcs += f", {sc['gc_frozen_objects']} frozen"
        bits.append(f"GC {gcs}")
    return "sched: " + " | ".join(bits)


def format_timing(stats: dict, name: str) -> str:
    """Compact text table (about 10 lines) of one process's :func:`timing_stats` result."""
    st, su = stats["steady"], stats["startup"]
    lines = [
        f"{name}: {stats['ticks']} ticks of {stats['period_us']:g} us "
        f"(first {stats['startup_ticks']} = start-up, reported apart); {_sched_line(stats.get('sched', {}))}",
        f"  {'steady [us]':<14}{'min':>8}{'mean':>8}{'p50':>8}{'p99':>8}{'p99.9':>8}{'max':>8}",
    ]
    for label, key in (("lateness", "lateness_us"), ("exec", "exec_us")):
        s = st[key]
        lines.append(
            f"  {label:<14}" + "".join(_fmt(s[k]) for k in ("min", "mean", "p50", "p99", "p99.9", "max"))
        )
    late = (
        "-"
        if st["late_commands"] is None
        else (
            f"{st['late_commands']} ({_pct(st['late_command_rate'])}), "
            f"longest run {st['longest_late_command_run']}"
        )
    )
    lines.append(
        f"  overruns {st['overruns']} ({_pct(st['overrun_rate'])}) | skipped periods "
        f"{st['skipped_periods']} ({_pct(st['skipped_rate'])}) | longest miss run "
        f"{st['longest_miss_run']}"
    )
    lines.append(f"  late commands {late}")
    hl, he = st["lateness_us"]["histogram"], st["exec_us"]["histogram"]
    over = f"  >= 1000 us: lateness {hl['overflow']}, exec {he['overflow']}"
    if hl["overflow_ticks"]:
        over += "; first late ticks " + ", ".join(f"{k} ({x:.0f} us)" for k, x in hl["overflow_ticks"][:4])
    lines.append(over)
    if su["ticks"]:
        sl = su["lateness_us"]
        lines.append(
            f"  start-up ({su['ticks']} ticks): lateness p99 {_fmt(sl['p99'], 0)} max "
            f"{_fmt(sl['max'], 0)} us, exec max {_fmt(su['exec_us']['max'], 0)} us, overruns "
            f"{su['overruns']}, skipped {su['skipped_periods']}"
        )
    return "\n".join(lines)
