"""Controller design in SI units: validated configuration of one controller (configure time).

This module runs once, when a controller is configured; it may use floats. The per-sample code
(``fixedpoint``, ``eso``, ``smc_fixed``, ``reference``) never imports it on its hot path. The laws'
parameters (names, units, ranges, readings) are in ``laws.py``; the gain sets in ``gain_sets.py``.

Notation (all SI): e = ω_ref − ω [rad/s]; χ = 3·p·ψf/(2·J) [rad/s² per A] so that the mechanical
model is ω̇ = χ·i_q + d with the lumped disturbance d = −(B·ω + T_L)/J [rad/s²].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from firmware_model.gain_sets import resolve_gains
from firmware_model.laws import CONTROLLER_NAMES, LAWS, finite_number, law_params, shown

__all__ = ["CONTROLLER_NAMES", "LAWS", "Design", "default_gains", "reference_segments", "resolve", "validate_gains"]

ESO_DEFAULTS: dict[str, object] = {"enabled": True, "bandwidth": 1000.0, "input": "measured"}
ESO_BANDWIDTH_RANGE: tuple[float, float] = (1.0, 20000.0)  # observer bandwidth [rad/s]
I_MAX_RANGE_A: tuple[float, float] = (0.01, 100.0)  # iq* clamp [A]: iq* is Q16 (±32768 A); 100 A keeps every term far from it
CHI_RANGE: tuple[float, float] = (1.0, 1.0e6)  # χ = 3pψf/(2J) [rad/s² per A]: the Q formats of the laws hold this span
ESO_INPUTS: tuple[str, ...] = ("measured", "command")
MOTOR_KEYS: tuple[str, ...] = ("R", "L", "psi_f", "p", "J", "B")


def default_gains(name: str) -> dict[str, Any]:
    """A fresh copy of the default (``tuned``) gains of controller ``name`` (SI units)."""
    return dict(resolve_gains(name)[0])


def validate_gains(name: str, gains: Any = None) -> dict[str, Any]:
    """The complete, validated gains of ``name`` for ``gains`` (None, a set name, a gains file or a
    mapping with an optional ``base``; missing parameters come from the base, default ``tuned``).

    Raises ValueError naming the offending gain and what is allowed.
    """
    return resolve_gains(name, gains)[0]


@dataclass(frozen=True)
class Design:
    """A validated controller design in SI units (input of both the fixed and the float build)."""

    name: str
    Ts: float  # sample period [s]
    i_max: float  # iq* clamp [A]
    chi: float  # 3pψf/(2J) [rad/s² per A]
    gains: dict[str, Any]  # every parameter of the law (laws.py), validated
    eso_enabled: bool
    eso_bandwidth: float  # [rad/s]
    eso_input: str  # "measured" | "command"
    motor: dict[str, float] = field(default_factory=dict)
    gain_source: str = "tuned"  # the set, file or override the gains were resolved from

    @property
    def eso_gains(self) -> tuple[float, float]:
        """Discrete ESO gains (L1 [1], L2 [1/s]) placing both error poles at z = exp(−ω_o·Ts).

        Error dynamics of the Euler-form observer used here are
        [ε1, ε2]_(k+1) = [[1−L1, Ts], [−L2, 1]]·[ε1, ε2]_k; char. poly z² − (2−L1)z + 1 − L1 + L2·Ts.
        A double root at p gives L1 = 2(1−p), L2 = (1−p)²/Ts → 2ω_o and ω_o² as Ts → 0 (Gao's
        bandwidth parameterisation), and stays stable for any ω_o (unlike plain forward Euler).
        """
        p = math.exp(-self.eso_bandwidth * self.Ts)
        return 2.0 * (1.0 - p), (1.0 - p) ** 2 / self.Ts


def chi_of(p: float, psi_f: float, J: float) -> float:
    """χ = 3·p·ψf/(2·J) [rad/s² per A]: the speed loop's gain from i_q to dω/dt."""
    return 3.0 * p * psi_f / (2.0 * J)


def _num(v: object, what: str) -> float:
    if not finite_number(v):
        raise ValueError(f"{what} must be a finite number, got {shown(v)}")
    return float(v)


