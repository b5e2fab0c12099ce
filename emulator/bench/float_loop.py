"""The reference loop: a scenario in plain double precision, the law's float twin around the plant.

What a researcher would write first, and the benchmark's second implementation of a run: the
same plant model (dq currents and speed, RK4 with the scenario's substeps, the drive's
pole-matched PI current loop with decoupling and the Vdc/√3 limit, the load steps) around the
float twin of the controller (firmware_model/smc_float.py, written from the paper's equations,
its ESO included), one sample of computation delay, no bus, no fixed point, no sensors'
quantisation. ``benchmarks/bench_speed.py`` times a lockstep case against it; the benchmark
compares the firmware's indices against it (the FOSMC memory section: the fixed-point law at its
memory against the printed law with full memory).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def float_signals(sc: Any, gains: dict[str, Any] | None = None) -> dict[str, np.ndarray]:
    """Run scenario ``sc`` (a resolved Scenario) in floats; ``gains`` replaces the law's parameters
    (e.g. a longer FOSMC memory). Returns per tick k: t [s], w and w_ref [rad/s] (the sample the
    controller answered), iq_ref [A] (its command), i_q [A], e [rad/s], T_L [N·m], and
    ctrl_sat_count (0: a float twin has no arithmetic saturation)."""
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
    cfg = sc.controller.firmware_cfg()
    if gains is not None:
        cfg = {**cfg, "gains": {**cfg["gains"], **gains}}
    ctrl = make_controller(sc.controller.name, cfg, sc.design_motor.model_dump(), Ts, d.i_max, arithmetic="float")
    loads = sorted((s.t, s.torque * sc.load.scale) for s in sc.load.steps)
    refs = sorted((s.t, s.w) for s in sc.reference.steps)

    def derivatives(a: float, b: float, c: float, ud: float, uq: float, tl: float) -> tuple[float, float, float]:
        wc = p * c
        return ((ud - R * a + wc * L * b) / L, (uq - R * b - wc * (L * a + psi)) / L, (kt * b - B * c - tl) / J)

    n = sc.n_ticks
    out = {k: np.zeros(n) for k in ("t", "w", "w_ref", "iq_ref", "i_q", "T_L")}
    i_d = i_q = w = 0.0
    xd = xq = 0.0
    cmd = 0.0
    for k in range(n):
        t = k * Ts
        tl = 0.0
        for lt, tq in loads:
            if t >= lt - 1e-12:
                tl = tq
        wref = 0.0
        for rt, rw in refs:
            if t >= rt - 1e-12:
                wref = rw
        nxt = ctrl.step(wref, w, i_q)
        out["t"][k], out["w"][k], out["w_ref"][k], out["iq_ref"][k] = t, w, wref, nxt
        out["i_q"][k], out["T_L"][k] = i_q, tl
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
        cmd = nxt  # one sample of computation delay
    out["e"] = out["w_ref"] - out["w"]
    out["ctrl_sat_count"] = np.zeros(n)  # a float twin never saturates arithmetically
    return out


def float_row(job: tuple[str, dict[str, Any], str]) -> dict[str, Any]:
    """One reference run as an engine job: (scenario, overrides, gains label) → {"metrics": its
    metrics row}, FOSMC's memory set to the whole run (every sample since t0 in its sums)."""
    from emulator.run.scenario import load_scenario
    from emulator.study.cases import Case, reduce_run

    scenario, overrides, label = job
    sc = load_scenario(scenario, overrides)
    gains = {"memory": sc.n_ticks} if sc.controller.name == "fractional" else None
    r = reduce_run(Case(sc.controller.name, label, label, scenario), sc, float_signals(sc, gains))
    return {"metrics": {**r.metrics, "stage": "float_reference", "memory": sc.n_ticks}}
