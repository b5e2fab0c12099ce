"""The load-step excursion bound against closed forms, against this project's plant driven by the
best causal command, and against the paper's printed excursions; and the signed excursions and
the bound as compute_metrics and the bench rows report them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from emulator.analysis.excursion_bound import _DelayCurrent, excursion_bound, first_tick_after
from emulator.analysis.metrics import compute_metrics
from emulator.physics import kernel
from emulator.physics.drive import current_loop_gains, voltage_limit
from emulator.physics.plant import Plant
from emulator.run.adapt import plant_params
from emulator.run.scenario import Scenario
from emulator.study.cases import flatten

RPM = 60.0 / (2.0 * math.pi)  # r/min per rad/s, the tests' own

# the paper's motor and drive
MOTOR = {"R": 0.9, "L": 8.5e-3, "psi_f": 0.175, "p": 4, "J": 2.8e-4, "B": 1.5e-4}
KT = 1.5 * 4 * 0.175  # N·m/A
VDC, IMAX, TS = 300.0, 10.0, 1e-4
W700 = 700.0 / RPM  # 73.30 rad/s
C = 4 * 0.175 / 8.5e-3  # p·ψf/L: slew gained per rad/s of excursion [A/s per rad/s]


def bound(dT: float, *, t_step: float = 0.2, w0: float = W700, i_q0: float | None = None,
          t_first_sample_after: float | None = None, **over) -> dict:  # fmt: skip
    """excursion_bound with the paper's motor and drive (``over`` replaces any of them); i_q0 holds
    the previous load (0 before a braking step, |ΔT| before a removal) and the friction at w0."""
    args = dict(MOTOR, Vdc=VDC, i_max=IMAX, Ts=TS)
    args.update(over)
    if i_q0 is None:
        i_q0 = ((0.0 if dT >= 0 else -dT) + args["B"] * w0) / KT
    t_first = first_tick_after(t_step, args["Ts"]) if t_first_sample_after is None else t_first_sample_after
    return excursion_bound(dT, i_q0=i_q0, w0=w0, t_step=t_step, t_first_sample_after=t_first, **args)


# --- (a) closed forms -------------------------------------------------------------------------


def test_first_tick_after_and_t_act_on_a_tick_and_between_ticks():
    assert first_tick_after(0.2, 1e-4) == pytest.approx(0.2001, abs=1e-15)
    assert first_tick_after(2000 * 1e-4, 1e-4) == pytest.approx(0.2001, abs=1e-15)  # 0.2 off by an ulp
    assert first_tick_after(0.20005, 1e-4) == pytest.approx(0.2001, abs=1e-15)
    assert first_tick_after(0.20009999, 1e-4) == pytest.approx(0.2001, abs=1e-15)
    assert first_tick_after(0.0, 1e-4) == pytest.approx(1e-4)
    assert first_tick_after(0.013, 1e-3, t0=0.0005) == pytest.approx(0.0135)
    on, mid = bound(1.2, t_step=0.2), bound(1.2, t_step=0.20005)
    assert on["t_act"] == pytest.approx(0.2002) and on["delay_s"] == pytest.approx(2 * TS)  # seen at 0.2001
    assert mid["t_act"] == pytest.approx(0.2002) and mid["delay_s"] == pytest.approx(1.5 * TS)
    with pytest.raises(ValueError, match="not after the step"):
        bound(1.2, t_first_sample_after=0.2)


@pytest.mark.parametrize("dT", [1.2, -1.2, 3.0])
@pytest.mark.parametrize("t_step", [0.2, 0.20003])
def test_infinite_slew_leaves_the_delay_alone(dT, t_step):
    """L → 0 with the current held until t_act: the current jumps at t_act, so X = |ΔT|·(t_act − t_j)/J
    (B = 0), and with friction X = |ΔT|·d/J − B·X·d/J, i.e. |ΔT|·d/(J + B·d)."""
    r = bound(dT, t_step=t_step, L=1e-12, B=0.0, current_held_until_act=True)
    d = first_tick_after(t_step, TS) + TS - t_step
    assert r["bound_rad_s"] == pytest.approx(abs(dT) * d / MOTOR["J"], rel=1e-9)
    assert r["delay_part_rad_s"] == pytest.approx(r["bound_rad_s"], rel=1e-9)
    assert r["tau_r"] < 1e-12 and r["reachable"] and not r["window_limited"]
    r = bound(dT, t_step=t_step, L=1e-12, current_held_until_act=True)
    assert r["bound_rad_s"] == pytest.approx(abs(dT) * d / (MOTOR["J"] + MOTOR["B"] * d), rel=1e-9)


def test_hand_computed_slew():
    """The 1.2 N·m braking step of the paper's motor at 700 r/min, held current, B = 0, by hand:
    A = 1.2/2.8e-4 = 4285.7 rad/s², d = 200 µs, ΔI = 1.2/1.05 = 1.1429 A, V_lim = 173.21 V,
    σ(w0) = (173.21 − 0 − 4·0.175·73.304)/8.5e-3 = 14340 A/s (i_q0 = 0), σ(X) = σ(w0) + 82.35·X;
    X = A·d + A·ΔI/(2σ(X)) is the root of c·X² + (σ0 − c·A·d)·X − A·d·σ0 − A·ΔI/2 = 0."""
    r = bound(1.2, B=0.0, i_q0=0.0, current_held_until_act=True)
    A, d, dI = 1.2 / 2.8e-4, 2e-4, 1.2 / KT
    s0 = (VDC / math.sqrt(3) - 4 * 0.175 * W700) / 8.5e-3
    assert r["slew_pre_step_A_per_s"] == pytest.approx(s0, rel=1e-12)
    assert s0 == pytest.approx(14340.3, abs=0.1)
    b, cc = s0 - C * A * d, -A * d * s0 - A * dI / 2
    x_star = (-b + math.sqrt(b * b - 4 * C * cc)) / (2 * C)
    assert r["bound_rad_s"] == pytest.approx(x_star, rel=1e-12)
    assert x_star == pytest.approx(0.857143 + 0.170, abs=1e-3)  # delay 0.857 + slew 0.170 rad/s
    assert r["delay_part_rad_s"] == pytest.approx(A * d, rel=1e-12)
    assert r["tau_r"] == pytest.approx(dI / (s0 + C * x_star), rel=1e-9)
    assert r["slew_A_per_s"] == pytest.approx(s0 + C * x_star, rel=1e-12)
    # σ at the pre-step speed alone would over-state the bound (a falling speed speeds the slew)
    assert r["bound_rad_s"] < A * d + A * dI / (2 * s0)


def test_slew_in_both_directions_by_hand():
    """s = sign(ΔT): σ = (V_lim − s·R·i_q0 − s·p·ψf·w0)/L. A removal (s = −1) has the back-EMF on
    its side: a faster slew, a smaller slew part than the braking step."""
    i0 = 1.2 / KT
    up = bound(1.2, i_q0=0.0, B=0.0, current_held_until_act=True)
    down = bound(-1.2, i_q0=i0, B=0.0, current_held_until_act=True)
    v = VDC / math.sqrt(3)
    assert up["v_lim_V"] == pytest.approx(voltage_limit(plant_params(scenario(0.01)).drive), rel=1e-15)
    assert down["slew_pre_step_A_per_s"] == pytest.approx(
        (v + 0.9 * i0 + 4 * 0.175 * W700) / 8.5e-3, rel=1e-12
    )
    assert down["headroom_A"] == pytest.approx(IMAX + i0)
    assert down["slew_part_rad_s"] < 0.6 * up["slew_part_rad_s"]
    assert down["delay_part_rad_s"] == pytest.approx(up["delay_part_rad_s"], rel=1e-12)


def test_back_emf_current_during_the_delay():
    """With the drive's voltage held, the current rises by δ(τ) = (p·ψf/L)·A·∫e^(−(R/L)(τ−u))·u du:
    δ against a quadrature of that integral, on both sides of the series switch; and with L → 0
    (δ → (p·ψf/R)·A·τ, the slew instant) the closed form X = A·d − (kt·p·ψf/(R·J))·A·d²/2."""
    for L in (8.5e-3, 1e-3, 1e-5):
        rho, c, A = 0.9 / L, 4 * 0.175 / L, 1.2 / 2.8e-4
        dc = _DelayCurrent(c, A, rho, off=False)
        for tau in (1e-5, 1e-4, 2e-4, 1e-3):
            u = np.linspace(0.0, tau, 20001)
            y = c * A * np.exp(-rho * (tau - u)) * u
            q = float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(u)))
            assert dc(tau) == pytest.approx(q, rel=1e-5), (L, tau)
            tt = np.linspace(0.0, tau, 2001)
            dd = np.array([dc(x) for x in tt])
            assert dc.area(tau) == pytest.approx(
                float(np.sum(0.5 * (dd[1:] + dd[:-1]) * np.diff(tt))), rel=1e-5
            )
    r = bound(1.2, L=1e-9, B=0.0)
    A, d = 1.2 / 2.8e-4, 2e-4
    X = A * d - KT * (4 * 0.175 / 0.9) / 2.8e-4 * A * d * d / 2
    assert r["bound_rad_s"] == pytest.approx(X, rel=1e-4)
    assert r["delay_current_A"] == pytest.approx(4 * 0.175 / 0.9 * A * d, rel=1e-4)
    # the paper's L: 7 mA by t_act, 0.4 % off the held-current bound
    r, held = bound(1.2), bound(1.2, current_held_until_act=True)
    assert r["delay_current_A"] == pytest.approx(C * A * d * d / 2, rel=0.01)
    assert r["delay_current_A"] == pytest.approx(0.00701, abs=1e-5)
    assert held["bound_rad_s"] * 0.995 < r["bound_rad_s"] < held["bound_rad_s"]


def test_more_load_than_the_current_can_cancel():
    """|ΔT| = 12 N·m > kt·(Imax − i_q0) = 10.5 N·m: without friction and without a window nothing
    limits the excursion (inf); with a window the model's excursion at the window's end (current
    held, L → 0: the current jumps to Imax at t_act), and without a window but with friction the
    speed at which friction balances the rest, (|ΔT| − kt·headroom)/B."""
    r = bound(12.0, B=0.0, i_q0=0.0)
    assert math.isinf(r["bound_rad_s"]) and not r["reachable"]
    t_w = 0.25
    r = bound(12.0, B=0.0, i_q0=0.0, L=1e-12, current_held_until_act=True, t_window_end=t_w)
    tw, d = t_w - 0.2, 2e-4
    assert r["bound_rad_s"] == pytest.approx((12.0 * tw - KT * IMAX * (tw - d)) / 2.8e-4, rel=1e-9)
    assert r["window_limited"] and not r["reachable"]
    r = bound(12.0, i_q0=0.0)
    assert r["bound_rad_s"] == pytest.approx((12.0 - KT * IMAX) / 1.5e-4, rel=1e-9)
    # a window that ends before t_act: the full deficit up to it
    r = bound(1.2, B=0.0, t_window_end=0.2 + 1.5e-4, current_held_until_act=True)
    assert r["bound_rad_s"] == pytest.approx(1.2 / 2.8e-4 * 1.5e-4, rel=1e-9) and r["window_limited"]
    assert bound(0.0)["bound_rad_s"] == 0.0


def test_the_bound_is_its_own_fixed_point():
    """X* = g(X*): the model's excursion with σ and the friction taken at X* is X* again."""
    for dT in (1.2, -1.2, 5.0, -8.0):
        r = bound(dT)
        x_star = r["bound_rad_s"]
        D = abs(dT) - MOTOR["B"] * x_star
        assert r["friction_relief_Nm"] == pytest.approx(MOTOR["B"] * x_star)
        assert r["current_needed_A"] == pytest.approx(D / KT)
        a = r["delay_part_rad_s"]
        slew = (D - KT * r["delay_current_A"]) / MOTOR["J"] * r["tau_r"] / 2
        assert x_star == pytest.approx(a + slew, rel=1e-9)
        assert r["tau_r"] == pytest.approx((D / KT - r["delay_current_A"]) / r["slew_A_per_s"], rel=1e-9)


