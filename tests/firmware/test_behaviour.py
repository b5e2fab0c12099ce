"""Behaviour: super-twisting's finite-time convergence, the ESO's convergence to a load, and no
drift of any controller at e = 0."""

from __future__ import annotations

import math

import pytest

from firmware_model import CONTROLLER_NAMES, default_gains, make_controller
from firmware_model.build import _eso as build_eso
from firmware_model.params import resolve
from tests.firmware.plant_sim import CHI, IMAX, LSB, MOTOR, T_LOAD, TS, W_REF, closed_loop, q16

NO_ESO = {"eso": {"enabled": False}}


# -- super-twisting: s → 0 in finite time on an ideal actuator with a bounded disturbance ------
STA_GAINS = {"base": "paper", "c": 50.0, "k1": 3.0, "k2": 5000.0, "anti_windup": True}


def sta_run(Ts: float, fixed: bool, T: float = 0.06) -> tuple[list[float], float]:
    """ω̇ = χ·i_q + d(t) with i_q = i_q* (ideal current loop, no delay), Euler-exact at Ts,
    d = −3000 + 1000·sin(2π·10 t) rad/s² (not estimated: ESO off, so u_eq has T̂_L = 0); ω_ref =
    20 rad/s. The surface s = ė + c e then obeys ṡ = −χ(k1|s|^½ sgn s + u1) + ρ(t) with
    |dρ/dt| = |c·ḋ + d̈| ≤ 7.1e6 rad/s⁴ < χ·k2 = 1.9e7. Returns s per sample and the time step."""
    ctrl = make_controller("super_twisting", {"eso": {"enabled": False}, "gains": STA_GAINS}, MOTOR, Ts, IMAX,
                           "fixed" if fixed else "float")  # fmt: skip
    w = iq = 0.0
    out = []
    scale = ctrl.TELEMETRY_SCALE[1]
    for k in range(round(T / Ts)):
        d = -3000.0 + 1000.0 * math.sin(2.0 * math.pi * 10.0 * k * Ts)
        iq = ctrl.step(q16(20.0), q16(w), q16(iq)) * LSB if fixed else ctrl.step(20.0, w, iq)
        w += (CHI * iq + d) * Ts
        out.append(ctrl.s * scale)
    return out, Ts


