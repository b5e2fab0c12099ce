"""Configure time: turn a validated SI :class:`~firmware_model.params.Design` into the integer
parameter block of a fixed-point controller (what a code generator would emit as a C const struct).

Every gain of the paper is divided by χ here so that the per-sample law produces currents
directly; every constant is an (M, R, S) triplet (tables.qconst) or a plain Q-format integer.
Integrator increments go straight into the Q40 long accumulators (qformats.LONG_GUARD), so a
gain as small as the paper's keeps its full precision.
"""

from __future__ import annotations

from firmware_model.eso import FixedEso
from firmware_model.laws import RPM_PER_RAD_S
from firmware_model.params import Design
from firmware_model.qformats import LONG_GUARD, Q_A, Q_I, Q_LPF, Q_OM, Q_W, Table
from firmware_model.smc_fixed import FIXED_CLASSES, FixedController
from firmware_model.smc_float import integral_bound
from firmware_model.tables import block_weights, gl_weights, pow_table, qconst

Q_FRAC = 30  # sat(x/φ) and sgn(x) as Q30 fractions
GL_SAMPLE_BITS = 26  # the FOSMC history holds e within ±2^26 (±1024 rad/s): 5 more bits of weights
Q_X = Q_I + LONG_GUARD  # Q40: long accumulators of currents and rad/s
S_W = 2.0**-Q_W
S_I = 2.0**-Q_I
S_A = 2.0**-Q_A


def q_int(value: float, q: int, what: str, bits: int = 31) -> int:
    """round(value·2^q), refusing values outside int(bits+1) (a configuration error, not a saturation)."""
    v = round(float(value) * 2.0**q)
    if not -(1 << bits) <= v < (1 << bits):
        raise ValueError(f"{what} = {value} does not fit its Q{q} format (|x| < {2.0 ** (bits - q):g})")
    return v


def fractional_weights(g: dict, h: float, n: int) -> tuple[tuple[Table, int], tuple[Table, int]]:
    """The two Grünwald–Letnikov MACs of FOSMC over the last ``n`` samples of e (Ts = ``h`` [s]),
    each quantised in its own block format: (S weights, q_d) with S = k_i D^(−α) e + k_d D^β e
    [rad/s] and (T weights, q_t) with T = k_i D^(1−α) e + k_d D^(1+β) e [rad/s²]. Each operator has
    its own weights (T is not the difference of S: a sample leaving the memory then moves T by its
    own, small, last weight only). Both MACs stay below 2^62 for samples within ±2^26."""
    a, b = g["alpha"], g["beta"]
    wm, wb = gl_weights(-a, n), gl_weights(b, n)
    wm1, wb1 = gl_weights(1.0 - a, n), gl_weights(1.0 + b, n)
    dj = [g["ki"] * h**a * x + g["kd"] * h**-b * y for x, y in zip(wm, wb, strict=True)]
    cj = [g["ki"] * h ** (a - 1.0) * x + g["kd"] * h ** (-1.0 - b) * y for x, y in zip(wm1, wb1, strict=True)]
    s_block = block_weights(dj, acc_bits=62, sample_bits=GL_SAMPLE_BITS)
    # T is taken by a normalised multiply: its block may be coarser than 1 (large k_d·h^(−1−β))
    t_block = block_weights(cj, acc_bits=62, sample_bits=GL_SAMPLE_BITS, min_q=-30)
    return s_block, t_block


def _eso(d: Design) -> FixedEso | None:
    if not d.eso_enabled:
        return None
    l1, l2 = d.eso_gains
    return FixedEso(
        qconst(d.Ts, Q_A, Q_W + 16),  # into the Q32 accumulator of ω̂
        qconst(d.chi * d.Ts, Q_I, Q_W + 16),
        qconst(l1, Q_W, Q_W + 16),
        qconst(l2, Q_W, Q_A + 16),  # into the Q28 accumulator of d̂
        qconst(1.0 / d.chi, Q_A, Q_I),
    )


def _units(d: Design) -> float:
    return RPM_PER_RAD_S if d.gains.get("units") == "rpm" else 1.0


def _edot_consts(d: Design) -> tuple:
    """ė = −Δω/Ts: 1/Ts from Q16 rad/s per sample to Q12 rad/s²; the low-pass Ts/(τ_d + Ts) in Q30;
    1/Ts from the ESO's Q32 ω̂ to Q12 (M, S for a normalised multiply)."""
    tau = d.gains.get("tau_d", 0.0)
    ixm, _, ixs = qconst(1.0 / d.Ts, Q_W + 16, Q_A)
    return (*qconst(1.0 / d.Ts, Q_W, Q_A), q_int(d.Ts / (tau + d.Ts), Q_LPF, "Ts/(tau_d+Ts)"), ixm, ixs)


