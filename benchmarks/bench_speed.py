"""A lockstep case of `pmsm-hil bench` beside the same case in a plain float loop, side by side.

The reference is what a researcher would write first (emulator/bench/float_loop.py): a
double-precision loop of the same plant (dq currents and speed, RK4 with 10 substeps of 10 µs,
the drive's PI current loop with decoupling and the Vdc/√3 limit) around the float twin of each
controller (firmware_model/smc_float.py, the ESO included), one sample of computation delay, no
bus, no fixed point, no telemetry. Each case of the paper stage (every controller × gain set ×
scenario) runs both ways in this process, alternating, each reduced to the bench's metrics row
(emulator/study/cases.py, ~12 ms), and the ratio lockstep / float is printed
per case with its median (goal: ≤ 1×). Then `pmsm-hil bench --quick` and the full `pmsm-hil
bench` run as the product commands, timed from the same process.

    .venv/bin/python benchmarks/bench_speed.py [--duration S] [--repeats N] [--no-full]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SETS = ("paper", "tuned")
SCENARIOS = ("paper_nodist", "paper_dist")


def float_run(case, sc) -> None:
    """The same case in plain floats (emulator/bench/float_loop.py), reduced to the same metrics row."""
    from emulator.bench.float_loop import float_signals
    from emulator.study.cases import reduce_run

    reduce_run(case, sc, float_signals(sc))


def main(argv: list[str] | None = None) -> int:
    import statistics

    from emulator.run.lockstep import lockstep_signals
    from emulator.run.scenario import load_scenario
    from emulator.study.cases import Case, reduce_run
    from firmware_model import CONTROLLER_NAMES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="override the scenarios' length [s]")
    ap.add_argument("--repeats", type=int, default=2, help="timed passes of each case each way (default 2)")
    ap.add_argument("--no-full", action="store_true", help="skip timing the full `pmsm-hil bench`")
    args = ap.parse_args(argv)
    ov = {} if args.duration is None else {"duration": args.duration}
    ratios, t_lock, t_float = [], 0.0, 0.0
    for scen in SCENARIOS:
        for gains in SETS:
            for name in CONTROLLER_NAMES:
                sc = load_scenario(scen, {**ov, "controller.name": name, "controller.gains": gains})
                lock, flo = [], []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    reduce_run(Case(name, gains, gains, scen), sc, lockstep_signals(sc, interface="loopback"))
                    lock.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    float_run(Case(name, gains, gains, scen), sc)
                    flo.append(time.perf_counter() - t0)
                a, b = min(lock), min(flo)
                t_lock, t_float = t_lock + a, t_float + b
                ratios.append(a / b)
                print(f"{scen:13s} {gains:6s} {name:15s} lockstep {a * 1e3:7.0f} ms  float loop {b * 1e3:7.0f} ms  {a / b:.2f}x")
    print(f"per case: median {statistics.median(ratios):.2f}x, worst {max(ratios):.2f}x; all {len(ratios)} cases: "
          f"lockstep {t_lock:.1f} s, float loop {t_float:.1f} s ({t_lock / t_float:.2f}x)")  # fmt: skip
    for label, extra in (("bench --quick", ["--quick"]), *(() if args.no_full else (("bench (full)", []),))):
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "emulator.cli", "bench", *extra, "--out", str(Path(tmp) / "b"), "--quiet"]
            if args.duration is not None:
                cmd += ["--duration", str(args.duration)]
            t0 = time.perf_counter()
            p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
            dt = time.perf_counter() - t0
        if p.returncode != 0:
            print(p.stdout + p.stderr, file=sys.stderr)
            return p.returncode
        print(f"pmsm-hil {label}: {dt:.1f} s (the whole command: runs, report, figures, recording)")
    return 0 if statistics.median(ratios) <= 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
