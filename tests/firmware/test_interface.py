"""The firmware_model API of docs/interfaces.md: names, signatures, errors, telemetry, counters,
reset, and the reference generator."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import firmware_model
from firmware_model import CONTROLLER_NAMES, LAWS, default_gains, law_params, make_controller, validate_gains
from firmware_model.qformats import I32_MAX, I32_MIN
from firmware_model.reference import ReferenceGenerator
from tests.firmware.plant_sim import IMAX, LSB, MOTOR, TS, closed_loop, q16


def test_names_and_defaults():
    assert CONTROLLER_NAMES == (
        "conventional",
        "integral",
        "terminal",
        "fractional",
        "adaptive",
        "super_twisting",
    )
    for name in CONTROLLER_NAMES:
        g = default_gains(name)
        spec = law_params(name)
        assert list(g) == list(spec)  # every parameter, in the law's order
        for k, v in g.items():
            p = spec[k]
            if p.kind in ("gain", "option"):
                assert p.lo <= v <= p.hi
            elif p.kind == "reading":
                assert v in p.choices
        g[next(iter(g))] = -1.0
        assert default_gains(name) != g  # a copy, not the table itself
        assert validate_gains(name, {}) == default_gains(name) == validate_gains(name, "tuned")


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_unknown_gain_names_the_gain_and_the_allowed_ones(name):
    with pytest.raises(ValueError) as exc:
        make_controller(name, {"gains": {"bogus_gain": 1.0}}, MOTOR, TS, IMAX)
    msg = str(exc.value)
    assert "bogus_gain" in msg and all(p.name in msg for p in LAWS[name])
    assert "\n" not in msg


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"name": "pid"}, "unknown controller"),
        ({"cfg": {"gains": {"k1": 1e9}}}, "outside"),
        ({"cfg": {"gains": {"k1": "fast"}}}, "finite number"),
        ({"cfg": {"eso": {"bandwidth": -5.0}}}, "eso.bandwidth"),
        ({"cfg": {"eso": {"enabled": "yes"}}}, "eso.enabled"),
        ({"cfg": {"eso": {"order": 3}}}, "unknown eso key"),
        ({"cfg": {"eso": {"input": "estimated"}}}, "eso.input"),
        ({"cfg": {"name": "integral"}}, "does not match"),
        ({"cfg": {"gain": {}}}, "unknown controller_cfg key"),
        ({"motor": {"R": 1.0}}, "motor_cfg lacks"),
        ({"Ts": 0.0}, "Ts must be"),
        ({"i_max": 1e6}, "i_max must be"),
        ({"arith": "double"}, "arithmetic"),
    ],
)
def test_bad_configuration_is_one_clear_line(kwargs, needle):
    with pytest.raises(ValueError) as exc:
        make_controller(
            kwargs.get("name", "super_twisting"),
            kwargs.get("cfg", {}),
            kwargs.get("motor", MOTOR),
            kwargs.get("Ts", TS),
            kwargs.get("i_max", IMAX),
            kwargs.get("arith", "fixed"),
        )
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_adaptive_bounds_and_integer_memory_are_checked():
    with pytest.raises(ValueError, match="omega_r <= H"):
        validate_gains("adaptive", {"omega_r": 2000.0, "H": 1000.0})
    with pytest.raises(ValueError, match="integer"):
        validate_gains("fractional", {"memory": 10.5})
    with pytest.raises(ValueError, match="one of continuous, printed"):
        validate_gains("terminal", {"sat": "smooth"})
    with pytest.raises(ValueError, match="true or false"):
        validate_gains("integral", {"anti_windup": 1})
    with pytest.raises(ValueError, match="needs the ESO"):
        make_controller("terminal", {"gains": {"edot": "eso"}, "eso": {"enabled": False}}, MOTOR, TS, IMAX)


@pytest.mark.parametrize("gains", ["paper", "tuned"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_telemetry_contract(name, gains):
    from tests.firmware.test_twins import sync

    fx = make_controller(name, {"gains": gains}, MOTOR, TS, IMAX)
    fl = make_controller(name, {"gains": gains}, MOTOR, TS, IMAX, arithmetic="float")
    for c in (fx, fl):
        assert c.TELEMETRY_FIELDS == firmware_model.qformats.TELEMETRY_FIELDS
        assert {"e", "s", "eso_w", "eso_d", "integ", "u1", "gain"} <= set(c.TELEMETRY_FIELDS)
        assert len(c.TELEMETRY_SCALE) == len(c.TELEMETRY_FIELDS)
    assert all(x == 1.0 for x in fl.TELEMETRY_SCALE)
    r = closed_loop(fx, fixed=True, n=1500, load=(1000, 2000))
    a, b, c = r["seq"][-1]
    sync(fl, fx)  # the twin in the same state, then one more sample into both
    fx.step(a, b, c)
    fl.step(a * LSB, b * LSB, c * LSB)
    si = [v * s for v, s in zip(fx.telemetry(), fx.TELEMETRY_SCALE, strict=True)]
    # SI = raw·scale agrees with the float twin's SI telemetry, field by field (a wrong scale is a
    # factor of 2^n, χ or Ts; the rounding of a term, e.g. c·|e|^α in s, stays within 1 %)
    for f, x, y, scale in zip(fx.TELEMETRY_FIELDS, si, fl.telemetry(), fx.TELEMETRY_SCALE, strict=True):
        assert x == pytest.approx(y, rel=1e-2, abs=4 * scale + 1e-9), f
    assert si[0] == pytest.approx(r["w_ref"] - r["ws"][-2], abs=1e-4)  # e: the last error seen


def test_saturation_is_counted_by_site_and_output_clamped():
    c = make_controller("conventional", {}, MOTOR, TS, IMAX)
    assert c.sat_count == 0
    out = c.step(I32_MAX, I32_MIN, 0)  # e = 2^32 − 1 does not fit int32
    assert out == q16(IMAX) and c.last_clamped == 1
    assert c.sat_counts.get("e") == 1 and c.sat_count >= 1
    out = c.step(I32_MIN, I32_MAX, 0)
    assert out == -q16(IMAX)
    assert c.sat_counts["e"] == 2
    c.reset()
    assert c.sat_count == 0 and c.sat_counts == {}


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_reset_reproduces_the_run_bit_for_bit(name):
    c = make_controller(name, {}, MOTOR, TS, IMAX)
    a = closed_loop(c, fixed=True, n=800, load=(400, 800))
    c.reset()
    b = closed_loop(c, fixed=True, n=800, load=(400, 800))
    assert a["us"] == b["us"]


def test_eso_switch_and_input_choice_change_behaviour():
    off = make_controller("conventional", {"eso": {"enabled": False}}, MOTOR, TS, IMAX)
    assert off.eso is None and off.eso_enabled is False
    on = make_controller("conventional", {"eso": {"enabled": True, "bandwidth": 500.0}}, MOTOR, TS, IMAX)
    assert on.eso_enabled
    meas = closed_loop(on, fixed=True, n=2000, load=(500, 2000))
    cmd = make_controller("conventional", {"eso": {"input": "command"}}, MOTOR, TS, IMAX)
    rc = closed_loop(cmd, fixed=True, n=2000, load=(500, 2000))
    assert meas["us"] != rc["us"]  # the command differs from the measured current by the delay
    ro = closed_loop(off, fixed=True, n=2000, load=(500, 2000))
    # without the ESO the conventional law has a steady error under load (no integral action)
    assert abs(ro["w_ref"] - ro["ws"][-1]) > 10 * abs(meas["w_ref"] - meas["ws"][-1])


# -- reference generator ---------------------------------------------------------------------
def test_reference_steps_on_integer_ticks():
    r = ReferenceGenerator([(0.0, 73.3), (0.2, -10.0), (0.2, 5.0), (0.35, 0.0)], TS)
    assert r.ticks == (0, 2000, 2000, 3500)
    assert r.at(0) == q16(73.3) and r.at(1999) == q16(73.3)
    assert r.at(2000) == q16(5.0)  # two steps on one tick: the last one wins
    assert r.at(3499) == q16(5.0) and r.at(3500) == 0 and r.at(10**7) == 0
    late = ReferenceGenerator([(0.001, 1.0)], TS)
    assert late.at(9) == 0 and late.at(10) == q16(1.0)


def test_reference_ramp_limited():
    rate = 37500.0  # rad/s², 3.75 rad/s per tick
    r = ReferenceGenerator([(0.0, 73.3), (0.001, 0.0)], TS, rate=rate)
    per_tick = round(rate * TS * 65536)
    assert [r.at(k) for k in range(4)] == [0, per_tick, 2 * per_tick, 3 * per_tick]
    assert r.at(10) == 10 * per_tick  # the ramp is cut short by the next step at tick 10 ...
    assert r.at(12) == 8 * per_tick  # ... which ramps down from where it had got to
    assert r.at(30) == 0


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 1.0), st.floats(-1000, 1000)), min_size=1, max_size=8),
    st.lists(st.integers(0, 12000), min_size=1, max_size=50),
    st.sampled_from([None, 1000.0, 50000.0]),
)
def test_reference_random_access_equals_sequential(steps, ks, rate):
    steps = sorted(steps)
    seq = ReferenceGenerator(steps, TS, rate=rate)
    rnd = ReferenceGenerator(steps, TS, rate=rate)
    table = [seq.at(k) for k in range(12001)]
    for k in ks:
        assert rnd.at(k) == table[k]
    if rate is None:  # pure steps: the value of the last step whose tick has come
        for k in ks:
            due = [w for t, w in steps if round(t / TS) <= k]
            assert table[k] == (round(due[-1] * 65536) if due else 0)


def test_reference_slope_is_the_ramps_own():
    rate = 37500.0
    r = ReferenceGenerator([(0.0, 73.3), (0.01, 73.3)], TS, rate=rate)
    per_tick = round(rate * TS * 65536)
    slope_q12 = round(per_tick / 65536 / TS * 4096)
    assert slope_q12 * 2.0**-12 == pytest.approx(rate, rel=1e-4)
    ramp_ticks = -(-q16(73.3) // per_tick)  # the tick at which the ramp reaches the target
    assert [r.slope(k) for k in range(3)] == [slope_q12] * 3
    assert r.slope(ramp_ticks - 1) == slope_q12 and r.slope(ramp_ticks) == 0
    assert ReferenceGenerator([(0.0, 73.3)], TS).slope(5) == 0  # steps: no slope
    down = ReferenceGenerator([(0.0, 10.0), (0.002, 0.0)], TS, rate=rate)
    assert down.slope(20) == -slope_q12


def test_reference_rejects_bad_input():
    for bad, needle in (
        ([], "non-empty"),
        ([(0.2, 1.0), (0.1, 2.0)], "non-decreasing"),
        ([(-1.0, 1.0)], ">= 0"),
        ([(0.0, 1e6)], "Q16 range"),
        ([(0.0,)], "pair"),
    ):
        with pytest.raises(ValueError, match=needle):
            ReferenceGenerator(bad, TS)
    with pytest.raises(ValueError, match="rate"):
        ReferenceGenerator([(0.0, 1.0)], TS, rate=-1.0)


def test_iq_out_of_adc_range_and_extremes_never_leave_int32():
    c = make_controller("super_twisting", {}, MOTOR, TS, IMAX)
    for wr, w, iq in ((I32_MAX, 0, I32_MAX), (I32_MIN, I32_MAX, I32_MIN), (0, 0, 0), (I32_MAX, I32_MAX, 0)):
        y = c.step(wr, w, iq)
        assert type(y) is int and -q16(IMAX) <= y <= q16(IMAX)
        assert all(I32_MIN <= v <= I32_MAX for v in c.telemetry())
    assert c.sat_count > 0
    assert abs(c.step(q16(1.0), q16(1.0), 0) * LSB) <= IMAX
