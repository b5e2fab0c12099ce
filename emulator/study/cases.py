"""One case = one run reduced to its metrics row: the unit of work of the benchmark, the tunes
and the sweeps (each a lockstep run on the loopback bus, or the real pair with ``bench --realtime``).

One case = one run of the same node code and codecs as ``pmsm-hil run --lockstep``, stepped over
the in-process ``loopback`` bus (bit for bit the same signals, a test says so). Its result holds
every metric (SI and r/min) and the signals the figures draw.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

FIGURE_COLUMNS = ("t", "w", "w_ref", "iq_ref", "T_L", "e", "s")
STEADY_WINDOW_S = 0.05  # the steady-state windows: the last 50 ms before each load step and of the run


NAMED_SETS = ("paper", "tuned")


def gains_label(spec: str) -> str:
    """What a gain set is called in a row: its name, or a gains file's stem."""
    return spec if spec in NAMED_SETS else os.path.splitext(os.path.basename(spec))[0]


@dataclass(frozen=True)
class Case:
    controller: str
    gains: str  # the label: a set name, or a gains file's stem
    gains_spec: str  # what resolves it: a set name or a file's absolute path
    scenario: str  # a shipped scenario's name or a file's path
    duration: float | None = None

    @property
    def key(self) -> str:
        return f"{self.scenario_name}/{self.gains}/{self.controller}"

    @property
    def scenario_name(self) -> str:
        return os.path.splitext(os.path.basename(self.scenario))[0]


@dataclass
class CaseResult:
    case: Case
    metrics: dict[str, Any]  # flat: name → number or None (results.json row)
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)  # with realtime only


def load_case_scenario(case: Case):
    from emulator.run.scenario import load_scenario

    ov: dict[str, Any] = {"controller.name": case.controller, "controller.gains": case.gains_spec}
    if case.duration is not None:
        ov["duration"] = case.duration
    return load_scenario(case.scenario, ov)


def _v(x: Any) -> float | None:
    x = x.get("value") if isinstance(x, dict) else x
    return None if x is None or not math.isfinite(float(x)) else float(x)


def steady_windows(t: np.ndarray, load_times: list[float]) -> list[np.ndarray]:
    """The steady-state windows as masks of ``t``: the last 50 ms before each load step and of the run."""
    out = []
    for end in [*load_times, float(t[-1]) + 1e-12]:
        sel = (t >= end - STEADY_WINDOW_S) & (t < end)
        if sel.sum() > 1:
            out.append(sel)
    return out


def effort_metrics(t: np.ndarray, iq: np.ndarray, i_max: float, load_times: list[float]) -> dict[str, float | None]:
    """Control effort and chattering of iq* [A]: peak, RMS, total variation, the share of samples
    and the time at the ±Imax limit, the steady-state ripple (peak-to-peak in the last 50 ms
    before each load step and of the run; the largest) and the steady-state total variation per
    second [A/s] (over the same windows). ``iq`` has no NaN (:func:`~emulator.analysis.metrics.held`)."""
    iq = np.asarray(iq, dtype=np.float64)  # already held over unanswered ticks (metrics.held)
    at_limit = np.abs(iq) >= i_max * (1.0 - 1e-9)
    ripple = tv_steady = steady_s = 0.0
    for sel in steady_windows(t, load_times):
        ripple = max(ripple, float(iq[sel].max() - iq[sel].min()))
        tv_steady += float(np.sum(np.abs(np.diff(iq[sel]))))
        steady_s += float(t[sel][-1] - t[sel][0])
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    return {
        "iq_tv_steady_A_per_s": tv_steady / steady_s if steady_s > 0.0 else None,
        "iq_at_limit_s": float(at_limit.sum()) * dt,
        "iq_peak_A": float(np.max(np.abs(iq))) if len(iq) else None,
        "iq_rms_A": float(np.sqrt(np.mean(iq * iq))) if len(iq) else None,
        "iq_tv_A": float(np.sum(np.abs(np.diff(iq)))),
        "iq_ripple_pp_A": ripple,
        "iq_at_limit_share": float(at_limit.mean()) if len(iq) else None,
    }


def settling_whole_run(t: np.ndarray, e: np.ndarray, band: float, t_step: float) -> float | None:
    """Time after the step at which |e| last leaves the ±2 % band over the whole run (None: still
    outside at the end): what the paper's text quotes for the disturbed case."""
    outside = np.abs(e) > band
    if not len(t) or outside[-1]:
        return None
    idx = np.nonzero(outside)[0]
    if not len(idx):
        return 0.0
    return float(t[idx[-1] + 1] - t_step) if idx[-1] + 1 < len(t) else None


