"""The report's "Why our numbers differ from the printed ones" section: per law and gain set, what
the law itself implies for the step response, computed from the gains and the plant, beside the
physical bound, our measurement and the paper's printed figure.

Four arguments per law (times are the benchmark's: 10–90 % rise, 2 % settling, from the step):

(a) the law's own manifold dynamics, in closed form where one exists: ASMC and STSMC slide on
    s = ė + c·e, so on s = 0 the error decays as e^(−c·t) (rise ln 9/c, settling ln 50/c, in any
    unit); TSMC's terminal manifold ė = −c|e|^α sat(e) (closed form between two levels, in the law's
    units); CSMC (s = e) obeys its reaching law, ė = −ε|e|^a sgn(e) − k|e|^(b·sgn(|e|−1))·e,
    integrated by quadrature of dt = de/f(e); ISMC's s = e + λ∫e with the same reaching law, a
    two-state ODE (RK4); FOSMC has none (see (b));
(b) the ideal loop: the law's float twin (firmware_model.smc_float) on ω̇ = χ·i_q, no current loop,
    no limit (the firmware's largest clamp), no delay, the ESO off; and the same behind the drive's
    first-order current loop, to separate what the current loop alone adds;
(c) the time-optimal response at ±Imax (the results' ``.bound`` keys): the physical lower bound;
(d) ours, measured (the bench's rows).

Each argument is marked unit-free (it holds whichever unit the paper evaluated its power laws in)
or unit-dependent (shown in both readings of the law's ``units``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from emulator.analysis.metrics import BAND, BoundTrajectory, compute_metrics
from emulator.bench.paper import PAPER_LAWS
from firmware_model.laws import PAPER_NAMES, RPM_PER_RAD_S, law_params
from firmware_model.params import I_MAX_RANGE_A
from firmware_model.smc_float import power_term, sgn_phi

#: laws whose surface is s = ė + c·e (on s = 0 the error decays as e^(−c·t))
LINEAR_SURFACE: tuple[str, ...] = ("adaptive", "super_twisting")
IDEAL_I_MAX = I_MAX_RANGE_A[1]  # [A] the ideal loop's clamp: the firmware's largest (a law that reaches it says so)
UNIT_NAMES = {"si": "rad/s", "rpm": "r/min"}
METRICS: tuple[tuple[str, str], ...] = (("rise_s", "rise"), ("settling_s", "settling"),
                                        ("overshoot_pct", "overshoot"), ("ISE_rpm", "ISE"))  # fmt: skip
SAME = 0.1  # two times within ±10 % are "the same" in the attribution
GL = tuple(a.tolist() for a in np.polynomial.legendre.leggauss(16))
QUIET_S = 0.02  # [s] ISMC's integration ends after this long with |e| below 1 % of the band


# ----------------------------------------------------------------------------------------------
# printed values (floats, strings such as "never", or objects with a .value)


def printed_value(x: Any) -> float | None:
    """A printed figure as a number: a float, an object's ``.value``, a numeric string; else None."""
    x = getattr(x, "value", x)
    if isinstance(x, bool) or x is None:
        return None
    if isinstance(x, (int, float)):
        return float(x) if math.isfinite(float(x)) else None
    try:
        return float(str(x))
    except ValueError:
        return None


def printed_text(x: Any) -> str | None:
    """A printed figure that is not a number (e.g. "never"), else None."""
    x = getattr(x, "value", x)
    return x if isinstance(x, str) and printed_value(x) is None else None


# ----------------------------------------------------------------------------------------------
# (a) the manifolds


def linear_manifold(c: float) -> dict[str, float | None]:
    """On s = ė + c·e = 0 after a step: e = e0·e^(−c·t): rise ln 9/c, 2 % settling ln 50/c [s]."""
    if c <= 0.0:
        return {"rise_s": None, "settling_s": None, "overshoot_pct": None}
    return {"rise_s": math.log(9.0) / c, "settling_s": math.log(1.0 / BAND) / c, "overshoot_pct": 0.0}


