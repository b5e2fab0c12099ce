"""µs per controller step of the six fixed-point controllers (pure Python ints, this machine).

Replays the benchmark scenario (73.3 rad/s step, 1.2 N·m load from mid-run; closed around the
float twin on a simple mechanical plant, quantised to the bus formats) into each fixed-point
controller and times every ``step`` call with time.perf_counter_ns (GC off, timer cost
subtracted). Prints the median, p99 and max, and checks the goals: ≤ 15 µs median per step for
five controllers, ≤ 40 µs for the fractional-order one.

    .venv/bin/python benchmarks/controller_step.py --steps 20000
"""

from __future__ import annotations

import argparse
import json
import sys

from firmware_model import CONTROLLER_NAMES
from firmware_model.complexity import DEFAULT_MOTOR, input_sequence, time_steps
from firmware_model.factory import make_controller

GOAL_US = {name: (40.0 if name == "fractional" else 15.0) for name in CONTROLLER_NAMES}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="samples per controller (default 20000)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the samples (default 3)")
    ap.add_argument("--controllers", nargs="+", choices=CONTROLLER_NAMES, default=list(CONTROLLER_NAMES))
    ap.add_argument("--no-eso", action="store_true", help="time the controllers with the ESO disabled")
    ap.add_argument("--gains", default="tuned", help="gain set: tuned (default), paper or a gains file")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = ap.parse_args(argv)
    if args.steps < 10 or args.repeats < 1:
        ap.error("--steps must be >= 10 and --repeats >= 1")
    cfg = {"eso": {"enabled": not args.no_eso}, "gains": args.gains}
    rows = {}
    for name in args.controllers:
        seq = input_sequence(name, args.steps, cfg, DEFAULT_MOTOR)
        ctrl = make_controller(name, cfg, DEFAULT_MOTOR, 1e-4, 10.0)
        rows[name] = time_steps(ctrl, seq, args.repeats)
        rows[name]["goal_us"] = GOAL_US[name]
        rows[name]["ok"] = rows[name]["us_median"] <= GOAL_US[name]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        eso = "off" if args.no_eso else "on"
        print(f"controller step time, {args.steps} samples x {args.repeats}, ESO {eso}")
        print(f"{'controller':<16}{'median µs':>10}{'p99 µs':>9}{'max µs':>9}{'goal µs':>9}  ok")
        for name, r in rows.items():
            print(
                f"{name:<16}{r['us_median']:>10.2f}{r['us_p99']:>9.2f}{r['us_max']:>9.1f}"
                f"{r['goal_us']:>9.0f}  {'yes' if r['ok'] else 'NO'}"
            )
        ov = next(iter(rows.values()))["timer_overhead_ns"]
        print(f"(timer overhead {ov:.0f} ns subtracted; max includes OS preemption)")
    return 0 if all(r["ok"] for r in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