def band_and_reach(s: list[float], Ts: float) -> tuple[float, float]:
    """Steady band max|s| over the second half, and the time after which |s| ≤ 4·band for good."""
    band = max(abs(x) for x in s[len(s) // 2 :])
    last_out = max(i for i, x in enumerate(s) if abs(x) > 4.0 * band)
    return band, (last_out + 1) * Ts


def test_super_twisting_reaches_s_zero_in_finite_time():
    res = [band_and_reach(*sta_run(Ts, fixed=False)) for Ts in (1e-4, 5e-5, 2.5e-5)]
    (b1, t1), (b2, t2), (b3, t3) = res
    # second-order sliding: the residual |s| shrinks as Ts² (an asymptotic or first-order sliding
    # law would shrink as Ts or not at all) ...
    assert 3.5 < b1 / b2 < 4.5 and 3.5 < b2 / b3 < 4.5
    # ... while the reaching time does not depend on Ts: it is finite (s = 0 in the limit Ts → 0)
    assert max(t1, t2, t3) < 0.03
    assert max(t1, t2, t3) - min(t1, t2, t3) < 0.1 * t3
    # the fixed-point controller does the same at 10 kHz, its band widened by ė's quantisation
    # (one Q16 LSB of speed per sample is 2^−16/Ts = 0.15 rad/s² of s)
    bf, tf = band_and_reach(*sta_run(1e-4, fixed=True))
    assert bf < 1.1 * b1 + 4 * LSB / 1e-4 and abs(tf - t1) < 0.1 * t1


# -- ESO -------------------------------------------------------------------------------------------
def test_eso_error_follows_the_double_pole_exactly():
    """Plant ω_(k+1) = ω_k + Ts(χu + d) (the ESO's own discretisation), d a step at k = 0: the
    estimation error is e_k = A^k e_0 with A = [[1−L1, Ts], [−L2, 1]], a double eigenvalue
    p = exp(−ω_o Ts), so d − d̂_k = d·(p^k + k·p^(k−1)(1 − p)) (Jordan form). Fixed ESO vs that."""
    for bw in (300.0, 1000.0, 5000.0):
        d_design = resolve("conventional", {"eso": {"bandwidth": bw}}, MOTOR, TS, IMAX)
        eso = build_eso(d_design)
        l2 = d_design.eso_gains[1]
        p = math.exp(-bw * TS)
        d = -T_LOAD / MOTOR["J"]  # −4286 rad/s²
        u = 0.5  # A
        w = 20.0
        worst = 0.0
        for k in range(1, 1500):
            eso.update(q16(w), q16(u))  # after k calls the estimate is d̂_k
            w += TS * (CHI * u + d)
            expected = d - d * (p**k + k * p ** (k - 1) * (1.0 - p))
            worst = max(worst, abs(eso.z2 * 2.0**-12 - expected))
        # quantisation: ω enters in Q16 (±½ LSB), i.e. ±½ LSB of ε, which moves d̂ by L2·½ LSB per
        # sample (filtered by the stable error dynamics), plus a few Q12 LSB of rounding
        tol = 4.0 * l2 * LSB + 4 * 2.0**-12
        assert worst < tol, (bw, worst, tol)
        assert abs(eso.z2 * 2.0**-12 - d) < tol  # converged to the step disturbance


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_eso_converges_to_a_constant_load(name):
    """Closed loop, T_L = 1.2 N·m from 0.1 s on: d̂ → −(T_L + Bω)/J (the lumped disturbance)."""
    ctrl = make_controller(name, {}, MOTOR, TS, IMAX)
    run = closed_loop(ctrl, fixed=True, n=3000, load=(1000, 10**9))
    i = ctrl.TELEMETRY_FIELDS.index("eso_d")
    d_hat = ctrl.telemetry()[i] * ctrl.TELEMETRY_SCALE[i]
    w = run["ws"][-1]
    lumped = -(T_LOAD + MOTOR["B"] * w) / MOTOR["J"]
    assert abs(d_hat - lumped) < 0.002 * abs(lumped), (d_hat, lumped)
    assert abs(d_hat - (-T_LOAD / MOTOR["J"])) < 0.015 * T_LOAD / MOTOR["J"]  # B·ω/J is 0.9 % of it
    # and its feed-forward carries the load current T_L/Kt
    j = ctrl.TELEMETRY_FIELDS.index("iq_ff")
    assert abs(ctrl.telemetry()[j] * LSB - (T_LOAD + MOTOR["B"] * w) / (CHI * MOTOR["J"])) < 0.002
    assert abs(w - W_REF) < 0.05


# -- no drift at e = 0 -------------------------------------------------------------------------
@pytest.mark.parametrize("arith", ["fixed", "float"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_no_drift_at_zero_error(name, arith):
    """ω_ref = ω = 50 rad/s held: with i_q = 0 the output is 0 and stays 0; with a constant
    i_q = 1 A (a constant load for the ESO) it settles to 1 A and then does not move."""
    for iq, expect in ((0.0, 0.0), (1.0, 1.0)):
        ctrl = make_controller(name, {}, MOTOR, TS, IMAX, arith)
        fixed = arith == "fixed"

        def step(ctrl=ctrl, iq=iq, fixed=fixed):
            if fixed:
                return ctrl.step(q16(50.0), q16(50.0), q16(iq)) * LSB
            return ctrl.step(50.0, 50.0, iq)

        for _ in range(3000):  # ESO settles (and the adaptive gain relaxes to Ω_r)
            step()
        t0 = ctrl.telemetry()
        outs = [step() for _ in range(20000)]
        t1 = ctrl.telemetry()
        if name != "super_twisting":  # its i_q* is its own state: it holds where it is
            assert abs(outs[-1] - expect) < 2 * LSB
        assert max(outs) - min(outs) <= (LSB if fixed else 1e-9), f"{name} drifts at e = 0"
        for f in ("integ", "u1", "gain"):
            k = ctrl.TELEMETRY_FIELDS.index(f)
            assert t1[k] == pytest.approx(t0[k], abs=1e-9), f"{name}.{f} drifts at e = 0"


@pytest.mark.parametrize("arith", ["fixed", "float"])
def test_fractional_memory_flushes_and_the_switching_integral_holds(arith):
    """After a burst of error and N samples of e = 0 the GL sums are exactly 0 (the short memory
    forgets), s = 0, and the printed law's k_s∫sgn(s)dt holds its value forever."""
    n_mem = int(default_gains("fractional")["memory"])
    ctrl = make_controller("fractional", NO_ESO, MOTOR, TS, IMAX, arith)
    fixed = arith == "fixed"
    i_s, i_u1 = ctrl.TELEMETRY_FIELDS.index("integ"), ctrl.TELEMETRY_FIELDS.index("u1")
    for _ in range(100):
        ctrl.step(q16(1.0), 0, 0) if fixed else ctrl.step(1.0, 0.0, 0.0)
    for _ in range(n_mem):
        ctrl.step(0, 0, 0) if fixed else ctrl.step(0.0, 0.0, 0.0)
    assert ctrl.telemetry()[i_s] == 0 and ctrl.telemetry()[1] == 0
    held = ctrl.telemetry()[i_u1]
    assert held != 0
    for _ in range(5000):
        ctrl.step(0, 0, 0) if fixed else ctrl.step(0.0, 0.0, 0.0)
    assert ctrl.telemetry()[i_u1] == held


# -- anti-windup -------------------------------------------------------------------------------
@pytest.mark.parametrize("arith", ["fixed", "float"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_integrators_do_not_wind_up_while_clamped(name, arith):
    """Locked rotor (ω = 0) under a 1000 rad/s reference: iq* is pinned at +Imax. On every sample
    that follows a clamped one, no integrator state (λ∫e, the switching integral u1) may move
    further towards the clamped side; then a reference reversal must unclamp at once (nothing
    stored to unwind)."""
    fixed = arith == "fixed"
    ctrl = make_controller(name, NO_ESO, MOTOR, TS, IMAX, arith)
    assert default_gains(name).get("anti_windup", True)  # the tuned set integrates conditionally
    idx = ctrl.TELEMETRY_FIELDS.index("integ" if name == "integral" else "u1")
    scale = ctrl.TELEMETRY_SCALE[idx]

    def step(wr: float) -> float:
        return ctrl.step(q16(wr), 0, q16(IMAX)) * LSB if fixed else ctrl.step(wr, 0.0, IMAX)

    clamped_samples = 0
    prev_out, prev_state = 0.0, 0.0
    for k in range(3000):
        out = step(1000.0)
        state = ctrl.telemetry()[idx] * scale
        if prev_out >= IMAX - 1e-9:
            clamped_samples += 1
            assert state <= prev_state + 1e-12, f"{name}: integrator wound up at sample {k}"
        elif prev_out <= -IMAX + 1e-9:
            assert state >= prev_state - 1e-12, f"{name}: integrator wound up at sample {k}"
        prev_out, prev_state = out, state
    assert clamped_samples > 2000, "never pinned at the clamp"
    assert prev_out >= IMAX - 1e-9
    # a fractional integral remembers its window (a FIR, not a wound-up state): it unclamps once
    # the window has seen the reversal
    n_rev = 3 + (int(default_gains(name)["memory"]) if name == "fractional" else 0)
    out = [step(-1000.0) for _ in range(n_rev)]
    assert out[-1] < IMAX - 1.0
