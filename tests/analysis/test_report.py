"""summary.md and the console summary: content taken from real metrics/timing dicts, layout bounds."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from emulator.analysis.metrics import compute_metrics
from emulator.analysis.report import format_console_summary, format_summary_md
from emulator.analysis.timing_stats import timing_stats

RPM = 60.0 / (2.0 * math.pi)  # r/min per rad/s, the tests' own

MOTOR = {"R": 0.9, "L": 8.5e-3, "psi_f": 0.175, "p": 4, "J": 2.8e-4, "B": 1.5e-4}
W = 700 / RPM


@pytest.fixture(scope="module")
def run():
    t = np.arange(0.0, 0.3, 1e-4)
    w = W * (1 - np.exp(-t / 4e-3))
    w -= np.where((t >= 0.15) & (t < 0.17), 4.0 * np.sin(np.pi * (t - 0.15) / 0.02), 0.0)
    w[t >= 0.25] -= 3.0  # a second load step from which the speed never recovers
    iq = np.clip(6.0 * (W - w), -10, 10)
    metrics = compute_metrics(
        t, np.full_like(t, W), w, iq, load_steps=[(0.15, 0.4), (0.25, 0.8)], motor=MOTOR, i_max=10.0
    )
    n = 4000
    lat = np.full(n, 3.0)
    ex = np.full(n, 20.0)
    lat[[500, 501, 2000]] = [150.0, 1200.0, 90.0]  # 3 overruns in the steady part
    missed = np.zeros(n, int)
    missed[[502]] = [12]
    plant = timing_stats(
        lat,
        ex,
        period_us=100,
        missed_periods=missed,
        late_commands=lat > 80,
        startup_ticks=200,
        sched={"policy": "SCHED_FIFO", "priority": 10, "cpu_affinity": [1], "gc_enabled": False},
    )
    ctrl = timing_stats(lat * 0 + 5.0, ex, period_us=100, startup_ticks=200, sched={})
    floor = {
        "duration_s": 10.0,
        "period_us": 100.0,
        "cpu": 1,
        "ticks": 99500,
        "periods": 100000,
        "missed_periods": 500,
        "miss_rate": 0.005,
        "longest_loss_periods": 800,
        "lateness_us": {"p50": 0.1, "p99": 4.0, "p99.9": 20.0, "max": 80000.0},
    }
    faults = {
        "plant": {"watchdog_trips": 1, "events": [{"t": 0.2, "text": "watchdog tripped"}] * 9},
        "controller": {"feedback_timeouts": 0},
        "status": {"code": 0, "message": "completed"},
    }
    extra = {
        "run_id": "20250101-000000-step-conventional",
        "mode": "real-time",
        "floor": floor,
        "bus": {
            "choice": {"interface": "unixcan", "channel": "pmsm0"},
            "load": {"load_pct": 74.2, "bitrate": 1000000},
        },
        "run_dir": "runs/20250101-000000-step-conventional",
        "wall_s": 1.5,
    }
    return metrics, {"plant": plant, "controller": ctrl}, faults, extra


def _unescaped_pipes(line: str) -> int:
    return len(re.findall(r"(?<!\\)\|", line))


def test_summary_md_shows_indices_bounds_timing_and_floor(run):
    metrics, timing, faults, extra = run
    md = format_summary_md("step700", "conventional", metrics, timing, faults, extra)
    lines = md.splitlines()
    assert lines[0] == "# step700 — conventional"
    assert len(lines) <= 60
    tr = metrics["tracking"]
    ise_row = next(x for x in lines if x.startswith("| ISE |"))
    assert f"{tr['ISE_rpm']['ratio']:.3g}" in ise_row and "(r/min)^2·s" in ise_row
    rise_row = next(x for x in lines if x.startswith("| rise 10–90 %"))
    assert f"{tr['rise_time']['bound'] * 1e3:.3g} ms" in rise_row  # bound 1.56 ms
    assert f"{tr['rise_time']['value'] * 1e3:.3g} ms" in rise_row
    # load steps: first recovers, second does not
    assert any("0.15 s" in x and "ms |" in x for x in lines)
    assert any("0.25 s" in x and "not recovered" in x for x in lines)
    # timing: plant overrun rate 3/3800 judged against the floor's 0.5 %
    plant_row = next(x for x in lines if x.startswith("| plant |"))
    assert f"{(3 / 3800) / 0.005:.3g}×" in plant_row and "SCHED_FIFO 10 CPU 1, GC off" in plant_row
    assert " 12 |" in plant_row  # skipped periods
    assert any(x.startswith("| floor (bare loop) |") and "500 lost" in x for x in lines)
    assert "watchdog tripped" in md and "load_pct 74.2" in md and "unixcan" in md
    # markdown tables: every row has the header's number of cells
    table: list[str] = []
    for x in [*lines, ""]:
        if x.startswith("|"):
            table.append(x)
        elif table:
            assert len({_unescaped_pipes(r) for r in table}) == 1, table
            table = []


def test_console_summary_fits_and_agrees(run):
    """The verdict first, the indices beside their bounds, timing beside the floor, the faults the
    verdict names on one line; every counter only with ``verbose``."""
    metrics, timing, faults, extra = run
    why = "drive safe or gated off 3.5 % of the run (1 watchdog trip)"
    faults = {**faults, "status": {"status": "completed-with-faults", "reasons": [why]}}
    extra = {**extra, "status": f"completed-with-faults: {why}"}
    text = format_console_summary("step700", "conventional", metrics, timing, faults, extra)
    lines = text.splitlines()
    assert len(lines) <= 15
    assert lines[0] == "status: completed-with-faults"
    assert lines[1].startswith("step700 / conventional")
    assert f"{metrics['tracking']['ISE_rpm']['ratio']:.3g}× bound" in text
    assert f"{(3 / 3800) / 0.005:.3g}× floor" in text
    assert "500 of 100000 periods lost (0.5 %)" in text
    assert f"  faults: {why} (every counter: summary.md, --verbose)" in lines
    assert "watchdog_trips" not in text and "feedback_timeouts" not in text
    assert lines[-1] == "  -> runs/20250101-000000-step-conventional"
    verbose = format_console_summary("step700", "conventional", metrics, timing, faults, extra, verbose=True)
    assert "watchdog_trips 1" in verbose and "feedback_timeouts 0" in verbose
    # however many fault counters the nodes report, the compact summary keeps its one faults line
    big_faults = {**{f"node{i}": {"a": i, "events": list(range(30))} for i in range(20)}, "status": faults["status"]}
    assert len(format_console_summary("s", "c", metrics, timing, big_faults, extra).splitlines()) == len(lines)


def test_json_round_trip_and_missing_parts(run):
    metrics, timing, faults, extra = run
    direct = format_summary_md("s", "c", metrics, timing, faults, extra)
    again = json.loads(json.dumps({"m": metrics, "t": timing, "f": faults, "e": extra}))
    assert format_summary_md("s", "c", again["m"], again["t"], again["f"], again["e"]) == direct
    # nothing measured: still a valid page, and a metrics error is shown as such
    md = format_summary_md("s", "c", {"error": "only 2 ticks recorded"}, {}, {}, {})
    assert "not computed: only 2 ticks recorded" in md and "- none" in md
    con = format_console_summary("s", "c", {}, timing, {}, {})
    assert "no floor measured" in con
