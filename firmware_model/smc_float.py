"""Float twins of the six laws, written from the paper's equations in SI floats (configure time and
tests; the firmware runs ``smc_fixed``).

Each twin evaluates its law term by term as printed (laws.py has them), with the discretisation
shared with the fixed-point firmware so that the two differ only by rounding and table error:

* ESO: the Euler-form observer of ``eso.py``; its estimate is updated with sample k before the law;
* integrators: backward-rectangle (the increment of sample k is added before the law reads it);
* ė = ω̇* − Δω/Ts (the measured speed, or the ESO's ω̂ with ``edot: eso``), then the optional
  low-pass; ω̇* is the reference generator's slope (0 for steps), ω̈* = 0;
* Grünwald–Letnikov: D^q e ≈ h^(−q) Σ_(j<N) w_j^(q) e_(k−j) over the last N samples (zero before
  the first), and D^(1−α) = d/dt D^(−α), D^(1+β) = d/dt D^β by one backward difference;
* the clamp to ±Imax remembers its side (``cdir``) for the anti-windup rule of every integrator.

``step(wref, w, iq, dwref=0.0)`` takes rad/s, rad/s, A, rad/s² and returns i_q* [A].
"""

from __future__ import annotations

import math

import numpy as np

from firmware_model.laws import RPM_PER_RAD_S
from firmware_model.params import Design
from firmware_model.qformats import TELEMETRY_FIELDS


def gl_weights(q: float, n: int) -> list[float]:
    """Grünwald–Letnikov weights w_j = (−1)^j C(q, j), j = 0..n−1 (q < 0: a fractional integral),
    by the recursion w_j = w_(j−1)·(1 − (q + 1)/j)."""
    w = [1.0]
    for j in range(1, n):
        w.append(w[-1] * (1.0 - (q + 1.0) / j))
    return w


