"""The six sliding-mode speed controllers of the paper in fixed-point integers (runtime; QFORMATS.md).

Every controller computes, at each sample k (inputs ω_ref, ω in Q16 rad/s, measured i_q in Q16 A,
the reference slope ω̇* in Q12 rad/s²):

1. e = ω_ref − ω (Q16, saturated);
2. the ESO update with (ω, u), u = measured i_q (default) or the last iq*; iq_ff = −d̂/χ (0 if off);
3. its law (laws.py) in current units: every gain of the paper is pre-divided by χ = 3pψf/(2J) at
   configure time, so each term is a current (Q16 A) and no division happens per sample;
4. iq* = clamp(law + iq_ff, ±Imax). ``cdir`` remembers the clamp side for the anti-windup rule
   (``anti_windup: true``): an integrator increment that pushes towards the side on which the
   previous output was clamped is skipped, and the integrator is bounded to what ±Imax needs.

Integrators are int64 long accumulators with 24 guard bits (qformats.LONG_*): the paper's gains
are small (k = 10 rad/s³ of the terminal law is 2.7e-7 A per sample, 0.02 LSB of Q16) and ours
large, and both must integrate without loss. Saturation accounting: ``sat_counts[site]`` counts
every arithmetic saturation (int32, or a long accumulator's range); the designed limits (±Imax
clamp, anti-windup bounds, the adaptive gain's projection on [Ω_r, H]) are counted apart
(``clamp_count``) or not at all.

Constants arrive in ``self._k`` as (M, R, S) triplets: x·c is written (x*M + R) >> S (IQmath
_IQNrsmpy with a per-constant shift) — one multiply, one add, one shift. The ``units: rpm``
reading is folded into the constants (|x_rpm|^a = (60/2π)^a·|x|^a), so no variable is rescaled.
Configuration flags (readings, anti-windup) are plain booleans fixed at configure time: branches
on them are what a C port resolves at compile time. The per-sample code is integers only: no float, no
division, no math module (a test scans this module's AST).
"""

from __future__ import annotations

from firmware_model.eso import FixedEso
from firmware_model.fixedpoint import isqrt, mul_norm, pow_frac
from firmware_model.mac import SampleRing, mac, weight_vector
from firmware_model.qformats import (
    I32_MAX,
    I32_MIN,
    LONG_GUARD,
    LONG_MAX,
    LONG_MIN,
    LONG_RND,
    ONE_FRAC,
    TELEMETRY_FIELDS,
)

_FRAC_RND = ONE_FRAC >> 1


