"""`pmsm-hil bench` end to end: the fast lockstep equals `pmsm-hil run --lockstep` bit for bit, a
short bench writes every file of its report folder (read back with the ecosystem's readers) and
gives the same results.json twice, and bad input stops before anything is written."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from emulator.bench.paper import PAPER_LAWS
from emulator.run.lockstep import compare_runs, lockstep_signals
from emulator.run.scenario import load_scenario
from tests.conftest import cli, run_cli

FILES = ("report.md", "report.html", "results.json", "results.csv", "comparison.rrd")
FIGURES = ("speed", "iq", "radar", "indices")


@pytest.mark.parametrize("name, gains", [("fractional", "paper"), ("super_twisting", "tuned"), ("integral", "paper")])
def test_the_fast_lockstep_equals_run_lockstep_bit_for_bit(tmp_path, name, gains):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--lockstep", "--viz", "off", "--controller", name,
                               "--gains", gains, "--duration", "0.3")  # fmt: skip
    assert rc == 0, out
    tab = pq.read_table(run_dir / "signals.parquet")
    ran = {c: tab.column(c).to_numpy(zero_copy_only=False) for c in tab.column_names}
    sc = load_scenario(run_dir / "scenario.yaml")
    fast = lockstep_signals(sc, interface="loopback")
    cols = sorted(set(ran) & set(fast))
    assert len(cols) > 40 and {"w", "iq_ref", "i_q", "s", "u1", "iqref_raw"} <= set(cols)
    assert {c: n for c, n in compare_runs(ran, fast, cols).items() if n} == {}


def _bench(out: Path, *more: str):
    return cli("bench", "--quick", "--duration", "0.25", "--out", str(out), "--quiet", *more, timeout=600)


def test_a_short_bench_writes_its_whole_report_and_repeats_exactly(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    p = _bench(a)
    assert p.returncode == 0, p.stderr
    for f in FILES:
        assert (a / f).stat().st_size > 0, f
    data = json.loads((a / "results.json").read_text())
    runs = data["runs"]
    assert len(runs) == 6 * 2 * 2
    assert {(r["controller"], r["gains"], r["scenario"]) for r in runs} == {
        (c, g, s) for c in PAPER_LAWS for g in ("paper", "tuned") for s in ("paper_nodist", "paper_dist")}
    assert all(r["samples"] == 2500 and r["iq_peak_A"] <= 10.0 for r in runs)
    with (a / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(runs) and float(rows[0]["full_run.ISE_rpm"]) == runs[0]["full_run.ISE_rpm"]
    # the figures are real PNGs (matplotlib reads them back), one of each per scenario
    import matplotlib.image as mpimg

    for s in ("paper_nodist", "paper_dist"):
        for fig in FIGURES:
            img = mpimg.imread(a / f"{fig}_{s}.png")
            assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
    md = (a / "report.md").read_text()
    for heading in ("## Summary", "## Assumptions and readings", "## Why our numbers differ", "## Findings",
                    "## The paper's claims, computed", "## Integral indices", "## Time-domain specifications",
                    "## Control effort and chattering", "## Held-out evaluation", "## Cost per step", "## Figures"):
        assert heading in md, heading
    pngs = sorted(p.name for p in a.glob("*.png"))
    assert len(pngs) == 8 + 6 + 1  # per scenario four, per controller one, the sliding figure
    html = (a / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(pngs) == md.count("![") and "<table>" in html
    assert 'src="speed' not in html
    # Rerun's own reader: every run's speed is in comparison.rrd, under its scenario and gain set,
    # with one blueprint (a tab per scenario and gain set)
    from viz.rrd_read import blueprint_count, read_scalars

    series = read_scalars(a / "comparison.rrd")
    for s in ("paper_nodist", "paper_dist"):
        for g in ("paper", "tuned"):
            for c in PAPER_LAWS:
                ticks, w = series[f"/compare/{s}/{g}/{c}/speed"]
                run = next(r for r in runs if (r["scenario"], r["gains"], r["controller"]) == (s, g, c))
                assert ticks[-1] == 2499 and np.isfinite(w).all() and run["samples"] == 2500
    assert blueprint_count(a / "comparison.rrd") == 1
    # the same command again gives the same results.json
    p = _bench(b)
    assert p.returncode == 0, p.stderr
    assert (b / "results.json").read_text() == (a / "results.json").read_text()


def test_a_realtime_bench_adds_the_pairs_timing(tmp_path):
    out = tmp_path / "rt"
    p = cli("bench", "--realtime", "--quick", "--controllers", "conventional", "--gains", "tuned", "--scenarios", "paper_dist",
            "--duration", "0.3", "--out", str(out), "--quiet", "--no-recording", timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr
    (run,) = json.loads((out / "results.json").read_text())["runs"]
    assert run["samples"] == 3000 and 0.0 <= run["rt.overrun_pct"] <= 100.0 and run["rt.ctrl_exec_p50_us"] > 0
    assert Path(run["rt.run_dir"], "signals.parquet").exists()
    assert "## Timing of the real pair" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--gains", "paper,nosuch"], "--gains nosuch: not a gain set"),
        (["--scenarios", "paper_dist,nosuch"], "nosuch: no such scenario file"),
        (["--controllers", "pid"], "unknown controller 'pid'"),
        (["--workers", "-1"], "--workers -1"),
        (["--duration", "0"], "--duration 0.0"),
        (["--scenarios", ","], "name at least one"),
        (["--reps", "1"], "--reps 1: must be 2 or more"),
        (["--scheduler", "nowhere"], "--scheduler nowhere"),
    ],
)
def test_bad_bench_input_is_one_line_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "never"
    p = cli("bench", "--out", str(out), *args)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
    assert not out.exists()


def test_the_reversed_load_case_is_shipped():
    sc = load_scenario("paper_dist_reversed")
    assert [(s.t, s.torque) for s in sc.load.steps] == [(0.2, 1.2), (0.6, -1.2)]
    sig = lockstep_signals(load_scenario("paper_dist_reversed", {"duration": 0.8}), interface="loopback")
    k = np.searchsorted(sig["t"], 0.79)
    assert abs(sig["T_L"][k] + 1.2) < 1e-12 and abs(sig["w"][k] - 73.3) < 0.1
