"""``pmsm-hil bench``: the paper's benchmark from one command, and the studies that let a reader
decide which law is better, at what, and how sure.

Stages (every lockstep run a job of the study engine, emulator/study/engine.py: a local Dask
cluster by default, or a cluster by address; results come back in job order, so the same seed
gives the same numbers on one worker or many):

1. *paper*: every controller × gain set × the paper's two scenarios (``--realtime``: as the real
   pair over the bus, one after the other), with their signals for the figures;
2. *experiments* (not with ``--quick``): the r/min reading, the ESO off and its bandwidth, FOSMC's
   memory beside the double-precision law with full memory (emulator/bench/experiments.py);
   and the robustness sweep over the plant's J and ψf (emulator/bench/robustness.py);
3. *held-out* (not with ``--quick``): every law and gain set on scenarios the tuner never saw, over
   seeded Monte-Carlo draws of plant and sensor noise (emulator/bench/suite.py, heldout.py);
4. *trade-off* (not with ``--quick``): a Pareto front of tracking against chattering per law from
   NSGA-II (emulator/study/pareto.py);
5. the cost per step, the figures and comparison.rrd, then report.md / report.html, results.json
   and results.csv (emulator/bench/report.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from emulator.analysis.timing_stats import json_safe
from emulator.study.cases import Case, CaseResult, gains_label

DEFAULT_SETS = ("paper", "tuned")
DEFAULT_SCENARIOS = ("paper_nodist", "paper_dist")
PARETO_SCENARIO = "paper_dist"  # the training scenario the fronts are measured on (it holds the step and both load steps)
PARETO_DURATION_S = 0.8


@dataclass
class BenchOptions:
    gains: tuple[str, ...] = DEFAULT_SETS  # set names or gains files
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    controllers: tuple[str, ...] = ()  # () = all six
    realtime: bool = False
    workers: int = 0  # 0 = the CPUs
    scheduler: str | None = None  # a Dask scheduler's address; None = a local cluster
    out: Path = Path("runs/bench")
    duration: float | None = None
    progress: bool = True
    complexity_steps: int = 500
    recording: bool = True
    quick: bool = False  # the paper stage only (24 runs)
    seed: int = 1  # the Monte-Carlo draws and the Pareto studies
    reps: int = 8  # Monte-Carlo draws per held-out scenario
    population: int = 12  # Pareto: trials per generation
    generations: int = 6  # Pareto: generations
    command: str = "pmsm-hil bench"
    argv: list[str] = field(default_factory=list)


def cases_of(opts: BenchOptions) -> list[Case]:
    from emulator.bench.paper import PAPER_LAWS

    names = opts.controllers or PAPER_LAWS
    return [Case(c, gains_label(g), g, s, opts.duration) for s in opts.scenarios for g in opts.gains for c in names]


def complexity_of(args: tuple[str, int]) -> tuple[dict[str, Any], list[dict]]:
    """Measured cost per step of every law for one gain set: (its deterministic part for
    results.json: operation counts and bytes, not µs; the measure() rows for the table)."""
    from emulator.bench.paper import PAPER_LAWS
    from firmware_model.complexity import measure

    gains, steps = args
    rows = [measure(n, steps=steps, controller_cfg={"gains": gains}, count_steps=min(steps, 300), repeats=1)
            for n in PAPER_LAWS]  # fmt: skip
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

    from emulator.run.orchestrator import RunOptions, run
    from emulator.study.cases import load_case_scenario, reduce_run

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


def _figure_job(args: tuple[str, Any, Path, str]) -> Path | None:
    """One figure (matplotlib in a worker): (kind, its data, the folder, its name)."""
    from emulator.bench import figures, study_figures

    kind, data, out, name = args
    if kind == "scenario":
        return figures.figure(data[0], data[1], out, name)
    if kind == "controller":
        return figures.controller_figure(data, name, out / f"controller_{name}.png")
    if kind == "sliding":
        return figures.sliding_figure(data, name, out / f"sliding_{name}.png")
    if kind == "pareto":
        return study_figures.pareto_figure(data, out / "pareto.png")
    if kind == "heldout":
        return study_figures.heldout_figure(data, name, out / f"heldout_{name.replace('.', '_')}.png")
    if kind == "robustness":
        return study_figures.robustness_figure(data, out / "robustness.png")
    if kind == "memory":
        return study_figures.memory_figure(data[0], data[1], out / "fosmc_memory.png")
    raise ValueError(f"unknown figure kind {kind!r}")


def _light(results: list[CaseResult]) -> list[CaseResult]:
    """The results with their signals in float32 (what a plot can show; half the data to send)."""
    import numpy as np

    return [CaseResult(r.case, r.metrics, {k: v.astype(np.float32) for k, v in r.signals.items()}) for r in results]


def _recording_job(args: tuple[list[CaseResult], Path]) -> Path:
    from viz.multi import write_grouped_comparison

    results, path = args
    groups: dict[str, dict[str, dict]] = {}
    for r in results:
        groups.setdefault(f"{r.case.scenario_name}/{r.case.gains}", {})[r.case.controller] = r.signals
    return write_grouped_comparison(path, groups, title="pmsm-hil bench: the paper's six controllers")


def paper_jobs(cases: list[Case]) -> list[Any]:
    """The paper stage as engine jobs: signals kept, term shares on the disturbed case."""
    from emulator.study.jobs import RunJob

    jobs = []
    for c in cases:
        ov: dict[str, Any] = {"controller.name": c.controller, "controller.gains": c.gains_spec}
        if c.duration is not None:
            ov["duration"] = c.duration
        jobs.append(RunJob(c.scenario, ov, c.gains, signals=True, shares=c.scenario_name == "paper_dist",
                           tags={"stage": "paper"}))  # fmt: skip
    return jobs


def _training(opts: BenchOptions) -> tuple[list[str], dict[str, Any] | None]:
    """The tuned set's training scenarios and protocol (its gains file's header)."""
    from emulator.bench.assumptions import tuned_protocol
    from firmware_model.gain_sets import GAINS_DIR

    proto = tuned_protocol(GAINS_DIR / "tuned.yaml") if "tuned" in opts.gains else None
    names: list[str] = list((proto or {}).get("scenarios") or [])
    for law in (proto or {}).get("controllers", {}).values():
        names += [s for s in law.get("scenarios", []) if s not in names]
    return names or list(DEFAULT_SCENARIOS), proto


def disjointness(training: list[str], heldout_jobs: list[Any]) -> dict[str, Any]:
    """The content signatures of the training scenarios and of every held-out draw, and whether any
    held-out draw is a training scenario (emulator/bench/suite.py signature)."""
    from emulator.bench.suite import signature
    from emulator.run.scenario import load_scenario

    train = {s: signature(load_scenario(s)) for s in training}
    held: dict[str, str] = {}
    for j in heldout_jobs:
        key = f"{j.tags['heldout']}/{j.tags['rep']}"
        if key not in held:
            held[key] = signature(load_scenario(j.scenario, j.overrides))
    common = sorted(set(train.values()) & set(held.values()))
    return {"training": train, "heldout": held, "disjoint": not common, "shared": common}


def run_bench(opts: BenchOptions) -> Path:
    """Run the benchmark and write its report folder; returns the folder."""
    import time

    from tqdm import tqdm

    from emulator.bench import experiments, heldout, report
    from emulator.bench.float_loop import float_row
    from emulator.bench.paper import PAPER_LAWS
    from emulator.study.engine import open_engine
    from emulator.study.jobs import run_job
    from emulator.study.pareto import ParetoOptions, ParetoStudy, pareto_fronts
    from firmware_model import gain_set
    from firmware_model.complexity import format_paper_table

    t_start = time.time()
    out = opts.out
    cases = cases_of(opts)
    scens = list(dict.fromkeys(c.scenario_name for c in cases))
    names = tuple(opts.controllers or PAPER_LAWS)
    labels = tuple(gains_label(g) for g in opts.gains)
    study_sets = tuple(g for g in opts.gains if g in DEFAULT_SETS) or ("paper",)
    ext_jobs: list[Any] = []
    held_jobs: list[Any] = []
    float_jobs: list[Any] = []
    studies: list[ParetoStudy] = []
    training, protocol = _training(opts)
    if not opts.quick:
        from emulator.bench.robustness import robustness_jobs

        ext_jobs = experiments.experiment_jobs(study_sets, opts.duration)
        ext_jobs += robustness_jobs(names, tuple(opts.gains), opts.duration)
        from emulator.run.scenario import load_scenario

        nominal = load_scenario("paper_dist").motor.model_dump()
        held_jobs = heldout.heldout_jobs(names, tuple(opts.gains), opts.reps, opts.seed, nominal, opts.duration)
        float_jobs = experiments.float_jobs(study_sets, opts.duration)
        from emulator.run.scenario import resolve_scenario_path

        train_path = str(resolve_scenario_path(PARETO_SCENARIO))
        paper_g, tuned_g = gain_set("paper"), gain_set("tuned")
        studies = [ParetoStudy(ParetoOptions(n, (train_path,), tuned_g[n], anchors=(paper_g[n],), population=opts.population,
                                             generations=opts.generations, seed=opts.seed,
                                             duration=opts.duration or PARETO_DURATION_S))
                   for n in names]  # fmt: skip
    n_runs = (0 if opts.realtime else len(cases)) + len(ext_jobs) + len(held_jobs) + len(float_jobs)
    n_runs += sum(s.opts.population * s.opts.generations for s in studies)
    with open_engine(opts.workers, opts.scheduler) as engine:  # reached (or refused) before anything is written
        out.mkdir(parents=True, exist_ok=True)
        with tqdm(total=n_runs, desc="bench", unit="run", disable=not opts.progress, leave=False) as bar:
            if opts.realtime:
                results = run_realtime(cases, out, opts.progress)
            else:
                res = engine.run(run_job, paper_jobs(cases), bar)
                results = [CaseResult(c, r["metrics"], r["signals"]) for c, r in zip(cases, res, strict=True)]
            rows_x = [r["metrics"] for r in engine.run(run_job, ext_jobs + held_jobs, bar)]
            floats = [r["metrics"] for r in engine.run(float_row, float_jobs, bar)]
            fronts = pareto_fronts(studies, engine, bar) if studies else []
        cost_res = engine.run(complexity_of, [(g, opts.complexity_steps) for g in opts.gains])
        cost = {gains_label(g): c for g, c in zip(opts.gains, cost_res, strict=True)}
        stage_rows: dict[str, list[dict[str, Any]]] = {}
        for r in rows_x:
            stage_rows.setdefault(r["stage"], []).append(r)
        held_rows = stage_rows.pop("heldout", [])
        agg = heldout.aggregate(held_rows)
        light = _light(results)
        fig_jobs: list[tuple[str, Any, Path, str]] = []
        from emulator.bench.figures import FIGURES

        for s in scens:
            sel = [r for r in light if r.case.scenario_name == s]
            fig_jobs += [("scenario", (sel, s), out, w) for w, _ in FIGURES]
        for n in names:
            fig_jobs.append(("controller", [r for r in light if r.case.controller == n], out, n))
        if "paper_dist" in scens:
            fig_jobs.append(("sliding", [r for r in light if r.case.scenario_name == "paper_dist"], out, "paper_dist"))
        if fronts:
            fig_jobs.append(("pareto", fronts, out, "pareto"))
        for key, *_ in heldout.METRICS if agg else ():
            fig_jobs.append(("heldout", agg, out, key))
        if stage_rows.get("robustness"):
            fig_jobs.append(("robustness", stage_rows["robustness"], out, "robustness"))
        if stage_rows.get("memory"):
            mem_rows = stage_rows["memory"] + [r.metrics for r in results if r.case.controller == "fractional"
                                               and r.metrics.get("memory") is not None]  # fmt: skip
            fig_jobs.append(("memory", (mem_rows, floats), out, "memory"))
        paths = engine.run(_figure_job, fig_jobs)
        if opts.recording:
            engine.run(_recording_job, [(results, out / "comparison.rrd")])
        where = engine.where
    figures = [p for p in paths if p is not None]
    stable = {g: c[0] for g, c in cost.items()}
    complexity_md = format_paper_table({g: c[1] for g, c in cost.items()})
    matrix = {
        "controllers": list(names),
        "gains": list(labels),
        "gains_sources": list(opts.gains),
        "scenarios": scens,
        "duration_s": opts.duration,
        "realtime": opts.realtime,
        "quick": opts.quick,
        "seed": opts.seed,
        "reps": opts.reps,
        "engine": ("the real pair over the bus" if opts.realtime else "lockstep on the loopback bus") + f", {where}",
    }
    study = {
        "training": training,
        "protocol": protocol,
        "heldout_scenarios": heldout.scenario_list() if held_jobs else [],
        "split": disjointness(training, held_jobs) if held_jobs else None,
        "heldout_rows": held_rows,
        "heldout_summary": agg,
        "experiments": stage_rows,
        "float_reference": floats,
        "pareto": fronts,
    }
    ctx = report.context(results, study, stable)
    data = json_safe(report.results_json(results, matrix, stable, study, ctx))
    report.write_json(out / "results.json", data)
    report.write_csv(out / "results.csv", [*data["runs"], *held_rows, *(r for rs in stage_rows.values() for r in rs), *floats])
    when = time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime(t_start))
    total = len(cases) + n_runs - (0 if opts.realtime else len(cases))
    header = (f"# pmsm-hil bench: the paper's six controllers, and which is better at what\n\nGenerated {when} by "
              f"`{opts.command}` ({matrix['engine']}; {total} runs in {time.time() - t_start:.0f} s: the paper's "
              f"{len(cases)} ({', '.join(matrix['controllers'])} × gains {', '.join(labels)} × {', '.join(scens)})"
              + ("" if opts.quick else f", {len(ext_jobs) + len(float_jobs)} experiments, {len(held_jobs)} held-out, "
                 f"{sum(s.opts.population * s.opts.generations for s in studies)} for the Pareto fronts") + ").")  # fmt: skip
    md = report.report_markdown(results, matrix, complexity_md, figures, header, study, ctx)
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "report.html").write_text(report.report_html(md, out), encoding="utf-8")
    return out