class FixedController:
    """Common part: state, ESO, ė, integrators, output clamp, telemetry, saturation counters."""

    name = ""
    arithmetic = "fixed"
    TELEMETRY_FIELDS = TELEMETRY_FIELDS
    #: int32 state variables (the C struct); subclasses add theirs
    STATE_FIELDS: tuple[str, ...] = (
        "e",
        "s",
        "integ",
        "u1",
        "gain",
        "iq_ff",
        "iq_unsat",
        "iq_last",
        "cdir",
        "clamp_count",
        "last_clamped",
    )
    #: the subset of STATE_FIELDS that are int64 long accumulators (8 bytes each in C)
    STATE_INT64: tuple[str, ...] = ()
    #: the law's own state variables (the paper's Table "tab: complexity" column "Extra States")
    LAW_STATES: tuple[str, ...] = ()
    #: int32 ring buffers (name → length given by the instance)
    BUFFER_FIELDS: tuple[str, ...] = ()

    def __init__(
        self,
        consts: tuple,
        eso: FixedEso | None,
        eso_measured: bool,
        imax: int,
        telemetry_scale: tuple[float, ...],
        flags: dict | None = None,
        edot_consts: tuple = (),
        init: dict | None = None,
        extra: dict | None = None,
    ) -> None:
        self._k = consts
        self._kd = edot_consts  # ė: 1/Ts as (M, R, S) from Q16 rad/s to Q12 rad/s², LPF coefficient Q30
        self.eso = eso
        self.eso_enabled = eso is not None
        self.eso_measured = eso_measured
        self.imax = imax
        self.nimax = -imax
        self.imax_x = imax << LONG_GUARD
        self.TELEMETRY_SCALE = telemetry_scale
        flags = flags or {}
        self.aw = bool(flags.get("anti_windup", False))
        self.edot_eso = bool(flags.get("edot_eso", False))
        self.flags = dict(flags)
        self._init = dict(init or {})
        for key, val in (extra or {}).items():
            setattr(self, key, val)
        self._sats: dict[str, int] = {}
        self._sat_total = 0
        self.reset()

    # -- bookkeeping --------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the power-on state: zero states and counters, ESO restarted."""
        self.e = 0
        self.s = 0
        self.integ = 0
        self.u1 = 0
        self.gain = 0
        self.iq_ff = 0
        self.iq_unsat = 0
        self.iq_last = 0
        self.cdir = 0
        self.clamp_count = 0
        self.last_clamped = 0
        self.ed_prev = 0
        self.edot = 0
        self.ed_started = 0
        self._reset_law()
        for key, val in self._init.items():
            setattr(self, key, val)
        self._sats.clear()
        self._sat_total = 0
        if self.eso is not None:
            self.eso.reset()

    def _reset_law(self) -> None:
        pass

    @property
    def sat_count(self) -> int:
        """Total arithmetic saturations since reset (controller + ESO)."""
        eso = self.eso
        return self._sat_total + (eso.sat_total if eso is not None else 0)

    @property
    def sat_counts(self) -> dict[str, int]:
        """Arithmetic saturations by site (controller and ESO sites together), a copy."""
        d = dict(self._sats)
        if self.eso is not None:
            for k, v in self.eso.sat_counts.items():
                d[k] = d.get(k, 0) + v
        return d

    def _sat(self, site: str) -> None:
        self._sats[site] = self._sats.get(site, 0) + 1
        self._sat_total += 1

    def telemetry(self) -> tuple[int, ...]:
        """Raw integers of TELEMETRY_FIELDS; SI = raw · TELEMETRY_SCALE."""
        eso = self.eso
        z1, z2 = (eso.z1, eso.z2) if eso is not None else (0, 0)
        return (self.e, self.s, z1, z2, self.integ, self.u1, self.gain, self.iq_ff, self.iq_unsat)

    # -- pieces of the per-sample path shared by the laws -------------------------------------
    def _s32(self, x: int, site: str) -> int:
        """Saturate to int32, counting the site."""
        if x > I32_MAX:
            self._sat(site)
            return I32_MAX
        if x < I32_MIN:
            self._sat(site)
            return I32_MIN
        return x

    def _front(self, wref: int, w: int, iq: int) -> tuple[int, int]:
        """e = ω_ref − ω (saturated) and the ESO feed-forward iq_ff (0 when the ESO is off)."""
        e = self._s32(wref - w, "e")
        self.e = e
        eso = self.eso
        if eso is None:
            return e, 0
        return e, eso.update(w, iq if self.eso_measured else self.iq_last)

    def _edot(self, w: int, dwref: int) -> int:
        """ė = ω̇* − Δω/Ts [Q12 rad/s²] of the measured speed (Q16), or of the ESO's ω̂ at its
        accumulator's Q32 precision (a normalised multiply), low-passed."""
        ITM, ITR, ITS, GD, IXM, IXS = self._kd
        src = self.eso.z1x if self.edot_eso else w
        if not self.ed_started:
            self.ed_prev = src
            self.ed_started = 1
        dw = src - self.ed_prev
        self.ed_prev = src
        dd = mul_norm(dw, IXM, IXS) if self.edot_eso else (dw * ITM + ITR) >> ITS
        raw = self._s32(dwref - dd, "edot")
        ed = self.edot
        ed = ed + (((raw - ed) * GD + 536870912) >> 30)  # GD = 2^30 (τ_d = 0): ed = raw exactly
        self.edot = ed
        return ed

    def _integrate(self, acc: int, inc: int, bound: int, site: str) -> int:
        """acc + inc for a long accumulator. With anti-windup: not towards the last clamp side,
        and within ±bound (a designed limit); without: within the accumulator's range (counted)."""
        if self.aw:
            if (inc > 0 and self.cdir > 0) or (inc < 0 and self.cdir < 0):
                return acc
            acc = acc + inc
            if acc > bound:
                return bound
            if acc < -bound:
                return -bound
            return acc
        acc = acc + inc
        if acc > LONG_MAX:
            self._sat(site)
            return LONG_MAX
        if acc < LONG_MIN:
            self._sat(site)
            return LONG_MIN
        return acc

    def _finish(self, u: int, ff: int) -> int:
        """iq* = clamp(u + iq_ff, ±Imax); updates cdir, counters and the telemetry copies."""
        u = self._s32(u + ff, "iq")
        self.iq_ff = ff
        self.iq_unsat = u
        imax = self.imax
        if u > imax:
            u = imax
            self.cdir = 1
            self.last_clamped = 1
            self.clamp_count += 1
        elif u < self.nimax:
            u = self.nimax
            self.cdir = -1
            self.last_clamped = 1
            self.clamp_count += 1
        else:
            self.cdir = 0
            self.last_clamped = 0
        self.iq_last = u
        return u

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:  # pragma: no cover
        raise NotImplementedError


