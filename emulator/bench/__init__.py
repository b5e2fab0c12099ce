"""``pmsm-hil bench``: the paper's benchmark from one command.

Every controller × gain set × scenario runs in lockstep (the node code of ``pmsm-hil run
--lockstep`` on the in-process loopback bus, spread over worker processes), or with ``realtime``
as the real pair over the bus, one after the other. The report folder holds report.md and
report.html (the paper's tables beside ours and the physical bounds, findings computed from the
numbers, figures), results.json and results.csv, and comparison.rrd.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from emulator.analysis.timing_stats import json_safe
from emulator.bench.matrix import Case, CaseResult

DEFAULT_SETS = ("paper", "tuned")
DEFAULT_SCENARIOS = ("paper_nodist", "paper_dist")


@dataclass
class BenchOptions:
    gains: tuple[str, ...] = DEFAULT_SETS  # set names or gains files
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    controllers: tuple[str, ...] = ()  # () = all six
    realtime: bool = False
    workers: int = 0  # 0 = the CPUs
    out: Path = Path("runs/bench")
    duration: float | None = None
    progress: bool = True
    complexity_steps: int = 500
    recording: bool = True
    command: str = "pmsm-hil bench"
    argv: list[str] = field(default_factory=list)


def gains_label(spec: str) -> str:
    return spec if spec in DEFAULT_SETS else Path(spec).stem


def cases_of(opts: BenchOptions) -> list[Case]:
    from firmware_model import CONTROLLER_NAMES

    names = opts.controllers or CONTROLLER_NAMES
    return [Case(c, gains_label(g), g, s, opts.duration) for s in opts.scenarios for g in opts.gains for c in names]


def complexity_of(gains: str, steps: int) -> tuple[dict[str, Any], list[dict]]:
    """Measured cost per step of every law for one gain set: (its deterministic part for
    results.json: operation counts and bytes, not µs; the measure() rows for the table)."""
    from firmware_model import CONTROLLER_NAMES
    from firmware_model.complexity import measure

    rows = [measure(n, steps=steps, controller_cfg={"gains": gains}, count_steps=min(steps, 300), repeats=1)
            for n in CONTROLLER_NAMES]  # fmt: skip
    stable = {r["name"]: {"ops": r["ops"], "ops_total": r["ops_total"], "state_bytes": r["state_bytes"],
                          "buffer_bytes": r["buffer_bytes"], "law_state_bytes": r["law_state_bytes"],
                          "law_states": r["law_states"]} for r in rows}  # fmt: skip
    return stable, rows


def run_realtime(cases: list[Case], out: Path, progress: bool) -> list[CaseResult]:
    """Each case as the real pair (one after the other: a pair needs the CPUs), its timing beside it."""
    import json

    import numpy as np
    import pyarrow.parquet as pq
    from tqdm import tqdm

    from emulator.bench.matrix import load_case_scenario, reduce_run
    from emulator.run.orchestrator import RunOptions, run

    runs_dir = out / "runs"
    results = []
    for case in tqdm(cases, desc="bench (real time)", unit="run", disable=not progress, leave=False):
        sc = load_case_scenario(case)
        # a run with faults (a watchdog trip on a noisy machine) is still a result: its verdict goes in the row
        res = run(sc, RunOptions(out=runs_dir, viz="off", progress=False, quiet=True, fail_on_faults="never"))
        if res.status != 0:
            raise RuntimeError(f"{case.key}: the real-time run ended with status {res.status}: {res.message}")
        tab = pq.read_table(res.run_dir / "signals.parquet")
        sig = {n: np.asarray(tab.column(n).to_numpy(zero_copy_only=False), dtype=np.float64) for n in tab.column_names}
        timing = json.loads((res.run_dir / "timing.json").read_text())
        r = reduce_run(case, sc, sig)
        r.metrics.update(realtime_row(timing, res.run_dir))
        results.append(r)
    return results


def realtime_row(timing: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    """The real pair's timing figures for the results row (rt.*): the plant's overruns and late
    commands over the whole run [%], the controller's execution and lateness (steady state) [µs]."""
    plant, ctrl = timing.get("plant", {}), timing.get("controller", {})
    ticks = timing.get("ticks") or 1
    c_exec = (ctrl.get("steady") or {}).get("exec_us") or {}
    c_late = (ctrl.get("steady") or {}).get("lateness_us") or {}
    return {
        "rt.overrun_pct": 100.0 * (plant.get("overruns_total") or 0) / ticks,
        "rt.late_pct": 100.0 * (timing.get("late_command_rate") or 0.0),
        "rt.ctrl_exec_p50_us": c_exec.get("p50"),
        "rt.ctrl_exec_p99_us": c_exec.get("p99"),
        "rt.response_p50_us": c_late.get("p50"),
        "rt.response_p99_us": c_late.get("p99"),
        "rt.status": (timing.get("verdict") or {}).get("status"),
        "rt.run_dir": str(run_dir),
    }


