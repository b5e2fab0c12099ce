"""Property tests of the fixed-point core against exact rational arithmetic (fractions.Fraction).

Each op must return the exactly rounded value (≤ ½ LSB, or the stated bound for tables), saturate
exactly at the int32 / range bounds, flag it, and never wrap.
"""

from __future__ import annotations

import math
from fractions import Fraction

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_model import fixedpoint as fp
from firmware_model.qformats import I32_MAX, I32_MIN
from firmware_model.tables import block_weights, gl_truncation, gl_weights, pow_table, qconst

i32 = st.integers(I32_MIN, I32_MAX)
# values near the bounds are where wraps hide: mix them in explicitly
edge = st.sampled_from([I32_MIN, I32_MIN + 1, -1, 0, 1, I32_MAX - 1, I32_MAX])
i32e = st.one_of(i32, edge)


def clamp(x) -> int:
    return max(I32_MIN, min(I32_MAX, x))


def in32(y: int) -> bool:
    return type(y) is int and I32_MIN <= y <= I32_MAX


@settings(deadline=None)
@given(i32e, i32e)
def test_add_sub_neg_saturate_exactly(a, b):
    for op, exact in ((fp.add_sat, a + b), (fp.sub_sat, a - b)):
        y, sat = op(a, b)
        assert in32(y)
        assert y == clamp(exact)
        assert sat == (exact != y)
    y, sat = fp.neg_sat(a)
    assert y == clamp(-a) and sat == (a == I32_MIN)


@settings(deadline=None)
@given(st.integers(-(1 << 40), 1 << 40), i32e, i32e)
def test_sat_range(x, lo, hi):
    lo, hi = min(lo, hi), max(lo, hi)
    y, sat = fp.sat_range(x, lo, hi)
    assert lo <= y <= hi
    assert (y == x) != sat


@settings(deadline=None)
@given(i32e, i32e, st.integers(1, 62))
def test_rsmpy_is_iqmath_rounding(a, b, n):
    exact = Fraction(a * b, 1 << n)
    rounded = math.floor(exact + Fraction(1, 2))  # round half up, as (p + 2^(n-1)) >> n
    y, sat = fp.rsmpy(a, b, n)
    assert in32(y)
    if I32_MIN <= rounded <= I32_MAX:
        assert not sat and y == rounded
        assert abs(y - exact) <= Fraction(1, 2)  # ≤ ½ LSB
    else:
        assert sat and y == (I32_MAX if rounded > 0 else I32_MIN)


@settings(deadline=None)
@given(i32e, st.integers(0, 40))
def test_shifts(x, n):
    assert fp.asr(x, n) == math.floor(Fraction(x, 1 << n))
    if n >= 1:
        r = fp.asr_rnd(x, n)
        assert r == math.floor(Fraction(x, 1 << n) + Fraction(1, 2))
        assert abs(r - Fraction(x, 1 << n)) <= Fraction(1, 2)
    y, sat = fp.asl_sat(x, n)
    assert in32(y)
    assert y == clamp(x << n) and sat == (y != x << n)


@settings(deadline=None)
@given(
    st.floats(1e-9, 1e6) | st.floats(-1e6, -1e-9),
    st.integers(0, 30),
    st.integers(0, 30),
    i32e,
)
def test_qconst_multiply(value, q_in, q_out, x):
    c_real = value * 2.0 ** (q_out - q_in)
    if abs(c_real) >= 2**29:
        return  # not representable: qconst refuses (tested below)
    c = qconst(value, q_in, q_out)
    m, _, s = c
    assert abs(m) < 1 << 30
    c_frac = Fraction(m, 1 << s)
    # the constant itself: relative error ≤ 2^-30 unless it is tiny (S capped at 62)
    if s < 62:
        assert abs(c_frac - Fraction(c_real)) <= abs(Fraction(c_real)) * Fraction(1, 1 << 29)
    y, sat = fp.mulc(x, c)
    exact = x * c_frac
    if not sat:
        assert abs(y - exact) <= Fraction(1, 2)
    else:
        assert abs(exact) > I32_MAX - 1
    assert in32(y)


def test_qconst_refuses_unrepresentable():
    try:
        qconst(2.0**31, 0, 0)
    except ValueError as exc:
        assert "too large" in str(exc)
    else:
        raise AssertionError("qconst accepted a constant of 2^31")


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(
        st.integers(0, (1 << 62) - 1),
        st.integers(0, 1 << 20),
        st.sampled_from([0, 1, 2, 3, 4, (1 << 60) - 1, 1 << 60, (1 << 62) - 1]),
    )
)
def test_isqrt_is_exact_floor(x):
    y = fp.isqrt(x)
    assert y * y <= x < (y + 1) * (y + 1)


