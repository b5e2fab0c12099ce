"""Chattering of the current command i_q* [A]: transient ringing as well as steady ripple.

Two measures per window of samples x (docs/design.md §7):

* **Excess total variation** ``tv_excess = Σ|Δx| − |ΣΔx|`` [A]: the total variation less the net
  change, i.e. the back-and-forth travel. A monotone signal (a clean step, an exponential
  approach) gives exactly 0: its differences share one sign, so both sums add the same numbers.
  Also per second of the window (``tv_excess_rate`` [A/s]). A sine of amplitude A and frequency f
  over T seconds gives ≈ 4·A·f·T.
* **High-frequency residual** ``r = x − running_median(x, W)`` with the odd window
  W = round(2 ms / Ts) | 1 (at least 3) samples. A running median leaves monotone runs and steps
  unchanged exactly (the middle of W ordered values is the centre sample), so r holds only the
  wiggles shorter than W; the ends are padded by repeating the end values (a constant extension
  keeps a monotone signal monotone). ``hf_rms = sqrt(mean r²)`` [A] and
  ``hf_energy = Σ r²·Ts`` [A²·s]. A ripple A·sin(2πft) with f > 1/(2 ms) gives hf_rms ≈ A/√2; a
  ring A·e^(−t/τ)·sin(2πft) gives hf_energy ≈ A²·τ/4 (f·τ ≫ 1).

Windows of a run (:func:`chatter_windows`): for each event (the reference step, then each load
step) a transient window [t_e, t_e + 20 ms) and a steady window, the last 50 ms before the next
event or the end (starting no earlier than the transient window's end; none when nothing is
left), named ``step``/``steady_step``, ``load_step1``/``steady_load_step1``, …; and ``run``, the
whole record. Each window's measures are computed on its own samples (its own median padding).

A ring that starts at a step inside a window is weighted up for the W/2 samples after the step:
there the median is a low order statistic of the ringing samples, not their level (e.g. +32 % of
the ring's energy for a 2.5 kHz, τ = 5 ms ring two ticks after the window starts, at 100 µs).
The event windows start at the event, so this happens only with the step a few ticks in.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

MEDIAN_SPAN_S = 0.002  # running-median window [s]: wiggles shorter than this are the residual
TRANSIENT_S = 0.02  # transient window after each event [s]
STEADY_S = 0.05  # steady window before the next event [s]
_CHUNK_ELEMENTS = 1 << 20  # median rows × window handled at once (bounded memory)
_QUANTITIES = ("tv_excess_A", "tv_excess_rate_A_per_s", "hf_rms_A", "hf_energy_A2s")


def median_window(Ts: float, span_s: float = MEDIAN_SPAN_S) -> int:
    """Odd running-median window [samples] spanning ``span_s`` at the period ``Ts`` [s], at least 3."""
    if not Ts > 0:
        raise ValueError(f"median_window: Ts must be > 0, got {Ts}")
    return max(3, int(round(span_s / Ts)) | 1)


def running_median(x: np.ndarray, W: int) -> np.ndarray:
    """Centred running median of x over an odd window of W samples, the ends padded with the end values."""
    x = np.asarray(x, dtype=np.float64)
    if W < 1 or W % 2 == 0:
        raise ValueError(f"running_median: W must be odd and >= 1, got {W}")
    if x.size == 0 or W == 1:
        return x.copy()
    h = W // 2
    view = sliding_window_view(np.pad(x, h, mode="edge"), W)
    out = np.empty_like(x)
    rows = max(1, _CHUNK_ELEMENTS // W)
    for i in range(0, x.size, rows):
        out[i : i + rows] = np.median(view[i : i + rows], axis=-1)
    return out


def hf_residual(x: np.ndarray, Ts: float, span_s: float = MEDIAN_SPAN_S) -> np.ndarray:
    """x less its running median over ``span_s`` [A]: the wiggles shorter than the window."""
    x = np.asarray(x, dtype=np.float64)
    return x - running_median(x, median_window(Ts, span_s))


def tv_excess(x: np.ndarray) -> float:
    """Total variation less the net change [A]: Σ|Δx| − |ΣΔx| (0 exactly for a monotone x)."""
    dx = np.diff(np.asarray(x, dtype=np.float64))
    if dx.size == 0:
        return 0.0
    return max(0.0, float(np.sum(np.abs(dx))) - abs(float(np.sum(dx))))


def window_chatter(x: np.ndarray, Ts: float) -> dict[str, float]:
    """The four measures of one window of samples x [A] at the period Ts [s] (the window lasts len(x)·Ts)."""
    x = np.asarray(x, dtype=np.float64)
    r = hf_residual(x, Ts)
    tv = tv_excess(x)
    duration = x.size * Ts
    return {
        "tv_excess_A": tv,
        "tv_excess_rate_A_per_s": tv / duration if duration > 0 else 0.0,
        "hf_rms_A": float(np.sqrt(np.mean(r * r))) if x.size else 0.0,
        "hf_energy_A2s": float(np.sum(r * r)) * Ts,
    }


def chatter_windows(
    t: np.ndarray | Sequence[float],
    events: Sequence[float],
    t_end: float,
    transient_s: float = TRANSIENT_S,
    steady_s: float = STEADY_S,
) -> dict[str, tuple[float, float]]:
    """The windows [start, end) [s] of a run, by name (module docstring), in time order, ``run`` last.

    Args:
        t: sample times [s]; the record starts at t[0].
        events: the reference step's time, then each load step's, non-decreasing [s]. An event
            at or after ``t_end`` has no windows (the names of the others keep their index).
        t_end: end of the record [s] (exclusive: the last sample's time plus Ts).
        transient_s, steady_s: the windows' lengths [s].
    """
    t = np.asarray(t, dtype=np.float64)
    ev = [float(e) for e in events]
    if any(b < a for a, b in pairwise(ev)):
        raise ValueError(f"chatter_windows: events must be in time order, got {ev}")
    out: dict[str, tuple[float, float]] = {}
    for i, te in enumerate(ev):
        if te >= t_end:
            continue
        name = "step" if i == 0 else f"load_step{i}"
        t_next = min([t_end, *(e for e in ev[i + 1 :] if e > te)])
        trans_end = min(te + transient_s, t_next)
        out[name] = (te, trans_end)
        start = max(t_next - steady_s, trans_end)
        if start < t_next:
            out[f"steady_{name}"] = (start, t_next)
    out["run"] = (float(t[0]) if t.size else 0.0, float(t_end))
    return out


def chatter_metrics(
    t: np.ndarray | Sequence[float], iq: np.ndarray | Sequence[float], events: Sequence[float], Ts: float
) -> dict[str, float]:
    """Chattering of i_q* [A] per window of :func:`chatter_windows`, as flat keys.

    ``chatter.<window>.<quantity>`` for every window with at least 2 samples, and
    ``chatter.steady.<quantity>`` / ``chatter.transient.<quantity>`` = the largest over the
    steady / transient windows; quantities ``tv_excess_A``, ``tv_excess_rate_A_per_s``,
    ``hf_rms_A``, ``hf_energy_A2s``. The record ends at t[-1] + Ts; a sample belongs to a window
    [a, b) when a ≤ t_k < b (to 1e-6·Ts).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(iq, dtype=np.float64)
    if t.shape != x.shape or t.ndim != 1:
        raise ValueError(f"chatter_metrics: t and iq must be 1-D of one length, got {t.shape} and {x.shape}")
    out: dict[str, float] = {}
    if t.size < 2:
        return out
    tol = 1e-6 * Ts
    worst: dict[str, dict[str, float]] = {"steady": {}, "transient": {}}
    for name, (a, b) in chatter_windows(t, events, float(t[-1]) + Ts).items():
        sel = (t >= a - tol) & (t < b - tol)
        if np.count_nonzero(sel) < 2:
            continue
        q = window_chatter(x[sel], Ts)
        for k, v in q.items():
            out[f"chatter.{name}.{k}"] = v
        kind = None if name == "run" else "steady" if name.startswith("steady_") else "transient"
        if kind is not None:
            for k, v in q.items():
                worst[kind][k] = max(worst[kind].get(k, 0.0), v)
    for kind, q in worst.items():
        for k in _QUANTITIES:
            if k in q:
                out[f"chatter.{kind}.{k}"] = q[k]
    return out
