"""Fixed-point core (runtime): int32 values in Q formats, int64 products, rounding shifts.

Integers only (no float, no division, no math/numpy) — a line-by-line port to C uses int32_t
values and int64_t products. Python ints never wrap; every function here saturates explicitly
and reports it, so that a C port with the same checks behaves identically.

Conventions
* ``asr(x, n)`` is the arithmetic (flooring) right shift of C on two's complement (x >> n);
* a *rounding shift* is (x + 2^(n−1)) >> n: round half up, error ≤ ½ LSB;
* ``rsmpy(a, b, n)`` = IQmath ``_IQNrsmpy``: (a·b + 2^(n−1)) >> n with the int64 product, saturated;
* ``mulc(x, c)`` multiplies by a configure-time constant c = (M, R, S): (x·M + R) >> S;
* functions returning ``(value, saturated)`` let the caller count the saturation at its own site.

The controllers inline these expressions in their hot paths (same text, same order of operations);
the property tests in tests/firmware check these reference versions against exact rationals.
"""

from __future__ import annotations

from firmware_model.qformats import I32_MAX, I32_MIN
from firmware_model.tables import RSQRT_SEED

_THREE_Q29 = 3 << 29


def sat32(x: int) -> tuple[int, bool]:
    """Saturate to int32: (value, saturated)."""
    if x > I32_MAX:
        return I32_MAX, True
    if x < I32_MIN:
        return I32_MIN, True
    return x, False


def sat_range(x: int, lo: int, hi: int) -> tuple[int, bool]:
    """Saturate to a variable's own range [lo, hi] (lo ≤ hi): (value, saturated)."""
    if x > hi:
        return hi, True
    if x < lo:
        return lo, True
    return x, False


def add_sat(a: int, b: int) -> tuple[int, bool]:
    """int32 + int32 with saturation (the sum is formed in 33+ bits, never wrapped)."""
    return sat32(a + b)


def sub_sat(a: int, b: int) -> tuple[int, bool]:
    """int32 − int32 with saturation."""
    return sat32(a - b)


def neg_sat(a: int) -> tuple[int, bool]:
    """−a with saturation (−INT32_MIN = INT32_MAX, saturated)."""
    return sat32(-a)


def asr(x: int, n: int) -> int:
    """Arithmetic shift right by n ≥ 0 (floor(x / 2^n))."""
    return x >> n


def asr_rnd(x: int, n: int) -> int:
    """Rounding arithmetic shift right by n ≥ 1: floor(x / 2^n + ½)."""
    return (x + (1 << (n - 1))) >> n


def asl_sat(x: int, n: int) -> tuple[int, bool]:
    """Arithmetic shift left by n ≥ 0 with saturation to int32."""
    return sat32(x << n)


def rsmpy(a: int, b: int, n: int) -> tuple[int, bool]:
    """IQmath _IQNrsmpy: (a·b + 2^(n−1)) >> n from the int64 product, saturated to int32 (n ≥ 1)."""
    return sat32((a * b + (1 << (n - 1))) >> n)


def mulc(x: int, c: tuple[int, int, int]) -> tuple[int, bool]:
    """x · constant, c = (M, R, S) from tables.qconst: (x·M + R) >> S, saturated to int32."""
    m, r, s = c
    return sat32((x * m + r) >> s)


def isqrt(x: int) -> int:
    """floor(√x) for 0 ≤ x < 2^62 (x ≤ 0 → 0): table seed + two Newton steps on 1/√, then exact fix-up.

    x is normalised by an even shift to xn ∈ [2^60, 2^62) (a CLZ instruction), X = xn/2^62.
    The top 8 bits of xn pick a Q29 seed of 1/√X (error ≤ 0.4 %); each Newton step
    r ← r(3 − X r²)/2 squares the error (→ 2^−29). y = X·r·2^31 ≈ √xn, shifted back, is then
    corrected by ±1 steps until y² ≤ x < (y+1)² (at most a few steps; one for x < 2^48).
    """
    if x <= 0:
        return 0
    sh = (62 - x.bit_length()) & -2
    xn = x << sh
    x31 = xn >> 31
    r = RSQRT_SEED[(xn >> 54) - 64]
    t = (r * r) >> 29
    u = (x31 * t) >> 31
    r = (r * (_THREE_Q29 - u)) >> 30
    t = (r * r) >> 29
    u = (x31 * t) >> 31
    r = (r * (_THREE_Q29 - u)) >> 30
    y = ((x31 * r) >> 29) >> (sh >> 1)
    while y * y > x:
        y -= 1
    while (y + 1) * (y + 1) <= x:
        y += 1
    return y


def pow_frac(x: int, tab: tuple) -> int:
    """x^a for 0 < x < 2^31 with a table from tables.pow_table (a ∈ (0,1), fixed Q in/out).

    n = bit_length(x) − 1 (CLZ); m = x << (30 − n) ∈ [2^30, 2^31); the top 8 fraction bits index
    the mantissa table, the low 22 bits interpolate it; the exponent table E[n] scales.
    Returns ≥ 0 and ≤ INT32_MAX for every table built by tables.pow_table (E < 2^31, mantissa < 2).
    """
    mt, dt, e, sh, rnd = tab
    n = x.bit_length() - 1
    m = x << (30 - n)
    i = (m >> 22) & 255
    mant = mt[i] + ((dt[i] * (m & 4194303)) >> 22)
    return (e[n] * mant + rnd) >> sh


def mul_norm(x: int, m: int, sh: int) -> int:
    """Round(x·m / 2^sh) for a wide operand x (|x| < 2^63): x is first normalised to 31
    significant bits (one CLZ and a shift; the bits dropped are taken off the shift), so that
    x·m fits int64 for |m| < 2^31. The result may exceed int32: the caller saturates it."""
    ax = x if x >= 0 else -x
    n = ax.bit_length() - 31
    if n > 0:
        x >>= n
        sh -= n
    if sh > 0:
        return (x * m + (1 << (sh - 1))) >> sh
    return (x * m) << -sh
