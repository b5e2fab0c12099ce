"""The figures of the benchmark's studies (PNG, matplotlib): the Pareto fronts of tracking against
chattering, the held-out means with their 95 % intervals, FOSMC's memory sweep."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emulator.bench.figures import COLORS, _plt, _save
from emulator.bench.paper import PAPER_LAWS
from firmware_model import PAPER_NAMES


def pareto_figure(fronts: list[dict[str, Any]], path: Path) -> Path:
    """Every law's evaluated trials (faint), its front (line), the paper's (square) and the tuned
    (star) gains, on log axes: tracking (IAE over its bound) against chattering [A]."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9.5, 6.4))
    for f in fronts:
        c = COLORS[f["controller"]]
        pts = f["trials"]
        ax.scatter([p["tracking"] for p in pts], [max(p["chattering"], 1e-6) for p in pts], s=8, color=c, alpha=0.25)
        fr = f["front"]
        ax.plot([p["tracking"] for p in fr], [max(p["chattering"], 1e-6) for p in fr], "-o", ms=3, lw=1.4, color=c,
                label=f"{PAPER_NAMES[f['controller']]} front ({len(fr)})")  # fmt: skip
        for p in f["anchors"]:
            ax.scatter([p["tracking"]], [max(p["chattering"], 1e-6)], marker="s" if p["trial"] == 0 else "*",
                       s=60 if p["trial"] == 0 else 140, color=c, edgecolor="k", lw=0.7, zorder=5)  # fmt: skip
    ax.scatter([], [], marker="s", color="w", edgecolor="k", label="paper's gains")
    ax.scatter([], [], marker="*", s=120, color="w", edgecolor="k", label="tuned gains")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tracking: IAE / its ±Imax bound (1 = the time-optimal response)")
    ax.set_ylabel("chattering: RMS of iq* − its 2 ms median [A]")
    ax.set_title("What each law can reach: Pareto fronts on the training scenario")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    return _save(fig, path, top_in=0.4, bottom_in=0.6, left=0.09)


def heldout_figure(agg: list[dict[str, Any]], metric: str, path: Path) -> Path:
    """One panel per held-out scenario: each law's mean and 95 % interval of ``metric``, a marker
    per gain set (log scale)."""
    plt = _plt()
    recs = [a for a in agg if a["metric"] == metric]
    scens = list(dict.fromkeys(a["heldout"] for a in recs))
    sets = list(dict.fromkeys(a["gains"] for a in recs))
    fig, axes = plt.subplots(1, max(1, len(scens)), figsize=(3.6 * max(1, len(scens)), 4.4), squeeze=False)
    for k, s in enumerate(scens):
        ax = axes[0][k]
        for j, g in enumerate(sets):
            a = next((x for x in recs if x["heldout"] == s and x["gains"] == g), None)
            if a is None:
                continue
            for i, n in enumerate(PAPER_LAWS):
                c = a["laws"].get(n)
                if not c or c.get("mean") is None:
                    continue
                y, lo, hi = c["mean"], c["lo"], c["hi"]
                ax.errorbar([i + 0.25 * j], [y], yerr=[[max(y - lo, 0.0)], [max(hi - y, 0.0)]], fmt="o" if j == 0 else "s",
                            color=COLORS[n], mfc=COLORS[n] if j == 0 else "white", ms=5, capsize=3,
                            label=g if i == 0 else None)  # fmt: skip
        ax.set_xticks(range(len(PAPER_LAWS)), [PAPER_NAMES[n] for n in PAPER_LAWS], rotation=40, fontsize=8)
        means = [c["mean"] for a in recs if a["heldout"] == s for c in a["laws"].values() if c.get("mean") is not None]
        if means and min(means) > 0.0:  # a log scale where every mean is positive (an overshoot may be 0)
            ax.set_yscale("log")
        ax.set_title(s, fontsize=10)
        ax.grid(alpha=0.3, axis="y", which="both")
    label = recs[0]["label"] if recs else metric
    unit = recs[0]["unit"] if recs else ""
    axes[0][0].set_ylabel(f"{label} [{unit}]")
    axes[0][0].legend(fontsize=8, title="gains (filled/open)")
    fig.suptitle(f"Held-out scenarios: {label}, mean and 95 % interval over the draws", fontsize=11)
    return _save(fig, path, top_in=0.6, bottom_in=0.85, left=0.07, wspace=0.3)


