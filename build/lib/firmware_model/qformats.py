"""Q formats of the firmware (integers only; the one table with units is QFORMATS.md).

A value x in Qn is the int32 round(x·2^n). Names follow QFORMATS.md.
"""

from __future__ import annotations

I32_MAX = 2147483647
I32_MIN = -2147483648

Q_W = 16  # speed ω, ω_ref, error e, ESO ω̂, surfaces s of e [rad/s]
Q_I = 16  # currents iq, iq*, every current-valued term [A]
Q_A = 12  # accelerations: ESO d̂, ω̇*, ė and the surfaces s of ė [rad/s²]
Q_OM = 8  # the adaptive switching gain Ω [rad/s³]
Q_P = 16  # outputs of |x|^a tables [(rad/s)^a]
Q_M = 30  # mantissa of the |x|^a tables and of the 1/√x Newton iteration [1]
Q_LPF = 30  # first-order filter coefficients [1]

# Integrators are int64 "long accumulators" (a DSP's 40/64-bit accumulator; an int64_t in C) with
# LONG_GUARD bits below their int32 view: λ∫e in Q40 rad/s, the switching integrals in Q40 A, the
# super-twisting state in Q40 A per sample, Ω (rate law) in Q32 rad/s³. Each is bounded so that
# its rounded view (x + 2^23) >> 24 fits int32; a sum that would leave that is saturated, counted.
LONG_GUARD = 24
LONG_RND = 1 << (LONG_GUARD - 1)
LONG_MAX = (1 << 55) - LONG_RND - 1
LONG_MIN = -(1 << 55)

POW_INDEX_BITS = 8  # |x|^a mantissa tables: 2^8 cells, linear interpolation on the 22 bits below
ONE_W = 1 << Q_W  # 1 rad/s in Q16
ONE_FRAC = 1 << 30  # 1.0 of a Q30 fraction (sat(s/φ), sgn s)

#: Telemetry fields, common to all six controllers (zero where a field has no meaning):
#: e [rad/s]; s [rad/s for CSMC, ISMC, FOSMC; rad/s² for TSMC, ASMC, STSMC]; eso_w ω̂ [rad/s];
#: eso_d d̂ [rad/s²]; integ: λ∫e (ISMC), the fractional part S of s (FOSMC) [rad/s], di_q*/dt
#: (STSMC) [A/s]; u1: the integral of the switching term, k∫sgn s/χ (TSMC), ∫Ω sgn σ/χ (ASMC),
#: k_s∫sgn s/χ (FOSMC) [A], u1 (STSMC) [A/s]; gain: Ω (ASMC) [rad/s³]; iq_ff: ESO feed-forward
#: −d̂/χ [A]; iq_unsat: i_q* before the ±Imax clamp [A].
TELEMETRY_FIELDS: tuple[str, ...] = (
    "e",
    "s",
    "eso_w",
    "eso_d",
    "integ",
    "u1",
    "gain",
    "iq_ff",
    "iq_unsat",
)


class Table(tuple):
    """A constant table (a ``const int32_t[]`` in C). A distinct type so that tools can tell a
    lookup table from a tuple of scalar constants (complexity.py counts its lookups)."""

    __slots__ = ()