def _reach_terms(ctl: FixedController, ae: int, a_s: int, sgn_s: int, k: tuple, a_sx: int = -1) -> int:
    """ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s of CSMC and ISMC, divided by χ [Q16 A], in the
    reading's units (folded into the constants); ae = |e|, a_s = |s| (Q16 rad/s), sgn_s = sgn(s);
    a_sx = |s| in Q40 where s comes from a long accumulator (the boundary layer's |s|/φ is then
    formed at that precision: a thin layer would amplify the Q16 rounding of s).

    k = (ε·U^(a−1)/χ as M, R, S; k·U^b/χ for the Q32 |s|^(1+b) as M, S; k·U^(−b)/χ as M, R, S;
    1/U, the |s| = 1 branch point, in Q16; tables |x|^a, |x|^b, |x|^(1−b); φ/U (0 = sgn) in Q16
    and U/φ into a Q30 fraction as M, R, S, for |s| in Q16, or in Q40 when a_sx is given).
    """
    (EM, ER, ES, KHM, KHS, KLM, KLR, KLS, ONE_U, TA, TB, TB1, PHI, IPM, IPR, IPS) = k
    if sgn_s == 0:
        return 0
    t1 = 0
    if ae:
        t1 = (pow_frac(ae, TA) * EM + ER) >> ES  # ε|e|^a/χ
        if t1 > I32_MAX:
            t1 = I32_MAX
            ctl._sat("eps_term")
        if a_s < PHI:  # boundary layer: × |s|/φ (a Q30 fraction)
            frac = (a_s * IPM + IPR) >> IPS if a_sx < 0 else mul_norm(a_sx, IPM, IPS)
            t1 = (t1 * frac + _FRAC_RND) >> 30
    if a_s >= ONE_U:
        t2 = mul_norm(pow_frac(a_s, TB) * a_s, KHM, KHS)  # k|s|^(1+b)/χ from the Q32 |s|^(1+b)
    else:
        t2 = (pow_frac(a_s, TB1) * KLM + KLR) >> KLS  # k|s|^(1−b)/χ
    if t2 > I32_MAX:
        t2 = I32_MAX
        ctl._sat("k_term")
    u = t1 + t2
    if u > I32_MAX:
        u = I32_MAX
        ctl._sat("reach")
    return u if sgn_s > 0 else -u


class FixedConventional(FixedController):
    """CSMC: s = e; iq* = [ω̇* + ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s]/χ − d̂/χ.

    For |s| ≥ 1 the k-term is k|s|^(1+b) sgn s, below it k|s|^(1−b) sgn s; both meet at |s| = 1.
    Constants: 1/χ (Q12 rad/s² → Q16 A) for ω̇*, the reaching terms (_reach_terms).
    """

    name = "conventional"

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:
        (DM, DR, DS, *reach) = self._k
        e, ff = self._front(wref_q16, w_q16, iq_q16)
        self.s = e
        ae = e if e >= 0 else self._s32(-e, "abs_e")
        u = _reach_terms(self, ae, ae, (e > 0) - (e < 0), reach)
        u = self._s32(u + ((dwref_q12 * DM + DR) >> DS), "law")
        return self._finish(u, ff)