def terminal_time(e_hi: float, e_lo: float, c: float, alpha: float, delta_e: float, printed: bool) -> float:
    """Time [s] for e to fall from e_hi to e_lo (> 0, law units) on ė = −c|e|^α sat(e): outside the
    layer ė = −c·e^α, inside it −(c/Δe)·e^(1+α) (continuous sat(e/Δe)) or −c·e^(1+α) (printed sat)."""
    t = 0.0
    hi_out, lo_out = max(e_hi, delta_e), max(e_lo, delta_e)
    if hi_out > lo_out:
        t += (hi_out ** (1.0 - alpha) - lo_out ** (1.0 - alpha)) / ((1.0 - alpha) * c)
    hi_in, lo_in = min(e_hi, delta_e), min(e_lo, delta_e)
    if hi_in > lo_in:
        gain = c if printed else c / delta_e
        t += (lo_in ** (-alpha) - hi_in ** (-alpha)) / (alpha * gain)
    return t


def terminal_manifold(g: dict[str, Any], e0: float, units: str) -> dict[str, float | None]:
    """TSMC's manifold ė = −c|e|^α sat(e) from e0 [rad/s], evaluated in ``units`` (si, rpm): rise
    from 0.9·e0 to 0.1·e0, settling from e0 to the 2 % band [s]; no overshoot."""
    U = RPM_PER_RAD_S if units == "rpm" else 1.0
    c, a, de, pr = float(g["c"]), float(g["alpha"]), float(g["delta_e"]), g["sat"] == "printed"
    if c <= 0.0:
        return {"rise_s": None, "settling_s": None, "overshoot_pct": None}
    x0 = abs(e0) * U
    return {"rise_s": terminal_time(0.9 * x0, 0.1 * x0, c, a, de, pr),
            "settling_s": terminal_time(x0, BAND * x0, c, a, de, pr), "overshoot_pct": 0.0}  # fmt: skip


def reaching_rate(g: dict[str, Any]) -> Callable[[float], float]:
    """CSMC's −ė on s = e, in the law's units: f(e) = ε|e|^a·sat_φ(e) + k|e|^(b·sgn(|e|−1))·e (e > 0)."""
    eps, k, a, b, phi = (float(g[p]) for p in ("eps", "k", "a", "b", "phi"))

    def f(e: float) -> float:
        return eps * abs(e) ** a * sgn_phi(e, phi) + k * power_term(e, b)

    return f


def quad_time(
    f: Callable[[float], float], e_hi: float, e_lo: float, breaks: tuple[float, ...] = ()
) -> float | None:
    """∫ de/f(e) from e_lo to e_hi (> 0): the time [s] ė = −f(e) takes from e_hi to e_lo, by
    Gauss–Legendre in ln e on panels ≤ 0.25 wide, split at ``breaks`` (where f has a kink)."""
    if not 0.0 < e_lo < e_hi:
        return 0.0 if e_lo >= e_hi else None
    cuts = sorted({math.log(e_lo), math.log(e_hi), *(math.log(x) for x in breaks if e_lo < x < e_hi)})
    x, w = GL
    total = 0.0
    for lo, hi in itertools.pairwise(cuts):
        n = max(1, math.ceil((hi - lo) / 0.25))
        for j in range(n):
            a, b = lo + (hi - lo) * j / n, lo + (hi - lo) * (j + 1) / n
            for xi, wi in zip(x, w, strict=True):
                e = math.exp(0.5 * (b - a) * xi + 0.5 * (b + a))
                fe = f(e)
                if fe <= 0.0:
                    return None
                total += 0.5 * (b - a) * wi * e / fe
    return total


