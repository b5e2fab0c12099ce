"""Each fixed-point law against its float twin (written from the paper's equation), both gain sets.

1. Step by step on the whole paper_dist scenario: the inputs are those the controller node saw in
   a lockstep run (bus-quantised ω, i_q, and ω_ref); before every sample the float twin is given
   the fixed-point controller's state (converted to SI), so the comparison is one step of
   arithmetic at a time and nothing accumulates: |Δiq*| must stay within the per-step rounding
   bound stated in QFORMATS.md, plus, on the samples where the two disagree about the sign of a
   switching function whose value is within rounding of zero, the jump that sign makes.
   The fixed controller must also reproduce the run's own commands bit for bit.
2. Closed loop: each implementation in its own loop on the test plant; ISE, IAE, 10–90 % rise
   within 1 %, overshoot within 1 % of itself or 0.01 percentage points of the step.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from firmware_model import CONTROLLER_NAMES, make_controller
from firmware_model.laws import RPM_PER_RAD_S
from tests.firmware.plant_sim import CHI, IMAX, LSB, MOTOR, TS, closed_loop, step_metrics

X = 2.0**-40  # a Q40 long accumulator's LSB
SETS = ("paper", "tuned")


@functools.cache
def paper_dist_inputs(name: str, gains: str) -> tuple[list[int], ...]:
    """(ω_ref, ω, i_q, iq*) per processed sample of a lockstep paper_dist run, Q16 integers."""
    from emulator.run.lockstep import lockstep_signals
    from emulator.run.scenario import load_scenario

    sig = lockstep_signals(load_scenario("paper_dist", {"controller.name": name, "controller.gains": gains}))
    ok = sig["ctrl_processed"] > 0
    wref = np.rint(sig["w_ref"][ok] * 65536.0).astype(np.int64)
    cols = (wref, sig["w_raw"][ok], sig["iq_raw_used"][ok], sig["iqref_raw"][ok])
    return tuple([int(v) for v in c] for c in cols)


def sync(fl, fx) -> None:
    """Give the float twin the fixed-point controller's state, in SI."""
    fl.cdir = fx.cdir
    fl.iq_last = fx.iq_last * LSB
    if fx.eso is not None:
        fl.z1, fl.z2, fl.eso_init = fx.eso.z1x * 2.0**-32, fx.eso.z2x * 2.0**-28, bool(fx.eso.started)
    if hasattr(fl, "ed_prev") and fx.ed_started:
        fl.ed_prev = fx.ed_prev * (2.0**-32 if fx.edot_eso else LSB)  # ω̂ at its Q32, or ω in Q16
        fl.edot = fx.edot * 2.0**-12
    n = fx.name
    if n == "integral":
        fl.integ = fx.integ_x * X
    elif n in ("terminal", "fractional", "adaptive"):
        fl.u1 = fx.u1_x * X
    if n == "fractional":
        fl.hist = fx.hist.buf * LSB  # the same mirrored ring layout, in rad/s
        fl.head = fx.hist.head
    elif n == "adaptive":
        fl.s_prev = fx.s_prev * 2.0**-12 if fx.s_started else None
        fl.gain = fx.gain_x * 2.0**-32 if fx.flags["rate"] else fl.gain
    elif n == "super_twisting":
        fl.u1 = fx.u1_x * X / TS
        fl.iq_last = fx.iq_x * X
        fl.w_prev = fx.w_prev * LSB
        fl.L_prev = fx.L_prev * LSB if fx.l_started else None


def sign(x: float) -> int:
    return (x > 0) - (x < 0)


def switching_sign(ctl, s: float, s_prev: float | None) -> int:
    """The sign of the switching function: of s, or of σ = s + sgn(ṡ)/(2Ω_r) (ASMC, printed)."""
    g = ctl.design.gains if hasattr(ctl, "design") else None
    if ctl.name == "adaptive" and g is not None and g["switching"] == "printed":
        ds = 0.0 if s_prev is None else s - s_prev
        return sign(s + sign(ds) / (2.0 * g["omega_r"]))
    return sign(s)


def switching_jump(fl, fx, prev_fx: float | None, prev_fl: float | None) -> float:
    """|Δiq*| [A] that a disagreement on the sign of the switching function makes at this sample
    (0 when both agree, or where the switching function is continuous)."""
    g, n = fl.g, fl.name
    sx = fx.s * fx.TELEMETRY_SCALE[1]
    if switching_sign(fl, sx, prev_fx) == switching_sign(fl, fl.s, prev_fl) != 0:
        return 0.0
    if n == "integral" and g["phi"] == 0.0:
        U = RPM_PER_RAD_S if g["units"] == "rpm" else 1.0
        return 2.0 * g["eps"] * abs(fl.e * U) ** g["a"] / (CHI * U) + 4.0 * g["k"] * LSB / CHI
    if n == "terminal":
        return 2.0 * g["k"] * TS / CHI
    if n == "fractional" and g["phi"] == 0.0:
        return 2.0 * g["ks"] * (TS if g["form"] == "printed" else 1.0 / g["kp"]) / CHI
    if n == "adaptive" and g["phi"] == 0.0:
        return 2.0 * fl.gain * TS / CHI
    if n == "super_twisting":
        return 2.0 * TS * TS * g["k2"] + 2.0 * TS * g["k1"] * math.sqrt(4.0 * 2.0**-12 * RPM_PER_RAD_S)
    return 0.0


