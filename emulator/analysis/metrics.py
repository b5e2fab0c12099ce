"""Benchmark indices of a speed-step run and their physical lower bounds (docs/design.md, "Metrics").

Units: every number in the returned dict sits in a ``{"value": v, "unit": "..."}`` object
(``v`` is a float, or ``None`` when it does not exist, e.g. never settled). Indices that have a
physical lower bound also carry ``"bound"`` (same unit) and ``"ratio"`` (value / bound).

Conventions (also written into the dict under ``"conventions"``):

* error ``e(t) = w_ref(t) - w(t)`` [rad/s]; r/min values use ``e·60/(2π)``;
* the step: ``step_time`` (default: ``t[0]`` when ``w_ref[0]`` already differs from ``w[0]``,
  i.e. the reference stepped at or before the first sample, else the first sample where ``w_ref``
  changes). ``w_start`` = reference before the step (``w[0]`` when the step is at ``t[0]``),
  ``w_target`` = reference at the end of the step window, step size ``Δ = w_target - w_start``;
* step window: ``[step_time, t_w)``, ``t_w`` = first load step or next reference change after the
  step, else the end of the record;
* ISE = ∫e² dt, IAE = ∫|e| dt, ITSE = ∫τ·e² dt, ITAE = ∫τ·|e| dt with τ = t - step_time, by the
  trapezoid rule over the samples; reported over the step window (``"tracking"``, with bounds)
  and over [step_time, end] (``"full_run"``);
* rise: time between the first crossings of ``w_start + 0.1Δ`` and ``w_start + 0.9Δ``
  (linear interpolation between samples);
* 2 % settling: band ±0.02·|Δ| around ``w_ref``; settling time = (time at which |e| last leaves
  the band inside the step window, interpolated) - step_time; ``None`` if |e| is still outside the
  band at the last sample of the window;
* overshoot: max over the step window of (w - w_target)·sign(Δ) / |Δ| · 100 %, floored at 0;
* steady-state error: mean of e over the last 50 ms of the record (and of the step window);
* |iq*|: peak, RMS (sqrt of the trapezoid time average of iq*²), total variation Σ|Δiq*| [A]
  (chattering), also divided by the record length [A/s] and over the last 50 ms only;
* load step j at t_j (torque = new load torque from t_j on, ΔT_j = T_j - T_(j-1), T_(-1) = 0),
  window [t_j, t_(j+1) or end): dip = max of e·sign(ΔT_j) (a braking load makes w fall), its
  time after t_j, and recovery time = (last time |e| is outside the same ±2 % band inside the
  window) - t_j; 0 if it never left, ``None`` if it is still outside at the window's end;
* the signed excursions of load step j in the same window: ``exc_pos`` = max(e) and ``exc_neg``
  = min(e) [rad/s, r/min], each with its time after t_j [s], not floored (exc_pos < 0 when e
  never goes positive). A braking load (ΔT_j > 0) makes e positive: the paper's "+4.70 near
  0.219 s and -5.19 near 0.650 s" are exc_pos of its first load step and exc_neg of its second;
* the excursion bound of load step j (when ``drive`` gives Vdc and ``motor`` R and L): the
  lower bound of :func:`emulator.analysis.excursion_bound.excursion_bound` on the excursion
  e·sign(ΔT_j) that no causal controller under the tick contract can go below (the sample delay,
  then the inverter's voltage slew at ±Imax), with Ts = t[1] - t[0], the first sample strictly
  after t_j, w0 = w_ref at the step, i_q0 = (T_(j-1) + B·w0)/kt and the window's end. It bounds
  the continuous excursion: the sampled dip can sit below it by at most its
  ``sampling_margin`` (kt·σ·Ts²/(8J));
* lower bound: the time-optimal response to the step. With iq = sign(Δ)·Imax from the step on,
  ``J dω/dt = sign(Δ)·1.5·p·ψf·Imax - B·ω - T_L0`` (T_L0 = load torque at the step), solved
  analytically (exponential, or a ramp when B = 0) from ω(step_time) = w(step_time) until ω
  reaches w_target, then held there (e = 0). It ignores the current loop, voltage limit, and the
  sample and bus delays, so no controller can have a smaller ISE/IAE/ITSE/ITAE, rise or settling
  time. Its indices are integrated with 64-point Gauss–Legendre on the analytic trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from emulator.analysis.excursion_bound import excursion_bound
from firmware_model.laws import RPM_PER_RAD_S

BAND = 0.02  # settling / recovery band, fraction of |step size|
STEADY_WINDOW_S = 0.05  # steady-state window [s]


class MetricsError(ValueError):
    """Bad input to :func:`compute_metrics` (one line saying what is wrong)."""


# ---------------------------------------------------------------------------------------------
# small helpers


def _q(value: float | None, unit: str, **more: Any) -> dict[str, Any]:
    """One JSON-safe quantity {"value", "unit", ...}; NaN/inf become None."""
    out: dict[str, Any] = {"value": _num(value), "unit": unit}
    for k, v in more.items():
        out[k] = _num(v) if isinstance(v, (int, float, np.floating, np.integer)) or v is None else v
    return out


def _num(v: Any) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _with_bound(value: float | None, unit: str, bound: float | None) -> dict[str, Any]:
    ratio = None
    if value is not None and bound is not None and math.isfinite(bound) and bound > 0:
        ratio = value / bound
    return _q(value, unit, bound=bound, ratio=ratio)


def _trapz(y: np.ndarray, x: np.ndarray) -> float:
    if len(x) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def _first_crossing(t: np.ndarray, r: np.ndarray, level: float) -> float | None:
    """First time r(t) >= level, linearly interpolated between samples; None if never."""
    idx = np.flatnonzero(r >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    r0, r1 = r[i - 1], r[i]
    return float(t[i - 1] + (t[i] - t[i - 1]) * (level - r0) / (r1 - r0))


def _last_exit(t: np.ndarray, ae: np.ndarray, band: float) -> tuple[bool, float | None]:
    """(settled, time) where time is when |e| last leaves the band (interpolated).

    ``settled`` is False when the last sample is still outside; time is None when it never was
    outside (then the caller uses the window start).
    """
    out = np.flatnonzero(ae > band)
    if out.size == 0:
        return True, None
    j = int(out[-1])
    if j == len(t) - 1:
        return False, None
    a0, a1 = ae[j], ae[j + 1]
    return True, float(t[j] + (t[j + 1] - t[j]) * (a0 - band) / (a0 - a1))


def _integrals(t: np.ndarray, e: np.ndarray, t0: float) -> dict[str, float]:
    """ISE, IAE, ITSE, ITAE of e over the samples t (trapezoid), time weight t - t0."""
    tau = t - t0
    ae = np.abs(e)
    return {
        "ISE": _trapz(e * e, t),
        "IAE": _trapz(ae, t),
        "ITSE": _trapz(tau * e * e, t),
        "ITAE": _trapz(tau * ae, t),
    }


_INDEX_UNITS = {
    "ISE": ("(rad/s)^2·s", "(r/min)^2·s", RPM_PER_RAD_S**2),
    "IAE": ("rad/s·s", "r/min·s", RPM_PER_RAD_S),
    "ITSE": ("(rad/s)^2·s^2", "(r/min)^2·s^2", RPM_PER_RAD_S**2),
    "ITAE": ("rad/s·s^2", "r/min·s^2", RPM_PER_RAD_S),
}


def _index_block(vals: dict[str, float], bounds: dict[str, float] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, (u_rad, u_rpm, f) in _INDEX_UNITS.items():
        b = None if bounds is None else bounds.get(name)
        out[f"{name}_rad_s"] = _with_bound(vals[name], u_rad, b)
        out[f"{name}_rpm"] = _with_bound(vals[name] * f, u_rpm, None if b is None else b * f)
    return out


# ---------------------------------------------------------------------------------------------
# the time-optimal (bound) trajectory


class BoundTrajectory:
    """ω(τ) under iq = sign(Δ)·Imax from ω0 at τ = 0 (τ = time after the step) [rad/s, s].

    ``J dω/dt = u - B·ω`` with ``u = sign(Δ)·1.5·p·ψf·Imax - T_L0`` [N·m]:
    ω(τ) = ω∞ + (ω0 - ω∞)·e^(-τ/τm), ω∞ = u/B, τm = J/B; or ω0 + (u/J)·τ when B = 0.
    """

    def __init__(
        self, w0: float, w_target: float, *, kt: float, i_max: float, J: float, B: float, T_L0: float = 0.0
    ) -> None:
        self.w0, self.w_target, self.J, self.B = float(w0), float(w_target), float(J), float(B)
        sgn = 1.0 if w_target >= w0 else -1.0
        self.u = sgn * kt * i_max - T_L0  # net driving torque at ω = 0 [N·m]
        self.accel0 = (self.u - self.B * self.w0) / self.J  # initial acceleration [rad/s²]

    def w(self, tau: np.ndarray | float) -> np.ndarray:
        tau = np.asarray(tau, dtype=float)
        if self.B == 0.0:
            return self.w0 + (self.u / self.J) * tau
        w_inf = self.u / self.B
        return w_inf + (self.w0 - w_inf) * np.exp(-tau * self.B / self.J)

    def time_to(self, level: float) -> float | None:
        """τ at which ω first reaches ``level`` (0 if already there); None if never."""
        dw = level - self.w0
        if dw == 0.0:
            return 0.0
        if dw * self.accel0 <= 0.0:
            return 0.0 if dw * (self.w_target - self.w0) < 0 else None
        if self.B == 0.0:
            return dw * self.J / self.u
        w_inf = self.u / self.B
        frac = dw / (w_inf - self.w0)  # fraction of the way to the asymptote
        if frac >= 1.0:
            return None
        return -(self.J / self.B) * math.log1p(-frac)

    def indices(self) -> dict[str, float] | None:
        """ISE, IAE, ITSE, ITAE of e = w_target - ω(τ) on [0, reach], 0 after; None if unreachable."""
        tr = self.time_to(self.w_target)
        if tr is None:
            return None
        if tr == 0.0:
            return {"ISE": 0.0, "IAE": 0.0, "ITSE": 0.0, "ITAE": 0.0}
        x, wts = np.polynomial.legendre.leggauss(64)
        tau = 0.5 * tr * (x + 1.0)
        wts = 0.5 * tr * wts
        e = self.w_target - self.w(tau)
        ae = np.abs(e)
        return {
            "ISE": float(np.sum(wts * e * e)),
            "IAE": float(np.sum(wts * ae)),
            "ITSE": float(np.sum(wts * tau * e * e)),
            "ITAE": float(np.sum(wts * tau * ae)),
        }


# ---------------------------------------------------------------------------------------------
# input checking


def _as_1d(name: str, a: Any, n: int | None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 1:
        raise MetricsError(f"compute_metrics: {name} must be 1-D, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise MetricsError(f"compute_metrics: {name} has {arr.size} samples, t has {n}")
    if not np.all(np.isfinite(arr)):
        raise MetricsError(f"compute_metrics: {name} contains NaN or inf")
    return arr


def _motor_params(motor: dict) -> tuple[float, float, float]:
    try:
        kt = 1.5 * float(motor["p"]) * float(motor["psi_f"])
        J = float(motor["J"])
    except KeyError as exc:
        raise MetricsError(
            f"compute_metrics: motor dict lacks {exc.args[0]!r} (needs p, psi_f, J, B)"
        ) from None
    B = float(motor.get("B", 0.0))
    if not (kt > 0 and J > 0 and B >= 0):
        raise MetricsError(f"compute_metrics: need p·psi_f > 0, J > 0, B >= 0 (got kt={kt}, J={J}, B={B})")
    return kt, J, B


# ---------------------------------------------------------------------------------------------
# main entry


CONVENTIONS = {
    "error": "e = w_ref - w [rad/s]; r/min = rad/s * 60/(2*pi)",
    "integration": "trapezoid rule over the samples; ITSE/ITAE weight = t - step_time",
    "windows": "tracking = [step_time, first load step or next reference change); "
    "full_run = [step_time, end of record]",
    "rise": "time between first crossings of w_start + 10 % and + 90 % of the step (interpolated)",
    "settling": "2 % band = +-0.02*|step| around w_ref; settling = last time |e| leaves the band "
    "in the tracking window - step_time; null if outside at the window's end",
    "overshoot": "max (w - w_target)*sign(step)/|step|*100 in the tracking window, >= 0",
    "steady_state": "mean of e over the last 50 ms of the window",
    "chattering": "total variation sum |iq*[k+1] - iq*[k]|",
    "recovery": "after load step j: last time |e| is outside the 2 % band before the next load "
    "step (or end) - t_j; 0 = never left, null = not back by then",
    "excursions": "after load step j, over [t_j, next load step or end): exc_pos = max(e), exc_neg = "
    "min(e) (signed, not floored), each with its time after t_j; a braking load makes e positive",
    "excursion_bound": "after load step j: the smallest excursion e*sign(dT_j) any causal controller "
    "can have: full deficit until the first command that saw the step acts (first sample after t_j "
    "+ Ts), the current rising meanwhile only by the lost back-EMF, then at the voltage slew "
    "(Vdc/sqrt(3) - R iq0 - p w psi_f)/L towards +-Imax; continuous-time (a sample may sit below it "
    "by sampling_margin)",
    "bound": "time-optimal step response: iq = sign(step)*Imax until w reaches w_target "
    "(J dw/dt = 1.5 p psi_f Imax - B w - T_L0, analytic), then held; ignores current "
    "loop, voltage limit and delays, so no controller beats it",
}


@dataclass(frozen=True)
class StepWindow:
    """The reference step of a record and its tracking window (see the module docstring)."""

    step_time: float  # [s]
    i_step: int  # its sample
    w_start: float  # reference before the step [rad/s]
    w_target: float  # reference at the end of the window [rad/s]
    t_end: float  # end of the window [s] (inf: the end of the record)
    i_last: int  # last sample of the window
    mask: np.ndarray  # samples of the window

    @property
    def delta(self) -> float:
        """Step size [rad/s]."""
        return self.w_target - self.w_start

    @property
    def band(self) -> float:
        """Settling band [rad/s]."""
        return BAND * abs(self.delta)


def find_step(t: np.ndarray, w_ref: np.ndarray, w: np.ndarray, loads: list[tuple[float, float]],
              step_time: float | None) -> StepWindow:  # fmt: skip
    """The step (given, or found from w_ref) and its window up to the first load step or the next
    reference change."""
    scale = 1.0 + float(np.max(np.abs(w_ref)))
    if step_time is None:
        if abs(w_ref[0] - w[0]) > 1e-9 * scale:
            i_step = 0
        else:
            ch = np.flatnonzero(np.abs(w_ref - w_ref[0]) > 1e-12 * scale)
            i_step = int(ch[0]) if ch.size else 0
        step_time = float(t[i_step])
    else:
        step_time = float(step_time)
        if not (t[0] <= step_time <= t[-1]):
            raise MetricsError(
                f"compute_metrics: step_time {step_time} s outside the record [{t[0]}, {t[-1]}] s"
            )
        i_step = int(np.searchsorted(t, step_time - 1e-12 * max(1.0, abs(step_time))))
    w_start = float(w[0]) if i_step == 0 else float(w_ref[i_step - 1])
    t_end = next((tl for tl, _ in loads if tl > step_time), float("inf"))
    after = np.flatnonzero(np.abs(w_ref[i_step:] - w_ref[i_step]) > 1e-12 * scale)
    if after.size:
        t_end = min(t_end, float(t[i_step + int(after[0])]))
    mask = (t >= t[i_step]) & (t < t_end)
    i_last = int(np.flatnonzero(mask)[-1])
    return StepWindow(step_time, i_step, w_start, float(w_ref[i_last]), t_end, i_last, mask)


def held(x: Sequence[float] | np.ndarray, first: float = 0.0) -> np.ndarray:
    """``x`` with each NaN replaced by the value before it (``first`` before any): a record's
    reference and command over the ticks the controller did not answer, as the plant held its
    last command. The one NaN policy of every index computed from a record."""
    x = np.asarray(x, dtype=float).copy()
    if not len(x):
        return x
    if np.isnan(x[0]):
        x[0] = first
    bad = np.isnan(x)
    if bad.any():
        idx = np.where(~bad, np.arange(len(x)), 0)
        np.maximum.accumulate(idx, out=idx)
        x = x[idx]
    return x


def record_metrics(sig: dict[str, np.ndarray], *, load_steps: Sequence[tuple[float, float]], motor: dict,
                   i_max: float, drive: dict) -> dict[str, Any]:  # fmt: skip
    """:func:`compute_metrics` of a run's record (``t``, ``w``, ``w_ref`` [rad/s], ``iq_ref``
    [A]), its reference and command :func:`held` over unanswered ticks: what `pmsm-hil run`
    writes to metrics.json and the benchmark's rows are made of, so the two always agree."""
    return compute_metrics(sig["t"], held(sig["w_ref"]), sig["w"], held(sig["iq_ref"]), load_steps=load_steps,
                           motor=motor, i_max=i_max, drive=drive)  # fmt: skip


