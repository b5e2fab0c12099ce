"""The six control laws of the paper, as parameter specifications (configure time; floats allowed).

Each law of "Sliding-Mode Control Strategies for PMSM: Benchmarking and Comparative Simulation
Study" (sections CSMC, ISMC, TSMC, ASMC, FOSMC, STSMC) is described here by its parameters: the
gains of the paper's Table ``tab:ctrl_tuning_values`` under the paper's names, then the
options this project adds (boundary layers, anti-windup, integral separation, filters) and the
*readings*: named choices where the printed law is ambiguous or garbled. One table, used by the
validation, the gain files, ``pmsm-hil check`` and the docs (QFORMATS.md "The laws").

Notation (SI): e = ω* − ω [rad/s], χ = 3·p·ψf/(2·J) [rad/s² per A], ω̇ = χ·i_q + d with the lumped
disturbance d = −(B·ω + T_L)/J estimated by the ESO as d̂ ("in all cases"). Every law's i_q*
below already has −d̂/χ added and is clamped to ±Imax by the firmware.

* conventional (CSMC): s = e; i_q* = [ω̇* + ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s]/χ − d̂/χ
* integral (ISMC): s = e + λ∫e; i_q* = [ω̇* + ε|e|^a sgn(s) + k|s|^(b·sgn(|s|−1)) s + λe]/χ − d̂/χ
* terminal (TSMC): s = ė + c|e|^α sat(e); i_q* = [c|e|^α sat(e) + k∫sgn(s)dt]/χ − d̂/χ
* fractional (FOSMC): s = k_p e + k_i D^(−α) e + k_d D^β e; i_q* = [ω̇* + w k_i D^(−α)e
  + w k_d D^β e + k_s∫sgn(s)dt + (w + a) k_p e + k_i D^(1−α) e + k_d D^(β+1) e]/χ − d̂/χ, a = B/J
* adaptive (ASMC): s = ė + c e; ṡ = −Ω sgn(σ), σ = s + ṡ/(2Ω_r|ṡ|);
  i_q* = [ω̇* + c e + ∫Ω sgn(σ)dt]/χ − d̂/χ, Ω from (η1, η2, η3, Ω_r, H)
* super_twisting (STSMC): s = ė + c e; di_q*/dt = u_eq + k1|s|^½ sgn(s) + u1, du1/dt = k2 sgn(s)
  (the paper's −sgn(g) with g = −k_t/J < 0), u_eq the paper's equivalent control with T_L → T̂_L
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CONTROLLER_NAMES: tuple[str, ...] = (
    "conventional",
    "integral",
    "terminal",
    "fractional",
    "adaptive",
    "super_twisting",
)

#: The paper's abbreviation of each law (its tables and text use these).
PAPER_NAMES: dict[str, str] = {
    "conventional": "CSMC",
    "integral": "ISMC",
    "terminal": "TSMC",
    "fractional": "FOSMC",
    "adaptive": "ASMC",
    "super_twisting": "STSMC",
}

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)  #: r/min per rad/s, the project's one conversion (and its inverse)
RAD_S_PER_RPM = 2.0 * math.pi / 60.0


def finite_number(v: object) -> bool:
    """``v`` is an int or float (not a bool) that a double holds, finite (an int of 400 digits is not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def shown(v: object, limit: int = 40) -> str:
    """``repr(v)``, cut to ``limit`` characters for a one-line message."""
    r = repr(v)
    return r if len(r) <= limit else f"{r[: limit - 1]}…"


@dataclass(frozen=True)
class Param:
    """One parameter of a law.

    kind: ``gain`` (a column of the paper's tuning table), ``option`` (a number this project adds:
    boundary layer, filter, memory length, separation band), ``switch`` (true/false), ``reading``
    (one of ``choices``: how an ambiguous printed law is read; the first choice is the most
    faithful reading). Numbers are closed ranges [lo, hi]; the fixed-point parameter block holds
    every value in the range.
    """

    name: str
    symbol: str
    unit: str
    kind: str
    doc: str
    lo: float = 0.0
    hi: float = 0.0
    choices: tuple[str, ...] = ()
    integer: bool = False

    @property
    def log_scale(self) -> bool:
        """True where the range spans decades (a tuner should search it in log space)."""
        return self.kind in ("gain", "option") and self.lo > 0.0 and self.hi / self.lo >= 100.0

    def allowed(self) -> str:
        """The allowed values as one phrase (for error messages and docs)."""
        if self.kind == "reading":
            return "one of " + ", ".join(self.choices)
        if self.kind == "switch":
            return "true or false"
        what = "an integer" if self.integer else "a number"
        return f"{what} in [{self.lo:g}, {self.hi:g}]"


def _g(name, symbol, unit, lo, hi, doc):
    return Param(name, symbol, unit, "gain", doc, lo, hi)


def _o(name, symbol, unit, lo, hi, doc, integer=False):
    return Param(name, symbol, unit, "option", doc, lo, hi, integer=integer)


def _r(name, symbol, choices, doc):
    return Param(name, symbol, "", "reading", doc, choices=tuple(choices))


def _sw(name, symbol, doc):
    return Param(name, symbol, "", "switch", doc)


# Parameters shared by several laws ----------------------------------------------------------------
_UNITS = _r(
    "units", "units", ("si", "rpm"),
    "units in which the power-law terms are evaluated: si = e and s in rad/s (rad/s² for ė "
    "surfaces); rpm = in r/min (r/min/s), the result converted back to rad/s². The paper does "
    "not say; its indices are in r/min",
)  # fmt: skip
_PHI = _o(
    "phi", "φ", "unit of s", 0.0, 1.0e4,
    "boundary layer: sgn(s) → sat(s/φ) (0 = the discontinuous sgn as printed)",
)  # fmt: skip
_AW = _sw(
    "anti_windup", "anti_windup",
    "conditional integration: an integrator does not move towards the side on which the "
    "previous i_q* was clamped at ±Imax, and is bounded to what ±Imax needs (false = as printed: "
    "integrators run freely, bounded only by their fixed-point range)",
)  # fmt: skip
_EDOT = _r(
    "edot", "ė", ("difference", "eso"),
    "how ė = ω̇* − ω̇ is formed: difference = backward difference of the measured speed; "
    "eso = backward difference of the ESO's speed estimate ω̂ (needs the ESO)",
)  # fmt: skip
_TAU_D = _o("tau_d", "τ_d", "s", 0.0, 0.1, "first-order low-pass on ė (0 = none, as printed)")
# the reaching law CSMC and ISMC share
_EPS = _g("eps", "ε", "rad/s² per (rad/s)^a", 0.0, 1.0e5, "gain of the power term ε|e|^a sgn(s)")
_K_POW = _g("k", "k", "rad/s² per (unit of s)^(1±b)", 0.0, 1.0e4, "gain of k|s|^(b·sgn(|s|−1)) s")
_A = _g("a", "a", "1", 0.05, 0.95, "exponent of |e| (0 < a < 1)")
_B = _g("b", "b", "1", 0.05, 0.95, "exponent of |s|: |s|^(1+b) for |s| > 1, |s|^(1−b) below")

LAWS: dict[str, tuple[Param, ...]] = {
    "conventional": (_EPS, _K_POW, _A, _B, _PHI, _UNITS),
    "integral": (
        _g("lam", "λ", "1/s", 0.0, 5.0e3, "weight of the integral in s = e + λ∫e"),
        _EPS,
        _K_POW,
        _A,
        _B,
        _PHI,
        _o("e_int", "e_int", "rad/s", 0.0, 1.0e4,
           "integral separation: ∫e runs only while |e| ≤ e_int (0 = always, as printed)"),
        _AW,
        _UNITS,
    ),
    "terminal": (
        _g("c", "c", "rad/s² per (rad/s)^α", 0.0, 5.0e4, "gain of the terminal term c|e|^α sat(e)"),
        _g("alpha", "α", "1", 0.05, 0.95, "terminal exponent (0.5 < α < 1 in the paper)"),
        _g("k", "k", "rad/s³", 0.0, 1.0e8, "gain of the reaching law ṡ = −k sgn(s) (k∫sgn(s)dt)"),
        _g("delta_e", "Δe", "rad/s", 1.0e-4, 100.0, "width of the saturation boundary layer"),
        _r("sat", "sat(e)", ("continuous", "printed"),
           "continuous = sat(e/Δe), the continuous saturation the text describes; printed = the "
           "printed cases (e inside ±Δe, ±1 outside), discontinuous at ±Δe unless Δe = 1"),
        _EDOT,
        _TAU_D,
        _AW,
        _UNITS,
    ),
    "fractional": (
        _g("kp", "k_p", "1", 1.0e-3, 100.0, "proportional weight of s"),
        _g("ki", "k_i", "s^-α", 0.0, 1.0e4, "weight of the fractional integral D^(−α) e"),
        _g("kd", "k_d", "s^β", 0.0, 10.0, "weight of the fractional derivative D^β e"),
        _g("alpha", "α", "1", 0.05, 0.95, "order of the fractional integral"),
        _g("beta", "β", "1", 0.05, 0.95, "order of the fractional derivative"),
        _g("w", "w", "1/s", 0.0, 1.0e5, "linear reaching gain of ṡ = −w s − k_s sgn(s)"),
        _g("ks", "k_s", "rad/s³ (printed) or rad/s² (derived)", 0.0, 1.0e8, "switching gain"),
        _o("memory", "N", "samples", 2, 10000,
           "Grünwald–Letnikov memory: the four fractional sums run over the last N samples (the "
           "paper's sums run from t0: N·Ts at least the run's length)", integer=True),
        _r("form", "form", ("printed", "derived"),
           "printed = the paper's i_q* as printed ((w + a)k_p e, k_s∫sgn(s)dt, no 1/k_p); derived = "
           "i_q* re-derived from its s and reaching law: [ω̇* + (w s + T + k_s sgn(s))/k_p]/χ, T = k_i D^(1−α)e + k_d D^(1+β)e"),
        _PHI,
        _AW,
    ),
    "adaptive": (
        _g("c", "c", "1/s", 0.0, 5.0e3, "slope of s = ė + c e"),
        _g("eta1", "η1", "1/s", 0.0, 1.0e6, "weight of |s| in the gain law"),
        _g("eta2", "η2", "1", 0.0, 1.0e3, "weight of |ṡ| in the gain law"),
        _g("eta3", "η3", "rad/s³", 0.0, 8.0e6, "constant of the gain law"),
        _g("omega_r", "Ω_r", "rad/s³", 1.0e-3, 8.0e6, "lower bound of Ω (and the Ω_r of σ)"),
        _g("H", "H", "rad/s³", 1.0e-3, 8.0e6, "upper bound of Ω"),
        _r("gain_law", "Ω", ("static", "rate"),
           "static = Ω = clamp(η1|s| − η2|ṡ| + η3, Ω_r, H) with ṡ from the last two samples (the "
           "printed expression as Ω's value, M_min + η3 read as Ω_r); rate = dΩ/dt = η1|s| − η2|ṡ| + η3, "
           "Ω projected on [Ω_r, H] (the expression read as an adaptation rate)"),
        _r("switching", "σ", ("printed", "surface"),
           "printed = sgn(s + ṡ/(2Ω_r|ṡ|)) = sgn(s + sgn(ṡ)/(2Ω_r)), numbers in SI; surface = sgn(s)"),
        _EDOT,
        _TAU_D,
        _PHI,
        _AW,
    ),
    "super_twisting": (
        _g("c", "c", "1/s", 0.0, 5.0e3, "slope of s = ė + c e"),
        _g("k1", "k1", "A/s per (rad/s²)^½", 0.0, 1.0e6, "gain L of the continuous term k1|s|^½ sgn(s)"),
        _g("k2", "k2", "A/s²", 0.0, 1.0e9, "gain W of the integral term du1/dt = k2 sgn(s)"),
        _o("phi", "φ", "unit of s", 0.0, 1.0e5,
           "boundary layer: |s|^½ sgn(s) → s/√φ and sgn(s) → s/φ inside |s| < φ (0 = as printed)"),
        _EDOT,
        _TAU_D,
        _AW,
        _UNITS,
    ),
}

#: The paper's Table tab:ctrl_tuning_values: its column "Key Gains / Parameters", in its order.
TABLE_GAINS: dict[str, tuple[str, ...]] = {
    name: tuple(p.name for p in params if p.kind == "gain") for name, params in LAWS.items()
}


def law_params(name: str) -> dict[str, Param]:
    """The parameters of law ``name`` by name (raises ValueError for an unknown controller)."""
    if name not in LAWS:
        raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)}")
    return {p.name: p for p in LAWS[name]}


