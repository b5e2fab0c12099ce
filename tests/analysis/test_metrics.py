"""compute_metrics against closed-form results (first-order response, ramp, bound, dips)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from emulator.analysis.metrics import MetricsError, compute_metrics

RPM = 60.0 / (2.0 * math.pi)  # r/min per rad/s, the tests' own


MOTOR = {"R": 0.9, "L": 8.5e-3, "psi_f": 0.175, "p": 4, "J": 2.8e-4, "B": 1.5e-4}
MOTOR_NO_B = {**MOTOR, "B": 0.0}
KT = 1.5 * 4 * 0.175  # N·m/A
W700 = 700.0 / RPM  # 73.30 rad/s


def v(d: dict) -> float:
    return d["value"]


def first_order(tau: float, W: float, ts: float, T: float, dt: float):
    t = np.arange(0.0, T + dt / 2, dt)
    on = t >= ts - 1e-12
    x = np.where(on, t - ts, 0.0)
    w_ref = np.where(on, W, 0.0)
    w = np.where(on, W * (1.0 - np.exp(-x / tau)), 0.0)
    return t, w_ref, w


def test_first_order_closed_forms():
    tau, W, ts, T, dt = 5e-3, W700, 0.01, 0.1, 1e-5
    t, w_ref, w = first_order(tau, W, ts, T, dt)
    m = compute_metrics(t, w_ref, w, np.zeros_like(t), motor=MOTOR, i_max=10.0)
    L = T - ts  # window length after the step
    ise = W**2 * tau / 2 * (1 - math.exp(-2 * L / tau))
    iae = W * tau * (1 - math.exp(-L / tau))
    itse = W**2 * ((tau / 2) ** 2 - (tau / 2) * math.exp(-2 * L / tau) * (L + tau / 2))
    itae = W * (tau**2 - tau * math.exp(-L / tau) * (L + tau))
    tr = m["tracking"]
    assert v(m["step"]["t_step"]) == pytest.approx(ts)
    assert v(tr["ISE_rad_s"]) == pytest.approx(ise, rel=1e-5)
    assert v(tr["IAE_rad_s"]) == pytest.approx(iae, rel=1e-5)
    assert v(tr["ITSE_rad_s"]) == pytest.approx(itse, rel=1e-5)
    assert v(tr["ITAE_rad_s"]) == pytest.approx(itae, rel=1e-5)
    assert v(tr["ISE_rpm"]) == pytest.approx(ise * RPM**2, rel=1e-5)
    assert v(tr["IAE_rpm"]) == pytest.approx(iae * RPM, rel=1e-5)
    assert v(tr["rise_time"]) == pytest.approx(tau * math.log(9), rel=1e-4)
    assert v(tr["settling_time"]) == pytest.approx(tau * math.log(50), rel=1e-4)
    assert v(tr["overshoot"]) == 0.0
    # steady state: mean of W e^{-x/tau} over the last 50 ms (closed form)
    a, b = (T - 0.05) - ts, T - ts
    sse = W * tau * (math.exp(-a / tau) - math.exp(-b / tau)) / 0.05
    assert v(m["full_run"]["steady_state_error_rad_s"]) == pytest.approx(sse, rel=1e-3)
    # a first-order lag is slower than the time-optimal response: every ratio > 1
    for k in ("ISE_rad_s", "IAE_rad_s", "ITSE_rad_s", "ITAE_rad_s", "rise_time", "settling_time"):
        assert tr[k]["ratio"] > 1.0, k


def test_ramp_at_the_acceleration_limit_meets_the_bound():
    """w = min(a·x, W) with a = kt·Imax/J is the B = 0 bound itself: ratio 1, known IAE."""
    a = KT * 10.0 / MOTOR_NO_B["J"]
    assert a == pytest.approx(37500.0)
    dt, ts = 1e-6, 1e-3
    t = np.arange(0.0, 0.02, dt)
    on = t >= ts - 1e-12
    w = np.where(on, np.minimum(a * (t - ts), W700), 0.0)
    w_ref = np.where(on, W700, 0.0)
    iq = np.where(on & (w < W700), 10.0, 0.0)
    m = compute_metrics(t, w_ref, w, iq, motor=MOTOR_NO_B, i_max=10.0)
    t_r = W700 / a
    tr = m["tracking"]
    assert v(m["bound"]["reach_time"]) == pytest.approx(t_r, rel=1e-12)
    assert v(m["bound"]["rise_time"]) == pytest.approx(0.8 * W700 / 37500.0, rel=1e-12)
    assert v(m["bound"]["rise_time"]) == pytest.approx(1.56e-3, abs=0.005e-3)
    closed = {
        "IAE": W700 * t_r / 2,
        "ISE": W700**2 * t_r / 3,
        "ITAE": W700 * t_r**2 / 6,
        "ITSE": W700**2 * t_r**2 / 12,
    }
    for name, val in closed.items():
        assert tr[f"{name}_rad_s"]["bound"] == pytest.approx(val, rel=1e-10), name
        assert v(tr[f"{name}_rad_s"]) == pytest.approx(val, rel=1e-3), name
        assert tr[f"{name}_rad_s"]["ratio"] == pytest.approx(1.0, abs=1e-3), name
    assert tr["rise_time"]["ratio"] == pytest.approx(1.0, abs=1e-3)
    assert v(m["current"]["iq_peak"]) == 10.0
    assert v(m["current"]["iq_time_at_limit"]) == pytest.approx(t_r, abs=2 * dt)
    assert v(m["current"]["iq_total_variation"]) == pytest.approx(20.0)  # up 10 A, down 10 A


def _rk4_bound(B: float, n: int = 200000):
    """Independent numerical solution of J dw/dt = kt·Imax - B·w (RK4), crossing times."""
    J = MOTOR["J"]
    f = lambda w: (KT * 10.0 - B * w) / J  # noqa: E731
    h = 3e-3 / n
    w, t, ts = 0.0, 0.0, {}
    levels = {"t10": 0.1 * W700, "t90": 0.9 * W700, "t100": W700}
    while len(ts) < 3:
        k1 = f(w)
        k2 = f(w + h / 2 * k1)
        k3 = f(w + h / 2 * k2)
        k4 = f(w + h * k3)
        w_new = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        for name, lv in levels.items():
            if name not in ts and w_new >= lv:
                ts[name] = t + h * (lv - w) / (w_new - w)
        w, t = w_new, t + h
    return ts


def test_bound_with_friction_is_exact():
    B = MOTOR["B"]
    dt = 1e-5
    t = np.arange(0.0, 0.05, dt)
    w_ref = np.full_like(t, W700)  # reference already stepped at t[0], motor at rest
    w = np.zeros_like(t)
    m = compute_metrics(t, w_ref, w, np.zeros_like(t), motor=MOTOR, i_max=10.0)
    assert v(m["step"]["t_step"]) == 0.0 and v(m["step"]["w_start"]) == 0.0
    # analytic: t(ω) = (J/B)·ln(w∞ / (w∞ - ω)), w∞ = kt·Imax/B
    w_inf = KT * 10.0 / B
    tm = MOTOR["J"] / B
    t_of = lambda om: tm * math.log(w_inf / (w_inf - om))  # noqa: E731
    rise = t_of(0.9 * W700) - t_of(0.1 * W700)
    assert v(m["bound"]["rise_time"]) == pytest.approx(rise, rel=1e-9)
    assert rise > 0.8 * W700 / 37500.0  # friction makes it (slightly) slower than 1.5638 ms
    num = _rk4_bound(B)
    assert v(m["bound"]["rise_time"]) == pytest.approx(num["t90"] - num["t10"], rel=1e-6)
    assert v(m["bound"]["reach_time"]) == pytest.approx(num["t100"], rel=1e-6)
    # the motor never moves: ISE = W²·T (trapezoid exact for a constant)
    assert v(m["tracking"]["ISE_rad_s"]) == pytest.approx(W700**2 * t[-1], rel=1e-12)
    assert v(m["tracking"]["rise_time"]) is None and v(m["tracking"]["settling_time"]) is None


def test_saturated_p_controller_cannot_beat_the_bound():
    """Simulate J dw/dt = kt·clip(Kp·e, ±Imax) - B·w; every index ratio must be >= 1."""
    J, B, dt = MOTOR["J"], MOTOR["B"], 1e-6
    n = 30000
    t = np.arange(n) * dt
    w = np.zeros(n)
    iq = np.zeros(n)
    for k in range(n - 1):
        iq[k] = np.clip(2.0 * (W700 - w[k]), -10.0, 10.0)
        w[k + 1] = w[k] + dt * (KT * iq[k] - B * w[k]) / J
    iq[-1] = iq[-2]
    m = compute_metrics(t, np.full(n, W700), w, iq, motor=MOTOR, i_max=10.0)
    for k in ("ISE_rad_s", "IAE_rad_s", "ITSE_rad_s", "ITAE_rad_s", "rise_time", "settling_time"):
        assert m["tracking"][k]["ratio"] >= 1.0 - 1e-3, k


def test_load_dip_and_recovery():
    tau, W, dt = 2e-3, W700, 1e-5
    t, w_ref, w = first_order(tau, W, 0.0, 0.2, dt)
    tl1, D, a, b = 0.05, 5.0, 2e-3, 12e-3  # triangular dip: down to D at +a, back at +b
    x = t - tl1
    dip = np.where((x >= 0) & (x < a), D * x / a, 0.0)
    dip += np.where((x >= a) & (x < b), D * (b - x) / (b - a), 0.0)
    tl2, h = 0.12, 1.0  # load removed: a small upward bump that stays inside the band
    x2 = t - tl2
    bump = np.where((x2 >= 0) & (x2 < 4e-3), h * np.sin(np.pi * np.clip(x2, 0, 4e-3) / 4e-3), 0.0)
    w = w - dip + bump
    m = compute_metrics(
        t, w_ref, w, np.zeros_like(t), load_steps=[(tl1, 0.5), (tl2, 0.0)], motor=MOTOR, i_max=10.0
    )
    band = 0.02 * W
    # settling is measured up to the first load step and ignores the dip
    assert v(m["step"]["window_end"]) == pytest.approx(tl1)
    assert v(m["tracking"]["settling_time"]) == pytest.approx(tau * math.log(50), rel=1e-4)
    s1, s2 = m["load_steps"]
    assert v(s1["delta_torque"]) == 0.5 and v(s2["delta_torque"]) == -0.5
    assert v(s1["dip_rad_s"]) == pytest.approx(D, rel=1e-6)
    assert v(s1["dip_rpm"]) == pytest.approx(D * RPM, rel=1e-6)
    assert v(s1["dip_pct_of_ref"]) == pytest.approx(D / W * 100, rel=1e-6)
    assert v(s1["time_of_dip"]) == pytest.approx(a, abs=dt)
    assert v(s1["recovery_time"]) == pytest.approx(b - (b - a) * band / D, abs=1e-7)
    # load removed: the speed rises (e < 0), dip counted along sign(ΔT) = -1; never left the band
    assert v(s2["dip_rad_s"]) == pytest.approx(h, rel=1e-3)
    assert v(s2["recovery_time"]) == 0.0


def test_not_recovered_is_none_and_band_fallback():
    """Settled at the start (no step: Δ = 0) → band falls back to 2 % of w_ref; dip never recovers."""
    dt = 1e-4
    t = np.arange(0.0, 0.1, dt)
    W = 100.0
    w = np.where(t >= 0.05, W - 10.0, W)
    m = compute_metrics(
        t, np.full_like(t, W), w, np.zeros_like(t), load_steps=[(0.05, 0.3)], motor=MOTOR, i_max=10.0
    )
    (s,) = m["load_steps"]
    assert v(s["band_rad_s"]) == pytest.approx(2.0)
    assert v(s["dip_rad_s"]) == pytest.approx(10.0)
    assert v(s["recovery_time"]) is None
    assert v(m["tracking"]["rise_time"]) is None


def test_output_is_json_and_every_number_has_a_unit():
    t, w_ref, w = first_order(3e-3, W700, 0.005, 0.08, 1e-4)
    m = compute_metrics(t, w_ref, w, np.sin(t * 1e3), load_steps=[(0.05, 0.2)], motor=MOTOR, i_max=10.0)
    json.dumps(m, allow_nan=False)

    def walk(node, path):
        if isinstance(node, dict):
            if "value" in node:
                assert isinstance(node.get("unit"), str), path
                for k, x in node.items():
                    if k != "unit":
                        assert x is None or isinstance(x, float), f"{path}.{k}"
                return
            for k, x in node.items():
                walk(x, f"{path}.{k}")
        elif isinstance(node, list):
            for i, x in enumerate(node):
                walk(x, f"{path}[{i}]")
        else:
            assert isinstance(node, str), f"{path}: bare {type(node).__name__} without a unit"

    walk(m, "metrics")
    # total variation of sin(1000 t): Σ|Δ| matches the numpy computation
    iq = np.sin(t * 1e3)
    assert v(m["current"]["iq_total_variation"]) == pytest.approx(np.abs(np.diff(iq)).sum())
    assert v(m["current"]["iq_rms"]) == pytest.approx(math.sqrt(np.trapezoid(iq**2, t) / t[-1]))


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"w": np.zeros(5)}, "w has 5 samples"),
        ({"w_ref": np.full(10, np.nan)}, "w_ref contains NaN"),
        ({"motor": {"p": 4, "J": 1e-3}}, "motor dict lacks 'psi_f'"),
        ({"t": np.zeros(10)}, "strictly increasing"),
        ({"i_max": 0.0}, "i_max must be > 0"),
    ],
)
def test_bad_input_one_line(kwargs, msg):
    args = {
        "t": np.arange(10.0),
        "w_ref": np.ones(10),
        "w": np.zeros(10),
        "iq_ref": np.zeros(10),
        "motor": MOTOR,
        "i_max": 10.0,
    }
    args.update(kwargs)
    with pytest.raises(MetricsError, match=msg) as ei:
        compute_metrics(args.pop("t"), args.pop("w_ref"), args.pop("w"), args.pop("iq_ref"), **args)
    assert "\n" not in str(ei.value)


def test_held_is_a_forward_fill_as_arrow_computes_it():
    """metrics.held against pyarrow's own fill_null_forward (NaN read as null), the first value 0."""
    import pyarrow as pa
    import pyarrow.compute as pc

    from emulator.analysis.metrics import held

    rng = np.random.default_rng(3)
    x = rng.normal(size=500)
    x[rng.random(500) < 0.3] = np.nan
    x[:4] = np.nan  # unanswered from the start: 0 until the first answer
    want = pc.fill_null_forward(pa.array(x, from_pandas=True)).to_numpy(zero_copy_only=False)
    want = np.where(np.isnan(want), 0.0, want)
    assert np.array_equal(held(x), want)
    assert held(np.array([])).size == 0