def compute_metrics(
    t: Sequence[float] | np.ndarray,
    w_ref: Sequence[float] | np.ndarray,
    w: Sequence[float] | np.ndarray,
    iq_ref: Sequence[float] | np.ndarray,
    *,
    load_steps: Sequence[tuple[float, float]] = (),
    motor: dict,
    i_max: float,
    step_time: float | None = None,
    drive: dict | None = None,
) -> dict[str, Any]:
    """Benchmark indices of one run (see the module docstring for every definition).

    Args:
        t: sample times [s], strictly increasing.
        w_ref, w: reference and actual mechanical speed [rad/s].
        iq_ref: current command iq* [A].
        load_steps: (t [s], new load torque [N·m]) of each step, in time order.
        motor: dict with p, psi_f [Wb], J [kg·m²], B [N·m·s]; R [Ω] and L [H] for the
            excursion bound.
        i_max: current command limit [A].
        step_time: time of the reference step [s] (default: see module docstring).
        drive: dict with Vdc [V] (other keys ignored); with motor R and L it adds each load
            step's excursion bound. The control period is t[1] - t[0].

    Returns:
        JSON-serialisable dict: "conventions", "step", "tracking", "full_run", "current",
        "load_steps", "bound".
    """
    t = _as_1d("t", t, None)
    n = t.size
    if n < 3:
        raise MetricsError(f"compute_metrics: need at least 3 samples, got {n}")
    if np.any(np.diff(t) <= 0):
        raise MetricsError("compute_metrics: t must be strictly increasing")
    w_ref = _as_1d("w_ref", w_ref, n)
    w = _as_1d("w", w, n)
    iq = _as_1d("iq_ref", iq_ref, n)
    kt, J, B = _motor_params(motor)
    if not (i_max > 0):
        raise MetricsError(f"compute_metrics: i_max must be > 0, got {i_max}")
    loads = sorted((float(a), float(b)) for a, b in load_steps)
    plant = _plant(motor, drive, kt, J, B, i_max)
    e = w_ref - w
    sw = find_step(t, w_ref, w, loads, step_time)
    step = {
        "t_step": _q(sw.step_time, "s"),
        "w_start": _q(sw.w_start, "rad/s"),
        "w_target": _q(sw.w_target, "rad/s"),
        "step_size_rad_s": _q(sw.delta, "rad/s"),
        "step_size_rpm": _q(sw.delta * RPM_PER_RAD_S, "r/min"),
        "window_end": _q(float(t[sw.i_last]) if not math.isfinite(sw.t_end) else sw.t_end, "s"),
        "band_rad_s": _q(sw.band, "rad/s"),
    }
    bound, b_idx, b_times = _bound(sw, float(w[sw.i_step]), loads, kt=kt, i_max=i_max, J=J, B=B)
    last = t >= t[-1] - STEADY_WINDOW_S
    full_run = _index_block(_integrals(t[t >= t[sw.i_step]], e[t >= t[sw.i_step]], sw.step_time), b_idx)
    full_run["steady_state_error_rad_s"] = _q(float(np.mean(e[last])), "rad/s")
    full_run["steady_state_error_rpm"] = _q(float(np.mean(e[last])) * RPM_PER_RAD_S, "r/min")
    full_run["steady_window"] = _q(float(t[-1] - t[last][0]), "s")
    return {
        "schema": "pmsm-hil/metrics/1",
        "conventions": CONVENTIONS,
        "step": step,
        "tracking": _tracking(sw, t, e, w, b_idx, b_times),
        "full_run": full_run,
        "current": _current(t, iq, last, i_max),
        "load_steps": [_load_step(j, loads, t, e, w_ref, sw.band, plant) for j in range(len(loads))],
        "bound": bound,
    }


