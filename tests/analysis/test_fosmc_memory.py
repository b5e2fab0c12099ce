"""FOSMC with the paper's gains: the firmware at its default memory against the printed law in
double precision with every sample since t0 in its sums (emulator/bench/float_loop.py)."""

from __future__ import annotations

import pytest

from emulator.bench.float_loop import float_signals
from emulator.run.lockstep import lockstep_signals
from emulator.run.scenario import load_scenario
from emulator.study.cases import Case, reduce_run


def test_fosmc_paper_gains_match_the_full_memory_float_law_on_paper_nodist():
    sc = load_scenario("paper_nodist", {"controller.name": "fractional", "controller.gains": "paper"})
    case = Case("fractional", "paper", "paper", "paper_nodist")
    fixed = reduce_run(case, sc, lockstep_signals(sc, interface="loopback")).metrics
    full = reduce_run(case, sc, float_signals(sc, {"memory": sc.n_ticks})).metrics
    for key in ("overshoot_pct", "full_run.IAE_rpm", "full_run.ISE_rpm", "rise_time_s"):
        assert fixed[key] == pytest.approx(full[key], rel=0.10), key