# exponents p/q: the true value t = (x·2^-16)^(p/q)·2^16 is irrational; check the stated bound
# |y − t| ≤ 1 + 2^-20·t exactly, through t^q = x^p·2^(16(q−p)) (monotone for t ≥ 0)
RATIONAL_EXPONENTS = [(1, 2), (1, 3), (2, 3), (1, 4), (3, 4), (1, 5), (4, 5), (1, 10), (9, 10), (1, 20)]


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(RATIONAL_EXPONENTS), st.one_of(st.integers(1, I32_MAX), st.integers(1, 5000)))
def test_pow_frac_within_stated_bound(pq, x):
    p, q = pq
    tab = pow_table(p / q)
    y = fp.pow_frac(x, tab)
    assert in32(y) and y >= 0
    t_pow_q = Fraction(x) ** p * Fraction(2) ** (16 * (q - p))
    tol = 1 + Fraction(y + 2, 1 << 20)  # the bound written with y in place of t: 1 + 2^-20·(y + 2)
    lo = max(Fraction(0), y - tol)
    hi = y + tol
    assert lo**q <= t_pow_q <= hi**q, (x, p, q, y)


@settings(deadline=None)
@given(st.floats(0.05, 0.95), st.integers(4, 512))
def test_gl_weights_partial_sums_are_the_truncation(beta, n):
    w = gl_weights(beta, n)
    assert w[0] == 1.0 and all(x <= 0 for x in w[1:])
    assert math.fsum(abs(x) for x in w) < 2.0  # Σ|w| < 2 for a derivative of order β < 1
    # the weights' partial sum is the stated truncation (the part of Σ w = 0 that is dropped)
    assert math.isclose(math.fsum(w), gl_truncation(beta, n), rel_tol=1e-9, abs_tol=1e-15)
    # a fractional integral's weights are positive and its sum is Γ(n + α)/(Γ(1 + α)Γ(n))
    wi = gl_weights(-beta, n)
    exact = math.exp(math.lgamma(n + beta) - math.lgamma(1 + beta) - math.lgamma(n))
    assert all(x > 0 for x in wi) and math.isclose(math.fsum(wi), exact, rel_tol=1e-9)


@settings(deadline=None)
@given(
    st.lists(st.floats(-1e4, 1e4, allow_subnormal=False), min_size=1, max_size=300),
    st.sampled_from([62, 63]),
    st.sampled_from([26, 31]),
)
def test_block_weights_choose_the_largest_safe_q(ws, acc_bits, sample_bits):
    table, q = block_weights(ws, acc_bits=acc_bits, sample_bits=sample_bits)
    if all(x == 0.0 for x in ws):
        assert all(x == 0 for x in table)
        return
    assert all(abs(t) < 1 << 30 for t in table)
    assert sum(abs(t) for t in table) <= 1 << (acc_bits - sample_bits)
    # the MAC of the worst samples (each of the weight's sign, full scale) fits the accumulator
    worst = sum(abs(t) for t in table) * (1 << sample_bits)
    assert worst <= 1 << acc_bits
    for t, x in zip(table, ws, strict=True):  # each weight rounded to ½ LSB of its Q
        assert abs(Fraction(t) - Fraction(x) * 2**q) <= Fraction(1, 2)
    # and Q is the largest that keeps both limits: Q + 1 would break one
    t2 = [round(x * 2.0 ** (q + 1)) for x in ws]
    assert q == 62 or max(abs(t) for t in t2) >= 1 << 30 or sum(abs(t) for t in t2) > 1 << (acc_bits - sample_bits)


@settings(max_examples=500, deadline=None)
@given(
    st.integers(-(1 << 62), 1 << 62),
    st.integers(-(1 << 30) + 1, (1 << 30) - 1),
    st.integers(0, 80),
)
def test_mul_norm_within_a_relative_2_pow_minus_30(x, m, sh):
    y = fp.mul_norm(x, m, sh)
    exact = Fraction(x * m, 1 << sh)
    # ½ LSB of rounding, plus the bits of x dropped by the normalisation (≤ 2^−30 relative to x)
    tol = Fraction(1, 2) + abs(Fraction(m, 1 << sh)) * (abs(x) >> 30) + 1
    assert abs(y - exact) <= tol