# --- (b) this project's plant, driven by the best causal command -----------------------------


def scenario(duration: float, loads=()) -> Scenario:
    return Scenario.model_validate({
        "duration": duration, "reference": {"steps": [{"t": 0.0, "rpm": 700}]},
        "load": {"steps": [{"t": t, "torque": q} for t, q in loads]},
    })  # fmt: skip


def simulate(t_j: float, T_prev: float, T_new: float, command: float | None = None) -> tuple[float, float]:
    """The plant at rest at 700 r/min holding T_prev, the load stepping to T_new at t_j, the command
    i_q0 until the first tick the new load can have reached (two ticks after the tick the plant
    first applies it: it holds T_L(t_k) over each tick), then ``command`` (default ±Imax). Returns
    (the largest s·(w0 − ω) over every 10 µs RK4 substep, i_q0). Each tick's substeps come from the
    kernel run on a copy of the state with 1…10 substeps: the drive's voltage is computed from the
    state at t_k alone, so these are the tick's own intermediate states."""
    sc = scenario(0.03, [(0.0, T_prev), (t_j, T_new)])
    pl = Plant(plant_params(sc))
    m = sc.motor
    i_q0 = (T_prev + m.B * W700) / m.kt
    pl.x[:] = 0.0
    pl.x[kernel.X_IQ], pl.x[kernel.X_W], pl.x[kernel.X_INT_Q] = i_q0, W700, m.R * i_q0  # at rest
    s = 1.0 if T_new >= T_prev else -1.0
    k_load = next(k for k in range(sc.n_ticks) if pl.T_L[k] == T_new)
    k_act = k_load + 2
    cmd = s * sc.drive.i_max if command is None else command
    exc = 0.0
    for k in range(sc.n_ticks):
        iq = i_q0 if k < k_act else cmd
        if k_load <= k < k_act + 5:
            for n in range(1, pl.params.substeps + 1):
                xc, Pc = pl.x.copy(), pl.P.copy()
                Pc[kernel.P_NSUB] = n
                kernel.tick(xc, Pc, iq, pl.T_L[k], True, np.zeros(kernel.N_OUT))
                exc = max(exc, s * (W700 - xc[kernel.X_W]))
            last = xc
        pl.advance(k, iq)
        if k_load <= k < k_act + 5:
            np.testing.assert_allclose(last[:4], pl.x[:4], rtol=1e-13)  # the probe's 10th substep is the tick
        exc = max(exc, s * (W700 - pl.x[kernel.X_W]))
    return exc, i_q0