def resolve(name: str, controller_cfg: dict | None, motor_cfg: dict, Ts: float, i_max: float) -> Design:
    """Validate the configuration and return a :class:`Design` (raises ValueError, one line)."""
    law_params(name)  # unknown controller → ValueError naming the allowed ones
    cfg = dict(controller_cfg or {})
    extra = set(cfg) - {"name", "gains", "eso"}
    if extra:
        raise ValueError(f"unknown controller_cfg key(s) {sorted(extra)}; allowed: name, gains, eso")
    if cfg.get("name") not in (None, name):
        raise ValueError(f"controller_cfg name {cfg['name']!r} does not match controller {name!r}")
    Ts = _num(Ts, "Ts")
    if not 1e-6 <= Ts <= 1e-2:
        raise ValueError(f"Ts must be in [1e-6, 1e-2] s, got {Ts}")
    i_max = _num(i_max, "i_max")
    if not I_MAX_RANGE_A[0] <= i_max <= I_MAX_RANGE_A[1]:
        raise ValueError(f"i_max must be in [{I_MAX_RANGE_A[0]:g}, {I_MAX_RANGE_A[1]:g}] A, got {i_max}")
    if not isinstance(motor_cfg, dict):
        raise ValueError("motor_cfg must be a dict with keys " + ", ".join(MOTOR_KEYS))
    missing = [k for k in MOTOR_KEYS if k not in motor_cfg]
    if missing:
        raise ValueError(f"motor_cfg lacks {missing}; needs {', '.join(MOTOR_KEYS)} (SI)")
    motor = {k: _num(motor_cfg[k], f"motor_cfg[{k!r}]") for k in MOTOR_KEYS}
    for k in ("psi_f", "p", "J"):
        if motor[k] <= 0.0:
            raise ValueError(f"motor_cfg[{k!r}] must be > 0, got {motor[k]}")
    chi = chi_of(motor["p"], motor["psi_f"], motor["J"])
    if not CHI_RANGE[0] <= chi <= CHI_RANGE[1]:
        raise ValueError(f"χ = 3pψf/(2J) = {chi:.4g} rad/s²/A is outside the supported [{CHI_RANGE[0]:g}, {CHI_RANGE[1]:g}]")

    gains, source = resolve_gains(name, cfg.get("gains"))

    eso = dict(ESO_DEFAULTS)
    user_eso = cfg.get("eso") or {}
    if not isinstance(user_eso, dict):
        raise ValueError("controller_cfg['eso'] must be a mapping")
    for k, v in user_eso.items():
        if k not in ESO_DEFAULTS:
            raise ValueError(f"unknown eso key {k!r}; allowed: {', '.join(ESO_DEFAULTS)}")
        eso[k] = v
    if not isinstance(eso["enabled"], bool):
        raise ValueError(f"eso.enabled must be true or false, got {eso['enabled']!r}")
    bw = _num(eso["bandwidth"], "eso.bandwidth")
    lo, hi = ESO_BANDWIDTH_RANGE
    if not lo <= bw <= hi:
        raise ValueError(f"eso.bandwidth = {bw} rad/s is outside [{lo}, {hi}]")
    if eso["input"] not in ESO_INPUTS:
        raise ValueError(f"eso.input must be one of {', '.join(ESO_INPUTS)}, got {eso['input']!r}")
    if gains.get("edot") == "eso" and not eso["enabled"]:
        raise ValueError(f"gain 'edot' = eso of controller {name!r} needs the ESO (eso.enabled: true)")
    return Design(
        name=name,
        Ts=Ts,
        i_max=i_max,
        chi=chi,
        gains=gains,
        gain_source=source,
        eso_enabled=eso["enabled"],
        eso_bandwidth=bw,
        eso_input=str(eso["input"]),
        motor=motor,
    )


def reference_segments(
    steps: list[tuple[float, float]], Ts: float, rate: float | None = None
) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...], int, int]:
    """Configure-time conversion of a step reference to integer ticks and Q16 values.

    steps: [(t_s, w_rad_s), ...] with non-decreasing t ≥ 0; tick k_i = round(t_i/Ts). Returns
    (ticks, start values Q16, target values Q16, rate Q16 per tick (0 = pure steps), the ramp's
    slope ω̇* in Q12 rad/s² (0 = pure steps)). With a rate
    limit [rad/s²] each segment ramps from the value reached when it starts (so a ramp cut short
    by the next step is handled exactly) — computed here once with integers.
    """
    Ts = _num(Ts, "Ts")
    if Ts <= 0.0:
        raise ValueError(f"Ts must be > 0, got {Ts}")
    if not isinstance(steps, (list, tuple)) or not steps:
        raise ValueError("reference steps must be a non-empty list of (t_s, w_rad_s)")
    ticks: list[int] = []
    targets: list[int] = []
    for i, item in enumerate(steps):
        try:
            t, wv = item
        except (TypeError, ValueError):
            raise ValueError(f"reference step {i} must be a (t_s, w_rad_s) pair, got {item!r}") from None
        t = _num(t, f"reference step {i} time")
        wv = _num(wv, f"reference step {i} speed")
        if t < 0.0:
            raise ValueError(f"reference step {i} time must be >= 0, got {t}")
        if abs(wv) >= 32768.0:
            raise ValueError(f"reference step {i} speed {wv} rad/s is outside the Q16 range ±32768")
        k = round(t / Ts)
        if ticks and k < ticks[-1]:
            raise ValueError(f"reference step times must be non-decreasing (step {i} at {t} s)")
        ticks.append(k)
        targets.append(round(wv * 65536.0))
    r = 0
    slope = 0
    if rate is not None:
        rate = _num(rate, "reference rate")
        if rate <= 0.0:
            raise ValueError(f"reference rate must be > 0 rad/s², got {rate}")
        r = max(1, round(rate * Ts * 65536.0))
        slope = round(r / 65536.0 / Ts * 4096.0)  # the slope the integer ramp actually has
    starts: list[int] = []
    v = 0
    for i, (k, tgt) in enumerate(zip(ticks, targets, strict=True)):
        starts.append(v)
        if r == 0:
            v = tgt
        else:
            k_next = ticks[i + 1] if i + 1 < len(ticks) else k
            span = abs(tgt - v)
            moved = min((k_next - k) * r, span)
            v = v + moved if tgt >= v else v - moved
    return tuple(ticks), tuple(starts), tuple(targets), r, slope