def _bound(sw: StepWindow, w0: float, loads: list[tuple[float, float]], *, kt: float, i_max: float,
           J: float, B: float) -> tuple[dict[str, Any], dict[str, float] | None, tuple]:  # fmt: skip
    """The time-optimal response's block, its indices, and its (rise, 2 % settling) times."""
    T_L0 = 0.0
    for tl, tq in loads:
        if tl <= sw.step_time:
            T_L0 = tq
    bt = BoundTrajectory(w0, sw.w_target, kt=kt, i_max=i_max, J=J, B=B, T_L0=T_L0)
    moves = sw.delta != 0
    b_idx = bt.indices() if moves else None
    times = [bt.time_to(sw.w_start + f * sw.delta) if moves else None for f in (0.1, 0.9, 1.0 - BAND)]
    b_rise = None if (times[0] is None or times[1] is None) else times[1] - times[0]
    block = {
        "torque_constant": _q(kt, "N·m/A"),
        "i_max": _q(i_max, "A"),
        "load_torque_at_step": _q(T_L0, "N·m"),
        "w0": _q(w0, "rad/s"),
        "initial_acceleration": _q(abs(bt.accel0), "rad/s^2"),
        "mechanical_time_constant": _q(J / B if B > 0 else None, "s"),
        "reach_time": _q(bt.time_to(sw.w_target) if moves else None, "s"),
        "rise_time": _q(b_rise, "s"),
        "settling_time": _q(times[2], "s"),
    }
    return block, b_idx, (b_rise, times[2])


