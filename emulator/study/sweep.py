"""``pmsm-hil sweep``: the plan's runs on the Dask engine, then results.parquet, report.md and the
figures (emulator/study/sweep_plan.py says what is varied and how)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emulator.study.sweep_plan import SweepOptions, plan


def sweep(opts: SweepOptions) -> tuple[Path, list[dict[str, Any]], str]:
    """Run the sweep; write results.parquet, report.md and the figures. Returns (folder, rows,
    where it ran)."""
    from tqdm import tqdm

    from emulator.study.engine import open_engine
    from emulator.study.jobs import run_job
    from emulator.study.sweep_report import write_report, write_results

    runs = plan(opts)
    with open_engine(opts.workers, opts.scheduler) as engine:
        with tqdm(total=len(runs), desc="sweep", unit="run", disable=not opts.progress, leave=False) as bar:
            results = engine.run(run_job, [j for _, j in runs], bar)
        where = engine.where
    rows = []
    for (ident, _), res in zip(runs, results, strict=True):
        m = dict(res["metrics"])
        m.pop("controller", None)
        m.pop("gains", None)
        rows.append({**ident, **m, "held": bool(m.get("in_band") and m.get("in_current"))})
    opts.out.mkdir(parents=True, exist_ok=True)
    write_results(opts.out / "results.parquet", rows)
    write_report(opts, rows, where)
    return opts.out, rows, where