@pytest.mark.parametrize(("T_prev", "T_new"), [(0.0, 1.2), (1.2, 0.0)])
def test_plant_with_the_best_command_stays_above_and_close_to_the_bound(T_prev, T_new):
    """A load step on a tick: the plant's excursion is at least the bound and within 0.5 % of it
    (0.27 % for the braking step, 0.14 % for the removal): with the ±Imax command the drive's PI
    saturates at once, so the current rises at the voltage slew; what is left is R·i_q growing and
    the speed's fall during the slew, which the bound takes at its most favourable."""
    exc, i_q0 = simulate(0.01, T_prev, T_new)
    b = bound(T_new - T_prev, t_step=0.01, i_q0=i_q0)["bound_rad_s"]
    assert b <= exc <= 1.005 * b, (exc, b, exc / b)


def test_the_held_current_model_is_no_bound_for_this_plant():
    """The plant's drive holds its voltage, not its current, over each tick: as the speed falls the
    back-EMF does too and the current rises by itself (2.7 mA by t_act, against 7 mA in the
    bound's δ). Without that term the 'bound' sits above the plant's excursion by 0.1 %."""
    exc, i_q0 = simulate(0.01, 0.0, 1.2)
    held = bound(1.2, t_step=0.01, i_q0=i_q0, current_held_until_act=True)["bound_rad_s"]
    assert exc < held < 1.002 * exc


