"""The drive-off share is judged per window as well as over the run (emulator/run/verdict.py):
a long run whose whole-run share is under the threshold still fails when one stretch of it is far
beyond, and the verdict names that stretch."""

from __future__ import annotations

import numpy as np

from canbus.frames import NodeState
from emulator.run.verdict import THRESHOLDS, fault_reasons

TS = 1e-4


def _run(seconds: float, off_at) -> dict[str, np.ndarray]:
    """Drive states of a run: off where ``off_at(t, k)`` is true, running elsewhere."""
    k = np.arange(int(round(seconds / TS)))
    t = k * TS
    state = np.where(off_at(t, k), int(NodeState.SAFE), int(NodeState.RUNNING))
    return {"drive_state": state, "t": t}


def test_ten_seconds_at_31_percent_in_a_100_s_run_fail_and_are_named():
    # 31 % of the ticks from 40 s to 50 s off (31 ticks of every 100), the rest of the run on
    sig = _run(100.0, lambda t, k: (t >= 40.0) & (t < 50.0) & (k % 100 < 31))
    reasons, failing = fault_reasons(sig, {}, faults_injected=False, lockstep=True)
    assert len(reasons) == 1 and reasons == failing
    assert reasons[0].startswith("drive safe or gated off 3.1 % of the run")  # 10 s × 31 % of 100 s
    assert "31.0 % from t = 40 s to 50 s" in reasons[0]
    assert THRESHOLDS["drive_off_share"] > 0.031  # the whole-run share alone would have passed


def test_the_same_share_spread_over_the_run_is_named_but_not_failing():
    sig = _run(100.0, lambda t, k: (k % 1000 >= 500) & (k % 1000 < 531))  # 3.1 %, everywhere: 1000 trips
    reasons, failing = fault_reasons(sig, {}, faults_injected=False, lockstep=True)
    assert reasons == ["drive safe or gated off 3.1 % of the run (1000 watchdog trips)"] and failing == []


def test_a_short_run_is_judged_over_the_run_only():
    sig = _run(1.5, lambda t, k: (t >= 0.3) & (t < 0.6))  # 20 % of 1.5 s: one window only
    reasons, failing = fault_reasons(sig, {}, faults_injected=False, lockstep=True)
    assert reasons == ["drive safe or gated off 20.0 % of the run (1 watchdog trip)"] and failing == []
