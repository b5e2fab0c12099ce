"""``pmsm-hil sweep`` as a real command: each row equals its own ``pmsm-hil run --lockstep``, the
table and plots are written, bad input is refused in one line with nothing written."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.conftest import assert_refused, cli

SMALL = ("sweep", "paper_dist", "--controllers", "conventional,super_twisting", "--gains", "tuned",
         "--vary", "motor.J=1.5e-4:6e-4:2", "--duration", "0.3", "--quiet")  # fmt: skip


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "out"
    p = cli(*SMALL, "--out", str(out), timeout=300)
    assert p.returncode == 0, p.stderr
    return out


def test_every_row_equals_its_own_lockstep_run(swept, tmp_path):
    rows = pq.read_table(swept / "results.parquet").to_pylist()
    assert len(rows) == 4
    assert {(r["controller"], r["motor.J"]) for r in rows} == {(c, j) for c in ("conventional", "super_twisting")
                                                               for j in (1.5e-4, 6e-4)}  # fmt: skip
    for i, r in enumerate(rows):
        args = shlex.split(r["command"])
        assert args[:2] == ["pmsm-hil", "run"] and "--lockstep" in args
        out = tmp_path / f"run{i}"
        p = cli(*args[1:], "--viz", "off", "--out", str(out), "--quiet", timeout=300)
        assert p.returncode == 0, p.stderr
        run_dir = next(out.iterdir())
        m = json.loads((run_dir / "metrics.json").read_text())
        scen = (run_dir / "scenario.yaml").read_text()
        assert f"J: {r['motor.J']}" in scen or f"J: {r['motor.J']:g}" in scen
        assert r["full_run.ISE_rpm"] == pytest.approx(m["full_run"]["ISE_rpm"]["value"], rel=1e-12)
        assert r["full_run.IAE_rpm"] == pytest.approx(m["full_run"]["IAE_rpm"]["value"], rel=1e-12)
        assert r["load_step1.dip_rpm"] == pytest.approx(m["load_steps"][0]["dip_rpm"]["value"], rel=1e-12)


def test_the_plant_varies_and_the_firmware_does_not(swept):
    rows = pq.read_table(swept / "results.parquet").to_pylist()
    by = {(r["controller"], r["motor.J"]): r for r in rows}
    # a heavier motor than designed for: the same torque command gives less acceleration, so the
    # tracking error over the run grows (the firmware's χ is the nominal one)
    for c in ("conventional", "super_twisting"):
        assert by[(c, 6e-4)]["full_run.IAE_rpm"] > by[(c, 1.5e-4)]["full_run.IAE_rpm"] or \
            by[(c, 6e-4)]["rise_time_s"] > by[(c, 1.5e-4)]["rise_time_s"]  # fmt: skip
    for r in rows:
        assert "controller.motor={" in r["command"] and "J: 0.00028" in r["command"]


def test_the_report_has_a_table_per_controller_and_the_plots(swept):
    md = (swept / "report.md").read_text()
    for c in ("conventional", "super_twisting"):
        assert f"| {c} | tuned | 2 |" in md
    png = swept / "vs_motor_J.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_two_keys_give_heatmaps(tmp_path):
    out = tmp_path / "out"
    p = cli("sweep", "paper_nodist", "--controllers", "integral", "--vary", "motor.R=0.6:1.2:2",
            "--vary", "sensors.speed_noise_std=0:0.5:2", "--duration", "0.12", "--quiet", "--workers", "1",
            "--out", str(out), timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert (out / "heatmap_full_run_IAE_rpm.png").stat().st_size > 5_000
    assert len(pq.read_table(out / "results.parquet")) == 4


def test_monte_carlo_rows_are_seeded(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    args = ("sweep", "paper_nodist", "--controllers", "conventional", "--vary", "motor.B=0:5e-3",
            "--monte-carlo", "3", "--seed", "4", "--duration", "0.12", "--quiet", "--workers", "1")  # fmt: skip
    assert cli(*args, "--out", str(a), timeout=300).returncode == 0
    assert cli(*args, "--out", str(b), timeout=300).returncode == 0
    ra, rb = (pq.read_table(x / "results.parquet").to_pylist() for x in (a, b))
    assert [r["motor.B"] for r in ra] == [r["motor.B"] for r in rb] and len({r["motor.B"] for r in ra}) == 3
    assert [r["full_run.IAE_rpm"] for r in ra] == [r["full_run.IAE_rpm"] for r in rb]


@pytest.mark.parametrize("extra, word", [
    (("--vary", "motor.Q=1:2:3"), "not a plant key"),
    (("--vary", "motor.J=6e-4:1e-4:3"), "range is empty"),
    (("--vary", "motor.J=-1:1:3"), "sweep point 0"),
    (("--scheduler", "tcp://127.0.0.1:9"), "cannot reach the Dask scheduler"),
    (("--controllers", "pid"), "unknown controller"),
    (("--gains", "/nonexistent.yaml"), "nor a gains file"),
])  # fmt: skip
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, extra, word):
    out = tmp_path / "out"
    base = ["sweep", "paper_dist", "--duration", "0.12", "--quiet"]
    if "--vary" not in extra:
        base += ["--vary", "motor.J=1e-4:2e-4:2"]
    p = cli(*base, *extra, "--out", str(out), timeout=120)
    assert_refused(p, word, out)


def test_a_sweep_without_vary_is_refused(tmp_path):
    p = cli("sweep", "paper_dist", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "--vary" in p.stderr