def stated_bound(fl, iq: float) -> float:
    """Per-step rounding bound [A] (QFORMATS.md "Fixed versus float twin"): ≤ 12 roundings of
    ½ LSB, the |x|^a tables (≤ 2^−20 relative), and where a term has unbounded slope at s = 0 or a
    boundary layer φ, the rounding of s seen through it."""
    g, n = fl.g, fl.name
    b = 6 * LSB + abs(fl.iq_unsat) * 2.0**-19
    U = RPM_PER_RAD_S if g.get("units") == "rpm" else 1.0
    ds = 2.0**-12 if n in ("terminal", "adaptive", "super_twisting") else LSB  # s's LSB (rounding ½)
    phi = g.get("phi", 0.0)
    if n == "super_twisting":  # Ts·k1·|s|^½ with s rounded to 2^−13: ≤ Ts·k1·√(2^−12)
        b += TS * g["k1"] * math.sqrt(ds * U)
        if phi > 0.0:  # inside the layer: Ts·k1·U·s/√φ and Ts²·k2·s/φ
            b += (TS * g["k1"] * U / math.sqrt(phi) + TS * TS * g["k2"] * U / phi) * ds
    elif phi > 0.0 and n == "fractional":  # sat(s/φ) of s rounded to Q16
        b += g["ks"] * (TS if g["form"] == "printed" else 1.0 / g["kp"]) / CHI * ds / phi
    elif phi > 0.0 and n == "adaptive":
        b += fl.gain * TS / CHI * ds / phi
    if n == "adaptive" and g["gain_law"] == "static" and g["omega_r"] < fl.gain < g["H"]:
        # Ω = η1|s| − η2|ṡ| + η3 between its clamps moves with the rounding of s (½ LSB, and with
        # edot: eso that of ė from the ESO's Q16 innovation, L1·2^−17/Ts), ṡ with twice it over Ts
        ds_s = ds / 2 + (fl.design.eso_gains[0] * 2.0**-17 / TS if g["edot"] == "eso" else 0.0)
        b += (g["eta1"] * ds_s + 2.0 * g["eta2"] * ds_s / TS) * TS / CHI
    return b


@pytest.mark.parametrize("gains", SETS)
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_fixed_step_equals_its_float_law_on_paper_dist(name, gains):
    wref, w, iq, iq_run = paper_dist_inputs(name, gains)
    # the whole scenario was answered, within the ±10 A limit (the paper's gains included)
    assert len(w) == 10000 and max(abs(v) for v in iq_run) <= 10 * 65536
    cfg = {"gains": gains}
    fx = make_controller(name, cfg, MOTOR, TS, IMAX)
    fl = make_controller(name, cfg, MOTOR, TS, IMAX, arithmetic="float")
    worst = worst_at = 0
    flips = 0
    for k in range(len(w)):
        sync(fl, fx)
        prev_fx = fx.s_prev * 2.0**-12 if name == "adaptive" and fx.s_started else None
        prev_fl = getattr(fl, "s_prev", None)
        y = fx.step(wref[k], w[k], iq[k])
        assert y == iq_run[k], f"{name}/{gains}: sample {k} differs from the run's own command"
        yf = fl.step(wref[k] * LSB, w[k] * LSB, iq[k] * LSB)
        jump = switching_jump(fl, fx, prev_fx, prev_fl)
        flips += jump > 0.0
        excess = abs(y * LSB - yf) - jump - stated_bound(fl, yf)
        if excess > worst:
            worst, worst_at = excess, k
    assert worst <= 0.0, f"{name}/{gains}: |Δiq*| exceeds its bound by {worst:.3e} A at sample {worst_at}"
    assert fx.sat_count == 0, fx.sat_counts
    assert flips < 0.05 * len(w), f"{name}/{gains}: {flips} sign disagreements: the bound would be vacuous"


@pytest.mark.parametrize("gains", SETS)
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_closed_loop_metrics_within_one_percent(name, gains):
    cfg = {"gains": gains}
    rf = closed_loop(make_controller(name, cfg, MOTOR, TS, IMAX), fixed=True, n=8000)
    rl = closed_loop(make_controller(name, cfg, MOTOR, TS, IMAX, arithmetic="float"), fixed=False, n=8000)
    if name == "fractional" and gains == "paper":  # a limit cycle at the ±Imax clamp: see QFORMATS.md
        assert max(abs(u) for u in rf["us"]) == pytest.approx(IMAX)
        return
    mf = step_metrics(rf["w_ref"], rf["ws"])
    ml = step_metrics(rl["w_ref"], rl["ws"])
    for key in ("ise", "iae", "rise"):
        assert abs(mf[key] - ml[key]) <= 0.01 * abs(ml[key]), (key, mf[key], ml[key])
    ov_f, ov_l = mf["overshoot_pct"], ml["overshoot_pct"]
    assert abs(ov_f - ov_l) <= max(0.01 * abs(ov_l), 0.01), (ov_f, ov_l)
    # no controller beats physics: 10–90 % of 73.3 rad/s at χ·Imax = 37 500 rad/s² takes 1.56 ms
    assert mf["rise"] >= 0.8 * rf["w_ref"] / (CHI * IMAX) - 1e-6