def _tracking(sw: StepWindow, t: np.ndarray, e: np.ndarray, w: np.ndarray, b_idx: dict[str, float] | None,
              b_times: tuple) -> dict[str, Any]:  # fmt: skip
    """Indices over the step window: integrals, rise, settling, overshoot, steady-state error."""
    ts_, es_, ws_ = t[sw.mask], e[sw.mask], w[sw.mask]
    tracking = _index_block(_integrals(ts_, es_, sw.step_time), b_idx)
    delta = sw.delta
    if delta != 0:
        r = (ws_ - sw.w_start) / delta
        t10, t90 = _first_crossing(ts_, r, 0.1), _first_crossing(ts_, r, 0.9)
        rise = None if (t10 is None or t90 is None) else t90 - t10
        settled, t_exit = _last_exit(ts_, np.abs(es_), sw.band)
        settling = (0.0 if t_exit is None else t_exit - sw.step_time) if settled else None
        overshoot = max(0.0, float(np.max((ws_ - sw.w_target) * np.sign(delta))) / abs(delta) * 100.0)
    else:
        rise = settling = overshoot = None
    tracking["rise_time"] = _with_bound(rise, "s", b_times[0])
    tracking["settling_time"] = _with_bound(settling, "s", b_times[1])
    tracking["overshoot"] = _q(overshoot, "%", bound=0.0)
    sse_w = ts_ >= ts_[-1] - STEADY_WINDOW_S
    tracking["steady_state_error_rad_s"] = _q(float(np.mean(es_[sse_w])), "rad/s")
    tracking["steady_state_error_rpm"] = _q(float(np.mean(es_[sse_w])) * RPM_PER_RAD_S, "r/min")
    return tracking


