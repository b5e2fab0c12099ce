"""The emulator pair at 10 kHz on the default bus: late commands, overruns, response latency,
beside the machine's floor measured in the same run.

The floor is the miss rate of a bare 100 µs busy-wait loop that does nothing (docs/design.md, "The floor"),
measured on each CPU the pair uses, in the gaps between pair blocks (this VM's noise changes from
minute to minute), in three conditions of the other CPU:

* idle — nothing else runs;
* duty — the other CPU replays its pair node's duty (wake a few µs before each 100 µs period
  boundary, stay busy until the node is done, sleep), timed from the previous block;
* hog — the other CPU is 100 % busy.

They differ because this VM's two vCPUs are coupled: the hypervisor preempts one for ~0.6 or
~1.6 ms on a 100 ms grid only while the other is busy (ftrace shows nothing running in the
guest meanwhile). The duty floor is the machine as the pair sees it; the idle floor is the
bare minimum. Rates are pooled over the blocks and also given as medians of blocks and floors.
The plant's CPU is isolated (kernel threads and IRQs moved off it, emulator.runtime.isolation) for the
whole benchmark, floors included, and put back at the end; so are the kernel knobs the run holds
(emulator.runtime.knobs: guest halt-polling, and the RT throttling lifted when the plant spins its
whole period, ``realtime.plant_shape: spin``, the default). The plant's duty replayed on its CPU
is then a spin through every period.

Goal: late commands and overruns each ≤ 2.5× the floor over 60 s with the Rerun recording on.
"""

from __future__ import annotations

import argparse

import numpy as np
from _pair import floor, loaded_floor, ratio, timed_run

from emulator.run.scenario import RealtimeConfig
from emulator.runtime import knobs
from emulator.runtime.isolation import isolate_cpu, restore
from emulator.runtime.realtime import pick_ctrl_cpu, pick_rt_cpu