class FixedIntegral(FixedController):
    """ISMC: s = e + λ∫e; iq* = [ω̇* + ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s + λe]/χ − d̂/χ.

    integ_x = λ∫e, a long accumulator in Q40 rad/s (its Q16 view ``integ``), incremented by λ·Ts·e
    (backward rectangle); with ``e_int`` > 0 only while |e| ≤ e_int (integral separation).
    """

    name = "integral"
    STATE_FIELDS = (*FixedController.STATE_FIELDS, "integ_x")
    STATE_INT64 = ("integ_x",)
    LAW_STATES = ("integ_x",)

    def _reset_law(self) -> None:
        self.integ_x = 0

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:
        (DM, DR, DS, LTM, LTR, LTS, EINT, XMAX, LM, LR, LS, *reach) = self._k
        e, ff = self._front(wref_q16, w_q16, iq_q16)
        if not EINT or -EINT <= e <= EINT:
            self.integ_x = self._integrate(self.integ_x, (e * LTM + LTR) >> LTS, XMAX, "integ")
        xi = (self.integ_x + LONG_RND) >> LONG_GUARD
        self.integ = xi
        s = self._s32(e + xi, "s")
        self.s = s
        ae = e if e >= 0 else self._s32(-e, "abs_e")
        a_s = s if s >= 0 else self._s32(-s, "abs_s")
        sx = (e << LONG_GUARD) + self.integ_x  # s at the accumulator's precision, Q40
        u = _reach_terms(self, ae, a_s, (s > 0) - (s < 0), reach, sx if sx >= 0 else -sx)
        u = u + ((e * LM + LR) >> LS) + ((dwref_q12 * DM + DR) >> DS)
        return self._finish(self._s32(u, "law"), ff)


class FixedTerminal(FixedController):
    """TSMC: s = ė + c|e|^α sat(e); iq* = [c|e|^α sat(e) + k∫sgn(s)dt]/χ − d̂/χ.

    With v = k∫sgn s/χ the law is the integral form of ṡ = −k sgn s: substituting it into
    ė = −χ·iq − d gives s = −χv − (d − d̂), so v integrates the model mismatch and s → 0 in finite
    time, after which ė = −c|e|^α sat(e) (terminal attractor). ``sat: continuous`` is sat(e/Δe),
    i.e. |e|^α·|e|/Δe inside ±Δe; ``sat: printed`` is |e|^α·e there; inside, both terms are taken
    from the Q32 product |e|^α·|e| by normalised multiplies (no rounding before the gain c).
    States: ė (ed_prev, edot) Q12, s Q12 rad/s², u1_x = v in Q40 A (its view u1 Q16).
    """

    name = "terminal"
    STATE_FIELDS = (*FixedController.STATE_FIELDS, "ed_prev", "edot", "ed_started", "u1_x")
    STATE_INT64 = ("ed_prev", "u1_x")
    LAW_STATES = ("ed_prev", "edot", "u1_x")

    def _reset_law(self) -> None:
        self.u1_x = 0

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:
        (TA, DE, ISM, _, ISS, IUM, _, IUS, CSM, CSR, CSS, CIM, CIR, CIS, KTS) = self._k
        e, ff = self._front(wref_q16, w_q16, iq_q16)
        ed = self._edot(w_q16, dwref_q12)
        ae = e if e >= 0 else self._s32(-e, "abs_e")
        ts = tu = 0  # c|e|^α sat(e) in s's Q12, and over χ in Q16 A
        if ae:
            ph = pow_frac(ae, TA)  # |e|^α, Q16
            if ae < DE or (ae == DE and self.flags["printed"]):  # inside the layer: × |e|/Δe (or |e|)
                x = ph * ae  # Q32, < 2^46 inside the layer
                ts, tu = mul_norm(x, ISM, ISS), mul_norm(x, IUM, IUS)
            else:
                ts, tu = (ph * CSM + CSR) >> CSS, (ph * CIM + CIR) >> CIS
            if e < 0:
                ts, tu = -ts, -tu
        s = self._s32(ed + ts, "s")
        self.s = s
        if s:
            self.u1_x = self._integrate(self.u1_x, KTS if s > 0 else -KTS, self.imax_x, "v")
        v = (self.u1_x + LONG_RND) >> LONG_GUARD
        self.u1 = v
        u = self._s32(tu + v, "law")
        return self._finish(u, ff)


