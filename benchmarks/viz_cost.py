"""What full-rate Rerun streaming costs the real-time pair: viz off and on, alternating, one run.

    .venv/bin/python benchmarks/viz_cost.py [--blocks 4] [--block-s 15]

Blocks of the real emulator pair (paper_dist, default bus) alternate --viz off / --viz save (every
10 kHz row of both rings streamed with rr.send_columns into recording.rrd). Between blocks nothing
else runs. Prints the late-command and overrun rates of each block, the pooled rates off vs on and
their ratio (goal: on ≤ 1.2× off), with the floor of both CPUs measured in the same run.
"""

from __future__ import annotations

import argparse

from _pair import floor, timed_run

from emulator.runtime.realtime import pick_ctrl_cpu, pick_rt_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=4, help="blocks per mode (default 4)")
    ap.add_argument("--block-s", type=float, default=15.0, help="seconds per block (default 15)")
    ap.add_argument("--floor-seconds", type=float, default=5.0)
    args = ap.parse_args()
    rt = pick_rt_cpu(-1)
    other = pick_ctrl_cpu(rt)
    floors = {c: floor(args.floor_seconds, c)["miss_rate"] for c in {rt, other}}
    pooled = {"off": [0, 0, 0], "save": [0, 0, 0]}  # ticks, late, overruns
    print(f"{'block':>5} {'viz':>5} {'late %':>8} {'overrun %':>10} {'resp p99 us':>12}")
    for b in range(args.blocks):
        for mode in ("off", "save"):
            r = timed_run("paper_dist", args.block_s, viz=mode)
            n = r["ticks"]
            pooled[mode][0] += n
            pooled[mode][1] += round(r["late_rate"] * n)
            pooled[mode][2] += round(r["overrun_rate"] * n)
            print(f"{b:>5} {mode:>5} {r['late_rate'] * 100:8.3f} {r['overrun_rate'] * 100:10.3f} "
                  f"{r['response_us'].get('p99', float('nan')):12.1f}")  # fmt: skip
    for c in {rt, other}:
        floors[c] = 0.5 * (floors[c] + floor(args.floor_seconds, c)["miss_rate"])
    print("\nfloor (bare 100 us busy loop): " + ", ".join(f"CPU {c} {v:.3%}" for c, v in sorted(floors.items())))
    rates = {m: (v[1] / v[0], v[2] / v[0]) for m, v in pooled.items()}
    for m, (late, over) in rates.items():
        print(f"viz {m:>4}: late commands {late:.3%}, overruns {over:.3%}  ({pooled[m][0]} ticks)")

    def ratio(a: float, b: float) -> str:
        return f"{a / b:.2f}x" if b > 0 else ("1.00x" if a == 0 else "inf")

    print(f"on/off: late commands {ratio(rates['save'][0], rates['off'][0])}, "
          f"overruns {ratio(rates['save'][1], rates['off'][1])}   (goal <= 1.2x)")  # fmt: skip


if __name__ == "__main__":
    main()
