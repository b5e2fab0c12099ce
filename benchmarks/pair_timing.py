"""The emulator pair at 10 kHz on the default bus: late commands, overruns, response latency,
beside the machine's floor measured in the same run.

The floor is the miss rate of a bare 100 µs busy-wait loop that does nothing (DESIGN.md §7),
measured on each CPU the pair uses. The noise of this VM changes from minute to minute (the floor
has been seen anywhere from 0.004 % to 0.5 %), so the run interleaves: floor blocks on both CPUs
between pair blocks, and the rates are pooled over the whole run. A tick of the pair fails when
either of its two CPUs stalls, so the pair is judged against the floor of each CPU and against
their sum (two independently preempted loops).

Goal: late commands and overruns each ≤ 2.5× the floor over 60 s with the Rerun recording on.
"""

from __future__ import annotations

import argparse

import numpy as np
from _pair import floor, loaded_floor, ratio, timed_run

from emulator.realtime import pick_ctrl_cpu, pick_rt_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="total pair time (default 60)")
    ap.add_argument("--blocks", type=int, default=4, help="pair blocks, floors between them (default 4)")
    ap.add_argument("--floor-seconds", type=float, default=4.0, help="floor per CPU per gap (default 4)")
    ap.add_argument("--scenario", default="paper_dist")
    ap.add_argument("--viz", default="save", choices=("save", "off"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override, e.g. --set realtime.spin_us=30")  # fmt: skip
    args = ap.parse_args()
    import yaml

    sets = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    plant_cpu = pick_rt_cpu(-1)
    ctrl_cpu = pick_ctrl_cpu(plant_cpu)
    cpus = sorted({plant_cpu, ctrl_cpu})
    floors: dict[int, list[float]] = {c: [] for c in cpus}
    loaded: dict[int, list[float]] = {c: [] for c in cpus}
    blocks = []

    def measure_floors() -> None:
        for c in cpus:
            floors[c].append(floor(args.floor_seconds, c)["miss_rate"])
            if len(cpus) > 1:
                other = next(o for o in cpus if o != c)
                loaded[c].append(loaded_floor(args.floor_seconds, c, other)["miss_rate"])

    measure_floors()
    for _ in range(args.blocks):
        blocks.append(timed_run(args.scenario, args.seconds / args.blocks, viz=args.viz, sets=sets))
        measure_floors()
    n = sum(b["ticks"] for b in blocks)
    late = sum(b["late_rate"] * b["ticks"] for b in blocks) / n
    over = sum(b["overrun_rate"] * b["ticks"] for b in blocks) / n
    skip = sum(b["skipped_rate"] * b["ticks"] for b in blocks) / n
    fl = {c: float(np.mean(v)) for c, v in floors.items()}
    both = sum(fl.values()) if len(cpus) > 1 else fl[plant_cpu]
    b0 = blocks[0]["bus"]
    print(f"transport: {b0.get('interface')} / {b0.get('channel')} (chosen by: {b0.get('source')})")
    print(f"placement: plant on CPU {plant_cpu}, controller on CPU {ctrl_cpu}, viz {args.viz} on the other CPUs")
    for c in cpus:
        print(f"floor CPU {c} (bare 100 us busy loop, {len(floors[c])} x {args.floor_seconds:g} s): "
              + " ".join(f"{v:.3%}" for v in floors[c]) + f"  mean {fl[c]:.3%}")  # fmt: skip
    lf = {c: float(np.mean(v)) for c, v in loaded.items() if v}
    for c, v in lf.items():
        print(f"floor CPU {c} while the other CPU is busy, as in the pair: "
              + " ".join(f"{x:.3%}" for x in loaded[c]) + f"  mean {v:.3%}")  # fmt: skip
    print(f"pair {args.seconds:g} s in {args.blocks} blocks, {n} ticks:")
    print("  block late/overrun: " + "  ".join(f"{b['late_rate']:.3%}/{b['overrun_rate']:.3%}" for b in blocks))
    print(f"  late commands   {late:.3%}  = {ratio(late, both)} floor of both CPUs, "
          f"{ratio(late, fl[ctrl_cpu])} of the controller's CPU   (goal <= 2.5x)")
    print(f"  overruns        {over:.3%}  = {ratio(over, fl[plant_cpu])} floor of the plant's CPU   (goal <= 2.5x)")
    print(f"  skipped periods {skip:.3%}  = {ratio(skip, fl[plant_cpu])} floor of the plant's CPU")
    if lf:
        print(f"  against the loaded floors: late commands {ratio(late, lf[ctrl_cpu])} (controller's CPU), "
              f"overruns {ratio(over, lf[plant_cpu])}, skipped {ratio(skip, lf[plant_cpu])} (plant's CPU)")
    # medians: one bad block or one noisy floor measurement moves a mean a long way on this VM
    md = lambda xs: float(np.median(xs))  # noqa: E731
    m_late, m_over = md([b["late_rate"] for b in blocks]), md([b["overrun_rate"] for b in blocks])
    fi_c, fi_p = md(floors[ctrl_cpu]), md(floors[plant_cpu])
    print(f"  medians of the {len(blocks)} blocks and of the floor measurements: late commands {m_late:.3%} = "
          f"{ratio(m_late, fi_c)} idle floor of the controller's CPU, overruns {m_over:.3%} = "
          f"{ratio(m_over, fi_p)} idle floor of the plant's CPU")  # fmt: skip
    if lf:
        fl_c, fl_p = md(loaded[ctrl_cpu]), md(loaded[plant_cpu])
        print(f"      against the loaded floors' medians: late commands {ratio(m_late, fl_c)}, "
              f"overruns {ratio(m_over, fl_p)}")  # fmt: skip
    p = [b["response_us"] for b in blocks if b["response_us"]]
    if p:
        med = lambda key: float(np.median([x[key] for x in p]))  # noqa: E731
        print(f"  response (plant publishes y_k -> controller has sent u_k), median of blocks: p50 {med('p50'):.1f} us"
              f"  p99 {med('p99'):.1f} us  p99.9 {med('p99.9'):.1f} us  max {max(x['max'] for x in p):.0f} us")
    print("run folders: " + " ".join(b["run_dir"] for b in blocks))


if __name__ == "__main__":
    main()
