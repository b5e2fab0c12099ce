"""The ``pmsm-hil`` command line.

    pmsm-hil run SCENARIO [--controller NAME] [--gains paper|tuned|FILE] [--duration S]
                          [--interface I --channel C] [--lockstep] [--viz save|live|off] [--out DIR]
    pmsm-hil replay RUN_DIR       lockstep replay of a real-time run; says whether it is bit-exact
    pmsm-hil view RUN_DIR         open the run's recording.rrd in the Rerun viewer
    pmsm-hil complexity           measured cost of each controller beside the paper's table
    pmsm-hil check SCENARIO       validate a scenario file and print it resolved, gains with units
    pmsm-hil doctor               undo what a killed run left (CPU isolation, kernel knobs, shared memory)
    pmsm-hil bench [--gains …] [--scenarios …] [--controllers …] [--realtime] [--workers N] [--out DIR]
                                  the paper's benchmark: every controller × gain set × scenario, a report
    pmsm-hil tune CONTROLLER [--trials N] [--seed S] [--sampler …] [--start …] [--cost …] [--workers N |
                  --scheduler ADDRESS] [--storage URL] [--out DIR]   gains for a stated cost (Optuna, Dask)
    pmsm-hil sweep SCENARIO --vary KEY=LO:HI:N [--monte-carlo N] [--controllers …] [--gains …] [--out DIR]
                                  robustness: the plant varied, the firmware nominal
    pmsm-hil timing [--seconds S] [--period-us P] [--interface I --channel C] [--pair SCENARIO]
                                  is this machine and bus fit for the loop? machine, floors, bus, pair

Bad input (scenario, flags, bus) prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from emulator.run.outdir import OutputError, OutputGuard, claim_out_dir
from emulator.run.scenario import ScenarioError, load_scenario, shipped_scenarios
from emulator.runtime.exit_status import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OUTPUT
from firmware_model.params import CONTROLLER_NAMES

CONTROLLERS = CONTROLLER_NAMES
T = TypeVar("T")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2 (argparse's own convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="pmsm-hil",
        description="Real-time PMSM speed-control emulator pair: plant + fixed-point sliding-mode firmware over CAN.",
    )
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scenario: plant, controller and viz as separate processes")
    r.add_argument("scenario", help=f"scenario file or shipped name ({', '.join(shipped_scenarios())})")
    r.add_argument("--controller", choices=CONTROLLERS, help="override the scenario's controller")
    _gains_flag(r)
    r.add_argument("--duration", type=float, metavar="S", help="override the run length [s]")
    r.add_argument("--interface", help="python-can interface (default: scenario, python-can config, then "
                   "socketcan/vcan0 if up, else unixcan)")  # fmt: skip
    r.add_argument("--channel", help="python-can channel (e.g. vcan0, pmsm0)")
    r.add_argument("--lockstep", action="store_true", help="one process, no pacing, python-can virtual bus")
    r.add_argument("--viz", choices=("save", "live", "off"), default="save",
                   help="save: recording.rrd (default); live: viewer or gRPC server + recording; off")  # fmt: skip
    r.add_argument(
        "--out", type=Path, default=Path("runs"), help="parent folder of the run folder (default runs/)"
    )
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any scenario key, e.g. --set realtime.spin_us=30 (YAML value)")  # fmt: skip
    r.add_argument("--bus-log", default="blf", metavar="FORMATS",
                   help="traffic log formats, comma-separated: blf (default), asc, log (candump -l)")  # fmt: skip
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--verbose", action="store_true", help="print every counter of the run, not only the faults the verdict names")
    r.add_argument("--wait", action="store_true",
                   help="if another real-time run holds this run's CPUs, wait for it to end (default: refuse)")  # fmt: skip
    r.add_argument("--fail-on-faults", choices=("auto", "always", "never"), default="auto",
                   help="exit 1 for a run completed with faults: auto (default) when a real-time run has one "
                        "beyond its threshold, always, or never (see the README's exit statuses)")  # fmt: skip

    rp = sub.add_parser("replay", help="replay a real-time run in lockstep and compare bit for bit")
    rp.add_argument("run_dir", type=Path)

    v = sub.add_parser("view", help="open a run's recording in the Rerun viewer")
    v.add_argument("run_dir", type=Path)

    c = sub.add_parser("complexity", help="measured cost of each controller per step, beside the paper's table")
    c.add_argument("--steps", type=int, default=20000, help="steps timed per controller (default 20000)")
    c.add_argument("--gains", default="paper,tuned", metavar="SETS",
                   help="comma-separated gain sets or files (default paper,tuned)")  # fmt: skip

    b = sub.add_parser("bench", help="the paper's benchmark: every controller × gain set × scenario, one report")
    b.add_argument("--gains", default="paper,tuned", metavar="SETS",
                   help="comma-separated gain sets or gains files (default paper,tuned)")  # fmt: skip
    b.add_argument("--scenarios", default="paper_nodist,paper_dist", metavar="NAMES",
                   help="comma-separated scenarios (shipped names or files; default paper_nodist,paper_dist; "
                        "paper_dist_reversed is the load reversal the paper leaves open)")  # fmt: skip
    b.add_argument("--controllers", default="all", metavar="NAMES", help="comma-separated, or all: the paper's laws")
    b.add_argument("--realtime", action="store_true", help="run each as the real pair over the bus (one after the other)")
    b.add_argument("--workers", type=int, default=0, help="Dask worker processes of the local cluster (default: the CPUs)")
    b.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the Dask cluster at this address (e.g. tcp://127.0.0.1:8786) instead of a local one")  # fmt: skip
    b.add_argument("--quick", action="store_true",
                   help="the paper stage only (6 laws × 2 gain sets × 2 scenarios): no experiments, held-out, Pareto")  # fmt: skip
    b.add_argument("--seed", type=int, default=1, help="seed of the Monte-Carlo draws and the Pareto studies (default 1)")
    b.add_argument("--reps", type=int, default=8, help="Monte-Carlo draws per held-out scenario (default 8)")
    b.add_argument("--population", type=int, default=12, help="Pareto: trials per NSGA-II generation (default 12)")
    b.add_argument("--generations", type=int, default=6, help="Pareto: NSGA-II generations (default 6)")
    b.add_argument("--duration", type=float, metavar="S", help="override every scenario's length [s]")
    b.add_argument("--out", type=Path, default=None, help="report folder (default runs/bench-<time>)")
    b.add_argument("--no-recording", action="store_true", help="skip comparison.rrd")
    b.add_argument("--quiet", action="store_true", help="no progress bar")

    t = sub.add_parser("tune", help="tune one law's gains for a stated cost (Optuna; runs on Dask)")
    t.add_argument("controller", choices=CONTROLLERS)
    t.add_argument("--scenarios", default="paper_nodist,paper_dist", metavar="NAMES",
                   help="comma-separated scenarios the cost sums over (default paper_nodist,paper_dist)")  # fmt: skip
    t.add_argument("--cost", default="paper", metavar="NAME|FILE",
                   help="paper (default: ISE and IAE over their bounds, overshoot > 2 %%, chattering, time at ±Imax), "
                        "smooth, or a YAML file of weights")  # fmt: skip
    t.add_argument("--trials", type=int, default=40, help="trials in the study, the start's included (default 40)")
    t.add_argument("--seed", type=int, default=1, help="the study's seed (default 1)")
    t.add_argument("--sampler", choices=("cmaes", "tpe", "random"), default="cmaes", help="Optuna sampler (default cmaes)")
    t.add_argument("--start", default="paper", metavar="SET|FILE",
                   help="gains the search starts from: paper (default: the paper's table), tuned, or a gains file")  # fmt: skip
    t.add_argument("--params", default=None, metavar="NAMES",
                   help="comma-separated parameters to search (default every searchable one; the rest keep the start's)")  # fmt: skip
    t.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter on the start gains and keep it out of the search, e.g. --fix anti_windup=true")  # fmt: skip
    t.add_argument("--batch", type=int, default=8, help="trials asked and told together (default 8; the results depend on it)")
    t.add_argument("--duration", type=float, metavar="S", help="override every scenario's length [s]")
    _engine_flags(t)
    t.add_argument("--storage", metavar="URL",
                   help="Optuna storage: sqlite:///FILE, another SQLAlchemy URL, or journal:FILE (default OUT/study.db)")  # fmt: skip
    t.add_argument("--out", type=Path, default=None, help="output folder (default runs/tune-<controller>-<time>)")
    t.add_argument("--merge-into", type=Path, metavar="FILE", help="also put the tuned gains into this gains file")
    t.add_argument("--quiet", action="store_true", help="no progress bar")

    sw = sub.add_parser("sweep", help="robustness: the plant varied over a grid or Monte-Carlo, the firmware nominal")
    sw.add_argument("scenario", help="scenario file or shipped name")
    sw.add_argument("--controllers", default="all", metavar="NAMES", help=f"comma-separated, or all: {', '.join(CONTROLLERS)}")
    sw.add_argument("--gains", default="tuned", metavar="SETS", help="comma-separated gain sets or gains files (default tuned)")
    sw.add_argument("--vary", action="append", default=[], metavar="KEY=LO:HI:N",
                    help="a plant key over N grid points (repeat for a grid over several); with --monte-carlo KEY=LO:HI")  # fmt: skip
    sw.add_argument("--monte-carlo", type=int, default=0, metavar="N", help="N seeded uniform draws instead of a grid")
    sw.add_argument("--seed", type=int, default=1, help="the Monte-Carlo seed (default 1)")
    sw.add_argument("--duration", type=float, metavar="S", help="override the scenario's length [s]")
    _engine_flags(sw)
    sw.add_argument("--out", type=Path, default=None, help="output folder (default runs/sweep-<scenario>-<time>)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")

    tm = sub.add_parser("timing", help="is this machine and bus fit for a 100 µs loop? machine, floor, bus, pair")
    tm.add_argument("--seconds", type=float, default=10.0, help="each measurement [s] (default 10)")
    tm.add_argument("--period-us", type=float, default=100.0, help="the loop's period [µs] (default 100)")
    tm.add_argument("--interface", help="python-can interface of the bus stage (default socketcan/vcan0 if up, else unixcan)")
    tm.add_argument("--channel", help="its channel (e.g. vcan0)")
    tm.add_argument("--cpus", default="", metavar="LIST", help="comma-separated CPUs to measure (default: all allowed)")
    tm.add_argument("--pair", metavar="SCENARIO", help="also run this scenario as the real pair, beside the floors")
    tm.add_argument("--out", type=Path, default=None, help="report folder (default runs/timing-<time>)")
    tm.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("doctor", help="find and undo what a killed run left: CPU isolation, kernel knobs, shared memory")

    ck = sub.add_parser("check", help="validate a scenario and print it fully resolved")
    ck.add_argument("scenario")
    ck.add_argument("--controller", choices=CONTROLLERS, help="override the scenario's controller")
    _gains_flag(ck)
    ck.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override any scenario key")
    ck.add_argument("--duration", type=float, metavar="S", help=argparse.SUPPRESS)
    return ap


def _engine_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=0, help="worker processes of the local Dask cluster (default: the CPUs)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at this address (tcp://host:port) instead")


def _items(text: str, flag: str) -> list[str]:
    out = [x.strip() for x in text.split(",") if x.strip()]
    if not out:
        raise ScenarioError(f"{flag} {text!r}: name at least one")
    return out


def _controllers(text: str, allowed: tuple[str, ...] = CONTROLLERS, why: str = "") -> list[str]:
    """--controllers: comma-separated names among ``allowed`` (``why``: what a known controller
    left out of them is not), or all of them."""
    ctrls = _items(text, "--controllers")
    if ctrls == ["all"]:
        return list(allowed)
    bad = [c for c in ctrls if c not in allowed]
    if bad:
        what = f"{bad[0]!r} is not {why}" if bad[0] in CONTROLLERS else f"unknown controller {bad[0]!r}"
        raise ScenarioError(f"--controllers: {what}; allowed: all, {', '.join(allowed)}")
    twice = [c for c in dict.fromkeys(ctrls) if ctrls.count(c) > 1]
    if twice:
        raise ScenarioError(f"--controllers {text}: {twice[0]!r} is named twice")
    return ctrls


def _check_duration(duration: float | None) -> None:
    if duration is not None and not 0.0 < duration <= 3600.0:
        raise ScenarioError(f"--duration {duration}: must be in (0, 3600] s")


def _engine_args(args: argparse.Namespace) -> None:
    if args.workers < 0:
        raise ScenarioError(f"--workers {args.workers}: must be 0 (the CPUs) or more")
    if args.scheduler and args.workers:
        raise ScenarioError("--workers sets the local cluster's size; with --scheduler the cluster's own workers run the jobs")


def _writing_into(out: Path, work: Callable[[], T], keep: tuple[str, ...] = ()) -> T:
    """Run a study verb's ``work`` into its output folder ``out``, made and proved writable first:
    a write error leaves nothing it made but the files named in ``keep`` (what was measured); late
    bad input (an engine that cannot be reached, a storage made with other settings) leaves nothing
    it made; an interrupt keeps what is done. Raises OutputError (status 4) for the folder, the
    verb's own errors otherwise."""
    guard = OutputGuard(out, claim_out_dir(out), keep)
    with guard:
        try:
            return work()
        except (KeyboardInterrupt, OSError):
            raise
        except BaseException:
            guard.discard_new(keep=set())
            raise


