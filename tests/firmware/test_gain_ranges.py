"""The Q formats hold every gain over its whole allowed range (laws.py), the paper's small gains
and this project's large ones alike: property tests with hypothesis.

For gains drawn over each parameter's range (log-uniform where it spans decades) and a drawn
input sequence of the benchmark's size (a 73 rad/s step, ω and i_q moving as a drive's would),
the fixed-point controller is stepped beside its float twin, the twin re-synchronised to the
fixed state before every sample (test_twins.sync). Then:

* no overflow: an arithmetic saturation is counted only on a sample where the twin's own value
  leaves its format (i_q* beyond the Q16 range, or the surface s beyond its Q16 rad/s or Q12
  rad/s² range), never silently and never spuriously;
* no loss of resolution: elsewhere |Δiq*| ≤ 8 LSB + 2^−13·|i_q*| (+ for super-twisting the
  Ts·k1·|s|^½ of s's own rounding, as in test_twins.stated_bound), and where the two disagree on
  the sign of a switching function within rounding of zero, plus the jump of that sign.
"""

from __future__ import annotations

import math
import os
import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_model import CONTROLLER_NAMES, LAWS, default_gains, make_controller
from tests.firmware.plant_sim import IMAX, LSB, MOTOR, TS
from tests.firmware.test_twins import stated_bound, switching_jump, sync

Q16_LIMIT = 32767.0  # [A], [rad/s]
Q12_LIMIT = 524287.0  # [rad/s²]


def outside_format(fl) -> bool:
    """The twin's i_q*, s or fractional S leaves the fixed-point format it is held in."""
    s_limit = Q12_LIMIT if fl.name in ("terminal", "adaptive", "super_twisting") else Q16_LIMIT
    values = (abs(fl.iq_unsat), abs(fl.s) * Q16_LIMIT / s_limit, abs(fl.integ) if fl.name == "fractional" else 0.0)
    return not all(math.isfinite(v) and v <= Q16_LIMIT for v in values)


def param_value(p, u: float, pick: int):
    """A value of parameter ``p`` from a uniform draw u ∈ [0, 1] (log-uniform over decades)."""
    if p.kind == "reading":
        return p.choices[pick % len(p.choices)]
    if p.kind == "switch":
        return bool(pick % 2)
    if p.log_scale:
        v = math.exp(math.log(p.lo) + u * (math.log(p.hi) - math.log(p.lo)))
    elif p.lo == 0.0 and p.hi >= 100.0:  # 0 or a log-uniform positive value
        v = 0.0 if u < 0.1 else math.exp(math.log(1e-3) + (u - 0.1) / 0.9 * (math.log(p.hi) - math.log(1e-3)))
    else:
        v = p.lo + u * (p.hi - p.lo)
    v = min(max(v, p.lo), p.hi)
    return int(round(v)) if p.integer else v


def draw_gains(name: str, us: list[float], picks: list[int]) -> dict:
    g = default_gains(name)
    for p, u, pick in zip(LAWS[name], us, picks, strict=False):
        g[p.name] = param_value(p, u, pick)
    if name == "fractional":
        g["memory"] = min(g["memory"], 2000)  # the cost per sample is N MACs; 2000 keeps the test short
    if name == "adaptive" and g["omega_r"] > g["H"]:
        g["omega_r"], g["H"] = g["H"], g["omega_r"]
    if g.get("edot") == "eso":
        g["edot"] = "difference" if picks[0] % 3 == 0 else "eso"
    return g


def inputs(seed: int, n: int) -> list[tuple[float, float, float]]:
    """ω_ref, ω, i_q [SI]: a 73.3 rad/s step that ω follows with a random rate, i_q within ±Imax."""
    rnd = random.Random(seed)
    w, iq, out = 0.0, 0.0, []
    wref = 73.3
    for k in range(n):
        if k == n // 2:
            wref = rnd.choice((0.0, -40.0, 150.0))
        w += (wref - w) * rnd.uniform(0.0, 0.05) + rnd.gauss(0.0, 0.05)
        iq = max(-IMAX, min(IMAX, iq + rnd.gauss(0.0, 0.3)))
        out.append((wref, w, iq))
    return out


DERANDOMIZE = os.environ.get("PMSM_HIL_RANDOM_DRAWS") != "1"  # set it to 1 to search new corners


def q16(x: float) -> int:
    return round(x * 65536.0)


# derandomize: the same 400 draws on every machine, so CI says the same thing twice; a corner a
# random draw found is kept below as its own case
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=DERANDOMIZE)
@given(
    name=st.sampled_from(CONTROLLER_NAMES),
    us=st.lists(st.floats(0.0, 1.0), min_size=12, max_size=12),
    picks=st.lists(st.integers(0, 5), min_size=12, max_size=12),
    seed=st.integers(0, 2**16),
    eso=st.booleans(),
)
def test_q_formats_hold_every_gain_in_range(name, us, picks, seed, eso):
    g = draw_gains(name, us, picks)
    if g.get("edot") == "eso" and not eso:
        g["edot"] = "difference"
    cfg = {"gains": g, "eso": {"enabled": eso}}
    fx = make_controller(name, cfg, MOTOR, TS, IMAX)
    fl = make_controller(name, cfg, MOTOR, TS, IMAX, arithmetic="float")
    for k, (wr, w, iq) in enumerate(inputs(seed, 300)):
        sync(fl, fx)
        prev_fx = fx.s_prev * 2.0**-12 if name == "adaptive" and fx.s_started else None
        prev_fl = getattr(fl, "s_prev", None)
        sat_before = fx.sat_count
        y = fx.step(q16(wr), q16(w), q16(iq)) * LSB
        yf = fl.step(q16(wr) * LSB, q16(w) * LSB, q16(iq) * LSB)
        if fx.sat_count > sat_before:
            assert outside_format(fl), (
                f"{name} {g}: saturation {fx.sat_counts} at sample {k} where the twin's i_q* "
                f"{fl.iq_unsat:.6g} A and s {fl.s:.6g} are inside their formats"
            )
            return  # beyond the format: the rest of the run is not a resolution question
        if abs(fl.iq_unsat) > Q16_LIMIT:
            raise AssertionError(f"{name} {g}: i_q* {fl.iq_unsat:.6g} A leaves Q16 but nothing was counted")
        tol = stated_bound(fl, yf) + 2 * LSB + 2.0**-13 * abs(fl.iq_unsat) + switching_jump(fl, fx, prev_fx, prev_fl)
        assert abs(y - yf) <= tol, f"{name} {g}: sample {k}: |Δiq*| = {abs(y - yf):.3e} A > {tol:.3e} A"


def test_adaptive_gain_law_cancellation_corner():
    """A case a random draw found: ASMC's static gain law η1|s| − η2|ṡ| with η1 ≈ 1.3e5 and η2 at
    its 1000 limit cancels two 1e9 terms to 5e6, so ė's rounding (edot: eso) reaches i_q*
    through η2/Ts: within the bound that states that path."""
    test_q_formats_hold_every_gain_in_range.hypothesis.inner_test(
        name="adaptive", us=[0.0, 0.9104720865186466, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        picks=[1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0], seed=556, eso=True)  # fmt: skip