def _current(t: np.ndarray, iq: np.ndarray, last: np.ndarray, i_max: float) -> dict[str, Any]:
    """The current command: peak, RMS, total variation (chattering), time at the limit."""
    duration = float(t[-1] - t[0])
    aiq = np.abs(iq)
    tv = float(np.sum(np.abs(np.diff(iq))))
    iq_last = iq[last]
    dur_last = float(t[last][-1] - t[last][0])
    tv_last = float(np.sum(np.abs(np.diff(iq_last))))
    at_limit = aiq >= i_max * (1.0 - 1e-6)
    return {
        "iq_peak": _q(float(np.max(aiq)), "A"),
        "iq_rms": _q(math.sqrt(_trapz(iq * iq, t) / duration), "A"),
        "iq_total_variation": _q(tv, "A"),
        "iq_total_variation_rate": _q(tv / duration, "A/s"),
        "iq_total_variation_rate_steady": _q(tv_last / dur_last if dur_last > 0 else None, "A/s"),
        "iq_time_at_limit": _q(_trapz(at_limit.astype(float), t), "s"),
    }


def _plant(
    motor: dict, drive: dict | None, kt: float, J: float, B: float, i_max: float
) -> dict[str, float] | None:
    """The motor and drive numbers the excursion bound needs, or None when ``drive`` or R, L are missing."""
    if drive is None or "Vdc" not in drive or "R" not in motor or "L" not in motor:
        return None
    plant = {"kt": kt, "J": J, "B": B, "i_max": i_max, "R": float(motor["R"]), "L": float(motor["L"]),
             "p": float(motor["p"]), "psi_f": float(motor["psi_f"]), "Vdc": float(drive["Vdc"])}  # fmt: skip
    if not (plant["R"] >= 0 and plant["L"] > 0 and plant["Vdc"] > 0):
        raise MetricsError(f"compute_metrics: need R >= 0, L > 0, Vdc > 0 (got R={plant['R']}, "
                           f"L={plant['L']}, Vdc={plant['Vdc']})")  # fmt: skip
    return plant


