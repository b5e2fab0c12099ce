"""Each float twin against the paper's i_q* evaluated by hand for known states, and the analytic
fractional calculus of a step (GL sums against Γ-function closed forms).

The inputs are chosen so that e, ė, ∫e, s and the integrator states are known in closed form;
the expected i_q* is then the paper's formula written out here independently of smc_float.py.
The ESO is off (d̂ = 0) except where its feed-forward itself is checked.
"""

from __future__ import annotations

import math

import pytest

from firmware_model import CONTROLLER_NAMES, make_controller
from firmware_model.laws import RPM_PER_RAD_S
from tests.firmware.plant_sim import CHI, IMAX, MOTOR, TS

NO_ESO = {"enabled": False}
A_FRICTION = MOTOR["B"] / MOTOR["J"]
KT = CHI * MOTOR["J"]


def twin(name: str, gains, eso: bool = False):
    return make_controller(name, {"gains": gains, "eso": {"enabled": eso}}, MOTOR, TS, IMAX, arithmetic="float")


@pytest.mark.parametrize("e", [2.0, 0.5, -2.0, -0.5, 1.0])
@pytest.mark.parametrize("units", ["si", "rpm"])
def test_conventional_is_the_printed_law(e, units):
    c = twin("conventional", {"base": "paper", "units": units})
    U = RPM_PER_RAD_S if units == "rpm" else 1.0
    x = abs(e) * U
    k_term = x**1.8 if x >= 1.0 else x**0.2  # |s|^(b·sgn(|s|−1))·|s| with b = 0.8
    expect = math.copysign(15.0 * x**0.6 + 5.0 * k_term, e) / U / CHI
    assert c.step(50.0 + e, 50.0, 0.0) == pytest.approx(expect, rel=1e-12)
    # the reference's slope enters as ω̇*/χ
    c.reset()
    assert c.step(50.0 + e, 50.0, 0.0, dwref=300.0) == pytest.approx(expect + 300.0 / CHI, rel=1e-12)


def test_conventional_boundary_layer_replaces_sgn():
    c = twin("conventional", {"base": "paper", "phi": 4.0})
    e = 1.0  # inside |s| < φ: ε|e|^a·s/φ
    assert c.step(e, 0.0, 0.0) == pytest.approx((15.0 * e**0.6 * e / 4.0 + 5.0 * e) / CHI, rel=1e-12)


def test_integral_after_a_constant_error():
    c = twin("integral", "paper")
    n, e = 100, 1.0
    for _ in range(n):
        out = c.step(e, 0.0, 0.0)
    integ = 30.0 * n * TS * e  # λ∫e, backward rectangle: every sample's e·Ts counted
    s = e + integ
    expect = (15.0 * e**0.6 + 5.0 * s**1.8 + 30.0 * e) / CHI  # sgn(s) = +1, |s| > 1
    assert c.telemetry()[4] == pytest.approx(integ, rel=1e-12)
    assert out == pytest.approx(expect, rel=1e-12)


def test_integral_separation_and_anti_windup():
    sep = twin("integral", {"base": "paper", "e_int": 5.0})
    for _ in range(50):
        sep.step(10.0, 0.0, 0.0)  # |e| > e_int: no integration
    assert sep.telemetry()[4] == 0.0
    aw = twin("integral", {"base": "paper", "anti_windup": True})
    free = twin("integral", "paper")
    for _ in range(200):  # e = 200 rad/s asks for far more than Imax: clamped
        aw.step(200.0, 0.0, 0.0)
        free.step(200.0, 0.0, 0.0)
    assert aw.cdir == 1 and aw.telemetry()[4] == pytest.approx(30.0 * TS * 200.0)  # the first sample only
    assert free.telemetry()[4] == pytest.approx(200 * 30.0 * TS * 200.0)


