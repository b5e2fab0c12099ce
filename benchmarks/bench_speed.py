"""Wall time of `pmsm-hil bench` beside a plain float re-implementation of the same runs.

The reference is what a researcher would write first: a double-precision loop of the same
plant (dq currents and speed, RK4 with 10 substeps of 10 µs, the drive's PI current loop with
decoupling and the Vdc/√3 limit) around the float twin of each controller (firmware_model's
smc_float, the ESO included), one sample of transport delay, no bus, no fixed point, no telemetry.
It runs every controller × gain set × scenario of the bench in this process, one after the other.
Then the bench itself runs as the product command (`pmsm-hil bench`, default workers), timed from
the same process, and the ratio is printed. Goal: ≤ 1×, never more than 1.5×.

    .venv/bin/python benchmarks/bench_speed.py [--duration S] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SETS = ("paper", "tuned")
SCENARIOS = ("paper_nodist", "paper_dist")


def float_run(sc) -> float:
    """One scenario in plain floats; returns the final speed (so nothing is optimised away)."""
    from emulator.physics.drive import current_loop_gains, voltage_limit
    from firmware_model import make_controller

    m, d = sc.motor, sc.drive
    Ts, n_sub = sc.control_period, sc.substeps
    h = Ts / n_sub
    R, L, psi, p, J, B = m.R, m.L, m.psi_f, m.p, m.J, m.B
    kt = 1.5 * p * psi
    g = current_loop_gains(m, d, Ts)
    kp, ki = g.kp, g.ki_per_sample
    u_lim = voltage_limit(d)
    ctrl = make_controller(sc.controller.name, sc.controller.model_dump(mode="json"), m.model_dump(), Ts, d.i_max,
                           arithmetic="float")  # fmt: skip
    loads = sorted((s.t, s.torque) for s in sc.load.steps)

    def derivatives(a, b, c, ud, uq, tl):
        wc = p * c
        return ((ud - R * a + wc * L * b) / L, (uq - R * b - wc * (L * a + psi)) / L, (kt * b - B * c - tl) / J)

    wref = sc.reference.steps[0].w
    i_d = i_q = w = 0.0
    xd = xq = 0.0
    cmd = 0.0
    for k in range(sc.n_ticks):
        t = k * Ts
        tl = 0.0
        for lt, tq in loads:
            if t >= lt:
                tl = tq
        nxt = ctrl.step(wref, w, i_q)
        # drive: PI current loops with decoupling, output limited to Vdc/√3
        ed, eq = -i_d, cmd - i_q
        we = p * w
        ud = kp * ed + xd - we * L * i_q
        uq = kp * eq + xq + we * (L * i_d + psi)
        mag = math.hypot(ud, uq)
        if mag > u_lim:
            ud, uq = ud * u_lim / mag, uq * u_lim / mag
        else:
            xd += ki * ed
            xq += ki * eq
        for _ in range(n_sub):  # RK4 of di_d, di_q, dω
            k1 = derivatives(i_d, i_q, w, ud, uq, tl)
            k2 = derivatives(i_d + 0.5 * h * k1[0], i_q + 0.5 * h * k1[1], w + 0.5 * h * k1[2], ud, uq, tl)
            k3 = derivatives(i_d + 0.5 * h * k2[0], i_q + 0.5 * h * k2[1], w + 0.5 * h * k2[2], ud, uq, tl)
            k4 = derivatives(i_d + h * k3[0], i_q + h * k3[1], w + h * k3[2], ud, uq, tl)
            i_d += h * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6
            i_q += h * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6
            w += h * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]) / 6
        cmd = nxt  # one sample of transport delay
    return w


def main(argv: list[str] | None = None) -> int:
    from emulator.run.scenario import load_scenario
    from firmware_model import CONTROLLER_NAMES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="override the scenarios' length [s]")
    ap.add_argument("--out", type=Path, default=None, help="the bench's report folder (default: a temporary one)")
    args = ap.parse_args(argv)
    ov = {} if args.duration is None else {"duration": args.duration}
    t0 = time.perf_counter()
    for scen in SCENARIOS:
        for gains in SETS:
            for name in CONTROLLER_NAMES:
                float_run(load_scenario(scen, {**ov, "controller.name": name, "controller.gains": gains}))
    t_float = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "bench"
        cmd = [sys.executable, "-m", "emulator.cli", "bench", "--out", str(out), "--quiet"]
        if args.duration is not None:
            cmd += ["--duration", str(args.duration)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
        t_bench = time.perf_counter() - t0
    if p.returncode != 0:
        print(p.stdout + p.stderr, file=sys.stderr)
        return p.returncode
    runs = len(SCENARIOS) * len(SETS) * len(CONTROLLER_NAMES)
    print(f"{runs} runs: plain float loop {t_float:.1f} s; pmsm-hil bench {t_bench:.1f} s "
          f"(whole command: runs, report, figures, recording) = {t_bench / t_float:.2f}x (goal <= 1x, never > 1.5x)")  # fmt: skip
    return 0 if t_bench <= 1.5 * t_float else 1


if __name__ == "__main__":
    sys.exit(main())