def sgn(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def sgn_phi(x: float, phi: float) -> float:
    """sgn(x), or sat(x/φ) with a boundary layer φ > 0."""
    if phi <= 0.0:
        return sgn(x)
    return max(-1.0, min(1.0, x / phi))


def power_term(x: float, b: float) -> float:
    """|x|^(b·sgn(|x|−1))·x: |x|^(1+b) sgn x above |x| = 1, |x|^(1−b) sgn x below (0 at 0)."""
    ax = abs(x)
    if ax == 0.0:
        return 0.0
    return sgn(x) * (ax ** (1.0 + b) if ax >= 1.0 else ax ** (1.0 - b))


#: The kinds of term a law's i_q* is made of (``FloatController.terms``): linear in e or ė
#: (integer order), the fractional-order operators (linear too), continuous nonlinear terms
#: (power laws, |s|^½), and the switching terms (sgn or sat of a surface, and their integrals).
TERM_KINDS: tuple[str, ...] = ("linear", "fractional", "nonlinear", "switching")


def _layer(x: float, phi: float) -> bool:
    """Whether sat(x/φ) is on its linear part (|x| < φ, φ > 0): the switching acts as a gain."""
    return phi > 0.0 and abs(x) < phi


class FloatController:
    """Common part: ESO, ė, anti-windup, output clamp, telemetry. Subclasses implement ``_law``
    and set ``terms`` (its output by TERM_KINDS) and ``in_layer``."""

    TELEMETRY_FIELDS = TELEMETRY_FIELDS
    TELEMETRY_SCALE = (1.0,) * len(TELEMETRY_FIELDS)
    arithmetic = "float"

    def __init__(self, design: Design) -> None:
        self.design = design
        self.name = design.name
        self.Ts = design.Ts
        self.chi = design.chi
        self.i_max = design.i_max
        self.eso_enabled = design.eso_enabled
        self.eso_measured = design.eso_input == "measured"
        self.l1, self.l2 = design.eso_gains
        self.g = design.gains
        self.U = RPM_PER_RAD_S if self.g.get("units") == "rpm" else 1.0
        self.aw = bool(self.g.get("anti_windup", False))
        self.sat_count = 0  # a float twin never saturates arithmetically
        self.sat_counts: dict[str, int] = {}
        self.reset()

    def reset(self) -> None:
        self.z1 = 0.0
        self.z2 = 0.0
        self.eso_init = False
        self.e = 0.0
        self.s = 0.0
        self.integ = 0.0
        self.u1 = 0.0
        self.gain = 0.0
        self.iq_ff = 0.0
        self.iq_unsat = 0.0
        self.iq_last = 0.0
        self.cdir = 0  # side of the last clamp: +1, −1, 0 (not clamped)
        self.clamp_count = 0
        self.last_clamped = 0
        self.ed_prev = None  # speed of the previous sample for ė
        self.edot = 0.0
        # the law's output by kind of term at the last step [A] (TERM_KINDS; the feed-forward
        # ω̇*/χ − d̂/χ apart), and whether its switching function was inside its boundary layer
        self.terms: dict[str, float] = dict.fromkeys(TERM_KINDS, 0.0)
        self.in_layer = False
        self._reset_law()

    def _reset_law(self) -> None:
        pass

    # -- pieces shared by the laws ---------------------------------------------------------------
    def _eso(self, w: float, iq: float) -> float:
        if not self.eso_enabled:
            return 0.0
        if not self.eso_init:
            self.z1 = w
            self.eso_init = True
        u = iq if self.eso_measured else self.iq_last
        err = w - self.z1
        self.z1 = self.z1 + self.Ts * (self.z2 + self.chi * u) + self.l1 * err
        self.z2 = self.z2 + self.l2 * err
        return -self.z2 / self.chi

    def _edot(self, w: float, dwref: float) -> float:
        """ė = ω̇* − Δω/Ts of the measured speed (or of ω̂), low-passed with τ_d."""
        src = self.z1 if self.g["edot"] == "eso" else w
        if self.ed_prev is None:
            self.ed_prev = src
        raw = dwref - (src - self.ed_prev) / self.Ts
        self.ed_prev = src
        gd = self.Ts / (self.g["tau_d"] + self.Ts)
        self.edot = self.edot + (raw - self.edot) * gd
        return self.edot

    def _may_integrate(self, effect: float) -> bool:
        """Conditional integration: not towards the side of the previous clamp (anti_windup)."""
        return not (self.aw and self.cdir * sgn(effect) > 0)

    def _bounded(self, x: float, bound: float) -> float:
        return max(-bound, min(bound, x)) if self.aw else x

    def step(self, wref: float, w: float, iq: float, dwref: float = 0.0) -> float:
        e = wref - w
        self.e = e
        ff = self._eso(w, iq)
        self.iq_ff = ff
        u = self._law(e, w, iq, dwref, ff)
        self.iq_unsat = u
        if u > self.i_max:
            u = self.i_max
            self.cdir = 1
        elif u < -self.i_max:
            u = -self.i_max
            self.cdir = -1
        else:
            self.cdir = 0
        self.last_clamped = 1 if self.cdir else 0
        self.clamp_count += self.last_clamped
        self.iq_last = u
        return u

    def _law(self, e: float, w: float, iq: float, dwref: float, ff: float) -> float:  # pragma: no cover
        raise NotImplementedError

    def telemetry(self) -> tuple:
        return (self.e, self.s, self.z1, self.z2, self.integ, self.u1, self.gain, self.iq_ff, self.iq_unsat)


class FloatConventional(FloatController):
    """CSMC: s = e; i_q* = [ω̇* + ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s]/χ − d̂/χ."""

    def _law(self, e, w, iq, dwref, ff):
        g, U = self.g, self.U
        s = e
        self.s = s
        eu, su = e * U, s * U
        sw = g["eps"] * abs(eu) ** g["a"] * sgn_phi(su, g["phi"]) / (U * self.chi)
        nl = g["k"] * power_term(su, g["b"]) / (U * self.chi)
        self.terms = {"linear": 0.0, "fractional": 0.0, "nonlinear": nl, "switching": sw}
        self.in_layer = _layer(su, g["phi"])
        return dwref / self.chi + sw + nl + ff


def integral_bound(d: Design) -> float:
    """Anti-windup bound of λ∫e [rad/s]: the |s| at which k|s|^(1±b) alone asks for Imax
    (30 000 rad/s, the Q16 range, when k = 0)."""
    g = d.gains
    U = RPM_PER_RAD_S if g["units"] == "rpm" else 1.0
    need = d.chi * d.i_max * U  # [unit of s per s]: k·f(s_u) = χ·Imax·U
    if g["k"] <= 0.0:
        return 30000.0
    r = need / g["k"]
    su = r ** (1.0 / (1.0 + g["b"])) if r >= 1.0 else r ** (1.0 / (1.0 - g["b"]))
    return min(su / U, 30000.0)


class FloatIntegral(FloatController):
    """ISMC: s = e + λ∫e; i_q* = [ω̇* + ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s + λe]/χ − d̂/χ."""

    def _reset_law(self):
        self.xi_max = integral_bound(self.design)

    def _law(self, e, w, iq, dwref, ff):
        g, U = self.g, self.U
        if self._may_integrate(e) and (g["e_int"] <= 0.0 or abs(e) <= g["e_int"]):
            self.integ = self._bounded(self.integ + g["lam"] * self.Ts * e, self.xi_max)
        s = e + self.integ
        self.s = s
        eu, su = e * U, s * U
        sw = g["eps"] * abs(eu) ** g["a"] * sgn_phi(su, g["phi"]) / (U * self.chi)
        nl = g["k"] * power_term(su, g["b"]) / (U * self.chi)
        lin = g["lam"] * e / self.chi
        self.terms = {"linear": lin, "fractional": 0.0, "nonlinear": nl, "switching": sw}
        self.in_layer = _layer(su, g["phi"])
        return dwref / self.chi + sw + nl + lin + ff


def terminal_phi(e_u: float, alpha: float, delta_e: float, printed: bool) -> float:
    """|e|^α sat(e) in the law's units: sat(e/Δe) (continuous) or the printed cases."""
    ae = abs(e_u)
    if ae == 0.0:
        return 0.0
    sat = (e_u if ae <= delta_e else sgn(e_u)) if printed else max(-1.0, min(1.0, e_u / delta_e))
    return ae**alpha * sat


class FloatTerminal(FloatController):
    """TSMC: s = ė + c|e|^α sat(e); i_q* = [c|e|^α sat(e) + k∫sgn(s)dt]/χ − d̂/χ."""

    def _law(self, e, w, iq, dwref, ff):
        g, U = self.g, self.U
        ed = self._edot(w, dwref)
        ph = terminal_phi(e * U, g["alpha"], g["delta_e"], g["sat"] == "printed")
        s = ed + g["c"] * ph / U  # [rad/s²] (the rpm reading scaled back)
        self.s = s
        if self._may_integrate(sgn(s)):
            self.u1 = self._bounded(self.u1 + sgn(s) * g["k"] * self.Ts / self.chi, self.i_max)
        nl = g["c"] * ph / (U * self.chi)
        self.terms = {"linear": 0.0, "fractional": 0.0, "nonlinear": nl, "switching": self.u1}
        self.in_layer = abs(e * U) < g["delta_e"]  # sat(e) on its linear part: c|e|^α·e/Δe
        return nl + self.u1 + ff


class FloatFractional(FloatController):
    """FOSMC: s = k_p e + k_i D^(−α) e + k_d D^β e, ṡ = −w s − k_s sgn(s); the paper's i_q*. Each
    of D^(−α), D^β, D^(1−α), D^(1+β) is its own Grünwald–Letnikov sum over the last N samples."""

    def _reset_law(self):
        g = self.g
        n = int(g["memory"])
        h = self.Ts
        self.wm = h ** g["alpha"] * np.array(gl_weights(-g["alpha"], n))
        self.wb = h ** -g["beta"] * np.array(gl_weights(g["beta"], n))
        self.wm1 = h ** (g["alpha"] - 1.0) * np.array(gl_weights(1.0 - g["alpha"], n))
        self.wb1 = h ** (-1.0 - g["beta"]) * np.array(gl_weights(1.0 + g["beta"], n))
        self.hist = np.zeros(2 * n)  # mirrored ring: hist[p:p + n] is the window, newest first
        self.head = 0

    def _law(self, e, w, iq, dwref, ff):
        g = self.g
        n = len(self.wm)
        p = self.head = (self.head - 1) % n
        self.hist[p] = self.hist[p + n] = e
        win = self.hist[p : p + n]
        Dm, Db = float(self.wm @ win), float(self.wb @ win)  # D^(−α) e, D^β e
        Dm1, Db1 = float(self.wm1 @ win), float(self.wb1 @ win)  # D^(1−α) e, D^(1+β) e
        s = g["kp"] * e + g["ki"] * Dm + g["kd"] * Db
        self.s = s
        self.integ = g["ki"] * Dm + g["kd"] * Db  # S, the fractional part of s
        sw = sgn_phi(s, g["phi"])
        self.in_layer = _layer(s, g["phi"])
        chi = self.chi
        S, T = g["ki"] * Dm + g["kd"] * Db, g["ki"] * Dm1 + g["kd"] * Db1
        if g["form"] == "derived":
            kp = g["kp"]
            self.terms = {"linear": g["w"] * e / chi, "fractional": (g["w"] * S + T) / (kp * chi),
                          "nonlinear": 0.0, "switching": g["ks"] * sw / (kp * chi)}  # fmt: skip
            return dwref / chi + sum(self.terms.values()) + ff
        a = self.design.motor["B"] / self.design.motor["J"]
        if self._may_integrate(sw):
            self.u1 = self._bounded(self.u1 + g["ks"] * self.Ts / chi * sw, self.i_max)
        self.terms = {"linear": (g["w"] + a) * g["kp"] * e / chi, "fractional": (g["w"] * S + T) / chi,
                      "nonlinear": 0.0, "switching": self.u1}  # fmt: skip
        return dwref / chi + sum(self.terms.values()) + ff


class FloatAdaptive(FloatController):
    """ASMC: s = ė + c e; ṡ = −Ω sgn(σ); i_q* = [ω̇* + c e + ∫Ω sgn(σ)dt]/χ − d̂/χ."""

    def _reset_law(self):
        self.s_prev = None
        self.gain = self.g["omega_r"]

    def _law(self, e, w, iq, dwref, ff):
        g = self.g
        ed = self._edot(w, dwref)
        s = ed + g["c"] * e
        self.s = s
        sdot = 0.0 if self.s_prev is None else (s - self.s_prev) / self.Ts
        self.s_prev = s
        shape = g["eta1"] * abs(s) - g["eta2"] * abs(sdot) + g["eta3"]
        om = shape if g["gain_law"] == "static" else self.gain + self.Ts * shape
        self.gain = max(g["omega_r"], min(g["H"], om))
        sigma = s + sgn(sdot) / (2.0 * g["omega_r"]) if g["switching"] == "printed" else s
        sw = sgn_phi(sigma, g["phi"])
        if self._may_integrate(sw):
            self.u1 = self._bounded(self.u1 + self.gain * self.Ts / self.chi * sw, self.i_max)
        self.terms = {"linear": g["c"] * e / self.chi, "fractional": 0.0, "nonlinear": 0.0, "switching": self.u1}
        self.in_layer = _layer(sigma, g["phi"])
        return (dwref + g["c"] * e) / self.chi + self.u1 + ff


class FloatSuperTwisting(FloatController):
    """STSMC: s = ė + c e; di_q*/dt = u_eq + k1|s|^½ sgn(s) + u1, du1/dt = k2 sgn(s).

    u_eq is the paper's equivalent control with the load torque replaced by the ESO's estimate
    T̂_L = −J·d̂ − B·ω, so (Bω + T̂_L)/k_t = −d̂/χ = iq_ff and dT̂_L/dt from its last two samples;
    without the ESO, T̂_L = 0. ω̈* = 0. i_q* is the integrator state, clamped to ±Imax.
    """

    def _reset_law(self):
        self.L_prev = None
        self.w_prev = 0.0

    def _law(self, e, w, iq, dwref, ff):
        g, m, U = self.g, self.design.motor, self.U
        kt = self.chi * m["J"]
        a = m["B"] / m["J"]
        ed = self._edot(w, dwref)
        s = ed + g["c"] * e
        self.s = s
        phi = g["phi"] / U  # the layer in SI
        if self._may_integrate(sgn(s)):
            self.u1 = self._bounded(self.u1 + g["k2"] * self.Ts * sgn_phi(s, phi), self.i_max / self.Ts)
        if self.eso_enabled:
            L = ff
            dT = 0.0 if self.L_prev is None else (ff - self.L_prev) - m["B"] / kt * (w - self.w_prev)
        else:
            L = m["B"] / kt * w
            dT = 0.0
        self.L_prev, self.w_prev = L, w
        u_eq = g["c"] * dwref / self.chi + (a - g["c"]) * iq + (g["c"] - a) * L + dT / self.Ts
        # |s_u|^½ sgn(s), or s_u/√φ inside the layer (continuous at |s_u| = φ)
        root = U * s / math.sqrt(g["phi"]) if abs(s) < phi else math.sqrt(abs(s * U)) * sgn(s)
        u = u_eq + g["k1"] * root + self.u1
        self.integ = u
        # i_q* is the integral of u: its terms are u's, per sample (A per sample)
        self.terms = {"linear": self.Ts * u_eq, "fractional": 0.0, "nonlinear": self.Ts * g["k1"] * root,
                      "switching": self.Ts * self.u1}  # fmt: skip
        self.in_layer = abs(s) < phi
        return self.iq_last + self.Ts * u


FLOAT_CLASSES: dict[str, type[FloatController]] = {
    "conventional": FloatConventional,
    "integral": FloatIntegral,
    "terminal": FloatTerminal,
    "fractional": FloatFractional,
    "adaptive": FloatAdaptive,
    "super_twisting": FloatSuperTwisting,
}