class FixedFractional(FixedController):
    """FOSMC: s = k_p e + k_i D^(−α) e + k_d D^β e, ṡ = −w s − k_s sgn(s).

    Two Grünwald–Letnikov MACs over the last N samples of e, each operator with its own weights:
    S = k_i D^(−α) e + k_d D^β e (the fractional part of s) and T = k_i D^(1−α) e + k_d D^(1+β) e
    (the derivative terms of the paper's i_q*), so the paper's i_q* reads
      printed: [ω̇* + (w + a)·k_p·e + w·S + T]/χ + k_s∫sgn(s)dt/χ − d̂/χ
      derived: [ω̇* + w·e + (w·S + T + k_s sgn(s))/k_p]/χ − d̂/χ
    A sample leaving the memory moves S and T by its own last weight, as the truncated sums do;
    T is not the backward difference of S (which would carry −w_(N−1)·e_(k−N)/h, a kick of the
    forgotten sample amplified by 1/h). Each MAC's weights are in a block format chosen at
    configure time so that its int64 accumulator cannot overflow (|S_x|, |T_x| < 2^62 for
    history samples within ±1024 rad/s, the range the history is saturated to); S_x and T_x keep
    the MAC's full precision and are brought to currents by normalised multiplies; s uses S's
    Q16 view. States: hist (N × Q16 e, newest first: a mirrored ring of 2N words, so the window
    is always one contiguous slice), u1_x Q40 A.
    """

    name = "fractional"
    STATE_FIELDS = (*FixedController.STATE_FIELDS, "u1_x")
    STATE_INT64 = ("u1_x",)
    LAW_STATES = ("u1_x",)
    BUFFER_FIELDS = ("hist",)

    def _reset_law(self) -> None:
        self.u1_x = 0
        if not hasattr(self, "hist"):
            self.hist = SampleRing(len(self.weights))
            self._ws = weight_vector(self.weights)
            self._wt = weight_vector(self.t_weights)
        self.hist.reset()

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:
        (_, _, EH, SR, SH, KPM, KPR, KPS, EM, ER, ES, WSM, WSS, TSM, TSS, SWM, SWR, SWS,
         PHI, IPM, IPR, IPS, DM, DR, DS) = self._k  # fmt: skip
        e, ff = self._front(wref_q16, w_q16, iq_q16)
        if e > EH:  # the history's range: ±1024 rad/s (the weights' Q is chosen for it)
            x = EH
            self._sat("gl_input")
        elif e < -EH:
            x = -EH
            self._sat("gl_input")
        else:
            x = e
        hist = self.hist
        hist.push(x)
        win = hist.window()
        Sx = mac(self._ws, win)  # Q(qd+16) rad/s
        Tx = mac(self._wt, win)  # Q(qt+16) rad/s²
        S = self._s32((Sx + SR) >> SH, "gl")  # Q16 rad/s
        self.integ = S
        s = self._s32(((e * KPM + KPR) >> KPS) + S, "s")
        self.s = s
        if s > 0:
            sw = ONE_FRAC if s >= PHI else (s * IPM + IPR) >> IPS
        elif s < 0:
            sw = -ONE_FRAC if s <= -PHI else (s * IPM + IPR) >> IPS
        else:
            sw = 0
        # w·s as w·k_p·e + w·S from their exact parts (s itself is rounded to Q16)
        u = ((e * EM + ER) >> ES) + self._s32(mul_norm(Sx, WSM, WSS), "ws_term")
        u = u + self._s32(mul_norm(Tx, TSM, TSS), "ds_term") + ((dwref_q12 * DM + DR) >> DS)
        if self.flags["derived"]:
            u = u + ((sw * SWM + SWR) >> SWS)
        else:
            if sw:
                self.u1_x = self._integrate(self.u1_x, (sw * SWM + SWR) >> SWS, self.imax_x, "v")
            v = (self.u1_x + LONG_RND) >> LONG_GUARD
            self.u1 = v
            u = u + v
        return self._finish(self._s32(u, "law"), ff)