def validate_params(name: str, values: dict) -> dict[str, float | str | bool]:
    """A complete parameter mapping of law ``name``, checked: every name known, every parameter
    present, numbers finite and in range (integers where required), readings among their choices,
    switches boolean, and the cross-parameter rules. Raises ValueError, one line, naming the
    parameter and what is allowed."""
    spec = law_params(name)
    if not isinstance(values, dict):
        raise ValueError(f"gains of {name!r} must be a mapping of parameter name to value")
    unknown = [g for g in values if g not in spec]
    if unknown:
        raise ValueError(f"unknown gain {unknown[0]!r} for controller {name!r}; allowed: {', '.join(spec)}")
    missing = [g for g in spec if g not in values]
    if missing:
        raise ValueError(f"gains of {name!r} lack {', '.join(missing)}")
    out: dict[str, float | str | bool] = {}
    for g, p in spec.items():
        v = values[g]
        if p.kind == "reading":
            if v not in p.choices:
                raise ValueError(f"gain {g!r} of controller {name!r} must be {p.allowed()}, got {v!r}")
            out[g] = v
        elif p.kind == "switch":
            if not isinstance(v, bool):
                raise ValueError(f"gain {g!r} of controller {name!r} must be true or false, got {v!r}")
            out[g] = v
        else:
            if not finite_number(v):
                raise ValueError(f"gain {g!r} of controller {name!r} must be a finite number, got {shown(v)}")
            x = float(v)
            if not p.lo <= x <= p.hi:
                raise ValueError(f"gain {g!r} = {v} of controller {name!r} is outside [{p.lo:g}, {p.hi:g}]")
            if p.integer and x != int(x):
                raise ValueError(f"gain {g!r} of controller {name!r} must be an integer, got {v}")
            out[g] = int(x) if p.integer else x
    if name == "adaptive" and out["omega_r"] > out["H"]:
        raise ValueError(f"adaptive gains need omega_r <= H, got {out['omega_r']:g} > {out['H']:g}")
    return out