def _load_step(j: int, loads: list[tuple[float, float]], t: np.ndarray, e: np.ndarray, w_ref: np.ndarray,
               band: float, plant: dict[str, float] | None = None) -> dict[str, Any]:  # fmt: skip
    """Load step j: its dip, when, the recovery into the band, its signed excursions and (with
    ``plant``) the excursion's lower bound."""
    tl, tq = loads[j]
    d_tq = tq - (loads[j - 1][1] if j else 0.0)
    t_next = loads[j + 1][0] if j + 1 < len(loads) else float("inf")
    entry: dict[str, Any] = {"t": _q(tl, "s"), "torque": _q(tq, "N·m"), "delta_torque": _q(d_tq, "N·m")}
    m = (t >= tl) & (t < t_next)
    if tl <= t[0] or not np.any(m) or np.count_nonzero(m) < 2:
        entry["note"] = "not inside the record (or at its first sample): no dip measured"
        return entry
    tj, ej = t[m], e[m]
    dev = ej * (1.0 if d_tq >= 0 else -1.0)
    k = int(np.argmax(dev))
    dip = max(0.0, float(dev[k]))
    ref_here = float(w_ref[m][0])
    b = band if band > 0 else BAND * abs(ref_here)
    settled, t_exit = _last_exit(tj, np.abs(ej), b)
    kp, kn = int(np.argmax(ej)), int(np.argmin(ej))
    entry.update({
        "dip_rad_s": _q(dip, "rad/s"),
        "dip_rpm": _q(dip * RPM_PER_RAD_S, "r/min"),
        "dip_pct_of_ref": _q(dip / abs(ref_here) * 100.0 if ref_here != 0 else None, "%"),
        "time_of_dip": _q(float(tj[k] - tl), "s"),
        "recovery_time": _q((0.0 if t_exit is None else t_exit - tl) if settled else None, "s"),
        "band_rad_s": _q(b, "rad/s"),
        "exc_pos_rad_s": _q(float(ej[kp]), "rad/s"),
        "exc_pos_rpm": _q(float(ej[kp]) * RPM_PER_RAD_S, "r/min"),
        "exc_pos_time": _q(float(tj[kp] - tl), "s"),
        "exc_neg_rad_s": _q(float(ej[kn]), "rad/s"),
        "exc_neg_rpm": _q(float(ej[kn]) * RPM_PER_RAD_S, "r/min"),
        "exc_neg_time": _q(float(tj[kn] - tl), "s"),
    })  # fmt: skip
    if plant is not None:
        entry.update(_excursion_bound(d_tq, tq - d_tq, tl, t_next, t, ref_here, dip, plant))
    return entry