def _gains_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gains", metavar="SET|FILE",
                   help="gain set: tuned (default), paper (the paper's Table tab:ctrl_tuning_values) or a gains file")  # fmt: skip


def _yaml_value(text: str):
    """A --set value as YAML reads it (1e12 is a number, as in YAML 1.2)."""
    from firmware_model.yaml_io import load_yaml

    return load_yaml(text)


def _overrides(args: argparse.Namespace) -> dict:
    import yaml

    from firmware_model.yaml_io import yaml_problem

    ov: dict = {}
    for item in args.set:
        if "=" not in item:
            raise ScenarioError(f"--set {item}: expected KEY=VALUE, e.g. --set duration=2")
        key, val = item.split("=", 1)
        try:
            ov[key.strip()] = _yaml_value(val)
        except yaml.YAMLError as exc:
            raise ScenarioError(f"--set {item}: {yaml_problem(exc)}") from None
    if args.controller:
        ov["controller.name"] = args.controller
    if getattr(args, "gains", None) is not None:
        if not args.gains.strip():
            raise ScenarioError(f"--gains '': name a gain set ({', '.join(_builtin_sets())}) or a gains file")
        ov = {"controller.gains": _gains_spec(args.gains), **ov}
    if args.duration is not None:
        ov["duration"] = args.duration
    return ov


