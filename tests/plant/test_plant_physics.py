"""The plant against independent expectations: analytic solutions, a conservation law, an
independent integrator, and the current loop's design bandwidth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from emulator.physics import kernel
from emulator.physics.drive import voltage_limit
from emulator.physics.plant import Plant
from emulator.run.adapt import plant_params
from emulator.run.scenario import MotorConfig, Scenario

KT = 1.5 * 4 * 0.175  # N·m/A with the paper's motor


def scenario(**over):
    """The plant's part of a scenario, schema-checked."""
    data = {"duration": 1.0, "reference": {"steps": [{"t": 0.0, "rpm": 700}]}}
    data.update(over)
    return Scenario.model_validate(data)


def locked_rotor_scenario(duration: float) -> Scenario:
    """J = 100 kg·m²: the rotor does not move in the test's time. A plant test only: the pair's
    schema refuses it (χ = 3pψf/(2J) below what the firmware's Q formats hold), so the motor
    is swapped in after validation."""
    sc = scenario(duration=duration)
    return sc.model_copy(update={"motor": MotorConfig(J=100.0)})


def plant(sc: Scenario, **kw) -> Plant:
    """The plant of a scenario, as the plant node builds it."""
    return Plant(plant_params(sc), **kw)


def run_const_iq(pl: Plant, iq: float, n: int) -> np.ndarray:
    """States (i_d, i_q, ω, θ) at t_0..t_n with a constant current command."""
    out = np.zeros((n + 1, 4))
    out[0] = pl.state
    for k in range(n):
        pl.advance(k, iq)
        out[k + 1] = pl.state
    return out


def test_steady_state_current_holds_load_torque():
    """A speed PI (in the test) holds 73.3 rad/s under 1.2 N·m: i_q = (T_L + Bω)/Kt; with B = 0, T_L/Kt."""
    for B in (1.5e-4, 0.0):
        sc = scenario(motor={"B": B}, load={"steps": [{"t": 0.0, "torque": 1.2}]}, duration=0.6)
        pl = plant(sc)
        w_ref, kp, ki, integ = 73.3, 0.5, 40.0, 0.0
        for k in range(sc.n_ticks):
            e = w_ref - pl.state[2]
            integ += ki * e * sc.control_period
            pl.advance(k, kp * e + integ)
        i_q, w = pl.state[1], pl.state[2]
        assert w == pytest.approx(w_ref, abs=1e-3)
        assert i_q == pytest.approx((1.2 + B * w) / KT, rel=1e-4)
    assert i_q == pytest.approx(1.142857, abs=1e-5)  # the 1.143 A (B = 0)


def test_free_acceleration_matches_analytic_solution():
    """At constant i_q = I: ω(t) = ω∞ + (ω(t1) − ω∞)·e^(−(B/J)(t − t1)), ω∞ = Kt·I/B (after the current settles)."""
    sc = scenario(duration=0.06)
    pl = plant(sc)
    I = 0.5  # 1875 rad/s²: stays far below the voltage limit
    x = run_const_iq(pl, I, sc.n_ticks)
    t = np.arange(sc.n_ticks + 1) * sc.control_period
    k1 = 100  # 10 ms: the 1 kHz current loop has settled (e^-63)
    # the drive holds i_q constant (0.1 % below I: the back-EMF ramps inside each held-voltage tick)
    i_q = x[k1:, 1]
    assert i_q.mean() == pytest.approx(I, rel=2e-3)
    assert i_q.std() < 1e-3 * I
    b = 1.5e-4 / 2.8e-4
    w_inf = KT * i_q.mean() / 1.5e-4
    w_exact = w_inf + (x[k1, 2] - w_inf) * np.exp(-b * (t[k1:] - t[k1]))
    np.testing.assert_allclose(x[k1:, 2], w_exact, rtol=5e-4)  # i_q settles its last 0.1 % meanwhile
    # the slope is the analytic acceleration (Kt·I − Bω)/J = 1875 rad/s² at low speed
    assert (x[-1, 2] - x[k1, 2]) / (t[-1] - t[k1]) == pytest.approx(
        (KT * i_q.mean() - 1.5e-4 * x[k1:, 2].mean()) / 2.8e-4, rel=1e-3
    )


def test_speed_saturates_at_back_emf_limit():
    sc = scenario(duration=0.5)
    pl = plant(sc)
    x = run_const_iq(pl, 10.0, sc.n_ticks)
    w_top = voltage_limit(sc.drive) / (sc.motor.p * sc.motor.psi_f)  # 247.4 rad/s
    assert w_top == pytest.approx(247.4, abs=0.1)
    assert x[-1, 2] == pytest.approx(w_top, rel=5e-3)
    assert x[-1, 2] < w_top  # the R·i and L terms eat a little of the voltage
    assert abs(x[-1, 2] - x[-100, 2]) < 1e-3  # settled: no more acceleration
    assert pl.out[kernel.O_UMAG] == pytest.approx(voltage_limit(sc.drive), rel=1e-9)
    assert pl.vlimit_count > 0


def test_rk4_10us_and_1us_agree():
    sc = scenario(duration=0.2, load={"steps": [{"t": 0.1, "torque": 1.2}]})
    a, b = plant(sc), plant(sc)
    b.set_substeps(100)  # 1 µs
    for k in range(sc.n_ticks):
        iq = 3.0 * math.sin(2 * math.pi * 20 * k * sc.control_period) + 1.5
        a.advance(k, iq)
        b.advance(k, iq)
    for va, vb in zip(a.state, b.state, strict=True):
        assert va == pytest.approx(vb, rel=1e-6, abs=1e-9)