def conventional_manifold(g: dict[str, Any], e0: float, units: str) -> dict[str, float | None]:
    """CSMC on s = e: ė = −f(e) from e0 [rad/s] in ``units``: rise and 2 % settling by quadrature [s]."""
    U = RPM_PER_RAD_S if units == "rpm" else 1.0
    f = reaching_rate(g)
    x0 = abs(e0) * U
    breaks = (1.0, float(g["phi"])) if g["phi"] > 0 else (1.0,)
    return {"rise_s": quad_time(f, 0.9 * x0, 0.1 * x0, breaks),
            "settling_s": quad_time(f, x0, BAND * x0, breaks), "overshoot_pct": 0.0}  # fmt: skip


def integral_trajectory(
    g: dict[str, Any], e0: float, units: str, t_end: float, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """ISMC's closed loop on an ideal plant, in the law's units: x = ∫e (while |e| ≤ e_int when set),
    s = e + λx, ė = −λe − ε|e|^a sat_φ(s) − k|s|^(b·sgn(|s|−1))·s; RK4 with step h [s] from e = e0
    [rad/s], stopped at t_end, or once |e| is below 1 % of the 2 % band with |s| there too or for
    QUIET_S on end (a slow tail inside a boundary layer). Returns (t [s], e [rad/s])."""
    U = RPM_PER_RAD_S if units == "rpm" else 1.0
    lam, eps, k, a, b, phi, e_int = (float(g[p]) for p in ("lam", "eps", "k", "a", "b", "phi", "e_int"))
    e_int_u = e_int * U

    def rhs(e: float, x: float) -> tuple[float, float]:
        s = e + lam * x
        de = -lam * e - eps * abs(e) ** a * sgn_phi(s, phi) - k * power_term(s, b)
        dx = e if e_int_u <= 0.0 or abs(e) <= e_int_u else 0.0
        return de, dx

    e, x = abs(e0) * U, 0.0
    rest = 0.01 * BAND * abs(e0) * U
    quiet_steps = max(1, int(round(QUIET_S / h)))
    ts, es = [0.0], [e]
    n = int(round(t_end / h))
    quiet = 0
    for i in range(1, n + 1):
        k1 = rhs(e, x)
        k2 = rhs(e + 0.5 * h * k1[0], x + 0.5 * h * k1[1])
        k3 = rhs(e + 0.5 * h * k2[0], x + 0.5 * h * k2[1])
        k4 = rhs(e + h * k3[0], x + h * k3[1])
        e += h * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]) / 6.0
        x += h * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]) / 6.0
        ts.append(i * h)
        es.append(e)
        quiet = quiet + 1 if abs(e) < rest else 0
        if quiet and (abs(e + lam * x) < rest or quiet >= quiet_steps):
            break
    return np.asarray(ts), np.asarray(es) / U


def step_measures(
    t: np.ndarray, e: np.ndarray, w_target: float, motor: dict[str, float]
) -> dict[str, float | None]:
    """Rise, 2 % settling [s], overshoot [%] and whole-run ISE [(r/min)²·s] of an error trajectory
    e(t) [rad/s] after a step to w_target from rest, with the benchmark's own conventions."""
    if len(t) < 3 or not np.all(np.isfinite(e)):
        return {"rise_s": None, "settling_s": None, "overshoot_pct": None, "ISE_rpm": None}
    if t[-1] - t[-2] <= 0.0:
        t, e = t[:-1], e[:-1]
    m = compute_metrics(t, np.full_like(t, w_target), w_target - e, np.zeros_like(t), motor=motor, i_max=1.0)
    tr = m["tracking"]
    return {"rise_s": tr["rise_time"]["value"], "settling_s": tr["settling_time"]["value"],
            "overshoot_pct": tr["overshoot"]["value"], "ISE_rpm": m["full_run"]["ISE_rpm"]["value"]}  # fmt: skip


def integral_manifold(g: dict[str, Any], e0: float, units: str, t_end: float, motor: dict[str, float],
                      h: float = 1e-5) -> dict[str, float | None]:  # fmt: skip
    """ISMC's two-state closed loop (integral_trajectory) reduced to rise, settling, overshoot."""
    t, e = integral_trajectory(g, e0, units, t_end, h)
    out = step_measures(t, e, abs(e0), motor)
    out.pop("ISE_rpm")
    return out


