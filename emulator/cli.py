"""The ``pmsm-hil`` command line.

    pmsm-hil run SCENARIO [--controller NAME] [--gains paper|tuned|FILE] [--duration S]
                          [--interface I --channel C] [--lockstep] [--viz save|live|off] [--out DIR]
    pmsm-hil replay RUN_DIR       lockstep replay of a real-time run; says whether it is bit-exact
    pmsm-hil view RUN_DIR         open the run's recording.rrd in the Rerun viewer
    pmsm-hil complexity           measured cost of each controller beside the paper's table
    pmsm-hil check SCENARIO       validate a scenario file and print it resolved, gains with units
    pmsm-hil doctor               undo what a killed run left (CPU isolation, shared memory)
    pmsm-hil bench [--gains …] [--scenarios …] [--controllers …] [--realtime] [--workers N] [--out DIR]
                                  the paper's benchmark: every controller × gain set × scenario, a report

Bad input (scenario, flags, bus) prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from emulator.run.scenario import ScenarioError, load_scenario, shipped_scenarios
from firmware_model.params import CONTROLLER_NAMES

CONTROLLERS = CONTROLLER_NAMES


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
    b.add_argument("--controllers", default="all", metavar="NAMES", help=f"comma-separated, or all: {', '.join(CONTROLLERS)}")
    b.add_argument("--realtime", action="store_true", help="run each as the real pair over the bus (one after the other)")
    b.add_argument("--workers", type=int, default=0, help="worker processes for lockstep (default: the CPUs)")
    b.add_argument("--duration", type=float, metavar="S", help="override every scenario's length [s]")
    b.add_argument("--out", type=Path, default=None, help="report folder (default runs/bench-<time>)")
    b.add_argument("--no-recording", action="store_true", help="skip comparison.rrd")
    b.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("doctor", help="find and undo what a killed run left: CPU isolation, shared memory")

    ck = sub.add_parser("check", help="validate a scenario and print it fully resolved")
    ck.add_argument("scenario")
    ck.add_argument("--controller", choices=CONTROLLERS, help="override the scenario's controller")
    _gains_flag(ck)
    ck.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override any scenario key")
    ck.add_argument("--duration", type=float, metavar="S", help=argparse.SUPPRESS)
    return ap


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
    if getattr(args, "gains", None):
        ov = {"controller.gains": _gains_spec(args.gains), **ov}
    if args.duration is not None:
        ov["duration"] = args.duration
    return ov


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
    from emulator.run.orchestrator import EXIT_OUTPUT, BadInput, RunOptions, run
    from emulator.run.runfolder import OutputError

    sc = load_scenario(args.scenario, _overrides(args))
    logs = tuple(f.strip() for f in args.bus_log.split(",") if f.strip())
    bad = [f for f in logs if f not in ("blf", "asc", "log")]
    if bad or not logs:
        raise ScenarioError(f"--bus-log {args.bus_log}: allowed formats are blf, asc, log (comma-separated)")
    opts = RunOptions(interface=args.interface, channel=args.channel, lockstep=args.lockstep, viz=args.viz,
                      out=args.out, progress=not args.quiet, bus_logs=logs, fail_on_faults=args.fail_on_faults)  # fmt: skip
    try:
        out = run(sc, opts)
    except BadInput as exc:
        print(f"pmsm-hil: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"pmsm-hil: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    print(out.summary.get("console", ""))
    print(f"run folder: {out.run_dir}")
    if out.status:
        print(f"pmsm-hil: {out.message}", file=sys.stderr)
    else:
        print(f"status: {out.message}")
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
    from emulator.run.scenario import resolve_scenario_path

    def items(text: str, flag: str) -> list[str]:
        out = [x.strip() for x in text.split(",") if x.strip()]
        if not out:
            raise ScenarioError(f"{flag} {text!r}: name at least one")
        return out

    gains = tuple(_gains_spec(g) for g in items(args.gains, "--gains"))
    scenarios = tuple(str(resolve_scenario_path(s)) for s in items(args.scenarios, "--scenarios"))
    ctrls = items(args.controllers, "--controllers")
    if ctrls == ["all"]:
        ctrls = list(CONTROLLERS)
    bad = [c for c in ctrls if c not in CONTROLLERS]
    if bad:
        raise ScenarioError(f"--controllers: unknown controller {bad[0]!r}; allowed: all, {', '.join(CONTROLLERS)}")
    if args.workers < 0:
        raise ScenarioError(f"--workers {args.workers}: must be 0 (the CPUs) or more")
    if args.duration is not None and not 0.0 < args.duration <= 3600.0:
        raise ScenarioError(f"--duration {args.duration}: must be in (0, 3600] s")
    # every case must load: refuse a bad scenario or gain set before running anything
    for s in scenarios:
        for g in gains:
            for c in ctrls:
                ov = {"controller.name": c, "controller.gains": g, **({"duration": args.duration} if args.duration else {})}
                load_scenario(s, ov)
    out = args.out or Path("runs") / time.strftime("bench-%Y%m%d-%H%M%S")
    opts = BenchOptions(gains=gains, scenarios=scenarios, controllers=tuple(ctrls), realtime=args.realtime,
                        workers=args.workers, out=out, duration=args.duration, progress=not args.quiet,
                        recording=not args.no_recording, command="pmsm-hil bench " + " ".join(sys.argv[2:]))  # fmt: skip
    folder = run_bench(opts)
    print(f"report: {folder / 'report.md'} (and report.html, results.json, results.csv, figures"
          f"{', comparison.rrd' if opts.recording else ''})")  # fmt: skip
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from emulator.run.describe import annotated_scenario

    sc = load_scenario(args.scenario, _overrides(args))
    print(annotated_scenario(sc), end="")
    return 0


def cmd_doctor(args: argparse.Namespace) -> int:
    from emulator.run.leftovers import clean_leftovers

    done = clean_leftovers()
    for line in done:
        print(line)
    if not done:
        print("nothing left by a killed run (no CPU isolation left moved, no stale shared memory or sockets)")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handlers = {"run": cmd_run, "replay": cmd_replay, "view": cmd_view, "complexity": cmd_complexity,
                "check": cmd_check, "bench": cmd_bench, "doctor": cmd_doctor}  # fmt: skip
    try:
        return handlers[args.cmd](args)
    except ScenarioError as exc:
        print(f"pmsm-hil: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pmsm-hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
