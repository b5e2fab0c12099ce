"""One job of a tune or a sweep: a scenario with overrides, run in lockstep on the loopback bus
(the benchmark's engine: the node code of ``pmsm-hil run --lockstep``), reduced to its metrics
row. Jobs are plain data, so that any Dask worker with this package can run them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class RunJob:
    scenario: str  # a scenario file's absolute path (or a shipped name)
    overrides: dict[str, Any] = field(default_factory=dict)  # dotted scenario keys → values
    gains_label: str = "trial"  # what the gains are called in the row
    signals: bool = False  # also return the figure signals (float32)


def run_job(job: RunJob) -> dict[str, Any]:
    """{"metrics": the run's flat metrics row, "signals": figure signals or None}."""
    from emulator.bench.matrix import Case, reduce_run
    from emulator.run.lockstep import lockstep_signals
    from emulator.run.scenario import load_scenario

    sc = load_scenario(job.scenario, job.overrides)
    sig = lockstep_signals(sc, interface="loopback")
    case = Case(sc.controller.name, job.gains_label, job.gains_label, job.scenario)
    r = reduce_run(case, sc, sig)
    light = {k: v.astype(np.float32) for k, v in r.signals.items()} if job.signals else None
    return {"metrics": r.metrics, "signals": light}