class FixedAdaptive(FixedController):
    """ASMC: s = ė + c e; ṡ = −Ω sgn(σ); iq* = [ω̇* + c e + ∫Ω sgn(σ)dt]/χ − d̂/χ.

    Ω [Q8 rad/s³] from shape = η1|s| − η2|ṡ| + η3 (ṡ = Δs/Ts): ``gain_law: static`` Ω = shape,
    ``rate`` dΩ/dt = shape (gain_x, Q32 long accumulator); either way projected on [Ω_r, H].
    σ = s + sgn(ṡ)/(2Ω_r) (``switching: printed``) or s. v = ∫Ω sgn(σ)dt/χ in Q40 A.
    """

    name = "adaptive"
    STATE_FIELDS = (*FixedController.STATE_FIELDS, "ed_prev", "edot", "ed_started", "s_prev", "s_started",
                    "gain_x", "u1_x")  # fmt: skip
    STATE_INT64 = ("ed_prev", "gain_x", "u1_x")
    LAW_STATES = ("ed_prev", "edot", "s_prev", "gain_x", "u1_x")

    def _reset_law(self) -> None:
        self.s_prev = 0
        self.s_started = 0
        self.gain_x = 0
        self.u1_x = 0

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:
        (CSM, CSR, CSS, CIM, CIR, CIS, E1M, E1R, E1S, E2M, E2R, E2S, ETA3, OMR, OMH, TSM, TSR, TSS,
         SIG, PHI, IPM, IPR, IPS, OTM, OTR, OTS, DM, DR, DS) = self._k  # fmt: skip
        e, ff = self._front(wref_q16, w_q16, iq_q16)
        ed = self._edot(w_q16, dwref_q12)
        s = self._s32(ed + ((e * CSM + CSR) >> CSS), "s")
        self.s = s
        if not self.s_started:
            self.s_prev = s
            self.s_started = 1
        ds = self._s32(s - self.s_prev, "ds")  # Ts·ṡ, Q12
        self.s_prev = s
        a_s = s if s >= 0 else -s
        a_ds = ds if ds >= 0 else -ds
        shape = ((a_s * E1M + E1R) >> E1S) - ((a_ds * E2M + E2R) >> E2S) + ETA3  # Q8 rad/s³
        if self.flags["rate"]:
            gx = self.gain_x + ((shape * TSM + TSR) >> TSS)  # Q32
            lo, hi = OMR << LONG_GUARD, OMH << LONG_GUARD
            gx = lo if gx < lo else hi if gx > hi else gx
            self.gain_x = gx
            om = (gx + LONG_RND) >> LONG_GUARD
        else:
            om = OMR if shape < OMR else OMH if shape > OMH else shape
        self.gain = om
        sig = s
        if self.flags["printed"]:  # σ = s + sgn(ṡ)/(2Ω_r)
            sig = self._s32(s + (SIG if ds > 0 else -SIG if ds < 0 else 0), "sigma")
        if sig > 0:
            sw = ONE_FRAC if sig >= PHI else (sig * IPM + IPR) >> IPS
        elif sig < 0:
            sw = -ONE_FRAC if sig <= -PHI else (sig * IPM + IPR) >> IPS
        else:
            sw = 0
        if sw:
            inc = (((om * sw + _FRAC_RND) >> 30) * OTM + OTR) >> OTS  # Ω·Ts/χ·sat(σ/φ), Q40 A
            self.u1_x = self._integrate(self.u1_x, inc, self.imax_x, "v")
        v = (self.u1_x + LONG_RND) >> LONG_GUARD
        self.u1 = v
        u = ((e * CIM + CIR) >> CIS) + v + ((dwref_q12 * DM + DR) >> DS)
        return self._finish(self._s32(u, "law"), ff)