def manifold(name: str, g: dict[str, Any], e0: float, units: str, t_end: float,
             motor: dict[str, float]) -> dict[str, float | None] | None:  # fmt: skip
    """(a) for law ``name``: its manifold's rise, settling, overshoot in ``units`` (None: no closed form)."""
    if name in LINEAR_SURFACE:
        return linear_manifold(float(g["c"]))
    if name == "terminal":
        return terminal_manifold(g, e0, units)
    if name == "conventional":
        return conventional_manifold(g, e0, units)
    if name == "integral":
        return integral_manifold(g, e0, units, t_end, motor)
    return None


MANIFOLD_FORM: dict[str, str] = {
    "adaptive": "s = ė + c·e = 0: e = e0·e^(−c·t), rise ln 9/c, settling ln 50/c",
    "super_twisting": "s = ė + c·e = 0: e = e0·e^(−c·t), rise ln 9/c, settling ln 50/c",
    "terminal": "ė = −c|e|^α sat(e): closed form between the levels",
    "conventional": "s = e: ė = −ε|e|^a sgn(e) − k|e|^(b·sgn(|e|−1))·e, dt = de/f(e) by quadrature",
    "integral": "s = e + λ∫e with the CSMC reaching law: two-state ODE, RK4",
    "fractional": "no closed form: the ideal loop (b) is its evidence",
}


# ----------------------------------------------------------------------------------------------
# (b) the ideal loop


def ideal_loop(name: str, gains: dict[str, Any], motor: dict[str, float], Ts: float, duration: float,
               w_target: float, current_bandwidth_rad_s: float | None = None) -> dict[str, Any]:  # fmt: skip
    """The float twin of law ``name`` with ``gains`` on ω̇ = χ·i_q from rest, the step to w_target
    [rad/s] at t = 0, for ``duration`` [s] at Ts [s]: no delay (the command of sample k acts over
    [t_k, t_(k+1))), the ESO off, i_q* clamped only at the firmware's largest ±IDEAL_I_MAX. With
    ``current_bandwidth_rad_s`` the current follows i_q* through the drive's first-order loop (pole
    exp(−ω_bw·Ts), integrated exactly), else i_q = i_q*. Returns rise, settling [s], overshoot
    [%], ISE [(r/min)²·s], peak |i_q*| [A], the share of samples at the clamp, the wall time [s]."""
    from firmware_model import make_controller

    cfg = {"name": name, "gains": dict(gains), "eso": {"enabled": False, "bandwidth": 1000.0}}
    ctrl = make_controller(name, cfg, motor, Ts, IDEAL_I_MAX, arithmetic="float")
    chi = ctrl.chi
    n = max(3, int(round(duration / Ts)))
    pole = math.exp(-current_bandwidth_rad_s * Ts) if current_bandwidth_rad_s else 0.0
    w = i = 0.0
    ws = np.empty(n)
    peak = 0.0
    for k in range(n):
        ws[k] = w
        u = ctrl.step(w_target, w, i)
        peak = max(peak, abs(u))
        if current_bandwidth_rad_s:
            w += chi * (u * Ts + (i - u) * (1.0 - pole) / current_bandwidth_rad_s)
            i = u + (i - u) * pole
        else:
            w += chi * u * Ts
            i = u
        if not math.isfinite(w):
            ws[k + 1 :] = np.nan
            break
    t = np.arange(n) * Ts
    out: dict[str, Any] = step_measures(t, w_target - ws, w_target, motor)
    out.update(peak_A=peak, ceiling_share=ctrl.clamp_count / n)
    return out


# ----------------------------------------------------------------------------------------------
# (c), (d): the bound and ours, from the bench's rows