# The paper's stated design conditions ("Parameter Selection and Tuning Guidelines"), as rules on a
# complete, validated parameter mapping. With the ESO's feed-forward cancelling d on the nominal
# plant, each law's reaching law is what is left of ṡ, so s·ṡ < 0 holds exactly when the reaching
# gains below are positive; the super-twisting and the exponent windows are printed as they are.
def reaching_problems(name: str, g: dict) -> list[str]:
    """Why the gains of law ``name`` break a condition the paper states for its design (empty when
    none): s·ṡ < 0 on the nominal plant, 0.5 < α < 1 (TSMC), α, β in [0.6, 0.9] (FOSMC),
    Ω_r ≤ H (ASMC), k1² > 4·k2 (STSMC, numbers in the units of the table)."""
    out: list[str] = []
    if name in ("conventional", "integral") and not (g["eps"] > 0.0 or g["k"] > 0.0):
        out.append("s·ṡ < 0 needs eps > 0 or k > 0")
    if name == "terminal":
        if not g["k"] > 0.0:
            out.append("s·ṡ < 0 needs k > 0")
        if not 0.5 < g["alpha"] < 1.0:
            out.append(f"the paper's 0.5 < alpha < 1 does not hold (alpha = {g['alpha']:g})")
    if name == "fractional":
        if not (g["ks"] > 0.0 or g["w"] > 0.0):
            out.append("s·ṡ < 0 needs ks > 0 or w > 0")
        for o in ("alpha", "beta"):
            if not 0.6 <= g[o] <= 0.9:
                out.append(f"the paper constrains {o} to 0.6–0.9 ({o} = {g[o]:g})")
    if name == "adaptive" and not 0.0 < g["omega_r"] <= g["H"]:
        out.append(f"s·ṡ < 0 needs 0 < omega_r <= H (omega_r = {g['omega_r']:g}, H = {g['H']:g})")
    if name == "super_twisting":
        if not g["k2"] > 0.0:
            out.append("the super-twisting needs k2 > 0")
        if not g["k1"] ** 2 > 4.0 * g["k2"]:
            out.append(f"the finite-time condition k1² > 4·k2 does not hold ({g['k1']:g}² ≤ 4·{g['k2']:g})")
    if name in ("terminal", "adaptive", "super_twisting") and not g["c"] > 0.0:
        out.append("the surface s = ė + c·e (or c|e|^α) needs c > 0")
    return out