def _builtin_sets() -> tuple[str, ...]:
    from firmware_model import BUILTIN_SETS

    return tuple(BUILTIN_SETS)


def _gains_spec(value: str) -> str:
    """A set name as given; a gains file as an absolute path (it is relative to the caller's cwd)."""
    from firmware_model import BUILTIN_SETS

    if value in BUILTIN_SETS:
        return value
    p = Path(value).expanduser()
    if not p.is_file():
        raise ScenarioError(f"--gains {value}: not a gain set ({', '.join(BUILTIN_SETS)}) nor a gains file")
    return str(p.resolve())


def cmd_run(args: argparse.Namespace) -> int:
    from emulator.run.orchestrator import BadInput, RunOptions, run

    sc = load_scenario(args.scenario, _overrides(args))
    logs = tuple(f.strip() for f in args.bus_log.split(",") if f.strip())
    bad = [f for f in logs if f not in ("blf", "asc", "log")]
    if bad or not logs:
        raise ScenarioError(f"--bus-log {args.bus_log}: allowed formats are blf, asc, log (comma-separated)")
    opts = RunOptions(interface=args.interface, channel=args.channel, lockstep=args.lockstep, viz=args.viz,
                      out=args.out, progress=not args.quiet, bus_logs=logs, fail_on_faults=args.fail_on_faults, wait=args.wait)  # fmt: skip
    try:
        out = run(sc, opts)
    except BadInput as exc:
        print(f"pmsm-hil: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    console = out.summary.get("console_verbose" if args.verbose else "console", "")
    if console:
        print(console)
    else:  # nothing was recorded (the run failed before its first tick)
        print(f"status: {out.message}")
    print(f"run folder: {out.run_dir}")
    if (out.run_dir / "recording.rrd").exists():
        print(f"view: pmsm-hil view {out.run_dir}")
    if out.status:
        print(f"pmsm-hil: {out.message}", file=sys.stderr)
    return out.status


def cmd_replay(args: argparse.Namespace) -> int:
    from emulator.run.replay import replay_run

    return replay_run(args.run_dir)


def cmd_view(args: argparse.Namespace) -> int:
    from viz.view import view

    return int(view(args.run_dir) or 0)


def cmd_complexity(args: argparse.Namespace) -> int:
    from firmware_model.complexity import format_paper_table, format_table, measure

    if args.steps < 10:
        raise ScenarioError(f"--steps {args.steps}: must be at least 10")
    sets = [_gains_spec(g.strip()) for g in args.gains.split(",") if g.strip()]
    if not sets:
        raise ScenarioError("--gains: name at least one gain set or file")
    results: dict[str, list[dict]] = {}
    for spec in sets:
        label = Path(spec).name if spec not in ("paper", "tuned") else spec
        try:
            results[label] = [measure(n, steps=args.steps, controller_cfg={"gains": spec}) for n in CONTROLLERS]
        except ValueError as exc:
            raise ScenarioError(f"--gains {spec}: {exc}") from None
        print(f"== gain set {label}")
        print(format_table(results[label]))
        print()
    print(format_paper_table(results))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    import time

    from emulator.bench import BenchOptions, run_bench
    from emulator.bench.paper import PAPER_LAWS
    from emulator.run.scenario import resolve_scenario_path

    gains = tuple(_gains_spec(g) for g in _items(args.gains, "--gains"))
    scenarios = tuple(str(resolve_scenario_path(s)) for s in _items(args.scenarios, "--scenarios"))
    ctrls = _controllers(args.controllers, PAPER_LAWS, "one of the paper's laws, which the benchmark compares")
    if args.workers < 0:
        raise ScenarioError(f"--workers {args.workers}: must be 0 (the CPUs) or more")
    for flag, v, lo in (("--reps", args.reps, 2), ("--population", args.population, 4), ("--generations", args.generations, 1),
                        ("--seed", args.seed, 0)):  # fmt: skip
        if v < lo:
            raise ScenarioError(f"{flag} {v}: must be {lo} or more")
    if args.scheduler:
        from emulator.study.engine import EngineError, check_scheduler_address

        try:
            check_scheduler_address(args.scheduler)
        except EngineError as exc:
            raise ScenarioError(str(exc)) from None
    _check_duration(args.duration)
    # every case must load: refuse a bad scenario or gain set before running anything
    for s in scenarios:
        for g in gains:
            for c in ctrls:
                ov = {"controller.name": c, "controller.gains": g, **({"duration": args.duration} if args.duration else {})}
                load_scenario(s, ov)
    out = args.out or Path("runs") / time.strftime("bench-%Y%m%d-%H%M%S")
    opts = BenchOptions(gains=gains, scenarios=scenarios, controllers=tuple(ctrls), realtime=args.realtime,
                        workers=args.workers, scheduler=args.scheduler, out=out, duration=args.duration,
                        progress=not args.quiet, recording=not args.no_recording, quick=args.quick, seed=args.seed,
                        reps=args.reps, population=args.population, generations=args.generations,
                        command="pmsm-hil bench " + " ".join(sys.argv[2:]))  # fmt: skip
    from emulator.study.engine import EngineError

    try:
        folder = _writing_into(out, lambda: run_bench(opts))
    except EngineError as exc:
        raise ScenarioError(str(exc)) from None
    print(f"report: {folder / 'report.md'} (and report.html, results.json, results.csv, figures"
          f"{', comparison.rrd' if opts.recording else ''})")  # fmt: skip
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    import time

    from emulator.run.scenario import resolve_scenario_path
    from emulator.study.cost import CostError, load_cost
    from emulator.study.engine import EngineError
    from emulator.study.tune import TuneError, tune
    from emulator.study.tune_data import TuneOptions

    _engine_args(args)
    if args.storage is not None and not args.storage.strip():
        raise ScenarioError("--storage '': name an Optuna storage (sqlite:///FILE, journal:FILE), or leave it out "
                            "for OUT/study.db")  # fmt: skip
    if not 1 <= args.trials <= 100000:
        raise ScenarioError(f"--trials {args.trials}: must be in [1, 100000]")
    if not 1 <= args.batch <= 1000:
        raise ScenarioError(f"--batch {args.batch}: must be in [1, 1000]")
    if not 0 <= args.seed < 2**31:
        raise ScenarioError(f"--seed {args.seed}: must be in [0, 2^31)")
    _check_duration(args.duration)
    scenarios = tuple(str(resolve_scenario_path(s).resolve()) for s in _items(args.scenarios, "--scenarios"))
    start = _gains_spec(args.start)
    for s in scenarios:  # every scenario must load with the start gains before anything runs
        load_scenario(s, {"controller.name": args.controller, "controller.gains": start,
                          **({"duration": args.duration} if args.duration else {})})  # fmt: skip
    try:
        cost = load_cost(args.cost)
    except CostError as exc:
        raise ScenarioError(str(exc)) from None
    params = tuple(_items(args.params, "--params")) if args.params is not None else ()
    fix = {}
    for item in args.fix:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise ScenarioError(f"--fix {item}: expected NAME=VALUE, e.g. --fix anti_windup=true")
        if name.strip() in fix:
            raise ScenarioError(f"--fix {item}: {name.strip()!r} is fixed twice")
        fix[name.strip()] = _yaml_value(value)
    both = [n for n in params if n in fix]
    if both:
        raise ScenarioError(f"--fix {both[0]}=… and --params …{both[0]}…: a fixed parameter is not searched; "
                            "name it in one of them")  # fmt: skip
    twice = [n for n in dict.fromkeys(params) if params.count(n) > 1]
    if twice:
        raise ScenarioError(f"--params {args.params}: {twice[0]!r} is named twice")
    if args.merge_into is not None:
        from emulator.study.tune_report import check_merge_into

        try:
            check_merge_into(args.merge_into)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
    shown = ["pmsm-hil tune", args.controller, f"--trials {args.trials}", f"--seed {args.seed}",
             f"--sampler {args.sampler}", f"--start {args.start}", f"--cost {args.cost}",
             f"--scenarios {args.scenarios}", f"--batch {args.batch}"]  # fmt: skip
    shown += [f"--params {args.params}"] if params else []
    shown += [f"--fix {item.strip()}" for item in args.fix]
    shown += [f"--duration {args.duration:g}"] if args.duration else []
    out = args.out or Path("runs") / time.strftime(f"tune-{args.controller}-%Y%m%d-%H%M%S")
    opts = TuneOptions(controller=args.controller, scenarios=scenarios, cost=cost, out=out, trials=args.trials,
                       seed=args.seed, sampler=args.sampler, start=start, params=params, fix=fix, batch=args.batch,
                       workers=args.workers, scheduler=args.scheduler, storage=args.storage, duration=args.duration,
                       progress=not args.quiet, command=" ".join(shown))  # fmt: skip
    keep = () if args.storage else ("study.db", "study.db-journal", "study.db-wal", "study.db-shm")
    try:
        res = _writing_into(out, lambda: tune(opts), keep)
        if args.merge_into is not None:
            from emulator.study.tune_report import merge_gains

            merge_gains(res, opts, args.merge_into)
    except (TuneError, EngineError) as exc:
        raise ScenarioError(str(exc)) from None
    except KeyboardInterrupt:
        print(f"pmsm-hil: interrupted; the study is kept in {opts.storage or out / 'study.db'}: "
              "the same command resumes it", file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    print(f"best cost {res.best.cost:.4g} (trial {res.best_trial} of {res.trials}, {res.pruned} pruned) "
          f"beside the start's {res.start.cost:.4g} and the paper's {res.paper.cost:.4g}")  # fmt: skip
    print(f"gains: {out / 'gains.yaml'} (and report.md, study.json, the figures; on {res.where})")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    import time

    from emulator.run.scenario import resolve_scenario_path
    from emulator.study.engine import EngineError
    from emulator.study.sweep import sweep
    from emulator.study.sweep_plan import SweepError, SweepOptions, parse_vary

    _engine_args(args)
    if not 0 <= args.monte_carlo <= 100000:
        raise ScenarioError(f"--monte-carlo {args.monte_carlo}: must be in [0, 100000]")
    if not 0 <= args.seed < 2**63:
        raise ScenarioError(f"--seed {args.seed}: must be ≥ 0")
    _check_duration(args.duration)
    if not args.vary:
        raise ScenarioError("--vary: name at least one plant key, e.g. --vary motor.J=0.5e-4:8e-4:5")
    ctrls = _controllers(args.controllers)
    scenario = str(resolve_scenario_path(args.scenario).resolve())
    try:
        varies = tuple(parse_vary(v, bool(args.monte_carlo)) for v in args.vary)
        keys = [v.key for v in varies]
        if len(set(keys)) != len(keys):
            raise SweepError(f"--vary: {next(k for k in keys if keys.count(k) > 1)!r} is varied twice")
        out = args.out or Path("runs") / time.strftime(f"sweep-{Path(scenario).stem}-%Y%m%d-%H%M%S")
        opts = SweepOptions(scenario=scenario, controllers=tuple(ctrls),
                            gains=tuple(_gains_spec(g) for g in _items(args.gains, "--gains")), varies=varies,
                            out=out, monte_carlo=args.monte_carlo, seed=args.seed, workers=args.workers,
                            scheduler=args.scheduler, duration=args.duration, progress=not args.quiet,
                            command="pmsm-hil sweep " + " ".join(sys.argv[2:]))  # fmt: skip
        folder, rows, where = _writing_into(out, lambda: sweep(opts))
    except (SweepError, EngineError) as exc:
        raise ScenarioError(str(exc)) from None
    held = sum(1 for r in rows if r["held"])
    diverged = sum(1 for r in rows if r.get("diverged"))
    print(f"{len(rows)} runs on {where}; {held} hold ±2 % and ±Imax" + (f"; {diverged} diverged" if diverged else ""))
    print(f"report: {folder / 'report.md'} (and results.parquet, the figures)")
    return 0


def cmd_timing(args: argparse.Namespace) -> int:
    import time

    from emulator.timing import TimingCheckError, TimingOptions, check_options, run_timing
    from emulator.timing.bus_timing import BusTimingError
    from emulator.timing.floor import FloorError

    try:
        cpus = tuple(int(c) for c in _items(args.cpus, "--cpus")) if args.cpus else ()
    except ValueError:
        raise ScenarioError(f"--cpus {args.cpus}: comma-separated CPU numbers, e.g. 0,1") from None
    if args.pair:
        load_scenario(args.pair)  # a bad scenario is refused before anything runs
    out = args.out or Path("runs") / time.strftime("timing-%Y%m%d-%H%M%S")
    opts = TimingOptions(seconds=args.seconds, period_us=args.period_us, interface=args.interface, channel=args.channel,
                         cpus=cpus, pair=args.pair, out=out, progress=not args.quiet,
                         command="pmsm-hil timing " + " ".join(sys.argv[2:]))  # fmt: skip
    try:
        check_options(opts)
        status, _ = _writing_into(out, lambda: run_timing(opts))
    except (TimingCheckError, BusTimingError, FloorError) as exc:
        raise ScenarioError(str(exc)) from None
    print(f"report: {out / 'timing-report.md'} (and timing.json, floor-histogram.png, bus-histogram.png)")
    return status


def cmd_check(args: argparse.Namespace) -> int:
    from emulator.run.describe import annotated_scenario

    sc = load_scenario(args.scenario, _overrides(args))
    print(annotated_scenario(sc), end="")
    return 0


def cmd_doctor(args: argparse.Namespace) -> int:
    import os

    from emulator.run.leftovers import clean_leftovers
    from emulator.runtime.isolation import STATE_DIR

    done = clean_leftovers()
    for line in done:
        print(line)
    blind = os.geteuid() != 0 and STATE_DIR.exists() and not os.access(STATE_DIR, os.R_OK | os.X_OK)
    if blind:  # root's records of kernel knobs and CPU isolation: not readable by this user
        print(f"cannot see {STATE_DIR} (root's): a root run's kernel knobs and CPU isolation are not checked; "
              "run pmsm-hil doctor as root for them")  # fmt: skip
    if not done:
        what = "no stale shared memory, sockets or bus locks of yours" if blind else (
            "no CPU isolation left moved, no kernel knob held, no stale shared memory, sockets or bus locks")
        print(f"nothing left by a killed run ({what})")
    return 0


def _interrupted(signum: int, _frame: object) -> None:
    """SIGTERM and SIGHUP end a verb as Ctrl-C does: its own clean-up runs, then one line, 130."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    handlers = {"run": cmd_run, "replay": cmd_replay, "view": cmd_view, "complexity": cmd_complexity,
                "check": cmd_check, "bench": cmd_bench, "doctor": cmd_doctor, "tune": cmd_tune, "sweep": cmd_sweep, "timing": cmd_timing}  # fmt: skip
    # `run` handles these itself, around the run (its folder is written); the other verbs unwind
    previous = {s: signal.signal(s, _interrupted) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        args = build_parser().parse_args(argv)
        return handlers[args.cmd](args)
    except ScenarioError as exc:
        print(f"pmsm-hil: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OutputError as exc:
        print(f"pmsm-hil: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    except KeyboardInterrupt:
        print("pmsm-hil: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


if __name__ == "__main__":
    sys.exit(main())