def _row(rows: list[dict], scenario: str, gains: str, controller: str) -> dict[str, Any]:
    for r in rows:
        if r.get("scenario") == scenario and r.get("gains") == gains and r.get("controller") == controller:
            return r
    return {}


def bound_of(rows: list[dict], scenario: Any) -> dict[str, float | None]:
    """The time-optimal response's rise, settling [s] and ISE [(r/min)²·s]: from the rows of the
    scenario where they carry it, else computed (metrics.BoundTrajectory) for the first step."""
    for r in rows:
        if r.get("scenario") == scenario.name and r.get("rise_time_s.bound") is not None:
            return {"rise_s": r.get("rise_time_s.bound"), "settling_s": r.get("settling_time_s.bound"),
                    "ISE_rpm": r.get("full_run.ISE_rpm.bound")}  # fmt: skip
    m, d = scenario.motor, scenario.drive
    target = scenario.reference.steps[0].w
    bt = BoundTrajectory(0.0, target, kt=m.kt, i_max=d.i_max, J=m.J, B=m.B)
    t10, t90, t98 = (bt.time_to(f * target) for f in (0.1, 0.9, 1.0 - BAND))
    idx = bt.indices()
    return {"rise_s": None if t10 is None or t90 is None else t90 - t10, "settling_s": t98,
            "ISE_rpm": None if idx is None else idx["ISE"] * RPM_PER_RAD_S**2}  # fmt: skip


def ours_of(row: dict[str, Any]) -> dict[str, float | None]:
    return {"rise_s": row.get("rise_time_s"), "settling_s": row.get("settling_time_s"),
            "overshoot_pct": row.get("overshoot_pct"), "ISE_rpm": row.get("full_run.ISE_rpm")}  # fmt: skip


def printed_of(printed: dict, scenario: str, controller: str, printed_indices: dict | None) -> dict[str, Any]:
    """The paper's figures of one law: rise, settling, overshoot (its text), ISE (its tables)."""
    table = printed.get(scenario, printed) if isinstance(printed, dict) else {}
    spec = table.get(controller, {}) if isinstance(table, dict) else {}
    out = {"rise_s": spec.get("rise"), "settling_s": spec.get("settling"), "overshoot_pct": spec.get("overshoot"),
           "ISE_rpm": None}  # fmt: skip
    if printed_indices:
        row = printed_indices.get(scenario, {}).get(controller)
        if row:
            out["ISE_rpm"] = row[0]
    return out


# ----------------------------------------------------------------------------------------------
# the argument per law


def _readings(name: str, gains: dict[str, Any]) -> list[str]:
    """The law's ``units`` readings, the one in use first (["si"] for a law without one)."""
    spec = law_params(name)
    if "units" not in spec:
        return ["si"]
    return [gains["units"], *(c for c in spec["units"].choices if c != gains["units"])]


def _units_mark(name: str, kind: str) -> str:
    has_units = "units" in law_params(name)
    if kind == "manifold":
        if name in LINEAR_SURFACE:
            return "unit-free"
        if name == "fractional":
            return "–"
        return "unit-dependent" if has_units else "rad/s (no units reading)"
    if kind == "ideal":
        return "unit-dependent" if has_units else "rad/s (no units reading)"
    return "unit-free"


def _fmt_time(x: float | None) -> str:
    if x is None:
        return "–"
    return f"{x * 1e3:.3g} ms" if abs(x) < 1.0 else f"{x:.3g} s"


def _fmt(metric: str, x: Any) -> str:
    text = printed_text(x)
    if text is not None:
        return text
    v = printed_value(x)
    if v is None:
        return "–"
    if metric.endswith("_s"):
        return _fmt_time(v)
    if metric == "overshoot_pct":
        return f"{v:.3g} %"
    return f"{v:.4g}"