@pytest.mark.parametrize("sat", ["continuous", "printed"])
def test_terminal_with_a_constant_deceleration(sat):
    """ω rises by δ per sample (ω̇ = δ/Ts), so ė = −δ/Ts from the second sample on."""
    c = twin("terminal", {"base": "paper", "sat": sat})
    delta, wref, n = 0.01, 50.0, 300
    v = 0.0
    for k in range(n):
        w = k * delta
        out = c.step(wref, w, 0.0)
        e = wref - w
        edot = 0.0 if k == 0 else -delta / TS
        ph = e**0.7  # |e| > Δe: sat = 1 in both readings
        s = edot + 20.0 * ph
        v += math.copysign(10.0 * TS / CHI, s)
    assert out == pytest.approx(20.0 * ph / CHI + v, rel=1e-12)
    assert c.telemetry()[1] == pytest.approx(s, rel=1e-12)


def test_terminal_sat_readings_inside_the_layer():
    e, de = 0.01, 0.02
    for sat, sat_value in (("continuous", e / de), ("printed", e)):
        c = twin("terminal", {"base": "paper", "sat": sat})
        out = c.step(e, 0.0, 0.0)  # first sample: ė = 0, s = c|e|^α sat(e) > 0
        expect = 20.0 * e**0.7 * sat_value / CHI + 10.0 * TS / CHI
        assert out == pytest.approx(expect, rel=1e-12)


def gl_step_response(q: float, n: int) -> float:
    """h^(−q) Σ_(j<n) w_j^(q) for a unit step from t0 = Γ(n − q)/(Γ(1 − q)Γ(n)) h^(−q) (exact)."""
    return math.exp(math.lgamma(n - q) - math.lgamma(1.0 - q) - math.lgamma(n)) * TS ** (-q)


def test_fractional_operators_of_a_step_match_the_gamma_forms():
    """e = 1 from t0: D^(−α)1 = t^α/Γ(1+α), D^β 1 = t^(−β)/Γ(1−β), and their derivatives;
    the GL sums equal the exact Γ ratios and tend to the continuous forms."""
    alpha, beta, n = 0.8, 0.7, 2000
    c = twin("fractional", {"base": "paper", "memory": n, "ks": 0.0})
    ki, kd, w = 30.0, 0.002, 40.0
    for _ in range(n):
        out = c.step(1.0, 0.0, 0.0)
    dm, db = gl_step_response(-alpha, n), gl_step_response(beta, n)
    dm1 = (dm - gl_step_response(-alpha, n - 1)) / TS
    db1 = (db - gl_step_response(beta, n - 1)) / TS
    t = n * TS
    assert dm == pytest.approx(t**alpha / math.gamma(1 + alpha), rel=2e-3)
    assert db == pytest.approx(t**-beta / math.gamma(1 - beta), rel=2e-3)
    assert dm1 == pytest.approx(t ** (alpha - 1) / math.gamma(alpha), rel=2e-3)
    assert db1 == pytest.approx(t ** (-1 - beta) / math.gamma(-beta), rel=2e-3)
    s = 1.0 + ki * dm + kd * db
    assert c.telemetry()[1] == pytest.approx(s, rel=1e-9)
    expect = (w * ki * dm + w * kd * db + (w + A_FRICTION) * 1.0 + ki * dm1 + kd * db1) / CHI
    assert out == pytest.approx(expect, rel=1e-9)
    der = twin("fractional", {"base": "paper", "memory": n, "form": "derived", "kp": 2.0})
    for _ in range(n):
        out = der.step(1.0, 0.0, 0.0)
    s2 = 2.0 + ki * dm + kd * db
    assert out == pytest.approx((w * s2 + ki * dm1 + kd * db1 + 8.0) / 2.0 / CHI, rel=1e-9)


