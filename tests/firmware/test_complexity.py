"""complexity.measure counts real operations and bytes; benchmarks/controller_step.py runs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_model import CONTROLLER_NAMES, default_gains
from firmware_model.complexity import (
    DEFAULT_MOTOR,
    KINDS,
    CountingInt,
    CountingTable,
    count_ops,
    format_table,
    input_sequence,
    measure,
    struct_bytes,
)
from firmware_model.factory import make_controller
from firmware_model.qformats import Table

REPO = Path(__file__).resolve().parents[2]


def test_counting_int_counts_each_operation_once():
    from firmware_model import complexity

    for k in KINDS:
        complexity._COUNTS[k] = 0
    a, m, r, s = CountingInt(12345), CountingInt(1 << 29), CountingInt(1 << 14), CountingInt(15)
    t = CountingTable(CountingInt(v) for v in Table((5, 6, 7)))
    y = (a * m + r) >> s  # one IQmath rsmpy: mul, add, shift
    z = t[y & 1] if y > 0 else -y  # logic, compare, table
    n = z.bit_length()  # clz
    counts = dict(complexity._COUNTS)
    assert counts == {"mul": 1, "add": 1, "shift": 1, "logic": 1, "compare": 1, "table": 1, "clz": 1}
    assert type(y) is CountingInt and int(y) == (12345 * (1 << 29) + (1 << 14)) >> 15
    assert int(z) in (5, 6) and int(n) == 3


def test_measure_reports_measured_figures():
    res = measure("super_twisting", steps=300, repeats=1, controller_cfg={"gains": "paper"})  # no layer
    keys = "ops ops_max ops_total state_bytes buffer_bytes param_bytes table_bytes us_median us_p99 sat_count"
    for key in keys.split():
        assert key in res
    assert set(res["ops"]) == set(KINDS)
    # one exact integer square root per step: one table seed, at least 6 Newton multiplies
    assert res["ops"]["table"] == pytest.approx(1.0, abs=0.05)
    assert res["ops"]["mul"] >= 6 + 5  # isqrt + ESO
    assert res["buffer_bytes"] == 0 and res["state_bytes"] > 0
    assert res["max_state_bits"] <= 47  # the ESO's long accumulators; everything else int32
    assert 0.0 < res["us_median"] < 500.0  # loose sanity bound only (shared machine)


def test_gl_memory_costs_exactly_two_macs_per_sample_of_memory():
    n = int(default_gains("fractional")["memory"])
    # φ = 0: sgn(s) takes no multiply, so nothing else in the step depends on the memory's effect
    a = measure("fractional", steps=200, repeats=1, controller_cfg={"gains": {"phi": 0.0}})
    b = measure("fractional", steps=200, repeats=1, controller_cfg={"gains": {"phi": 0.0, "memory": n // 2}})
    # one tap of S = k_i D^(−α)e + k_d D^β e and one of T = k_i D^(1−α)e + k_d D^(1+β)e per sample
    assert a["ops"]["mul"] - b["ops"]["mul"] == pytest.approx(2 * (n - n // 2), abs=1e-9)
    assert a["ops"]["add"] - b["ops"]["add"] == pytest.approx(2 * (n - n // 2), abs=1e-9)
    assert a["buffer_bytes"] == 4 * n and b["buffer_bytes"] == 4 * (n // 2)
    assert a["table_bytes"] - b["table_bytes"] == 2 * 4 * (n - n // 2)  # the two weight tables


def test_eso_costs_exactly_five_multiplies():
    seq = input_sequence("conventional", 300)  # the same inputs for both: same branches in the law
    m = DEFAULT_MOTOR
    on, _, _ = count_ops(make_controller("conventional", {}, m, 1e-4, 10.0), seq)
    off, _, _ = count_ops(make_controller("conventional", {"eso": {"enabled": False}}, m, 1e-4, 10.0), seq)
    assert on["mul"] - off["mul"] == pytest.approx(5.0, abs=1e-9)  # Ts·d̂, χTs·u, L1·ε, L2·ε, d̂/χ
    b_on = struct_bytes(make_controller("conventional", {}, m, 1e-4, 10.0))
    b_off = struct_bytes(make_controller("conventional", {"eso": {"enabled": False}}, m, 1e-4, 10.0))
    assert b_on["state_bytes"] - b_off["state_bytes"] == 4 * (3 + 2 * 2)  # z1, z2, started + 2 int64


def test_format_table_has_a_row_per_controller():
    results = [measure(n, steps=50, repeats=1, count_steps=20) for n in CONTROLLER_NAMES]
    text = format_table(results)
    for n in CONTROLLER_NAMES:
        assert any(line.startswith(n) for line in text.splitlines())
    assert "µs med" in text and "state B" in text


def test_measure_rejects_bad_arguments():
    with pytest.raises(ValueError, match="unknown controller"):
        measure("pid")
    with pytest.raises(ValueError, match="steps"):
        measure("integral", steps=3)


def test_benchmark_script_prints_figures():
    p = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "controller_step.py"), "--steps", "300", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    rows = json.loads(p.stdout)
    assert set(rows) == set(CONTROLLER_NAMES)
    for r in rows.values():
        assert r["us_median"] > 0 and r["n"] == 900  # 300 samples x 3 passes
    assert p.returncode in (0, 1)  # 1 only if a goal was missed (load on the shared machine)
    bad = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "controller_step.py"), "--steps", "2"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert bad.returncode == 2 and "--steps" in bad.stderr