def _attribute(metric: str, label: str, p: Any, law: dict[str, float | None], in_use: str,
               lagged: float | None, bound: float | None, ours: float | None, imax: float,
               unit_dependent: bool, printed_gains: bool, comparable: bool) -> str:  # fmt: skip
    """One metric's line: printed vs law-implied (ideal loop, None where it does not settle) vs the
    ±Imax bound vs ours, then what follows from them. ``printed_gains``: these are the gains the
    printed figures belong to; ``comparable``: the metric means the same on the ideal loop (times
    always; the whole-run ISE only for a scenario without load)."""
    pv = printed_value(p)
    li = law.get(in_use)
    vals = [v for v in law.values() if v is not None]

    def show(v: float | None) -> str:
        return "does not settle" if v is None else _fmt(metric, v)

    head = [f"printed {_fmt(metric, p)}"]
    head.append("law-implied " + (", ".join(f"{show(v)} ({UNIT_NAMES[u]})" for u, v in law.items())
                                  if len(law) > 1 else show(li)))  # fmt: skip
    if lagged is not None:
        head.append(f"with the current loop {_fmt(metric, lagged)}")
    if bound is not None:
        head.append(f"±{imax:g} A bound {_fmt(metric, bound)}")
    head.append(f"ours {_fmt(metric, ours)}")
    why: list[str] = []
    lower_is_better = metric != "overshoot_pct"
    if printed_gains and pv is not None and bound is not None and 0.0 < pv < bound:
        why.append(
            f"the printed {label} is {bound / pv:.3g}× below the bound: no controller reaches it on this plant"
        )
    if printed_gains and lower_is_better and comparable and pv is not None and pv > 0.0:
        scope = ("in every units reading" if unit_dependent and len(law) > 1
                 else "(the law has no units reading)" if not unit_dependent else "")  # fmt: skip
        if not vals:
            why.append(f"the printed gains' own law does not settle on the ideal loop {scope}")
        elif pv < min(vals) * (1.0 - SAME):
            why.append(f"the printed gains' own law gives {min(vals) / pv:.3g}× the printed {label} {scope}, with no "
                       f"limit and no delay: no plant and no unit choice gives the printed {label}")  # fmt: skip
        elif pv <= max(vals) * (1.0 + SAME) and len(vals) > 1:
            why.append(
                f"the printed {label} lies within the span of the units readings: it depends on the unit"
            )
        else:
            why.append(f"the law alone gives {pv / max(vals):.3g}× less than printed: the printed value leaves "
                       "room for plant limits")  # fmt: skip
    if not printed_gains and pv is not None and pv > 0.0 and ours is not None and lower_is_better:
        why.append(f"ours/printed = {ours / pv:.3g} (the printed figure belongs to the paper's gains)")
    if lower_is_better and comparable and ours is not None and li is not None and li > 0.0:
        r = ours / li
        if abs(r - 1.0) <= SAME:
            why.append(f"ours follow the law (ours/law-implied = {r:.3g})")
        elif r > 1.0 and bound is not None and li < bound:
            why.append(f"the law asks for more than ±{imax:g} A gives (law-implied below the bound): ours are "
                       f"{ours / bound:.3g}× the bound")  # fmt: skip
        elif r > 1.0 and lagged is not None and abs(ours / lagged - 1.0) <= SAME:
            why.append(f"ours are {r:.3g}× the law-implied, as with the current loop alone")
        elif r > 1.0:
            why.append(
                f"ours are {r:.3g}× the law-implied: the current loop, the sample of delay and the limits"
            )
        else:
            why.append(f"ours are {r:.3g}× the ideal loop's")
    elif lower_is_better and comparable and ours is not None and li is None and lagged:
        why.append(f"ours/with-the-current-loop = {ours / lagged:.3g}")
    return f"{label}: " + ", ".join(head) + (" — " + "; ".join(why) if why else "")


