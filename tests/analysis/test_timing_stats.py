"""timing_stats on hand-built arrays with known answers, and against numpy / a brute-force timeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator.analysis.timing_stats import (
    TimingStatsError,
    format_timing,
    longest_miss_run,
    longest_run,
    timing_stats,
)
from emulator.runtime.realtime import current_sched_info

LAT = np.array([1, 2, 3, 0.5, 1500, 2, 3, 4, -1, 5], dtype=float)
EXE = np.array([10, 10, 10, 120, 10, 10, 10, 10, 10, 2000], dtype=float)
MISSED = np.array([0, 0, 0, 0, 1, 14, 0, 0, 0, 0])
LATE = np.array([0, 0, 0, 0, 1, 1, 1, 0, 0, 1], dtype=bool)
SCHED = {"policy": "SCHED_FIFO", "priority": 50, "cpu_affinity": {1}, "gc_enabled": False}


def test_hand_built_known_answers():
    s = timing_stats(
        LAT, EXE, period_us=100, missed_periods=MISSED, late_commands=LATE, startup_ticks=0, sched=SCHED
    )
    st_ = s["steady"]
    assert st_["ticks"] == 10 and s["startup"]["ticks"] == 0
    assert st_["overruns"] == 3  # ticks 3 (120.5), 4 (1510), 9 (2005)
    assert st_["skipped_periods"] == 15
    assert st_["periods"] == 25
    assert st_["skipped_rate"] == pytest.approx(15 / 25)
    assert st_["overrun_rate"] == pytest.approx(0.3)
    # tick 3 overran (1), tick 4: 1 skipped + overran (3), tick 5: 14 skipped (17), then clean
    assert st_["longest_miss_run"] == 17
    assert st_["late_commands"] == 4 and st_["longest_late_command_run"] == 3
    lat = st_["lateness_us"]
    assert lat["min"] == -1 and lat["max"] == 1500 and lat["mean"] == pytest.approx(LAT.mean())
    h = lat["histogram"]
    assert h["underflow"] == 1 and h["overflow"] == 1
    assert h["bins"] == [[0, 1], [1, 1], [2, 2], [3, 2], [4, 1], [5, 1]]
    assert h["overflow_ticks"] == [[4, 1500.0]]
    assert sum(c for _, c in h["bins"]) + h["underflow"] + h["overflow"] == 10
    he = st_["exec_us"]["histogram"]
    assert he["bins"] == [[10, 8], [120, 1]] and he["overflow_ticks"] == [[9, 2000.0]]
    assert s["sched"] == {"policy": "SCHED_FIFO", "priority": 50, "cpu_affinity": [1], "gc_enabled": False}
    json.dumps(s, allow_nan=False)


def test_cumulative_missed_equals_per_tick():
    a = timing_stats(LAT, EXE, period_us=100, missed_periods=MISSED, startup_ticks=3, sched={})
    b = timing_stats(
        LAT,
        EXE,
        period_us=100,
        missed_periods=np.cumsum(MISSED),
        missed_cumulative=True,
        startup_ticks=3,
        sched={},
    )
    assert a == b
    assert a["startup"]["ticks"] == 3 and a["steady"]["ticks"] == 7
    assert a["startup"]["overruns"] == 0 and a["steady"]["overruns"] == 3
    assert a["steady"]["late_commands"] is None


def test_percentiles_histogram_and_overflow_listing_on_random_data():
    rng = np.random.default_rng(1)
    n = 50_000
    lat = rng.exponential(8.0, n)
    lat[rng.choice(n, 60, replace=False)] += 1200.0  # 60 stalls beyond the histogram
    ex = rng.normal(30.0, 3.0, n)
    ticks = np.arange(n) + 1000  # tick numbers need not start at 0
    s = timing_stats(lat, ex, period_us=100, startup_ticks=500, sched={}, ticks=ticks)
    steady = lat[500:]
    sl = s["steady"]["lateness_us"]
    for key, p in (("p50", 50), ("p99", 99), ("p99.9", 99.9)):
        assert sl[key] == pytest.approx(np.percentile(steady, p), rel=1e-12)
    assert sl["n"] == n - 500
    h = sl["histogram"]
    assert sum(c for _, c in h["bins"]) + h["underflow"] + h["overflow"] == n - 500
    ref = np.histogram(steady, bins=np.arange(0, 1001))[0]
    assert dict((b, c) for b, c in h["bins"]) == {i: int(c) for i, c in enumerate(ref) if c}
    over_idx = np.flatnonzero(steady >= 1000)
    assert h["overflow"] == over_idx.size
    assert h["overflow_ticks"] == [[int(ticks[500 + i]), float(steady[i])] for i in over_idx[:20]]
    assert s["startup"]["lateness_us"]["histogram"]["overflow"] == int(np.sum(lat[:500] >= 1000))


def test_nan_samples_left_out_and_counted():
    lat = np.array([1.0, np.nan, 3.0, 5.0])
    ex = np.array([1.0, 1.0, np.nan, 1.0])
    s = timing_stats(lat, ex, period_us=100, sched={})["steady"]
    assert s["invalid_samples"] == {"lateness": 1, "exec": 1}
    assert s["lateness_us"]["n"] == 3 and s["lateness_us"]["mean"] == pytest.approx(3.0)
    assert s["overruns"] == 0


def _brute_force_miss_run(overrun, skipped):
    timeline = []
    for o, k in zip(overrun, skipped, strict=True):
        timeline += [True] * int(k) + [bool(o)]
    return longest_run(np.array(timeline, dtype=bool))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 3)), min_size=0, max_size=60))
def test_longest_miss_run_matches_a_timeline_expansion(rows):
    overrun = np.array([r[0] for r in rows], dtype=bool)
    skipped = np.array([r[1] for r in rows], dtype=np.int64)
    assert longest_miss_run(overrun, skipped) == _brute_force_miss_run(overrun, skipped)


def test_longest_run():
    assert longest_run(np.array([], dtype=bool)) == 0
    assert longest_run(np.array([1, 1, 0, 1, 1, 1, 0, 1], dtype=bool)) == 3
    assert longest_run(np.ones(7, dtype=bool)) == 7


def test_format_timing_is_compact_and_shows_the_figures():
    s = timing_stats(
        LAT,
        EXE,
        period_us=100,
        missed_periods=MISSED,
        late_commands=LATE,
        startup_ticks=2,
        sched=current_sched_info(),
    )
    text = format_timing(s, "plant")
    lines = text.splitlines()
    assert len(lines) <= 12 and max(len(x) for x in lines) <= 160
    assert lines[0].startswith("plant: 10 ticks of 100 us")
    assert "1500.0" in text and "overruns 3" in text and "skipped periods 15" in text
    assert "longest miss run 17" in text and "4 (1500 us)" in text


def test_current_sched_info_reads_this_process():
    import os

    info = current_sched_info()
    assert info["pid"] == os.getpid()
    assert info["cpu_affinity"] == sorted(os.sched_getaffinity(0))
    assert info["policy"] in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"exec_us": np.zeros(3)}, "exec_us has 3 ticks"),
        ({"period_us": 0}, "period_us must be > 0"),
        ({"missed_periods": np.array([0, 1, 0] + [0] * 7), "missed_cumulative": True}, "decreases"),
        ({"late_commands": np.zeros(2, dtype=bool)}, "late_commands has 2 ticks"),
    ],
)
def test_bad_input_one_line(kwargs, msg):
    args = {"lateness_us": LAT, "exec_us": EXE, "period_us": 100, "sched": {}}
    args.update(kwargs)
    with pytest.raises(TimingStatsError, match=msg) as ei:
        timing_stats(args.pop("lateness_us"), args.pop("exec_us"), **args)
    assert "\n" not in str(ei.value)
