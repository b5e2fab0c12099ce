"""Print the machine's timing floor: a bare 100 µs busy-wait loop that does nothing.

    .venv/bin/python benchmarks/floor.py --seconds 10 [--cpu 1] [--subprocess] [--json out.json]

Every timing benchmark quotes its misses as a ratio to this figure (docs/design.md, "The floor").
"""

from __future__ import annotations

import argparse
import json
import sys

from emulator.timing.floor import FloorError, busy_loop_floor, format_floor, run_floor_in_subprocess


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="measurement length [s] (default 10)")
    ap.add_argument("--cpu", type=int, default=None, help="pin the loop to this CPU (default: unpinned)")
    ap.add_argument("--period-us", type=float, default=100.0, help="period [us] (default 100)")
    ap.add_argument("--subprocess", action="store_true", help="run the loop in a fresh OS process")
    ap.add_argument("--json", metavar="PATH", help="also write the full result as JSON to PATH")
    a = ap.parse_args(argv)
    try:
        if a.subprocess:
            res = run_floor_in_subprocess(a.seconds, a.cpu, a.period_us)
        else:
            res = busy_loop_floor(a.seconds, a.period_us, a.cpu)
    except FloorError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(format_floor(res))
    lat = res["lateness_us"]
    print(
        f"  ticks {res['ticks']}, loss events {res['loss_events']}, longest loss "
        f"{res['longest_loss_periods']} periods, lateness max {lat['max']:.0f} us, "
        f"ticks late >= 10/100/1000/10000 us: " + "/".join(str(v) for v in res["ticks_late_over_us"].values())
    )
    print(
        f"  sched: {res['sched']['policy']}, CPU {res['sched']['cpu_affinity']}, GC off during the loop, "
        f"sched_rt_runtime_us {res['sched']['sched_rt_runtime_us']}"
    )
    if res["first_losses"]:
        print(
            "  first losses [k, periods lost, lateness us]: "
            + ", ".join(str(x) for x in res["first_losses"][:8])
        )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