def why_law(name: str, label: str, gains: dict[str, Any], scenario: Any, rows: list[dict], printed: dict,
            printed_indices: dict | None = None, printed_set: str = "paper") -> dict[str, Any]:  # fmt: skip
    """The four arguments and the attribution of law ``name`` with gain set ``label``."""
    motor = scenario.design_motor.model_dump()
    Ts, dur = scenario.control_period, scenario.duration
    target = scenario.reference.steps[0].w
    w_bw = 2.0 * math.pi * scenario.drive.current_bandwidth_hz
    readings = _readings(name, gains)
    man = {u: manifold(name, gains, target, u, dur, motor) for u in readings}
    if name in LINEAR_SURFACE:
        man = {readings[0]: man[readings[0]]}
    ideal = {u: ideal_loop(name, {**gains, **({"units": u} if "units" in gains else {})}, motor, Ts, dur, target)
             for u in readings}  # fmt: skip
    lagged = ideal_loop(name, gains, motor, Ts, dur, target, current_bandwidth_rad_s=w_bw)
    row = _row(rows, scenario.name, label, name)
    bound = bound_of(rows, scenario)
    ours = ours_of(row)
    pr = printed_of(printed, scenario.name, name, printed_indices)
    unit_dep = "units" in law_params(name)
    load_free = not any(st.torque for st in scenario.load.steps) and not scenario.load.ramps
    lines = []
    for metric, mlabel in METRICS:
        law = {u: (v.get(metric) if v.get("settling_s") is not None else None) for u, v in ideal.items()}
        lag = lagged.get(metric) if lagged.get("settling_s") is not None else None
        lines.append(_attribute(metric, mlabel, pr.get(metric), law, readings[0], lag, bound.get(metric),
                                ours.get(metric), scenario.drive.i_max, unit_dep, printed_gains=label == printed_set,
                                comparable=metric != "ISE_rpm" or load_free))  # fmt: skip
    return {
        "controller": name,
        "law": PAPER_NAMES[name],
        "gains": label,
        "in_use": readings[0],
        "manifold": {
            "form": MANIFOLD_FORM[name],
            "units": _units_mark(name, "manifold"),
            "readings": {u: v for u, v in man.items() if v is not None},
        },
        "ideal": {"units": _units_mark(name, "ideal"), "readings": ideal},
        "current_loop": lagged,
        "bound": {"units": "unit-free", **bound},
        "ours": ours,
        "printed": pr,
        "attribution": lines,
        "setup": {
            "scenario": scenario.name,
            "Ts": Ts,
            "duration_s": dur,
            "w_target": target,
            "current_bandwidth_hz": scenario.drive.current_bandwidth_hz,
        },
    }


def why(gain_sets: dict[str, dict[str, dict]], scenario: Any, rows: list[dict], printed: dict, *,
        printed_indices: dict | None = None, printed_set: str = "paper") -> list[dict]:  # fmt: skip
    """Per gain set and law of the paper's (PAPER_LAWS): (a) the manifold's own dynamics, (b) the ideal loop, (c) the ±Imax bound,
    (d) ours, and one attribution line per metric.

    gain_sets: label → controller → complete gains; scenario: the resolved Scenario the rows ran
    (its motor, drive, reference, control period and duration); rows: the bench's result rows
    (emulator/bench/matrix.py flatten keys with controller, gains, scenario); printed: the paper's
    time-domain figures, scenario → controller → {"rise", "settling", "overshoot"} (floats,
    strings or objects with a ``.value``; emulator/bench/paper.py PRINTED_SPECS); printed_indices:
    optionally the paper's index tables (PRINTED_INDICES) for the ISE line; printed_set: the label
    of the set whose gains the printed figures belong to (its laws are held to them).
    """
    return [why_law(name, label, g, scenario, rows, printed, printed_indices, printed_set)
            for label, s in gain_sets.items() for name, g in s.items() if name in PAPER_LAWS]  # fmt: skip


# ----------------------------------------------------------------------------------------------
# Markdown


def _cells(d: dict[str, Any]) -> str:
    return " | ".join(_fmt(m, d.get(m)) for m, _ in METRICS)