def _excursion_bound(d_tq: float, t_prev: float, tl: float, t_next: float, t: np.ndarray, w0: float, dip: float,
                     plant: dict[str, float]) -> dict[str, Any]:  # fmt: skip
    """The excursion bound's entries of one load step: rad/s and r/min, each with its delay and slew
    parts, the dip's ratio to it, its sampling margin, t_act [s] and tau_r [s] (null: the current
    cannot cancel the load), and whether the window ended before the deficit closed."""
    Ts = float(t[1] - t[0])
    after = np.flatnonzero(t > tl + 1e-9 * Ts)  # the first sample strictly after t_j (on a sample: the next)
    if after.size == 0:
        return {}
    pl = plant
    r = excursion_bound(
        d_tq,
        J=pl["J"],
        B=pl["B"],
        kt=pl["kt"],
        R=pl["R"],
        L=pl["L"],
        p=pl["p"],
        psi_f=pl["psi_f"],
        Vdc=pl["Vdc"],
        i_max=pl["i_max"],
        i_q0=(t_prev + pl["B"] * w0) / pl["kt"],
        w0=w0,
        Ts=Ts,
        t_step=tl,
        t_first_sample_after=float(t[after[0]]),
        t_window_end=min(t_next, float(t[-1])),
    )
    X = r["bound_rad_s"]
    ratio = dip / X if math.isfinite(X) and X > 0 else None
    more = {"t_act": r["t_act"], "tau_r": r["tau_r"]}
    return {
        "excursion_bound_window_limited": bool(r["window_limited"]),
        "excursion_bound_rad_s": _q(X, "rad/s", ratio=ratio, delay_part=r["delay_part_rad_s"],
                                    slew_part=r["slew_part_rad_s"],
                                    sampling_margin=r["sampling_margin_rad_s"], **more),
        "excursion_bound_rpm": _q(r["bound_rpm"], "r/min", ratio=ratio, delay_part=r["delay_part_rpm"],
                                  slew_part=r["slew_part_rpm"],
                                  sampling_margin=r["sampling_margin_rad_s"] * RPM_PER_RAD_S, **more),
    }  # fmt: skip
