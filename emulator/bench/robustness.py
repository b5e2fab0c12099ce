"""Robustness from the sweep engine: every law against a grid of plants it was not designed for.

The sweep's own plan (emulator/study/sweep_plan.py: the plant varied, the firmware pinned to the
nominal motor) over the inertia J (×0.5 to ×2.5 of the paper's) and the flux linkage ψf (±20 %) on
paper_dist, both gain sets. Each row carries the ``pmsm-hil run --lockstep`` command that
reproduces it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emulator.bench.paper import PAPER_LAWS
from emulator.bench.tables import fmt
from emulator.study.sweep_plan import SweepOptions, Vary, plan
from firmware_model import PAPER_NAMES

SCENARIO = "paper_dist"
VARIES = (Vary("motor.J", 1.4e-4, 7.0e-4, 5), Vary("motor.psi_f", 0.14, 0.21, 3))  # the nominal 2.8e-4, 0.175 on the grid


def robustness_jobs(controllers: tuple[str, ...], sets: tuple[str, ...], duration: float | None) -> list[Any]:
    """The sweep's jobs, each tagged with its point and its reproducing command."""
    from emulator.run.scenario import resolve_scenario_path

    opts = SweepOptions(str(resolve_scenario_path(SCENARIO)), controllers, sets, VARIES, Path("."), duration=duration)
    jobs = []
    for ident, job in plan(opts):
        job.tags = {"stage": "robustness", **{k: v for k, v in ident.items() if k not in ("controller", "gains")}}
        jobs.append(job)
    return jobs


def robustness_table(rows: list[dict[str, Any]]) -> str:
    """Per law and gain set: the plants it held (±2 % band after each transient, within ±Imax), its
    ISE at the nominal plant and at its worst, and where the worst is."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["gains"], r["controller"]), []).append(r)
    lines = ["| law | gains | plants held | ISE at the nominal plant | worst ISE (× nominal) | worst at J, ψf |",
             "|---|---|---:|---:|---:|---|"]  # fmt: skip
    for (g, n), rs in sorted(by.items(), key=lambda x: (x[0][0], PAPER_LAWS.index(x[0][1]))):
        held = sum(1 for r in rs if r.get("in_band") and r.get("in_current"))
        nominal = min(rs, key=lambda r: abs(r["motor.J"] / 2.8e-4 - 1.0) + abs(r["motor.psi_f"] / 0.175 - 1.0))
        worst = max(rs, key=lambda r: r.get("full_run.ISE_rpm") or float("inf"))
        a, b = nominal.get("full_run.ISE_rpm"), worst.get("full_run.ISE_rpm")
        ratio = f" ({b / a:.2g}×)" if a and b else ""
        lines.append(f"| {PAPER_NAMES[n]} | {g} | {held}/{len(rs)} | {fmt(a, 4)} | {fmt(b, 4)}{ratio} | "
                     f"{worst['motor.J']:.3g} kg·m², {worst['motor.psi_f']:.3g} Wb |")  # fmt: skip
    return "\n".join(lines)