@pytest.mark.parametrize(("T_prev", "T_new"), [(0.0, 1.2), (1.2, 0.0)])
def test_plant_with_a_step_between_ticks(T_prev, T_new):
    """t_j halfway between ticks: the bound counts the deficit from t_j to (first tick after) + Ts =
    1.5·Ts; the plant applies the load from the next tick and sees it a tick later, so its
    deficit lasts 2·Ts and its excursion is ~1.26–1.29× the bound."""
    exc, i_q0 = simulate(0.01005, T_prev, T_new)
    b = bound(T_new - T_prev, t_step=0.01005, i_q0=i_q0)["bound_rad_s"]
    assert 1.2 * b < exc < 1.35 * b, (exc, b)


def test_a_command_of_only_the_new_steady_current_lags_by_the_current_loop():
    """Commanding i_q0 + ΔT/kt at t_act keeps the PI linear (Kp·ΔI + the back-EMF feed-forward is
    below V_lim), so the current follows the loop's first-order 1 kHz response (τ = 159 µs, twice
    the slew's τ_r ≈ 80 µs) and never quite closes the deficit: 1.52× the bound. The ±Imax command
    saturates the PI (Kp·(Imax − i_q0) ≫ V_lim), which is why the bound is reached."""
    sc = scenario(0.01)
    g = current_loop_gains(plant_params(sc).motor, plant_params(sc).drive, TS)
    v = voltage_limit(plant_params(sc).drive)
    i_q0 = MOTOR["B"] * W700 / KT
    assert g.kp == pytest.approx(39.86, abs=0.01)
    assert g.kp * (IMAX - i_q0) > 2 * v  # 398 V against 173 V: the bound's command saturates
    assert g.kp * 1.2 / KT + 4 * 0.175 * W700 < v  # 97 V: the steady command does not
    exc, i_q0 = simulate(0.01, 0.0, 1.2, command=(1.2 + MOTOR["B"] * W700) / KT)
    b = bound(1.2, t_step=0.01, i_q0=i_q0)["bound_rad_s"]
    assert 1.4 * b < exc < 1.7 * b, exc / b