def _boundary(phi: float, q: int, q_x: int | None = None) -> tuple:
    """φ in Q``q`` (0 = sgn) and 1/φ into a Q30 fraction (sat(x/φ)) for an operand in Q``q_x``
    (default Q``q``). The operand is inside the layer, |x| < φ, so the multiplier may be as wide
    as that allows."""
    if phi <= 0.0:
        return (0, 0, 0, 0)
    q_x = q if q_x is None else q_x
    lim = q_int(phi, q, "phi")
    return (lim, *qconst(1.0 / phi, q_x, Q_FRAC, in_bits=max(1, lim.bit_length() + q_x - q)))


def _layer_gain(value: float, phi: float) -> tuple:
    """(M, R, S) of a gain applied to s only inside its boundary layer |s| < φ (Q12 in, Q40 out):
    the operand is narrower than φ in Q12, so the multiplier may be as wide as that allows."""
    if value == 0.0:
        return (0, 0, 0)
    return qconst(value, Q_A, Q_X, in_bits=max(1, q_int(phi, Q_A, "phi").bit_length()))


def _reach(d: Design, q_s: int = Q_W) -> tuple:
    """Constants of _reach_terms (CSMC, ISMC) with the units U folded in: ε·U^(a−1)/χ,
    k·U^b/χ (for the Q32 |s|^(1+b)), k·U^(−b)/χ, the branch point 1/U, |x|^a, |x|^b, |x|^(1−b),
    φ/U and U/φ (for |s| in Q``q_s``)."""
    g, U = d.gains, _units(d)
    km, _, ks = qconst(g["k"] * U ** g["b"] / d.chi, 2 * Q_W, Q_I)
    return (
        *qconst(g["eps"] * U ** (g["a"] - 1.0) / d.chi, Q_W, Q_I),
        km,
        ks,
        *qconst(g["k"] * U ** -g["b"] / d.chi, Q_W, Q_I),
        q_int(1.0 / U, Q_W, "1/U"),
        pow_table(g["a"]),
        pow_table(g["b"]),
        pow_table(1.0 - g["b"]),
        *_boundary(g["phi"] / U, Q_W, q_s),
    )


def _scale(s_s: float = S_W, integ: float = S_W, u1: float = S_I, gain: float = 0.0) -> tuple[float, ...]:
    # e, s, eso_w, eso_d, integ, u1, gain, iq_ff, iq_unsat
    return (S_W, s_s, S_W, S_A, integ, u1, gain, S_I, S_I)