def flatten(m: dict[str, Any], eff: dict[str, Any], t: np.ndarray, e: np.ndarray) -> dict[str, Any]:
    """The metrics dict of one run as one flat row: every index in r/min and rad/s with its bound."""
    row: dict[str, Any] = {}
    for win in ("tracking", "full_run"):
        for idx in ("ISE", "IAE", "ITSE", "ITAE"):
            for unit in ("rpm", "rad_s"):
                q = m[win][f"{idx}_{unit}"]
                row[f"{win}.{idx}_{unit}"] = _v(q)
                row[f"{win}.{idx}_{unit}.bound"] = _v(q.get("bound"))
    tr = m["tracking"]
    for k in ("rise_time", "settling_time"):
        row[f"{k}_s"] = _v(tr[k])
        row[f"{k}_s.bound"] = _v(tr[k].get("bound"))
    row["overshoot_pct"] = _v(tr["overshoot"])
    step = m["step"]
    band = _v(step["band_rad_s"]) or 0.0
    row["settling_whole_run_s"] = settling_whole_run(t, e, band, _v(step["t_step"]) or 0.0)
    row["ess_rpm"] = _v(m["full_run"]["steady_state_error_rpm"])
    row["ess_rad_s"] = _v(m["full_run"]["steady_state_error_rad_s"])
    for j, ls in enumerate(m.get("load_steps") or []):
        if "dip_rpm" not in ls:  # a load step after the end of the run
            continue
        p = f"load_step{j + 1}"
        row[f"{p}.t_s"] = _v(ls["t"])
        row[f"{p}.torque_Nm"] = _v(ls["torque"])
        row[f"{p}.dip_rpm"] = _v(ls["dip_rpm"])
        row[f"{p}.dip_rad_s"] = _v(ls["dip_rad_s"])
        row[f"{p}.recovery_s"] = _v(ls["recovery_time"])
        row[f"{p}.exc_pos_rpm"] = _v(ls["exc_pos_rpm"])  # max of e = w_ref - w over the step's window
        row[f"{p}.exc_pos_t_s"] = _v(ls["exc_pos_time"])  # its time after the load step
        row[f"{p}.exc_neg_rpm"] = _v(ls["exc_neg_rpm"])  # min of e
        row[f"{p}.exc_neg_t_s"] = _v(ls["exc_neg_time"])
        row[f"{p}.exc_bound_rpm"] = _v(ls.get("excursion_bound_rpm"))  # None without a drive
    row.update(eff)
    return row


def held_metrics(t: np.ndarray, e: np.ndarray, sig: dict[str, np.ndarray], i_max: float, band: float,
                 load_times: list[float]) -> dict[str, Any]:
    """Whether the run held its reference and its current: ``in_band`` = |e| within the ±2 % band
    [rad/s] over every steady-state window (after each transient), ``i_q_peak_A`` = the largest
    |i_q| of the motor [A], ``in_current`` = that peak within ±Imax (+1 %: the drive's PI may
    overshoot its clamped command by a little), ``finite`` = no NaN or ±inf in ω."""
    w = np.asarray(sig["w"], dtype=np.float64)
    finite = bool(np.all(np.isfinite(w)))
    wins = steady_windows(t, load_times)
    in_band = finite and bool(wins) and all(bool(np.all(np.abs(e[sel]) <= band)) for sel in wins)
    iq = np.asarray(sig.get("i_q", np.zeros_like(w)), dtype=np.float64)
    peak = float(np.nanmax(np.abs(iq))) if len(iq) else 0.0
    return {"finite": finite, "in_band": in_band, "i_q_peak_A": peak,
            "in_current": finite and peak <= i_max * 1.01}  # fmt: skip


def run_case(case: Case) -> CaseResult:
    """One lockstep run of ``case`` on the loopback bus, reduced to its metrics and figure signals."""
    from emulator.run.lockstep import lockstep_signals

    sc = load_case_scenario(case)
    sig = lockstep_signals(sc, interface="loopback")
    return reduce_run(case, sc, sig)


def reduce_run(case: Case, sc: Any, sig: dict[str, np.ndarray], timing: dict | None = None) -> CaseResult:
    from emulator.analysis.chatter import chatter_metrics
    from emulator.analysis.metrics import held, record_metrics
    from emulator.run.adapt import load_steps

    t = sig["t"]
    wref = held(sig["w_ref"])  # the run's own policy: unanswered ticks hold the last reference and command
    iq = held(sig["iq_ref"])
    loads = load_steps(sc)
    m = record_metrics(sig, load_steps=loads, motor=sc.motor.model_dump(), i_max=sc.drive.i_max,
                       drive=sc.drive.model_dump())  # fmt: skip
    e = wref - sig["w"]
    eff = effort_metrics(t, iq, sc.drive.i_max, [lt for lt, _ in loads])
    row = flatten(m, eff, t, e)
    # chattering per window: the reference step at 0 and each load step, transient and steady
    row.update(chatter_metrics(t, iq, [0.0, *(lt for lt, _ in loads)], sc.control_period))
    row.update(held_metrics(t, e, sig, sc.drive.i_max, band=_v(m["step"]["band_rad_s"]) or 0.0,
                            load_times=[lt for lt, _ in loads]))  # fmt: skip
    row["saturations"] = int(np.nanmax(sig["ctrl_sat_count"])) if len(t) else 0
    row["samples"] = int(len(t))
    from firmware_model import PAPER_NAMES

    meta = {
        "controller": case.controller,
        "law": PAPER_NAMES[case.controller],
        "gains": case.gains,
        "scenario": case.scenario_name,
        "duration_s": float(sc.duration),
    }
    signals = {c: np.asarray(sig[c], dtype=np.float64) for c in FIGURE_COLUMNS if c in sig}
    if "e" not in signals:
        signals["e"] = e
    return CaseResult(case=case, metrics={**meta, **row}, signals=signals, timing=timing or {})