# --- (c) the paper's printed excursions ------------------------------------------------------

# (section, r/min as printed, the load step: 0.2 s applies 1.2 N·m, 0.6 s removes it)
PAPER = [("TSMC", +4.70, 0.2), ("TSMC", -5.19, 0.6), ("ASMC", +1.52, 0.2), ("ASMC", -2.19, 0.6),
         ("FOSMC", +3.15, 0.2), ("FOSMC", +6.72, 0.6)]  # fmt: skip


def test_the_papers_printed_excursions_are_all_below_the_bound():
    """The paper's motor (R 0.9 Ω, L 8.5 mH, ψf 0.175 Wb, p 4, J 2.8e-4, B 1.5e-4, Vdc 300 V, ±10 A,
    Ts 100 µs, 700 r/min): 9.77 r/min for the 1.2 N·m step (8.17 delay + 1.60 slew) and 9.04 r/min
    for its removal (8.17 + 0.87). Every printed excursion is below the bound, and below it less
    its sampling margin: no causal controller under this tick contract reaches them."""
    up, down = bound(1.2), bound(-1.2)
    assert up["bound_rpm"] == pytest.approx(9.768, abs=1e-3)
    assert down["bound_rpm"] == pytest.approx(9.035, abs=1e-3)
    for law, printed, t_j in PAPER:
        r = up if t_j == 0.2 else down
        floor = (r["bound_rad_s"] - r["sampling_margin_rad_s"]) * RPM
        assert abs(printed) < floor < r["bound_rpm"], (
            f"{law} at {t_j} s: printed {printed:+.2f} r/min, bound {r['bound_rpm']:.3f} r/min "
            f"(delay {r['delay_part_rpm']:.3f} + slew {r['slew_part_rpm']:.3f}; sampled floor {floor:.3f})"
        )


# --- compute_metrics and the bench row -------------------------------------------------------


def bump(t: np.ndarray, t0: float, amp: float, t_peak: float, width: float) -> np.ndarray:
    """A smooth excursion amp·(x·e^(1−x))², x = (t − t0)/t_peak, from t0, peaking at t0 + t_peak
    [rad/s]; ``width`` scales how long it takes to die out (x·e^(1−x) → 0)."""
    x = np.clip((t - t0) / t_peak, 0.0, None)
    return amp * (x * np.exp(1.0 - x)) ** (2.0 * width)


