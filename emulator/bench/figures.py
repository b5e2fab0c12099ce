"""The report's figures (PNG, matplotlib): speed overlays per scenario like the paper's joint
figures with zooms on the step and the load steps, iq* overlays, a radar chart of the indices
normalised by their bounds, and bar charts of each index beside the paper's printed value."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from emulator.bench.paper import INDICES, PRINTED_INDICES, TABLE_ORDER
from emulator.study.cases import CaseResult
from firmware_model import PAPER_NAMES
from firmware_model.laws import RPM_PER_RAD_S

COLORS = {"conventional": "#1f77b4", "integral": "#ff7f0e", "terminal": "#2ca02c", "fractional": "#d62728",
          "adaptive": "#9467bd", "super_twisting": "#8c564b"}  # fmt: skip
DPI = 100


def _save(fig, path: Path, top_in: float = 0.35, bottom_in: float = 0.5, **margins: float) -> Path:
    """Fixed margins, top and bottom in inches (tight_layout costs a third of a figure's time),
    and fast PNG compression."""
    h = fig.get_size_inches()[1]
    fig.subplots_adjust(**{"left": 0.06, "right": 0.98, "top": 1 - top_in / h, "bottom": bottom_in / h,
                           "hspace": 0.45, "wspace": 0.2, **margins})  # fmt: skip
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 1})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _group(results: list[CaseResult], scenario: str) -> dict[str, dict[str, CaseResult]]:
    """gain set → controller → result, for one scenario (in the results' order)."""
    out: dict[str, dict[str, CaseResult]] = {}
    for r in results:
        if r.case.scenario_name == scenario:
            out.setdefault(r.case.gains, {})[r.case.controller] = r
    return out


def _load_times(group: dict[str, dict[str, CaseResult]]) -> list[float]:
    r = next(iter(next(iter(group.values())).values()))
    return [r.metrics[k] for k in sorted(r.metrics) if k.startswith("load_step") and k.endswith(".t_s")]


def _window(ax, res: dict[str, CaseResult], col: str, t0: float, t1: float, scale: float, ref: bool) -> None:
    first = None
    for ctrl, r in res.items():
        s = r.signals
        sel = (s["t"] >= t0) & (s["t"] <= t1)
        ax.plot(s["t"][sel] * 1e3 if t1 - t0 < 0.2 else s["t"][sel], s[col][sel] * scale, lw=1.0,
                color=COLORS[ctrl], label=PAPER_NAMES[ctrl])  # fmt: skip
        first = first or r
    if ref and first is not None:
        s = first.signals
        sel = (s["t"] >= t0) & (s["t"] <= t1)
        ax.plot(s["t"][sel] * 1e3 if t1 - t0 < 0.2 else s["t"][sel], s["w_ref"][sel] * RPM_PER_RAD_S, "k--", lw=0.8,
                label="reference")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.set_xlabel("t [ms]" if t1 - t0 < 0.2 else "t [s]")


def speed_overlay(results: list[CaseResult], scenario: str, path: Path) -> Path:
    """Per gain set (a row): the whole run, its first 25 ms, and 10 ms before to 60 ms after each
    load step (the zooms), six controllers and ω* in r/min."""
    plt = _plt()
    group = _group(results, scenario)
    loads = _load_times(group)
    ncol = 2 + len(loads)
    fig, axes = plt.subplots(len(group), ncol, figsize=(4.6 * ncol + 3, 3.6 * len(group)), squeeze=False,
                             gridspec_kw={"width_ratios": [2.2] + [1] * (ncol - 1)})  # fmt: skip
    for row, (gains, res) in enumerate(group.items()):
        t_end = max(r.signals["t"][-1] for r in res.values())
        _window(axes[row][0], res, "w", 0.0, t_end, RPM_PER_RAD_S, True)
        axes[row][0].set_ylabel("speed [r/min]")
        axes[row][0].set_title(f"{scenario}, {gains} gains: rotor speed")
        _window(axes[row][1], res, "w", 0.0, min(0.025, t_end), RPM_PER_RAD_S, True)
        axes[row][1].set_title("the step, first 25 ms")
        for j, tl in enumerate(loads):
            _window(axes[row][2 + j], res, "w", tl - 0.01, tl + 0.06, RPM_PER_RAD_S, True)
            axes[row][2 + j].set_title(f"load step {j + 1} at {tl:g} s")
    axes[0][0].legend(ncol=4, fontsize=8, loc="lower right")
    return _save(fig, path, left=0.04, wspace=0.25)


def iq_overlay(results: list[CaseResult], scenario: str, path: Path) -> Path:
    """Per gain set: the current command iq* over the whole run and its first 25 ms."""
    plt = _plt()
    group = _group(results, scenario)
    fig, axes = plt.subplots(len(group), 2, figsize=(13, 3.4 * len(group)), squeeze=False,
                             gridspec_kw={"width_ratios": [2.2, 1]})  # fmt: skip
    for row, (gains, res) in enumerate(group.items()):
        t_end = max(r.signals["t"][-1] for r in res.values())
        _window(axes[row][0], res, "iq_ref", 0.0, t_end, 1.0, False)
        axes[row][0].set_ylabel("iq* [A]")
        axes[row][0].set_title(f"{scenario}, {gains} gains: control effort iq*")
        _window(axes[row][1], res, "iq_ref", 0.0, min(0.025, t_end), 1.0, False)
        axes[row][1].set_title("the step, first 25 ms")
    axes[0][0].legend(ncol=3, fontsize=8)
    return _save(fig, path)


RADAR_AXES = (("ISE", "full_run.ISE_rpm"), ("IAE", "full_run.IAE_rpm"), ("ITSE", "full_run.ITSE_rpm"),
              ("ITAE", "full_run.ITAE_rpm"), ("rise", "rise_time_s"), ("settling", "settling_time_s"))  # fmt: skip


def radar(results: list[CaseResult], scenario: str, path: Path) -> Path:
    """Per gain set: bound/value of each index and time (1 = at the physical bound, the outer ring;
    a larger polygon is better), one polygon per controller."""
    plt = _plt()
    group = _group(results, scenario)
    n = len(RADAR_AXES)
    angles = [2 * math.pi * i / n for i in range(n)] + [0.0]
    fig, axes = plt.subplots(1, len(group), figsize=(5.2 * len(group), 5.2), subplot_kw={"projection": "polar"},
                             squeeze=False)  # fmt: skip
    for col, (gains, res) in enumerate(group.items()):
        ax = axes[0][col]
        for ctrl, r in res.items():
            vals = []
            for _name, key in RADAR_AXES:
                v, b = r.metrics.get(key), r.metrics.get(f"{key}.bound")
                vals.append(0.0 if not v or b is None else min(1.0, b / v))
            ax.plot(angles, [*vals, vals[0]], color=COLORS[ctrl], lw=1.2, label=PAPER_NAMES[ctrl])
            ax.fill(angles, [*vals, vals[0]], color=COLORS[ctrl], alpha=0.06)
        ax.set_xticks(angles[:-1], [a for a, _ in RADAR_AXES])
        ax.set_ylim(0, 1)
        ax.set_title(f"{scenario}, {gains} gains\nbound / value (1 = the physical bound)", fontsize=10)
    axes[0][-1].legend(loc="upper right", bbox_to_anchor=(1.35, 1.1), fontsize=8)
    return _save(fig, path, top_in=0.9, bottom_in=0.3, left=0.04, right=0.9, wspace=0.35)


def index_bars(results: list[CaseResult], scenario: str, path: Path) -> Path:
    """One panel per index (log scale): per controller a bar per gain set and the paper's printed
    value (hatched), the physical bound as a dashed line."""
    plt = _plt()
    group = _group(results, scenario)
    printed = PRINTED_INDICES.get(scenario, {})
    ctrls = [c for c, _ in TABLE_ORDER if any(c in res for res in group.values())]
    sets = list(group)
    width = 0.8 / (len(sets) + (1 if printed else 0))
    fig, axes = plt.subplots(1, len(INDICES), figsize=(4.6 * len(INDICES), 4.2), squeeze=False)
    x = np.arange(len(ctrls))
    for k, idx in enumerate(INDICES):
        ax = axes[0][k]
        bound = None
        for j, gains in enumerate(sets):
            vals = [group[gains].get(c).metrics.get(f"full_run.{idx}_rpm") if c in group[gains] else np.nan for c in ctrls]
            ax.bar(x + j * width, [v if v else np.nan for v in vals], width, label=f"ours, {gains}",
                   color=[COLORS[c] for c in ctrls], alpha=0.55 + 0.4 * (j == 0), edgecolor="k", lw=0.4)  # fmt: skip
            r0 = next(iter(group[gains].values()))
            bound = r0.metrics.get(f"full_run.{idx}_rpm.bound")
        if printed:
            vals = [printed[c][k] for c in ctrls]
            ax.bar(x + len(sets) * width, vals, width, label="paper, printed", color="white", edgecolor="k",
                   hatch="///", lw=0.6)  # fmt: skip
        if bound:
            ax.axhline(bound, color="k", ls="--", lw=0.8, label="physical bound")
        ax.set_yscale("log")
        ax.set_xticks(x + width * (len(sets) - (0 if printed else 1)) / 2, [PAPER_NAMES[c] for c in ctrls],
                      rotation=30, fontsize=8)  # fmt: skip
        ax.set_title(f"{idx} [r/min units], {scenario}", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=7)
    return _save(fig, path, top_in=0.35, bottom_in=0.85, left=0.04, wspace=0.25)


FIGURES = (("speed", "speed_overlay"), ("iq", "iq_overlay"), ("radar", "radar"), ("indices", "index_bars"))


def figure(results: list[CaseResult], scenario: str, out: Path, which: str) -> Path | None:
    """One figure of one scenario (``which``: a name of FIGURES), written to out/<which>_<scenario>.png."""
    fn = dict(FIGURES)[which]
    return globals()[fn](results, scenario, out / f"{which}_{scenario}.png")


def scenario_figures(results: list[CaseResult], scenario: str, out: Path) -> list[Path]:
    """Every figure of one scenario: speed with its zooms, iq*, radar, index bars."""
    paths = [figure(results, scenario, out, w) for w, _ in FIGURES]
    return [p for p in paths if p is not None]


def controller_figure(results: list[CaseResult], controller: str, path: Path) -> Path:
    """The paper's per-controller layout: (a) without, (b) with the load disturbance, the rotor
    speed over each gain set (top) and the current command (bottom)."""
    plt = _plt()
    scens = [s for s in ("paper_nodist", "paper_dist") if any(r.case.scenario_name == s for r in results)]
    fig, axes = plt.subplots(2, len(scens), figsize=(7.0 * len(scens), 6.4), squeeze=False, sharex="col")
    styles = {"paper": "-", "tuned": "-"}
    for col, s in enumerate(scens):
        rs = [r for r in results if r.case.scenario_name == s and r.case.controller == controller]
        for i, r in enumerate(rs):
            sig = r.signals
            alpha = 1.0 if i == 0 else 0.7
            axes[0][col].plot(sig["t"], sig["w"] * RPM_PER_RAD_S, styles.get(r.case.gains, "-"), lw=1.1, alpha=alpha,
                              color=COLORS[controller] if i == 0 else "0.35", label=f"{r.case.gains} gains")  # fmt: skip
            axes[1][col].plot(sig["t"], sig["iq_ref"], lw=0.9, alpha=alpha,
                              color=COLORS[controller] if i == 0 else "0.35", label=f"{r.case.gains} gains")  # fmt: skip
        if rs:
            axes[0][col].plot(rs[0].signals["t"], rs[0].signals["w_ref"] * RPM_PER_RAD_S, "k--", lw=0.8, label="reference")
        axes[0][col].set_title(f"({'ab'[col]}) {'without' if s == 'paper_nodist' else 'with'} the load disturbance ({s})")
        axes[0][col].set_ylabel("rotor speed [r/min]")
        axes[1][col].set_ylabel("iq* [A]")
        axes[1][col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{PAPER_NAMES[controller]}: rotor speed and control effort", fontsize=12)
    return _save(fig, path, top_in=0.7, bottom_in=0.55, left=0.07, wspace=0.2, hspace=0.25)


def sliding_figure(results: list[CaseResult], scenario: str, path: Path, window_s: float = 0.06) -> Path:
    """Reaching and sliding, per law (a column) over the first ``window_s`` after the step: the
    surface s(t) over its largest |s| with the reaching time (the first time it is within 2 % of
    that or changes sign) marked (top), and the phase portrait ė against e in r/min (bottom), each
    gain set a line."""
    plt = _plt()
    names = [c for c, _ in TABLE_ORDER if any(r.case.controller == c and r.case.scenario_name == scenario for r in results)]
    fig, axes = plt.subplots(2, len(names), figsize=(3.3 * len(names), 6.6), squeeze=False)
    for col, n in enumerate(names):
        for r in (x for x in results if x.case.controller == n and x.case.scenario_name == scenario):
            sig = r.signals
            sel = sig["t"] <= window_s
            t, s, e = sig["t"][sel], sig["s"][sel].astype(np.float64), sig["e"][sel].astype(np.float64) * RPM_PER_RAD_S
            peak = float(np.max(np.abs(s))) or 1.0
            line = axes[0][col].plot(t * 1e3, s / peak, lw=1.0, label=f"{r.case.gains}")
            tr = r.metrics.get("reach_time_s")
            if tr is not None and tr <= window_s:
                axes[0][col].axvline(tr * 1e3, color=line[0].get_color(), ls=":", lw=1.0)
            edot = np.gradient(e, t) * 1e-3 if len(t) > 2 else np.zeros_like(e)  # r/min per ms
            axes[1][col].plot(e, edot, lw=0.8, color=line[0].get_color(), label=f"{r.case.gains}")
        axes[0][col].set_title(f"{PAPER_NAMES[n]}: s / max|s|", fontsize=10)
        axes[0][col].set_xlabel("t [ms]")
        axes[1][col].set_xlabel("e [r/min]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[1][0].set_ylabel("ė [r/min per ms]")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{scenario}: reaching (dotted: reaching time) and the phase portrait, first {window_s * 1e3:g} ms",
                 fontsize=11)  # fmt: skip
    return _save(fig, path, top_in=0.6, bottom_in=0.55, left=0.05, wspace=0.35, hspace=0.35)
