"""Linear extended state observer of speed and lumped disturbance (runtime, integers only).

Model ω̇ = χ·u + d, d = −(B·ω + T_L)/J lumped (constant between samples). Euler-form observer
with gains placing both error poles at z = exp(−ω_o·Ts) (see params.Design.eso_gains)::

    ε    = ω_k − ω̂_k
    ω̂_(k+1) = ω̂_k + Ts·(d̂_k + χ·u_k) + L1·ε
    d̂_(k+1) = d̂_k + L2·ε
    iq_ff   = −d̂_(k+1)/χ          (the feed-forward every controller adds to its law)

Formats: the two observer integrators are *long accumulators* (int64, as a DSP's 40/64-bit
accumulator; two int32 words in the C struct): ``z1x`` = ω̂ in Q32 rad/s, ``z2x`` = d̂ in Q28
rad/s², each bounded to [−2^47, 2^47 − 2^15) so that its rounded high word fits int32: ``z1`` = ω̂ Q16 rad/s,
``z2`` = d̂ Q12 rad/s². The 16 extra fraction bits matter: with ω̂ in Q16 only, the per-sample
increment Ts·δd̂ of a small d̂ error is below 1 LSB and is rounded away, which leaves a ±1 LSB
limit cycle on iq_ff at a constant load (measured with a Q16 ω̂); with them the
increments are kept and iq* is constant. All products still take int32 operands (ε, d̂, u in
their int32 formats) and constants with |M| < 2^30, so every product fits int64.

ω̂ starts at the first measured speed (no start-up transient), d̂ at 0. The estimate used at
tick k is the one updated with the tick-k sample (the freshest value available).
"""

from __future__ import annotations

from firmware_model.qformats import I32_MAX, I32_MIN

# bounds of z1x, z2x such that the rounded high word (x + 2^15) >> 16 stays within int32
LONG_MAX = (1 << 47) - (1 << 15) - 1
LONG_MIN = -(1 << 47)
_RND16 = 1 << 15


class FixedEso:
    """Integer ESO. Constants: (M, R, S) triplets from the parameter block (tables.qconst)."""

    STATE_FIELDS = ("z1", "z2", "z1x", "z2x", "started")
    STATE_INT64 = ("z1x", "z2x")  # long accumulators (8 bytes each in the C struct)

    def __init__(self, ts_q: tuple, chits_q: tuple, l1_q: tuple, l2_q: tuple, invchi_q: tuple) -> None:
        # Ts: Q12 rad/s² → Q32 rad/s; χ·Ts: Q16 A → Q32 rad/s; L1: Q16 → Q32 rad/s;
        # L2: Q16 rad/s → Q28 rad/s²; 1/χ: Q12 rad/s² → Q16 A
        self._k = (*ts_q, *chits_q, *l1_q, *l2_q, *invchi_q)
        self.sat_counts: dict[str, int] = {}
        self.sat_total = 0
        self.reset()

    def reset(self) -> None:
        self.z1 = 0
        self.z2 = 0
        self.z1x = 0
        self.z2x = 0
        self.started = 0
        self.sat_counts.clear()
        self.sat_total = 0

    def _sat(self, site: str) -> None:
        self.sat_counts[site] = self.sat_counts.get(site, 0) + 1
        self.sat_total += 1

    def update(self, w: int, u: int) -> int:
        """One observer step with the measured speed w (Q16) and current u (Q16); returns iq_ff Q16."""
        (TM, TR, TS, CM, CR, CS, AM, AR, AS, BM, BR, BS, IM, IR, IS) = self._k
        if not self.started:
            self.z1x = w << 16
            self.z1 = w
            self.started = 1
        z1x = self.z1x
        z2 = self.z2
        err = w - self.z1
        if err > I32_MAX:
            err = I32_MAX
            self._sat("eso_err")
        elif err < I32_MIN:
            err = I32_MIN
            self._sat("eso_err")
        z1x = z1x + ((z2 * TM + TR) >> TS) + ((u * CM + CR) >> CS) + ((err * AM + AR) >> AS)
        if z1x > LONG_MAX:
            z1x = LONG_MAX
            self._sat("eso_w")
        elif z1x < LONG_MIN:
            z1x = LONG_MIN
            self._sat("eso_w")
        z2x = self.z2x + ((err * BM + BR) >> BS)
        if z2x > LONG_MAX:
            z2x = LONG_MAX
            self._sat("eso_d")
        elif z2x < LONG_MIN:
            z2x = LONG_MIN
            self._sat("eso_d")
        self.z1x = z1x
        self.z2x = z2x
        self.z1 = (z1x + _RND16) >> 16
        z2 = (z2x + _RND16) >> 16
        self.z2 = z2
        ff = -((z2 * IM + IR) >> IS)
        if ff > I32_MAX:
            ff = I32_MAX
            self._sat("iq_ff")
        elif ff < I32_MIN:
            ff = I32_MIN
            self._sat("iq_ff")
        return ff
