"""The chattering measures against closed forms: monotone signals give exactly 0, a sine ripple
its RMS and 4·A·f·T, a decaying ring its energy A²·τ/4 and 4·A·f·τ; and the windows of a run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from emulator.analysis.chatter import (
    chatter_metrics,
    chatter_windows,
    median_window,
    running_median,
    tv_excess,
    window_chatter,
)
from emulator.study.cases import effort_metrics


def ring(u: np.ndarray, A: float, f: float, tau: float) -> np.ndarray:
    """A·e^(−u/τ)·sin(2πf·u) for u ≥ 0, 0 before [A]."""
    return np.where(u >= 0, A * np.exp(-np.clip(u, 0, None) / tau) * np.sin(2 * np.pi * f * u), 0.0)


def ring_energy(A: float, f: float, tau: float) -> float:
    """∫_0^∞ (A·e^(−u/τ)·sin ωu)² du = (A²·τ/4)·(ωτ)²/(1 + (ωτ)²) [A²·s]: A²·τ/4 for f·τ ≫ 1."""
    w = 2 * np.pi * f * tau
    return A * A * tau / 4 * w * w / (1 + w * w)


def ring_tv(A: float, f: float, tau: float) -> float:
    """Total variation of the ring over [0, ∞) [A]: its extrema |v_n| = |v_0|·q^n, q = e^(−π/(ωτ)),
    visited 0 → v_0 → v_1 → …, so TV = 2·|v_0|/(1 − q); → 4·A·f·τ for f·τ ≫ 1."""
    w = 2 * np.pi * f * tau
    phi = math.atan(w)
    v0 = A * math.sin(phi) * math.exp(-phi / w)
    return 2 * v0 / (1 - math.exp(-math.pi / w))


def test_median_window_is_odd_2ms_at_least_3():
    assert median_window(1e-4) == 21
    assert median_window(1e-5) == 201
    assert median_window(5e-4) == 5  # round(4) | 1
    assert median_window(1e-3) == 3
    assert median_window(1e-2) == 3  # round(0.2) = 0 → 1 → at least 3


def test_running_median_leaves_monotone_signals_and_steps_exactly():
    rng = np.random.default_rng(1)
    up = np.cumsum(rng.exponential(1.0, 5000))  # strictly increasing, irregular
    flat_runs = np.repeat(np.arange(50.0), 100)  # a staircase
    for x in (up, -up, flat_runs, np.where(np.arange(1000) < 300, 0.0, 10.0)):
        for W in (3, 21, 201):
            np.testing.assert_array_equal(running_median(x, W), x)


def test_clean_step_and_exponential_approach_give_exactly_zero():
    Ts = 1e-4
    t = np.arange(2000) * Ts
    step = np.where(t >= 0.05, 10.0, 0.0)
    approach = 10.0 * (1.0 - np.exp(-t / 5e-3))
    for x in (step, approach, -approach):
        assert tv_excess(x) == 0.0
        q = window_chatter(x, Ts)
        assert q == {"tv_excess_A": 0.0, "tv_excess_rate_A_per_s": 0.0, "hf_rms_A": 0.0, "hf_energy_A2s": 0.0}
        m = chatter_metrics(t, x, [0.0, 0.05, 0.12], Ts)
        assert m and all(v == 0.0 for v in m.values()), m


@pytest.mark.parametrize("phase", np.linspace(0.0, 2 * np.pi, 7)[:-1])
def test_sine_ripple_rms_and_total_variation(phase):
    """A = 0.5 A at 4 kHz on 3 A, sampled at 10 µs (25 samples a period, 8.04 periods in the 2.01 ms
    median window), 0.2 s. The running median is one of the window's samples and is pulled by the
    0.04 period left over, so it wanders a little around the 3 A offset: hf_rms = A/√2 within 2 %
    (0.5 % at worst over these phases). The sampled peaks sit at most 1 − cos(π·f·Ts) = 0.8 % below A,
    so the excess TV is 4·A·f·T within 1 %."""
    Ts, f, A, T = 1e-5, 4000.0, 0.5, 0.2
    t = np.arange(int(round(T / Ts))) * Ts
    q = window_chatter(3.0 + A * np.sin(2 * np.pi * f * t + phase), Ts)
    assert q["hf_rms_A"] == pytest.approx(A / math.sqrt(2), rel=0.02)
    assert q["hf_energy_A2s"] == pytest.approx(A * A / 2 * T, rel=0.04)
    assert q["tv_excess_A"] == pytest.approx(4 * A * f * T, rel=0.01)
    assert q["tv_excess_rate_A_per_s"] == pytest.approx(4 * A * f, rel=0.01)


@pytest.mark.parametrize("phase", np.linspace(0.0, 2 * np.pi, 7)[:-1])
def test_sine_ripple_at_the_control_period(phase):
    """The project's Ts = 100 µs: a 2 kHz ripple has 5 samples a period and 4.2 periods in the
    21-sample window; the window's middle sample then lands up to a few hundredths of A off the
    offset (4.5 % at worst over these phases), so hf_rms = A/√2 within 6 %."""
    Ts, f, A = 1e-4, 2000.0, 0.5
    t = np.arange(2000) * Ts
    q = window_chatter(1.0 + A * np.sin(2 * np.pi * f * t + phase), Ts)
    assert q["hf_rms_A"] == pytest.approx(A / math.sqrt(2), rel=0.06)


@pytest.mark.parametrize(
    ("Ts", "f", "tau", "tv_rel"), [(1e-5, 2000.0, 0.01, 0.003), (1e-4, 2500.0, 0.005, 1e-3)]
)
def test_decaying_ring_after_a_step_energy_and_total_variation(Ts, f, tau, tv_rel):
    """10 A + A·e^(−t/τ)·sin(2πft) from the window's first sample (the window starts at the step, as
    the event windows do): hf_energy is the ring's energy (A²·τ/4·(ωτ)²/(1 + (ωτ)²): the median of
    the ring over 2 ms is its 10 A level to 1e-4 of the energy) and the excess TV the ring's total
    variation 2|v0|/(1 − q) ≈ 4·A·f·τ (sampled peaks: 0.2 % low at 50 samples a period; 2.5 kHz at
    100 µs samples every peak)."""
    A, T = 1.0, 10 * tau
    u = np.arange(int(round(T / Ts))) * Ts
    q = window_chatter(10.0 + ring(u, A, f, tau), Ts)
    assert q["hf_energy_A2s"] == pytest.approx(ring_energy(A, f, tau), rel=1e-3)
    assert q["hf_energy_A2s"] == pytest.approx(A * A * tau / 4, rel=2e-3)  # f·τ ≥ 12.5
    assert q["tv_excess_A"] == pytest.approx(ring_tv(A, f, tau), rel=tv_rel)
    assert q["tv_excess_A"] == pytest.approx(4 * A * f * tau, rel=tv_rel + 1e-3)


def test_a_step_with_a_ring_is_told_apart_from_a_step_alone():
    """A run at 100 µs: the reference step's command 0 → 10 A, a load step at 0.2 s whose command
    steps 10 → 12 A two ticks later, with or without a 2.5 kHz ring (A = 1 A, τ = 5 ms) after it.
    The step alone: every measure exactly 0. With the ring: the load step's transient window sees
    it; the steady windows (the last 50 ms before each event or the end, where the ring has decayed
    to e^(−30) of A) and the steady ripple of effort_metrics see nothing."""
    Ts, f, tau, A = 1e-4, 2500.0, 0.005, 1.0
    t = np.arange(4000) * Ts
    t_jump = 0.2 + 2 * Ts
    clean = np.where(t >= t_jump - 1e-9, 12.0, 10.0)
    clean[0] = 0.0
    ringing = clean + ring(t - t_jump, A, f, tau)
    events = [0.0, 0.2]
    m0 = chatter_metrics(t, clean, events, Ts)
    assert all(v == 0.0 for v in m0.values()), m0
    m1 = chatter_metrics(t, ringing, events, Ts)
    # the transient window [0.2, 0.22) holds the two flat ticks, the jump and the ring: the median
    # takes the ring's low values for W/2 samples after the jump (the window straddles the step),
    # which weights the ring up there, by at most 3·A²·(W/2 + 1)·Ts
    E = ring_energy(A, f, tau) * (1 - math.exp(-2 * 0.0198 / tau))  # the part inside the window
    W = median_window(Ts)
    assert E < m1["chatter.load_step1.hf_energy_A2s"] < E + 3 * A * A * (W // 2 + 1) * Ts
    assert m1["chatter.transient.hf_rms_A"] == m1["chatter.load_step1.hf_rms_A"] > 0.2
    tv_inside = ring_tv(A, f, tau) * (1 - math.exp(-0.0198 / tau))  # the extrema decay as e^(−t/τ)
    assert m1["chatter.load_step1.tv_excess_A"] == pytest.approx(tv_inside, rel=0.01)
    assert m1["chatter.step.hf_rms_A"] == 0.0
    assert m1["chatter.steady.hf_rms_A"] < 1e-12
    assert m1["chatter.steady.tv_excess_A"] < 1e-10  # ≈ 4·A·e^(−30)·f·50 ms
    assert m1["chatter.run.hf_rms_A"] > 0.0
    eff = effort_metrics(t, ringing, 10.0, [0.2])
    assert eff["iq_ripple_pp_A"] < 1e-12 and eff["iq_tv_steady_A_per_s"] < 1e-9


def test_windows_of_a_run_with_two_load_steps():
    t = np.arange(10000) * 1e-4
    w = chatter_windows(t, [0.0, 0.2, 0.6], 1.0)
    expected = {
        "step": (0.0, 0.02),
        "steady_step": (0.15, 0.2),
        "load_step1": (0.2, 0.22),
        "steady_load_step1": (0.55, 0.6),
        "load_step2": (0.6, 0.62),
        "steady_load_step2": (0.95, 1.0),
        "run": (0.0, 1.0),
    }
    assert list(w) == list(expected)
    for name, (a, b) in expected.items():
        assert w[name] == pytest.approx((a, b), abs=1e-12), name
    # an event after the end has no windows; close events clip the transient and steady windows
    w = chatter_windows(t, [0.0, 0.2, 0.23, 1.5], 1.0)
    assert "load_step3" not in w and "steady_load_step3" not in w
    assert w["load_step1"] == pytest.approx((0.2, 0.22))
    assert w["steady_load_step1"] == pytest.approx((0.22, 0.23))  # starts where the transient ends
    assert w["steady_load_step2"] == pytest.approx((0.95, 1.0))
    w = chatter_windows(t, [0.0, 0.2, 0.21], 1.0)
    assert w["load_step1"] == pytest.approx((0.2, 0.21)) and "steady_load_step1" not in w
    with pytest.raises(ValueError, match="time order"):
        chatter_windows(t, [0.0, 0.6, 0.2], 1.0)


def test_chatter_metrics_keys_and_samples_per_window():
    """Each window's keys, the aggregates, and the samples each window holds (t_k in [a, b))."""
    Ts = 1e-4
    t = np.arange(10000) * Ts
    rng = np.random.default_rng(3)
    iq = rng.normal(size=t.size)
    m = chatter_metrics(t, iq, [0.0, 0.2, 0.6], Ts)
    names = [
        "step",
        "steady_step",
        "load_step1",
        "steady_load_step1",
        "load_step2",
        "steady_load_step2",
        "run",
    ]
    qty = ["tv_excess_A", "tv_excess_rate_A_per_s", "hf_rms_A", "hf_energy_A2s"]
    assert set(m) == {f"chatter.{n}.{k}" for n in [*names, "steady", "transient"] for k in qty}
    sel = slice(2000, 2200)  # load_step1 = [0.2, 0.22): 200 samples
    assert m["chatter.load_step1.tv_excess_A"] == tv_excess(iq[sel])
    assert m["chatter.load_step1.tv_excess_rate_A_per_s"] == pytest.approx(tv_excess(iq[sel]) / 0.02)
    assert m["chatter.steady_load_step2.hf_rms_A"] == window_chatter(iq[9500:], Ts)["hf_rms_A"]
    assert m["chatter.run.hf_energy_A2s"] == window_chatter(iq, Ts)["hf_energy_A2s"]
    for k in qty:
        assert m[f"chatter.steady.{k}"] == max(
            m[f"chatter.{n}.{k}"] for n in names if n.startswith("steady_")
        )
        assert m[f"chatter.transient.{k}"] == max(
            m[f"chatter.{n}.{k}"] for n in ("step", "load_step1", "load_step2")
        )
