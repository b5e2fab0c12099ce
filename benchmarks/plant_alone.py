"""The plant alone at 10 kHz against a scripted current-command source, with its timing summary.

Floor (a bare 100 µs busy loop on the same CPU) before and after, in the same run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _pair import floor, ratio, rt_cpu, timed_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--floor-seconds", type=float, default=10.0)
    ap.add_argument("--viz", default="off", choices=("off", "save"))
    args = ap.parse_args()
    cpu = rt_cpu()
    f1 = floor(args.floor_seconds, cpu)
    r = timed_run("paper_nodist", args.seconds, viz=args.viz, controller="scripted")
    f2 = floor(args.floor_seconds, cpu)
    fl = 0.5 * (f1["miss_rate"] + f2["miss_rate"])
    timing = json.loads((Path(r["run_dir"]) / "timing.json").read_text())
    from emulator.analysis.timing_stats import format_timing

    print(format_timing(timing["plant"], "plant"))
    print(
        f"\nfloor (bare 100 us busy loop, CPU {cpu}): {f1['miss_rate']:.3%} before, {f2['miss_rate']:.3%} after"
    )
    print(
        f"plant alone {args.seconds:g} s: late commands {r['late_rate']:.3%} ({ratio(r['late_rate'], fl)} floor), "
        f"overruns {r['overrun_rate']:.3%} ({ratio(r['overrun_rate'], fl)}), "
        f"skipped periods {r['skipped_rate']:.3%} ({ratio(r['skipped_rate'], fl)})"
    )
    print(
        f"plant work per tick p50 {r['plant_exec_p50_us']} us; sched {r['plant_sched'].get('policy') or r['plant_sched']}"
    )
    print(f"run folder: {r['run_dir']}")


if __name__ == "__main__":
    main()