def memory_figure(rows: list[dict[str, Any]], floats: list[dict[str, Any]], path: Path) -> Path:
    """FOSMC's IAE and overshoot against its memory N, per scenario and gain set, with the
    double-precision full-memory law as a dashed line."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), squeeze=False)
    series: dict[tuple[str, str], list[tuple[int, dict[str, Any]]]] = {}
    for r in rows:
        series.setdefault((r["scenario"], r["gains"]), []).append((int(r["memory"]), r))
    styles = ["-o", "-s", "--o", "--s"]
    for k, (key, label) in enumerate((("full_run.IAE_rpm", "IAE [r/min·s]"), ("overshoot_pct", "overshoot [%]"))):
        ax = axes[0][k]
        for i, ((s, g), pts) in enumerate(sorted(series.items())):
            pts.sort(key=lambda x: x[0])
            line = ax.plot([m for m, _ in pts], [r.get(key) for _, r in pts], styles[i % 4], lw=1.2, ms=4,
                           label=f"{s}, {g}")  # fmt: skip
            ref = next((f for f in floats if f["scenario"] == s and f["gains"] == g), None)
            if ref is not None and ref.get(key) is not None:
                ax.axhline(ref[key], color=line[0].get_color(), ls=":", lw=1.0)
        ax.set_xscale("log")
        ax.set_xlabel("memory N [samples] (10 000 = the whole 1 s run)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("FOSMC: the Grünwald–Letnikov memory (dotted: double precision, every sample since t0)", fontsize=11)
    return _save(fig, path, top_in=0.5, bottom_in=0.6, left=0.07, wspace=0.25)


def robustness_figure(rows: list[dict[str, Any]], path: Path) -> Path:
    """ISE against the plant's inertia J at the nominal ψf, per law (a colour) and gain set (a
    line style), the firmware designed for the nominal motor; a hollow marker where the run did not
    hold its band or its current."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9.5, 5.2))
    psi = sorted({r["motor.psi_f"] for r in rows}, key=lambda v: abs(v - 0.175))[0] if rows else None
    for (n, g), pts in sorted(_series(rows, psi).items()):
        pts.sort(key=lambda r: r["motor.J"])
        x = [r["motor.J"] for r in pts]
        y = [r.get("full_run.ISE_rpm") for r in pts]
        ax.plot(x, y, "-" if g == "paper" else "--", color=COLORS[n], lw=1.2, label=f"{PAPER_NAMES[n]}, {g}")
        for r in pts:
            held = bool(r.get("in_band") and r.get("in_current"))
            ax.scatter([r["motor.J"]], [r.get("full_run.ISE_rpm")], s=22, color=COLORS[n] if held else "white",
                       edgecolor=COLORS[n], zorder=4)  # fmt: skip
    ax.axvline(2.8e-4, color="k", ls=":", lw=0.8)
    ax.set_xlabel("plant inertia J [kg·m²] (dotted: the nominal the firmware is designed for)")
    ax.set_ylabel("ISE [(r/min)²·s], paper_dist")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title(f"Robustness (the sweep engine): ISE against J at ψf = {psi} Wb; hollow: not held")
    return _save(fig, path, top_in=0.4, bottom_in=0.6, left=0.09)


def _series(rows: list[dict[str, Any]], psi: float | None) -> dict[tuple[str, str], list[dict[str, Any]]]:
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r["motor.psi_f"] == psi:
            out.setdefault((r["controller"], r["gains"]), []).append(r)
    return out