class FixedSuperTwisting(FixedController):
    """STSMC: s = ė + c e; di_q*/dt = u_eq + k1|s|^½ sgn(s) + u1, du1/dt = k2 sgn(s).

    Integrated per sample in Q40 A (Ts·di_q*/dt is a current step): iq_x += Ts·u_eq + Ts·k1|s|^½
    sgn s + Ts·u1, with Ts·u1 (u1_x) += Ts²·k2·sgn s; iq_x is the command itself, clamped to ±Imax.
    Ts·u_eq = Ts(a − c)·iq + Ts(c − a)·L + ΔT + Ts·c·ω̇*/χ, a = B/J, with L = (Bω + T̂_L)/k_t: the
    ESO's iq_ff (T̂_L = −J d̂ − Bω), or (B/k_t)·ω without the ESO (T̂_L = 0); ΔT = Ts·dT̂_L/dt/k_t
    = ΔL − (B/k_t)Δω with the ESO, 0 without. |s|^½ is the exact isqrt(|s|·2^12) (Q12); with
    ``units: rpm`` the constant carries (60/2π)^½. With ``phi`` > 0, inside |s| < φ the sgn(s) of
    u1 is s/φ and |s|^½ sgn(s) is s/√φ (both continuous at the layer's edge).
    """

    name = "super_twisting"
    STATE_FIELDS = (*FixedController.STATE_FIELDS, "ed_prev", "edot", "ed_started", "u1_x", "iq_x",
                    "L_prev", "w_prev", "l_started")  # fmt: skip
    STATE_INT64 = ("ed_prev", "u1_x", "iq_x")
    LAW_STATES = ("ed_prev", "edot", "u1_x", "iq_x", "L_prev", "w_prev")

    def _reset_law(self) -> None:
        self.u1_x = 0
        self.iq_x = 0
        self.L_prev = 0
        self.w_prev = 0
        self.l_started = 0

    def step(self, wref_q16: int, w_q16: int, iq_q16: int, dwref_q12: int = 0) -> int:
        (CSM, CSR, CSS, K1M, K1R, K1S, K2T, U1MAX, ACM, ACR, ACS, CAM, CAR, CAS,
         BKM, BKR, BKS, BLM, BLR, BLS, DCM, DCR, DCS, PHI, IPM, IPR, IPS, K2M, K2R, K2S,
         KLM, KLR, KLS) = self._k  # fmt: skip
        e, ff = self._front(wref_q16, w_q16, iq_q16)
        ed = self._edot(w_q16, dwref_q12)
        s = self._s32(ed + ((e * CSM + CSR) >> CSS), "s")
        self.s = s
        a_s = s if s >= 0 else self._s32(-s, "abs_s")
        if a_s < PHI:  # boundary layer: sat(s/φ) for sgn(s), s/√φ for |s|^½ sgn(s)
            if s:
                frac = (s * IPM + IPR) >> IPS  # s/φ, Q30
                self.u1_x = self._integrate(self.u1_x, (frac * K2M + K2R) >> K2S, U1MAX, "u1")
            t = (s * KLM + KLR) >> KLS  # Ts·k1·U·s/√φ, Q40 A
        else:
            self.u1_x = self._integrate(self.u1_x, K2T if s > 0 else -K2T, U1MAX, "u1")
            t = (isqrt(a_s << 12) * K1M + K1R) >> K1S  # Ts·k1·U^½·|s|^½, Q40 A
            if s < 0:
                t = -t
        if self.eso_enabled:
            L = ff
            if not self.l_started:
                self.L_prev = L
                self.w_prev = w_q16
                self.l_started = 1
            dT = ((L - self.L_prev) << LONG_GUARD) - (((w_q16 - self.w_prev) * BKM + BKR) >> BKS)
        else:
            L = (w_q16 * BLM + BLR) >> BLS  # (B/k_t)·ω, Q16 A
            dT = 0
        self.L_prev = L
        self.w_prev = w_q16
        du = ((iq_q16 * ACM + ACR) >> ACS) + ((L * CAM + CAR) >> CAS) + dT + ((dwref_q12 * DCM + DCR) >> DCS)
        du = du + t + self.u1_x
        acc = self.iq_x + du
        if acc > LONG_MAX:
            acc = LONG_MAX
            self._sat("iq_x")
        elif acc < LONG_MIN:
            acc = LONG_MIN
            self._sat("iq_x")
        self.integ = self._s32((du + LONG_RND) >> LONG_GUARD, "didt")
        self.u1 = (self.u1_x + LONG_RND) >> LONG_GUARD
        iq = (acc + LONG_RND) >> LONG_GUARD
        out = self._finish(iq, 0)
        self.iq_ff = ff
        self.iq_x = acc if out == iq else out << LONG_GUARD
        return out


FIXED_CLASSES: dict[str, type[FixedController]] = {
    "conventional": FixedConventional,
    "integral": FixedIntegral,
    "terminal": FixedTerminal,
    "fractional": FixedFractional,
    "adaptive": FixedAdaptive,
    "super_twisting": FixedSuperTwisting,
}