def _figure_job(args: tuple[list[CaseResult], str, Path, str]) -> Path | None:
    from emulator.bench.figures import figure

    return figure(*args)


def _figure_jobs(pool: Any, results: list[CaseResult], scen: str, out: Path) -> list[Any]:
    """One job per figure of a scenario (they are drawn in parallel), each sent the scenario's
    results with their signals in float32 (what a plot can show; half the data to send)."""
    import numpy as np

    from emulator.bench.figures import FIGURES

    light = [CaseResult(r.case, r.metrics, {k: v.astype(np.float32) for k, v in r.signals.items()})
             for r in results if r.case.scenario_name == scen]  # fmt: skip
    return [pool.submit(_figure_job, (light, scen, out, w)) for w, _ in FIGURES]


def _recording_job(args: tuple[list[CaseResult], Path]) -> Path:
    from viz.multi import write_grouped_comparison

    results, path = args
    groups: dict[str, dict[str, dict]] = {}
    for r in results:
        groups.setdefault(f"{r.case.scenario_name}/{r.case.gains}", {})[r.case.controller] = r.signals
    return write_grouped_comparison(path, groups, title="pmsm-hil bench: the paper's six controllers")


def run_bench(opts: BenchOptions) -> Path:
    """Run the benchmark and write its report folder; returns the folder."""
    from tqdm import tqdm

    from emulator.bench import report
    from emulator.bench.matrix import run_case
    from firmware_model.complexity import format_paper_table

    t_start = time.time()
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    cases = cases_of(opts)
    scens = list(dict.fromkeys(c.scenario_name for c in cases))
    workers = opts.workers or (os.cpu_count() or 1)
    if opts.realtime:
        results = run_realtime(cases, out, opts.progress)
    # the workers import what their jobs need themselves, in parallel (faster than here, then fork)
    cost: dict[str, tuple[dict, list[dict]]] = {}
    figures: dict[str, list[Path]] = {}
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        # the cost per step does not depend on the runs: measured while they run
        fut_cost = {gains_label(g): pool.submit(complexity_of, g, opts.complexity_steps) for g in opts.gains}
        if not opts.realtime:
            by_case: dict[int, CaseResult] = {}
            futs = {pool.submit(run_case, c): i for i, c in enumerate(cases)}
            left = {s: sum(1 for c in cases if c.scenario_name == s) for s in scens}
            fut_fig = {}
            with tqdm(total=len(cases), desc="bench", unit="run", disable=not opts.progress, leave=False) as bar:
                for f in as_completed(futs):
                    i = futs[f]
                    by_case[i] = f.result()
                    bar.update()
                    s = cases[i].scenario_name
                    left[s] -= 1
                    if left[s] == 0:  # a scenario is complete: draw it while the others run
                        done = [by_case[j] for j in sorted(by_case) if cases[j].scenario_name == s]
                        fut_fig[s] = _figure_jobs(pool, done, s, out)
            results = [by_case[i] for i in range(len(cases))]
        else:
            fut_fig = {s: _figure_jobs(pool, results, s, out) for s in scens}
        fut_rec = pool.submit(_recording_job, (results, out / "comparison.rrd")) if opts.recording else None
        for s in scens:
            figures[s] = [p for p in (f.result() for f in fut_fig[s]) if p is not None]
        for g, f in fut_cost.items():
            cost[g] = f.result()
        if fut_rec is not None:
            fut_rec.result()
    stable = {g: c[0] for g, c in cost.items()}
    complexity_md = format_paper_table({g: c[1] for g, c in cost.items()})
    matrix = {
        "controllers": list(dict.fromkeys(c.controller for c in cases)),
        "gains": [gains_label(g) for g in opts.gains],
        "gains_sources": list(opts.gains),
        "scenarios": scens,
        "duration_s": opts.duration,
        "realtime": opts.realtime,
        "engine": "real pair over the bus" if opts.realtime else "lockstep on the loopback bus",
    }
    data = json_safe(report.results_json(results, matrix, stable))
    report.write_json(out / "results.json", data)
    report.write_csv(out / "results.csv", data["runs"])
    when = time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime(t_start))
    header = (f"# pmsm-hil bench: the paper's six controllers\n\nGenerated {when} by `{opts.command}` "
              f"({matrix['engine']}; {len(cases)} runs: {', '.join(matrix['controllers'])} × gains "
              f"{', '.join(matrix['gains'])} × {', '.join(scens)}).")  # fmt: skip
    md = report.report_markdown(results, matrix, complexity_md, figures, header)
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "report.html").write_text(report.report_html(md, out), encoding="utf-8")
    return out