def build_fixed(d: Design) -> FixedController:
    """The fixed-point controller for design ``d``."""
    g = d.gains
    ic = 1.0 / d.chi
    U = _units(d)
    dw = qconst(ic, Q_A, Q_I)  # ω̇*/χ: Q12 rad/s² → Q16 A
    imax = q_int(d.i_max, Q_I, "i_max")
    flags = {"anti_windup": g.get("anti_windup", False), "edot_eso": g.get("edot") == "eso"}
    edot = _edot_consts(d) if "edot" in g else ()
    init: dict = {}
    extra: dict = {}
    scale = _scale()
    n = d.name
    if n == "conventional":
        k = (*dw, *_reach(d))
    elif n == "integral":
        k = (
            *dw,
            *qconst(g["lam"] * d.Ts, Q_W, Q_X),
            q_int(g["e_int"], Q_W, "e_int") if g["e_int"] > 0.0 else 0,
            q_int(integral_bound(d), Q_X, "integral bound", bits=55),
            *qconst(g["lam"] * ic, Q_W, Q_I),
            *_reach(d, Q_X),  # its layer's |s|/φ from the Q40 s
        )
    elif n == "terminal":
        flags["printed"] = g["sat"] == "printed"
        ua = U ** g["alpha"] / U  # |e_u|^α sat(e_u)/U = U^(α−1)|e|^α sat(e_u)
        inside = U if flags["printed"] else U / g["delta_e"]  # sat(e_u) = e_u or e_u/Δe in the layer
        k = (
            pow_table(g["alpha"]),
            q_int(g["delta_e"] / U, Q_W, "delta_e"),
            # inside the layer both terms are taken from the Q32 product |e|^α·|e| at once: rounded
            # to Q16 before the gain c, a small |e|^(1+α)/Δe would leave a dead zone around e = 0
            *qconst(g["c"] * ua * inside, 2 * Q_W, Q_A),
            *qconst(g["c"] * ua * inside * ic, 2 * Q_W, Q_I),
            *qconst(g["c"] * ua, Q_W, Q_A),
            *qconst(g["c"] * ua * ic, Q_W, Q_I),
            q_int(g["k"] * d.Ts * ic, Q_X, "k·Ts/χ", bits=55),
        )
        scale = _scale(s_s=S_A)
    elif n == "fractional":
        derived = g["form"] == "derived"
        flags["derived"] = derived
        nmem, h = int(g["memory"]), d.Ts
        kp = g["kp"] if derived else 1.0
        (s_weights, qd), (t_weights, qt) = fractional_weights(g, h, nmem)
        if qd < 1 or max(abs(v) for v in t_weights) >= 1 << 30:
            raise ValueError("fractional gains k_i, k_d too large for the surface accumulator")
        a = d.motor["B"] / d.motor["J"]
        e_gain = g["w"] * ic if derived else (g["w"] + a) * g["kp"] * ic  # w·k_p·e/k_p, or (w + a)·k_p·e
        wsm, _, wss = qconst(g["w"] * ic / kp, qd + Q_W, Q_I)
        tsm, _, tss = qconst(ic / kp, qt + Q_W, Q_I)
        k = (
            s_weights,
            t_weights,
            (1 << GL_SAMPLE_BITS) - 1,
            1 << (qd - 1),
            qd,  # S_x (Q(qd+16)) → S (Q16)
            *qconst(g["kp"], Q_W, Q_W),
            *qconst(e_gain, Q_W, Q_I),
            wsm,
            wss,
            tsm,
            tss,
            *(qconst(g["ks"] * ic / kp, Q_FRAC, Q_I) if derived else qconst(g["ks"] * d.Ts * ic, Q_FRAC, Q_X)),
            *_boundary(g["phi"], Q_W),
            *dw,
        )
        extra = {"weights": s_weights, "t_weights": t_weights}
        scale = _scale(integ=2.0**-Q_W)
    elif n == "adaptive":
        flags["rate"] = g["gain_law"] == "rate"
        flags["printed"] = g["switching"] == "printed"
        omr = q_int(g["omega_r"], Q_OM, "omega_r")
        k = (
            *qconst(g["c"], Q_W, Q_A),
            *qconst(g["c"] * ic, Q_W, Q_I),
            *qconst(g["eta1"], Q_A, Q_OM),
            *qconst(g["eta2"] / d.Ts, Q_A, Q_OM),
            q_int(g["eta3"], Q_OM, "eta3"),
            omr,
            q_int(g["H"], Q_OM, "H"),
            *qconst(d.Ts, 0, LONG_GUARD),  # dΩ = Ts·shape: Q8 → Q32 (rate law)
            q_int(1.0 / (2.0 * g["omega_r"]), Q_A, "1/(2·omega_r)"),
            *_boundary(g["phi"], Q_A),
            *qconst(d.Ts * ic, Q_OM, Q_X),
            *dw,
        )
        init = {"gain_x": omr << LONG_GUARD, "gain": omr}
        scale = _scale(s_s=S_A, gain=2.0**-Q_OM)
    elif n == "super_twisting":
        m = d.motor
        a = m["B"] / m["J"]
        kt = d.chi * m["J"]
        k = (
            *qconst(g["c"], Q_W, Q_A),
            *qconst(d.Ts * g["k1"] * U**0.5, Q_A, Q_X, in_bits=22),  # × isqrt(|s|·2^12) < 2^22
            q_int(d.Ts * d.Ts * g["k2"], Q_X, "Ts²·k2", bits=55),
            q_int(d.i_max, Q_X, "u1 bound", bits=55),
            *qconst(d.Ts * (a - g["c"]), Q_I, Q_X),
            *qconst(d.Ts * (g["c"] - a), Q_I, Q_X),
            *qconst(m["B"] / kt, Q_W, Q_X),
            *qconst(m["B"] / kt, Q_W, Q_I),
            *qconst(d.Ts * g["c"] * ic, Q_A, Q_X),
            *_boundary(g["phi"] / U, Q_A),
            *qconst(d.Ts * d.Ts * g["k2"], Q_FRAC, Q_X),
            *_layer_gain(d.Ts * g["k1"] * U / g["phi"] ** 0.5 if g["phi"] > 0.0 else 0.0, g["phi"] / U),
        )
        scale = _scale(s_s=S_A, integ=S_I / d.Ts, u1=S_I / d.Ts)
    else:  # pragma: no cover - resolve() already refused it
        raise ValueError(f"unknown controller {n!r}")
    return FIXED_CLASSES[n](
        k,
        _eso(d),
        d.eso_input == "measured",
        imax,
        scale,
        flags=flags,
        edot_consts=edot,
        init=init,
        extra=extra,
    )
