"""A lower bound on the speed excursion after a load step that no causal controller can beat.

The model (docs/design.md §2 for the tick contract, §7 for the metric). s = sign(ΔT) is the way
i_q must move (ΔT > 0, a braking load: the speed falls and e = ω* − ω grows positive); the
excursion is X = max of s·(w0 − ω) [rad/s]; A = |ΔT|/J.

* **Delay.** The plant publishes y_k = S(x_k) at t_k, the state before it integrates
  [t_k, t_(k+1)); the controller answers y_k with u_k, which the plant applies over
  [t_(k+1), t_(k+2)). The speed is continuous, so a load step at t_j is first visible in the
  first sample strictly after t_j, and the earliest command reacting to it acts from
  ``t_act = (first tick > t_j) + Ts``: t_j + 2·Ts for a step on a tick, between t_j + Ts and
  t_j + 2·Ts otherwise. (This project's plant holds T_L(t_k) over each tick, so a step between
  ticks acts there from the next tick and is seen one tick later: its excursion is larger than
  this continuous-time rule assumes, and the bound still holds.)
* **The current during the delay.** Until t_act the drive regulates i_q to the command that
  holds the previous load, i_q0. Its voltage does not rise above the steady u_q0 = R·i_q0 +
  p·ψf·w0 (its PI and its back-EMF feed-forward only oppose the deviation), but the speed moving
  away from w0 changes the back-EMF (a falling speed loses some, a rising one gains some), and
  the current moves the needed way on its own: ``L·s·di_q/dt ≤ p·ψf·s·(w0 − ω) − R·s·Δi_q``
  with s·(w0 − ω) ≤ A·(t − t_j), i.e. ``s·Δi_q ≤ δ(t) = (p·ψf/L)·A·∫ e^(−(R/L)(t−τ))·(τ − t_j) dτ``
  (≈ (p·ψf/L)·A·(t − t_j)²/2 while t − t_j ≪ L/R). For the paper's motor δ(t_act) = 7 mA against
  the 1.14 A the load needs; the plant's drive lets 2.7 mA through (its PI opposes the rise).
  ``current_held_until_act=True`` drops this (an ideal current source holds i_q0 exactly: the
  deficit is the full ΔT until t_act).
* **Slew.** From t_act the best command is ±Imax. The q axis obeys
  ``L di_q/dt = u_q − R·i_q − p·ω·(L·i_d + ψf)`` with ``|u_q| ≤ V_lim = Vdc/√3``
  (``emulator.physics.drive.voltage_limit``) and i_d = 0 (the drive holds i_d* = 0 and
  decouples the axes), so ``s·di_q/dt ≤ σ = (V_lim − s·R·i_q0 − s·p·ψf·ω)/L``. This is the
  voltage slew: the drive's PI reaches it only when it saturates, i.e. when Kp·ΔI plus the
  back-EMF feed-forward exceeds V_lim. For the paper's motor at 10 kHz (pole-matched Kp =
  39.9 V/A for 1 kHz, emulator/physics/drive.py) the ±Imax command asks Kp·(Imax − i_q0) ≈ 398 V
  ≫ V_lim = 173 V, so the PI saturates and the slew is reached; a command of only the new
  steady current (ΔI = ΔT/kt = 1.14 A, Kp·ΔI ≈ 46 V) stays linear and follows the loop's
  first-order 1 kHz response, whose 159 µs time constant is twice the slew's τ_r ≈ 80 µs. No
  PI, saturated or not, is faster than σ.
* **The speed in σ.** σ grows as the speed moves the way the load pushes it, in both
  directions: a braking load (s = +1) slows the motor and lowers the back-EMF that opposes the
  rising current; a load removal (s = −1) speeds it up and raises the back-EMF that helps the
  current fall. σ is therefore largest at the excursion's peak X, and the bound uses
  ``σ(X) = σ(w0) + p·ψf·X/L``, solved self-consistently with X (below). i_q0 in the R·i_q term
  is the conservative end as well: s·i_q only grows after t_act.
* **Friction.** The viscous term relieves the deficit by B·|ω − w0| ≤ B·X in either direction
  (a falling speed loses friction torque, a rising one gains it); the bound subtracts B·X from
  |ΔT| (1e-4 of it for the paper's motor: B·X ≈ 1.5e-4 N·m against 1.2 N·m). A Coulomb term is
  constant while ω keeps its sign and drops out of the deficit.

With D = |ΔT| − B·X and the current bound ι(t) = δ(t) until t_act, δ(t_act) + σ·(t − t_act)
after it (both capped at the headroom Imax − s·i_q0), the deficit D − kt·ι closes no earlier
than t_c, where kt·ι(t_c) = D, and::

    X ≥ g(X) = (1/J)·∫_(t_j)^(t_c) (D − kt·ι(t)) dt                       [rad/s]
             = (D/J)·(t_act − t_j) − (kt/J)·∫δ   +   ((D − kt·δ_act)/J)·τ_r/2
               delay part                            slew part, τ_r = t_c − t_act

(with ``current_held_until_act``: δ = 0 and g = (D/J)·(t_act − t_j) + (D/J)·τ_r/2,
τ_r = (D/kt)/σ). g decreases with X (σ grows, D shrinks), so the true excursion is at least the
fixed point X* = inf{X : g(X) ≤ X}, found by bisection: any X below it would have X < g(X).

**More load than the current can cancel.** When D/kt exceeds the headroom the deficit never
closes: the speed keeps moving until friction balances it (at X = (|ΔT| − kt·headroom)/B; inf
when B = 0) or the window ends. With ``t_window_end`` the bound is the excursion the same model
reaches by then (the same rule applies when the deficit closes only after the window's end);
without it, the friction balance. The motor current is taken to stay within ±Imax (the drive
clamps its command there).

**Sampling.** X* bounds the continuous excursion. Near the peak the deficit changes at most at
kt·σ, so a sample within Ts/2 of the peak lies at most kt·σ·Ts²/(8·J) below it: that margin is
reported, and the sampled maximum of e is at least X* minus it.

Assumptions: the run is at rest at w0 before the step (e = 0, i_q = i_q0), the controller does
not know the load profile ahead (it is causal in the samples), and during the delay the current
stays between i_q0 and i_q0 + s·δ (the drive's loop opposes a deviation without overshooting it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from firmware_model.laws import RPM_PER_RAD_S

_BISECT_STEPS = 200  # halvings of a bracket: far below float resolution
_SERIES = 1e-2  # below this R·t/L the back-EMF current uses its Taylor series (no cancellation)


def first_tick_after(t_step: float, Ts: float, t0: float = 0.0) -> float:
    """The first tick t0 + k·Ts strictly after ``t_step`` [s] (a step within 1e-9·Ts of a tick is on it)."""
    k = math.floor((t_step - t0) / Ts + 1e-9) + 1
    return t0 + k * Ts


class _DelayCurrent:
    """δ(τ) [A], the most the current can rise by τ [s] after the step with the drive's voltage
    held at its steady value, and its integral [A·s]: (p·ψf/L)·A·∫_0^τ e^(−ρ(τ−u))·u du, ρ = R/L."""

    def __init__(self, c: float, A: float, rho: float, off: bool) -> None:
        self.k = 0.0 if off else c * A  # [A/s²]
        self.rho = rho  # [1/s]

    def __call__(self, tau: float) -> float:
        x = self.rho * tau
        if x < _SERIES:
            return self.k * tau * tau * (0.5 - x / 6.0 + x * x / 24.0)
        return self.k * (x + math.expm1(-x)) / (self.rho * self.rho)

    def area(self, tau: float) -> float:
        x = self.rho * tau
        if x < _SERIES:
            return self.k * tau**3 * (1.0 / 6.0 - x / 24.0 + x * x / 120.0)
        r = self.rho
        return self.k * (r * tau * tau / 2.0 - tau - math.expm1(-x) / r) / (r * r)

    def reach(self, level: float, horizon: float) -> float | None:
        """Smallest τ ≤ horizon with δ(τ) ≥ level; None if δ stays below it (δ is non-decreasing)."""
        if self(horizon) < level:
            return None
        lo, hi = 0.0, horizon
        for _ in range(_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            if self(mid) >= level:
                hi = mid
            else:
                lo = mid
        return hi


def _current_area(tau: float, d: float, delta: _DelayCurrent, sigma: float, cap: float) -> float:
    """∫_0^τ ι [A·s]: ι = min(cap, δ) for τ < d (the delay), min(cap, δ(d) + σ·(τ − d)) after."""
    t_cap = delta.reach(cap, d)
    if tau <= d:
        if t_cap is None or tau <= t_cap:
            return delta.area(tau)
        return delta.area(t_cap) + cap * (tau - t_cap)
    a1 = _current_area(d, d, delta, sigma, cap)
    i_act = min(cap, delta(d))
    rest = tau - d
    if i_act >= cap or sigma <= 0.0:
        return a1 + i_act * rest
    t_top = (cap - i_act) / sigma
    if rest <= t_top:
        return a1 + i_act * rest + sigma * rest * rest / 2.0
    return a1 + i_act * t_top + sigma * t_top * t_top / 2.0 + cap * (rest - t_top)


def excursion_bound(
    delta_torque: float,
    *,
    J: float,
    B: float,
    R: float,
    L: float,
    p: float,
    psi_f: float,
    Vdc: float,
    i_max: float,
    i_q0: float,
    w0: float,
    Ts: float,
    t_step: float,
    t_first_sample_after: float,
    t_window_end: float | None = None,
    kt: float | None = None,
    current_held_until_act: bool = False,
) -> dict[str, Any]:
    """The lower bound on the speed excursion after a load step of ``delta_torque`` (module docstring).

    Args:
        delta_torque: ΔT = new − previous load torque [N·m] (> 0: a braking load, the speed falls).
        J [kg·m²], B [N·m·s], R [Ω], L [H], p (pole pairs), psi_f [Wb]: the motor.
        Vdc: DC-link voltage [V]; the voltage limit is Vdc/√3.
        i_max: current limit [A].
        i_q0: q current before the step [A], the one holding the previous load.
        w0: mechanical speed before the step [rad/s].
        Ts: control period [s].
        t_step: time of the load step [s].
        t_first_sample_after: the first sample time strictly after ``t_step`` [s]
            (:func:`first_tick_after` on a uniform grid).
        t_window_end: end of the window the excursion is measured in [s]; None: unbounded.
        kt: torque constant [N·m/A]; default 1.5·p·ψf.
        current_held_until_act: True: i_q stays exactly i_q0 until t_act (no back-EMF current
            during the delay).

    Returns:
        ``bound_rad_s``/``bound_rpm`` (inf when nothing limits the excursion), its
        ``delay_part_*`` and ``slew_part_*`` [rad/s, r/min], ``t_act`` [s], ``delay_s`` =
        t_act − t_step, ``tau_r`` [s] (slew time after t_act until the deficit closes; inf: it
        does not), ``slew_A_per_s`` (σ at the peak) and ``slew_pre_step_A_per_s`` (σ at w0),
        ``delay_current_A`` (δ at t_act), ``v_lim_V``, ``headroom_A``, ``current_needed_A``,
        ``friction_relief_Nm``, ``sampling_margin_rad_s``, and the flags ``reachable`` (the
        current can cancel the load) and ``window_limited`` (the window ends before the deficit
        closes).
    """
    if not (
        J > 0 and B >= 0 and R >= 0 and L > 0 and p > 0 and psi_f > 0 and Vdc > 0 and i_max > 0 and Ts > 0
    ):
        raise ValueError("excursion_bound: need J, L, p, psi_f, Vdc, i_max, Ts > 0 and B, R >= 0")
    if not t_first_sample_after > t_step:
        raise ValueError(
            f"excursion_bound: first sample {t_first_sample_after} s is not after the step {t_step} s"
        )
    kt = 1.5 * p * psi_f if kt is None else float(kt)
    s = 1.0 if delta_torque >= 0 else -1.0
    dT = abs(float(delta_torque))
    v_lim = Vdc / math.sqrt(3.0)
    t_act = t_first_sample_after + Ts
    d = t_act - t_step
    headroom = max(0.0, i_max - s * i_q0)
    sigma0 = (v_lim - s * R * i_q0 - s * p * psi_f * w0) / L
    c = p * psi_f / L  # back-EMF current slope per rad/s of excursion [A/s per rad/s]
    delta = _DelayCurrent(c, dT / J, R / L, current_held_until_act)
    tw = math.inf if t_window_end is None else float(t_window_end) - t_step

    def model(X: float) -> tuple[float, float, float, bool]:
        """(excursion, its delay part, τ_c after the step, reachable) of the model at excursion X."""
        D = max(0.0, dT - B * X)
        need = D / kt
        sigma = max(0.0, sigma0 + c * X)
        tau_c = math.inf
        if need <= headroom:
            t1 = delta.reach(need, d)
            if t1 is not None:
                tau_c = t1
            elif sigma > 0.0:
                tau_c = d + (need - delta(d)) / sigma
        end = min(tau_c, tw)
        if math.isinf(end):
            return math.inf, math.inf, tau_c, False

        def exc(tau: float) -> float:
            return (D * tau - kt * _current_area(tau, d, delta, sigma, headroom)) / J

        return exc(end), exc(min(end, d)), tau_c, math.isfinite(tau_c)

    X = 0.0 if dT == 0.0 else _fixed_point(lambda x: model(x)[0], dT, B, kt, headroom)
    if math.isfinite(X):
        _, a, tau_c, reachable = model(X)
        b = X - a  # the slew part: g(X*) − delay part, to the bisection's resolution
        tau_r = max(0.0, tau_c - d)
    else:
        a = b = tau_r = tau_c = math.inf
        reachable = False
    sigma = max(0.0, sigma0 + c * X)
    return {
        "bound_rad_s": X,
        "bound_rpm": X * RPM_PER_RAD_S,
        "delay_part_rad_s": a,
        "delay_part_rpm": a * RPM_PER_RAD_S,
        "slew_part_rad_s": b,
        "slew_part_rpm": b * RPM_PER_RAD_S,
        "t_act": t_act,
        "delay_s": d,
        "tau_r": tau_r,
        "slew_A_per_s": sigma,
        "slew_pre_step_A_per_s": sigma0,
        "delay_current_A": min(headroom, delta(d)),
        "v_lim_V": v_lim,
        "headroom_A": headroom,
        "current_needed_A": max(0.0, dT - B * X) / kt if math.isfinite(X) else dT / kt,
        "friction_relief_Nm": B * X,
        "sampling_margin_rad_s": kt * sigma * Ts * Ts / (8.0 * J),
        "reachable": reachable,
        "window_limited": math.isfinite(X) and tw < tau_c,
    }


def _fixed_point(g: Callable[[float], float], dT: float, B: float, kt: float, headroom: float) -> float:
    """inf{X ≥ 0 : g(X) ≤ X} for a non-increasing g ≥ 0 (inf when g stays above X)."""
    lo, hi = 0.0, g(0.0)
    if math.isinf(hi):
        # nothing finite at X = 0: friction (or a larger σ) may still stop the excursion further out
        hi = max(1.0, (dT - kt * headroom) / B if B > 0.0 else 0.0)
        for _ in range(200):
            if g(hi) <= hi:
                break
            hi *= 2.0
        else:
            return math.inf
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if g(mid) > mid:
            lo = mid
        else:
            hi = mid
    return hi