def test_compute_metrics_reports_signed_excursions_and_the_bound():
    """e = w_ref − w: +0.5 rad/s at 19 ms after the 0.2 s braking step and an undershoot near
    −0.3 rad/s at 80 ms; −0.601 rad/s at 50 ms after the 0.6 s removal (e never positive there:
    exc_pos is the largest e, below 0)."""
    t = np.arange(10000) * TS
    e = (bump(t, 0.2, 0.5, 0.019, 1.0) - bump(t, 0.2, 0.3, 0.08, 20.0)) * (t < 0.6)
    e = e - bump(t, 0.6, 0.6, 0.05, 1.0) - 1e-3 * (t >= 0.6)
    w_ref = np.full_like(t, W700)
    m = compute_metrics(t, w_ref, w_ref - e, np.zeros_like(t), load_steps=[(0.2, 1.2), (0.6, 0.0)],
                        motor=MOTOR, i_max=IMAX, drive={"Vdc": VDC, "i_max": IMAX})  # fmt: skip
    a, b = m["load_steps"]
    s1, s2 = slice(2000, 6000), slice(6000, 10000)
    # (compute_metrics forms e from w_ref − w again: equal to 1e-12)
    assert a["exc_pos_rad_s"]["value"] == pytest.approx(float(np.max(e[s1])), abs=1e-12)
    assert a["exc_pos_rad_s"]["value"] == pytest.approx(0.5, rel=1e-6)
    assert a["exc_pos_time"]["value"] == pytest.approx(0.019, abs=1e-9)
    assert a["exc_pos_rpm"]["value"] == pytest.approx(0.5 * RPM, rel=1e-6)
    assert a["exc_neg_rad_s"]["value"] == pytest.approx(float(np.min(e[s1])), abs=1e-12)
    assert a["exc_neg_rad_s"]["value"] < -0.25
    assert a["exc_neg_time"]["value"] == pytest.approx(float(t[2000 + np.argmin(e[s1])] - 0.2), abs=1e-12)
    assert b["exc_neg_rad_s"]["value"] == pytest.approx(-0.601, rel=1e-6)
    assert b["exc_neg_time"]["value"] == pytest.approx(0.05, abs=1e-9)
    assert b["exc_pos_rad_s"]["value"] == pytest.approx(float(np.max(e[s2])), abs=1e-12)
    assert b["exc_pos_rad_s"]["value"] < 0.0  # signed, not floored
    assert b["exc_pos_rpm"]["unit"] == "r/min" and b["exc_pos_time"]["unit"] == "s"
    assert a["dip_rad_s"]["value"] == pytest.approx(0.5, rel=1e-6)  # the dip as before
    # the bound: the paper's case (the window ends at the next step or the record's end)
    for entry, dT, t_j, t_w in ((a, 1.2, 0.2, 0.6), (b, -1.2, 0.6, t[-1])):
        ref = bound(dT, t_step=t_j, t_window_end=t_w)
        q = entry["excursion_bound_rpm"]
        assert q["value"] == pytest.approx(ref["bound_rpm"], rel=1e-9)
        assert q["delay_part"] + q["slew_part"] == pytest.approx(q["value"], rel=1e-12)
        assert entry["excursion_bound_rad_s"]["value"] == pytest.approx(ref["bound_rad_s"], rel=1e-9)
        assert q["ratio"] == pytest.approx(entry["dip_rpm"]["value"] / q["value"])
        assert q["t_act"] == pytest.approx(ref["t_act"])
    assert "excursion_bound" in m["conventions"] and "excursions" in m["conventions"]
    # no drive, or no R/L: no bound
    m = compute_metrics(
        t, w_ref, w_ref - e, np.zeros_like(t), load_steps=[(0.2, 1.2)], motor=MOTOR, i_max=IMAX
    )
    assert "excursion_bound_rpm" not in m["load_steps"][0] and "exc_pos_rpm" in m["load_steps"][0]
    no_rl = {k: v for k, v in MOTOR.items() if k not in ("R", "L")}
    m = compute_metrics(t, w_ref, w_ref - e, np.zeros_like(t), load_steps=[(0.2, 1.2)], motor=no_rl, i_max=IMAX,
                        drive={"Vdc": VDC})  # fmt: skip
    assert "excursion_bound_rpm" not in m["load_steps"][0]
    # the bench row
    row = flatten(compute_metrics(t, w_ref, w_ref - e, np.zeros_like(t), load_steps=[(0.2, 1.2), (0.6, 0.0)],
                                  motor=MOTOR, i_max=IMAX, drive={"Vdc": VDC}), {}, t, e)  # fmt: skip
    assert row["load_step1.exc_pos_rpm"] == pytest.approx(0.5 * RPM, rel=1e-6)
    assert row["load_step1.exc_pos_t_s"] == pytest.approx(0.019, abs=1e-9)
    assert row["load_step2.exc_neg_rpm"] == pytest.approx(-0.601 * RPM, rel=1e-6)
    assert row["load_step2.exc_neg_t_s"] == pytest.approx(0.05, abs=1e-9)
    assert row["load_step1.exc_neg_t_s"] > 0.019
    assert row["load_step1.exc_bound_rpm"] == pytest.approx(9.768, abs=1e-3)
    assert row["load_step2.exc_bound_rpm"] == pytest.approx(9.035, abs=1e-3)
