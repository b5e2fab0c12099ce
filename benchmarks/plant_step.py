"""Median µs per plant tick (drive + RK4 model + sensors), compiled kernel and interpreter.

Goal ≤ 10 µs on this machine, so most of each 100 µs period stays free for the bus and the
controller. Prints medians of one run, side by side.
"""

from __future__ import annotations

import argparse
import statistics
import time

from emulator.physics import kernel
from emulator.physics.plant import Plant
from emulator.run.scenario import load_scenario


def per_tick_us(pl: Plant, ticks: int) -> list[float]:
    out = []
    clock = time.perf_counter_ns
    for k in range(ticks):
        t0 = clock()
        pl.sample(k)
        pl.advance(k, 1.5)
        out.append((clock() - t0) * 1e-3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--scenario", default="paper_dist")
    args = ap.parse_args()
    kernel.warm_up()
    sc = load_scenario(args.scenario, {"duration": max(1.0, args.ticks * 1e-4)})
    compiled = per_tick_us(Plant(sc), args.ticks)
    interp = per_tick_us(Plant(sc, compiled=False), min(args.ticks, 3000))
    print(f"plant tick (sample + drive + 10 RK4 substeps), {args.ticks} ticks")
    print(
        f"  compiled kernel (numba): median {statistics.median(compiled):6.2f} us   "
        f"p99 {sorted(compiled)[int(0.99 * len(compiled))]:6.2f} us   goal <= 10 us"
    )
    print(f"  same code interpreted  : median {statistics.median(interp):6.2f} us")


if __name__ == "__main__":
    main()
