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
    shares: bool = False  # also measure the law's term shares (emulator/analysis/term_shares.py)
    tags: dict[str, Any] = field(default_factory=dict)  # copied into the row (a study's own keys)


def run_job(job: RunJob) -> dict[str, Any]:
    """{"metrics": the run's flat metrics row, "signals": figure signals or None}. A run whose plant
    or law diverges (a signal not finite) is a row too: ``diverged`` holds the reason, ``finite``
    is False and the indices are absent, so a study records the case and goes on."""
    from emulator.analysis.metrics import MetricsError
    from emulator.run.lockstep import lockstep_signals
    from emulator.run.scenario import load_scenario
    from emulator.study.cases import Case, reduce_run

    sc = load_scenario(job.scenario, job.overrides)
    sig = lockstep_signals(sc, interface="loopback")
    case = Case(sc.controller.name, job.gains_label, job.gains_label, job.scenario)
    try:
        r = reduce_run(case, sc, sig)
    except MetricsError as exc:
        reason = str(exc).removeprefix("compute_metrics: ")
        row = {"controller": sc.controller.name, "gains": job.gains_label, "finite": False, "diverged": reason,
               "in_band": False, "in_current": False, **job.tags}  # fmt: skip
        return {"metrics": row, "signals": None}
    if job.shares:
        from emulator.analysis.term_shares import term_shares

        r.metrics.update(term_shares(sig, sc.controller.name, sc.controller.firmware_cfg(), sc.design_motor.model_dump(),
                                     sc.control_period, sc.drive.i_max))  # fmt: skip
    r.metrics["reach_time_s"] = reaching_time(np.asarray(sig["t"]), np.asarray(sig["s"]))
    if sc.controller.name == "fractional":
        r.metrics["memory"] = int(sc.controller.gains["memory"])  # the GL memory N [samples]
    r.metrics.update(job.tags)
    light = {k: v.astype(np.float32) for k, v in r.signals.items()} if job.signals else None
    return {"metrics": r.metrics, "signals": light}


def reaching_time(t: np.ndarray, s: np.ndarray, fraction: float = 0.02) -> float | None:
    """The end of the reaching phase [s]: the first time the law's surface s comes within
    ``fraction`` of its largest |s| or changes sign (None: never)."""
    a = np.abs(s)
    if not len(a) or float(a.max()) == 0.0:
        return None
    k0 = int(np.argmax(a))
    sign0 = np.sign(s[k0])
    after = np.flatnonzero((a[k0:] <= fraction * a[k0]) | (np.sign(s[k0:]) != sign0))
    return float(t[k0 + after[0]] - t[0]) if after.size else None