def test_a_run_and_the_benchmark_judge_one_record_alike():
    """A lockstep record with stretches the controller did not answer (its columns NaN, as in a
    real-time run): the run's metrics.json figures and the benchmark's row agree index for index."""
    from emulator.analysis.metrics import record_metrics
    from emulator.run.adapt import load_steps
    from emulator.run.lockstep import lockstep_signals
    from emulator.run.scenario import load_scenario
    from emulator.study.cases import Case, reduce_run

    sc = load_scenario("paper_dist", {"duration": 0.7})
    sig = {k: np.asarray(v, dtype=float).copy() for k, v in lockstep_signals(sc, interface="loopback").items()}
    for a, b in ((3, 9), (2005, 2040), (6000, 6003)):
        sig["w_ref"][a:b] = np.nan
        sig["iq_ref"][a:b] = np.nan
    m = record_metrics(sig, load_steps=load_steps(sc), motor=sc.motor.model_dump(), i_max=sc.drive.i_max,
                       drive=sc.drive.model_dump())  # fmt: skip
    row = reduce_run(Case(sc.controller.name, "tuned", "tuned", "paper_dist"), sc, sig).metrics
    for idx in ("ISE", "IAE", "ITSE", "ITAE"):
        assert row[f"tracking.{idx}_rpm"] == m["tracking"][f"{idx}_rpm"]["value"]
    assert row["overshoot_pct"] == m["tracking"]["overshoot"]["value"]
    assert row["load_step1.dip_rpm"] == m["load_steps"][0]["dip_rpm"]["value"]
    assert np.isfinite(row["iq_rms_A"]) and row["iq_rms_A"] > 0