def test_fractional_memory_forgets():
    """After N samples of zero error, a burst is forgotten: S = 0 exactly."""
    c = twin("fractional", {"base": "paper", "memory": 64})
    for _ in range(10):
        c.step(1.0, 0.0, 0.0)
    for _ in range(64):
        c.step(0.0, 0.0, 0.0)
    assert c.telemetry()[4] == 0.0  # S = k_i D^(−α)e + k_d D^β e


@pytest.mark.parametrize("gain_law", ["static", "rate"])
def test_adaptive_gain_law_and_switching(gain_law):
    c = twin("adaptive", {"base": "paper", "gain_law": gain_law, "H": 1e6})
    delta, wref, n = 0.002, 60.0, 200
    v, om, s_prev = 0.0, 1.0, None
    for k in range(n):
        w = k * delta
        out = c.step(wref, w, 0.0)
        edot = 0.0 if k == 0 else -delta / TS
        s = edot + 15.0 * (wref - w)
        sdot = 0.0 if s_prev is None else (s - s_prev) / TS
        s_prev = s
        shape = 2.0 * abs(s) - 1.5 * abs(sdot) + 0.2
        om = max(1.0, min(1e6, shape if gain_law == "static" else om + TS * shape))
        sigma = s + (math.copysign(1.0, sdot) if sdot else 0.0) / (2.0 * 1.0)
        v += om * TS / CHI * math.copysign(1.0, sigma)
    assert c.telemetry()[6] == pytest.approx(om, rel=1e-12)
    assert out == pytest.approx(15.0 * (wref - w) / CHI + v, rel=1e-12)


def test_super_twisting_integrates_its_current_rate():
    """Constant e, ω, i_q (ESO off): s = c·e, u1 = n·Ts·k2, and i_q* is the sum of Ts·di/dt with
    the paper's u_eq = (B/J − c)i_q + (B/k_t)(c − B/J)ω (T̂_L = 0)."""
    c = twin("super_twisting", "paper")
    e, w, iq, n = 0.4, 30.0, 0.2, 50
    s = 15.0 * e
    u_eq = (A_FRICTION - 15.0) * iq + MOTOR["B"] / KT * (15.0 - A_FRICTION) * w
    expect = 0.0
    for k in range(1, n + 1):
        out = c.step(w + e, w, iq)
        expect += TS * (u_eq + 8.0 * math.sqrt(s) + k * TS * 3.0)
    assert out == pytest.approx(expect, rel=1e-9)
    assert c.telemetry()[5] == pytest.approx(n * TS * 3.0, rel=1e-12)  # u1 [A/s]


@pytest.mark.parametrize("name", [n for n in CONTROLLER_NAMES if n != "super_twisting"])
def test_eso_feed_forward_is_added_to_every_law(name):
    """With the ESO on, i_q* is the ESO-off law plus −d̂/χ (d̂ read from the twin itself)."""
    on, off = twin(name, "paper", eso=True), twin(name, "paper")
    for k in range(40):
        w = 10.0 + 0.05 * k
        on.step(20.0, w, 0.5)
        off.step(20.0, w, 0.5)
        d_hat = on.telemetry()[3]
        unsat_on, unsat_off = on.telemetry()[8], off.telemetry()[8]  # before the ±Imax clamp
        assert unsat_on == pytest.approx(unsat_off - d_hat / CHI, abs=1e-12)


def test_super_twisting_boundary_layer():
    """Inside |s| < φ: |s|^½ sgn(s) → s/√φ and sgn(s) → s/φ (continuous at |s| = φ)."""
    c = twin("super_twisting", {"base": "paper", "phi": 100.0})
    e, w, iq = 0.4, 30.0, 0.0
    s = 15.0 * e  # 6 rad/s² < φ
    u_eq = MOTOR["B"] / KT * (15.0 - A_FRICTION) * w
    u1 = 3.0 * TS * s / 100.0
    out = c.step(w + e, w, iq)
    assert out == pytest.approx(TS * (u_eq + 8.0 * s / math.sqrt(100.0) + u1), rel=1e-12)