def test_current_loop_step_matches_design_bandwidth():
    """Locked rotor (huge J): i_q(t_k) = i*(1 − e^(−ω_bw t_k)) at the samples, ω_bw = 2π·1 kHz."""
    sc = locked_rotor_scenario(0.01)
    pl = plant(sc)
    x = run_const_iq(pl, 1.0, 30)
    t = np.arange(31) * sc.control_period
    w_bw = 2 * math.pi * 1000.0
    expected = 1.0 - np.exp(-w_bw * t)
    assert np.max(np.abs(x[:, 1] - expected)) < 5e-3
    # the bandwidth read back from the samples: −ln(1 − i_q(t_k)/i*)/t_k = ω_bw
    w_est = -np.log(1.0 - x[1:6, 1]) / t[1:6]
    np.testing.assert_allclose(w_est, w_bw, rtol=0.01)
    # and the d axis stays at 0 (decoupling)
    assert np.max(np.abs(x[:, 0])) < 1e-3


def test_power_balance():
    """∫1.5·u·i dt = ∫1.5·R·i² dt + Δ(0.75·L·i²) + ∫ω·T_e dt, and ∫ω·T_e dt = ΔE_kin + ∫(Bω² + T_L·ω) dt."""
    sc = scenario(duration=0.05, load={"steps": [{"t": 0.0, "torque": 0.5}]})
    pl = plant(sc)
    pl.set_substeps(1)
    pl.Ts_fine = h = 1e-5
    pl.P[kernel.P_H] = h
    n = 5000
    rec = np.zeros((n + 1, 7))
    i_d, i_q, w, _ = pl.state
    rec[0, :3] = (i_d, i_q, w)
    for k in range(n):
        pl.advance(0, 4.0 if k < 2500 else -3.0)  # T_L is constant: tick 0's value
        rec[k, 3:5] = pl.out[0], pl.out[1]  # u held over [t_k, t_k + h)
        i_d, i_q, w, _ = pl.state
        rec[k + 1, :3] = (i_d, i_q, w)
    R, L, J, B = 0.9, 8.5e-3, 2.8e-4, 1.5e-4
    idd, iqq, ww = rec[:, 0], rec[:, 1], rec[:, 2]
    ud, uq = rec[:-1, 3], rec[:-1, 4]
    mid = lambda v: 0.5 * (v[1:] + v[:-1])  # noqa: E731 - trapezoid over each step
    p_in = 1.5 * (ud * mid(idd) + uq * mid(iqq))
    p_cu = 1.5 * R * mid(idd**2 + iqq**2)
    p_mech = mid(ww * KT * iqq)
    e_mag = 0.75 * L * (idd**2 + iqq**2)
    lhs = p_in.sum() * h
    rhs = p_cu.sum() * h + (e_mag[-1] - e_mag[0]) + p_mech.sum() * h
    assert lhs == pytest.approx(rhs, rel=1e-3)
    w_mech = p_mech.sum() * h
    e_kin = 0.5 * J * (ww[-1] ** 2 - ww[0] ** 2)
    loss = (mid(B * ww**2) + mid(0.5 * ww)).sum() * h
    assert w_mech == pytest.approx(e_kin + loss, rel=1e-3)


def test_compiled_kernel_equals_interpreted():
    from numba.core.registry import CPUDispatcher

    assert isinstance(kernel.tick, CPUDispatcher) and kernel.tick_py is not kernel.tick  # two implementations
    sc = scenario(duration=0.02, load={"coulomb": 0.05, "steps": [{"t": 0.01, "torque": 0.3}]})
    a, b = plant(sc), plant(sc, compiled=False)
    for k in range(200):
        iq = 12.0 if k > 150 else 5.0  # beyond ±i_max at the end: the clamp flag too
        fa, fb = a.advance(k, iq), b.advance(k, iq)
        assert fa == fb
        np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.phys, b.phys, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(a.y, b.y)
    assert a.clamp_count == b.clamp_count == 49


def test_tick_telemetry_is_the_state_sample_and_voltages_of_that_tick():
    """phys after advance(k) holds x_k (before the step), y_k as decoded from its raw integers,
    and the voltages the drive held over the tick; the flags say whether the command was clamped."""
    sc = scenario(duration=0.02)
    pl = plant(sc)
    col = {c: i for i, c in enumerate(kernel.PHYS_COLUMNS)}
    for k in range(120):
        i_d, i_q, w, th = pl.state
        y = pl.sample(k)
        flags = pl.advance(k, 11.0 if k == 100 else 4.0)
        ph = pl.phys
        assert (ph[col["w"]], ph[col["theta"]], ph[col["i_d"]], ph[col["i_q"]]) == (w, th, i_d, i_q)
        assert tuple(ph[[col["speed_raw"], col["angle_raw"], col["id_raw"], col["iq_raw"]]]) == y
        assert ph[col["w_meas"]] == y[0] / 65536.0 and ph[col["i_q_meas"]] == y[3] / 2048.0
        assert tuple(ph[[col["u_d"], col["u_q"], col["u_mag"], col["T_e"]]]) == tuple(pl.out[:4])
        assert bool(flags & 2) == (k == 100)  # 11 A > i_max = 10 A


def test_disabled_drive_lets_the_rotor_coast():
    """Gates off: no current, the rotor decelerates by B and T_L only (analytic exponential)."""
    sc = scenario(duration=0.2)
    pl = plant(sc)
    run_const_iq(pl, 5.0, 200)
    w0 = pl.state[2]
    for k in range(200, 1200):
        pl.advance(k, 5.0, enabled=False)
    t = 1000 * sc.control_period
    assert pl.state[1] == 0.0
    assert pl.state[2] == pytest.approx(w0 * math.exp(-1.5e-4 / 2.8e-4 * t), rel=1e-9)
