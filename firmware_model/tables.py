"""Configure-time generation of the firmware's constant tables and Q-format constants (floats allowed).

What a parameter-block generator would emit as ``const int32_t`` arrays: the mantissa and exponent
tables of |x|^a, the 1/√x seed of the integer square root, Grünwald–Letnikov weights, and the
(M, R, S) triplets of every gain (y = (x·M + R) >> S, R = 2^(S−1), the IQmath ``_IQNrsmpy`` form).
"""

from __future__ import annotations

import math
from functools import lru_cache

from firmware_model.qformats import POW_INDEX_BITS, Q_M, Table

QConst = tuple[int, int, int]  # (M, R, S): y = (x·M + R) >> S

M_BITS = 30  # |M| < 2^30: x·M + R fits a signed int64 for any int32 x


def qconst(value: float, q_in: int, q_out: int, in_bits: int = 31) -> QConst:
    """(M, R, S) with (x·M + R) >> S ≈ x·value for x in Q``q_in`` and the result in Q``q_out``.

    S is the largest shift (≤ 62) that keeps |M| < 2^30, so the constant's relative error is
    ≤ 2^−30 (constants smaller than 2^−32 of the output LSB lose precision; none in the ranges).
    For an operand known to be narrower than int32 (|x| < 2^in_bits, e.g. a square root) the
    multiplier may grow to |M| < 2^(61 − in_bits) with S = 0, the product still within int64.
    Raises ValueError if the constant cannot be represented.
    """
    c = float(value) * 2.0 ** (q_out - q_in)
    if not math.isfinite(c):
        raise ValueError(f"constant {value!r} is not finite")
    if c == 0.0:
        return (0, 0, 0)
    s = M_BITS - 1 - math.floor(math.log2(abs(c)))
    s = max(0, min(62, s))
    m = round(c * 2.0**s)
    while abs(m) >= 1 << M_BITS and s > 0:
        s -= 1
        m = round(c * 2.0**s)
    if abs(m) >= 1 << max(M_BITS, 61 - in_bits):
        raise ValueError(f"constant {value!r} (Q{q_in}→Q{q_out}) is too large for its multiplier")
    return (m, (1 << (s - 1)) if s > 0 else 0, s)


def qconst_value(c: QConst, q_in: int, q_out: int) -> float:
    """The real number a (M, R, S) triplet actually multiplies by (for error bounds in tests)."""
    m, _, s = c
    return m * 2.0 ** (-s) * 2.0 ** (q_in - q_out)


def to_q(value: float, q: int) -> int:
    """round(value·2^q), saturated to int32 (configure-time conversion of a constant)."""
    v = round(float(value) * 2.0**q)
    return max(-(1 << 31), min((1 << 31) - 1, v))


@lru_cache(maxsize=64)
def pow_table(a: float, q_in: int = 16, q_out: int = 16) -> tuple:
    """Tables of y = x^a for x > 0 in Q``q_in`` (int32), y in Q``q_out``: (MT, DT, E, SH, RND).

    x = 2^n·(1+f), n = bit_length(x)−1 ∈ [0, 30]: y = E[n]·(1+f)^a. The mantissa (1+f)^a ∈ [1, 2)
    is tabulated in Q30 at 2^8 points (MT, slope DT) and linearly interpolated; E[n] =
    2^((n−q_in)·a + q_out + G) with G guard bits (the largest G keeping E < 2^31); SH = 30 + G.
    Interpolation error ≤ 2^−16·a(1−a)/8 ≤ 2^−21 relative (second derivative bound), plus ≤ 1 LSB
    of rounding: |y − x^a| ≤ 1 + 2^−20·x^a LSB (tests check it against exact powers).
    """
    if not 0.0 < a < 1.0:
        raise ValueError(f"pow_table exponent must be in (0, 1), got {a}")
    n_ent = 1 << POW_INDEX_BITS
    mant = [round((1.0 + i / n_ent) ** a * 2.0**Q_M) for i in range(n_ent + 1)]
    mt = Table(mant[:-1])
    dt = Table(mant[i + 1] - mant[i] for i in range(n_ent))
    ex = [2.0 ** ((n - q_in) * a + q_out) for n in range(31)]
    g = 30 - math.floor(math.log2(max(ex)))
    g = max(0, g)
    e = Table(min(round(v * 2.0**g), (1 << 31) - 1) for v in ex)
    sh = Q_M + g
    return (mt, dt, e, sh, 1 << (sh - 1))


def _rsqrt_seed() -> Table:
    """Q29 seeds of 1/√X at the centre of the 192 cells X ∈ [i/256, (i+1)/256), i = 64..255."""
    return Table(round(2.0**29 / math.sqrt((i + 0.5) / 256.0)) for i in range(64, 256))


RSQRT_SEED: Table = _rsqrt_seed()


def gl_weights(q: float, n: int) -> list[float]:
    """Grünwald–Letnikov weights w_j = (−1)^j C(q, j) of D^q, j = 0..n−1, newest sample first
    (q < 0: a fractional integral of order −q), by w_j = w_(j−1)·(1 − (q + 1)/j)."""
    w = [1.0]
    for j in range(1, n):
        w.append(w[-1] * (1.0 - (q + 1.0) / j))
    return w


def gl_truncation(beta: float, n: int) -> float:
    """Σ_(j ≥ n) |w_j| of D^β, β ∈ (0, 1): = |Σ_(j < n) w_j| = Π_(j=1..n−1)(1 − β/j) ≈ n^(−β)/Γ(1−β).

    The short-memory error of D^β e is ≤ this · h^(−β) · sup|e| over the forgotten past
    (Podlubny's short-memory principle: ≤ sup|e|·L^(−β)/Γ(1−β) for a window L = n·h).
    """
    p = 1.0
    for j in range(1, n):
        p *= 1.0 - beta / j
    return p


ACC_BITS = 63  # a signed int64 accumulator
SAMPLE_BITS = 31  # |e| < 2^31 (an int32 sample)


def block_weights(weights: list[float], acc_bits: int = ACC_BITS, sample_bits: int = SAMPLE_BITS,
                  min_q: int = 0) -> tuple[Table, int]:  # fmt: skip
    """Quantise real weights into one Q format chosen for the whole block (block floating point).

    Q is the largest shift with max|w|·2^Q < 2^30 (each product w·e of an int32 sample fits
    int64 with room) and Σ|w|·2^Q ≤ 2^(acc_bits − sample_bits): the MAC of samples below
    2^sample_bits then stays below 2^acc_bits whatever they are (acc_bits = 62 leaves room for the
    difference of two sums). Q may go down to ``min_q`` (negative: weights larger than 2^30 are
    held as multiples of 2^−Q; a block whose result is taken by a normalised multiply needs no
    fraction bits). Returns (Table of round(w·2^Q), Q).
    """
    top = max((abs(x) for x in weights), default=0.0)
    total = math.fsum(abs(x) for x in weights)
    if top == 0.0:
        return Table(0 for _ in weights), 30
    budget = acc_bits - sample_bits
    q = min(29 - math.floor(math.log2(top)), budget - math.ceil(math.log2(total)), 62)
    while q > min_q and (max(abs(round(x * 2.0**q)) for x in weights) >= 1 << 30 or
                         sum(abs(round(x * 2.0**q)) for x in weights) > 1 << budget):
        q -= 1  # fmt: skip
    return Table(round(x * 2.0**q) for x in weights), q