def why_markdown(items: list[dict]) -> str:
    """The section as Markdown: per gain set a table of the arguments per law, then the attribution."""
    lines = [
        "## Why our numbers differ from the printed ones",
        "",
        "Per law: (a) the law's own manifold dynamics (closed form where one exists), (b) the ideal loop — the "
        "law's float twin on ω̇ = χ·i_q with no current loop, no current limit, no delay and no observer, and "
        "the same behind the drive's current loop only —, (c) the time-optimal response at ±Imax, the "
        "physical lower bound, (d) ours. *unit-free*: holds in whichever unit the laws are evaluated; "
        "*unit-dependent*: shown for both readings of the law's `units`. A printed time below (b) cannot come "
        "from the printed gains on any plant; one below (c) from no controller on this plant.",
        "",
    ]
    if items:
        st = items[0]["setup"]
        lines += [f"The ideal loops run {st['scenario']}'s step from rest to {st['w_target'] * RPM_PER_RAD_S:.4g} "
                  f"r/min for {st['duration_s']:g} s at Ts = {st['Ts'] * 1e3:g} ms; the current loop is the "
                  f"drive's, first order at {st['current_bandwidth_hz']:g} Hz; their clamp is ±{IDEAL_I_MAX:g} A "
                  "(the firmware's largest), reached only where a law's line says so (peak |i_q*| in the "
                  "table).", ""]  # fmt: skip
    for label in dict.fromkeys(i["gains"] for i in items):
        lines += [f"### {label} gains", "",
                  "| law | argument | units | rise 10–90 % | settling 2 % | overshoot | ISE [(r/min)²·s] | peak \\|i_q*\\| |",
                  "|---|---|---|---:|---:|---:|---:|---:|"]  # fmt: skip
        mine = [i for i in items if i["gains"] == label]
        for it in mine:
            law = it["law"]
            lines.append(f"| {law} | printed (the paper) | – | {_cells(it['printed'])} | – |")
            for u, v in it["manifold"]["readings"].items():
                tag = "" if it["manifold"]["units"] == "unit-free" else f", {UNIT_NAMES[u]}"
                lines.append(f"| {law} | (a) manifold{tag} | {it['manifold']['units']} | {_cells(v)} | – |")
            if not it["manifold"]["readings"]:
                lines.append(f"| {law} | (a) manifold: {it['manifold']['form']} | – | – | – | – | – | – |")
            for u, v in it["ideal"]["readings"].items():
                use = " (in use)" if u == it["in_use"] and len(it["ideal"]["readings"]) > 1 else ""
                use += "" if v["settling_s"] is not None else ", does not settle"
                lines.append(f"| {law} | (b) ideal loop, {UNIT_NAMES[u]}{use} | {it['ideal']['units']} | {_cells(v)} | "
                             f"{v['peak_A']:.3g} A |")  # fmt: skip
            cl = it["current_loop"]
            tail = "" if cl["settling_s"] is not None else ", does not settle"
            lines.append(f"| {law} | (b) ideal loop + current loop{tail} | {it['ideal']['units']} | {_cells(cl)} | "
                         f"{cl['peak_A']:.3g} A |")  # fmt: skip
            lines.append(f"| {law} | (c) ±Imax bound | unit-free | {_cells(it['bound'])} | – |")
            lines.append(f"| {law} | (d) ours | – | {_cells(it['ours'])} | – |")
        lines += ["", "Attribution:", ""]
        for it in mine:
            notes = []
            for u, v in it["ideal"]["readings"].items():
                if v["ceiling_share"] > 0.0:
                    notes.append(f"the ideal loop ({UNIT_NAMES[u]}) sits at the ±{IDEAL_I_MAX:g} A clamp for "
                                 f"{100 * v['ceiling_share']:.3g} % of its samples")  # fmt: skip
            lines.append(f"- **{it['law']}** ({it['manifold']['form']}): " + "; ".join(it["attribution"])
                         + (f". Note: {'; '.join(notes)}." if notes else "."))  # fmt: skip
        lines.append("")
    return "\n".join(lines)