FLOOR_KINDS = ("idle", "duty", "hog")
FLOOR_TEXT = {
    "idle": "the other CPU idle",
    "duty": "the other CPU running its pair node's duty",
    "hog": "the other CPU 100 % busy",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="total pair time (default 60)")
    ap.add_argument("--blocks", type=int, default=6, help="pair blocks, floors between them (default 6)")
    ap.add_argument("--floor-seconds", type=float, default=3.0, help="each floor per CPU per gap (default 3)")
    ap.add_argument("--scenario", default="paper_dist")
    ap.add_argument("--viz", default="save", choices=("save", "off"))
    ap.add_argument("--isolate", default="all", choices=("all", "threads", "none"),
                    help="move kernel threads and IRQs (all), kernel threads only, or nothing off the "
                         "plant's CPU (default all)")  # fmt: skip
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override, e.g. --set realtime.spin_us=30")  # fmt: skip
    args = ap.parse_args()
    import yaml

    sets = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    sets["realtime.isolate"] = False  # the benchmark holds the isolation itself, over floors and blocks
    plant_cpu = pick_rt_cpu(-1)
    ctrl_cpu = pick_ctrl_cpu(plant_cpu)
    cpus = sorted({plant_cpu, ctrl_cpu})
    two = len(cpus) > 1
    iso = None
    if two and args.isolate != "none":
        iso = isolate_cpu(plant_cpu, [c for c in cpus if c != plant_cpu], move_irqs=args.isolate == "all")
    holds: list[knobs.Hold] = []
    shape = sets.get("realtime.plant_shape", RealtimeConfig().plant_shape)
    if two:
        halt_poll_us = float(sets.get("realtime.halt_poll_us", RealtimeConfig().halt_poll_us))
        holds, spinning = knobs.hold_for_pair(spin=shape == "spin", halt_poll_us=halt_poll_us)
        shape = "spin" if spinning else "sleep"  # as the run itself falls back
    # the duty each node puts on its CPU: [us before the period boundary, us busy after it]
    spin_us = 100.0 if shape == "spin" else float(sets.get("realtime.spin_us", RealtimeConfig().spin_us))
    poll_us = float(sets.get("realtime.controller_poll_us", RealtimeConfig().controller_poll_us))
    duty = {ctrl_cpu: [min(poll_us, 100.0), 50.0], plant_cpu: [spin_us, 25.0]}
    floors: dict[str, dict[int, list[float]]] = {k: {c: [] for c in cpus} for k in FLOOR_KINDS}
    blocks = []

    def measure_floors() -> None:
        for c in cpus:
            floors["idle"][c].append(floor(args.floor_seconds, c)["miss_rate"])
            if two:
                other = next(o for o in cpus if o != c)
                floors["duty"][c].append(loaded_floor(args.floor_seconds, c, other, tuple(duty[other]))["miss_rate"])
                floors["hog"][c].append(loaded_floor(args.floor_seconds, c, other)["miss_rate"])

    try:
        measure_floors()
        for _ in range(args.blocks):
            b = timed_run(args.scenario, args.seconds / args.blocks, viz=args.viz, sets=sets)
            blocks.append(b)
            if b["response_us"]:
                duty[ctrl_cpu][1] = b["response_us"]["p50"]  # the controller is busy until it has sent u_k
            if b["plant_exec_p50_us"]:
                duty[plant_cpu][1] = b["plant_exec_p50_us"]
            measure_floors()
    finally:
        if iso is not None:
            restore(iso)
        for h in holds:
            knobs.release(h)
    n = sum(b["ticks"] for b in blocks)
    pooled = {key: sum(b[key] * b["ticks"] for b in blocks) / n for key in ("late_rate", "overrun_rate", "skipped_rate")}
    median = {key: float(np.median([b[key] for b in blocks])) for key in pooled}
    b0 = blocks[0]["bus"]
    print(f"transport: {b0.get('interface')} / {b0.get('channel')} (chosen by: {b0.get('source')})")
    print(f"placement: plant on CPU {plant_cpu}, controller on CPU {ctrl_cpu}, viz {args.viz} on the other CPUs")
    print(f"plant shape: {shape}; kernel knobs held: " + ("; ".join(
        f"{h.knob.path.name} {h.old} -> {h.value} ({'in force' if h.in_force else h.reason})" for h in holds) or "none"))
    if iso is not None:
        r = iso.report()
        print(f"isolation of CPU {plant_cpu} over the whole benchmark: {r['n_kernel_threads_moved']} kernel threads "
              f"and {len(r['irqs_moved'])} IRQs moved to CPU {r['housekeeping_cpus']}; unmovable IRQs: "
              f"{', '.join(r['irqs_unmovable']) or 'none'}; not permitted: {r['not_permitted']}")  # fmt: skip
    print(f"floors: bare 100 us busy loop, {len(floors['idle'][cpus[0]])} x {args.floor_seconds:g} s per CPU and kind, "
          "between the pair blocks")  # fmt: skip
    for kind in FLOOR_KINDS:
        for c in cpus:
            v = floors[kind][c]
            if v:
                print(f"  CPU {c}, {FLOOR_TEXT[kind]:42s}: " + " ".join(f"{x:.3%}" for x in v)
                      + f"  mean {np.mean(v):.3%} median {np.median(v):.3%}")  # fmt: skip
    print(f"  duty replayed (last): CPU {ctrl_cpu} {duty[ctrl_cpu][0]:.0f} us before to {duty[ctrl_cpu][1]:.0f} us after "
          f"each period boundary (controller), CPU {plant_cpu} {duty[plant_cpu][0]:.0f} / {duty[plant_cpu][1]:.0f} us (plant)")  # fmt: skip
    print(f"pair {args.seconds:g} s in {args.blocks} blocks, {n} ticks:")
    print("  block late/overrun/skipped: "
          + "  ".join(f"{b['late_rate']:.3%}/{b['overrun_rate']:.3%}/{b['skipped_rate']:.3%}" for b in blocks))  # fmt: skip
    rows = (("late commands", "late_rate", ctrl_cpu, "controller's"), ("overruns", "overrun_rate", plant_cpu, "plant's"),
            ("skipped periods", "skipped_rate", plant_cpu, "plant's"))  # fmt: skip
    for label, key, c, whose in rows:
        goal = "   (goal <= 2.5x)" if key != "skipped_rate" else ""
        for stat, val, agg in (("pooled", pooled[key], np.mean), ("median", median[key], np.median)):
            ratios = ", ".join(f"{ratio(val, float(agg(floors[k][c])))} {k}" for k in FLOOR_KINDS if floors[k][c])
            print(f"  {label:15s} {stat} {val:.3%} = {ratios} floor of the {whose} CPU{goal}")
    p = [b["response_us"] for b in blocks if b["response_us"]]
    if p:
        med = lambda key: float(np.median([x[key] for x in p]))  # noqa: E731
        print(f"  response (plant publishes y_k -> controller has sent u_k), median of blocks: p50 {med('p50'):.1f} us"
              f"  p99 {med('p99'):.1f} us  p99.9 {med('p99.9'):.1f} us  max {max(x['max'] for x in p):.0f} us")
    print("run folders: " + " ".join(b["run_dir"] for b in blocks))


if __name__ == "__main__":
    main()
