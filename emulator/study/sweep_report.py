"""What a sweep writes: results.parquet (one row per run, every metric), report.md with a table per
controller (worst case, median, the share of runs that hold), and PNGs: each index against each
varied key with one line per controller, and heatmaps where two keys make a grid."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from emulator.study.sweep_plan import SWEEP_KEYS, SweepOptions

#: the indices the tables and plots show: (column, label, lower is better)
INDICES: tuple[tuple[str, str], ...] = (
    ("full_run.ISE_rpm", "ISE [(r/min)²·s]"),
    ("full_run.IAE_rpm", "IAE [r/min·s]"),
    ("overshoot_pct", "overshoot [%]"),
    ("load_step1.dip_rpm", "load-step dip [r/min]"),
    ("iq_tv_steady_A_per_s", "steady-state TV of iq* [A/s]"),
    ("i_q_peak_A", "peak |i_q| [A]"),
)


def write_results(path: Path, rows: list[dict[str, Any]]) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = list(dict.fromkeys(k for r in rows for k in r))
    table = pa.Table.from_pylist([{c: _cell(r.get(c)) for c in cols} for r in rows])
    tmp = path.with_name(path.name + ".part")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return path


def _cell(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _values(rows: list[dict[str, Any]], col: str) -> np.ndarray:
    return np.array([np.nan if r.get(col) is None else float(r[col]) for r in rows], dtype=np.float64)


def _fmt(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{v:.4g}"


def controller_table(rows: list[dict[str, Any]], controllers: list[str], gains: list[str]) -> list[str]:
    head = ("| controller | gains | runs | holds ±2 % and ±Imax | diverged | "
            + " | ".join(f"{lab} median / worst" for _, lab in INDICES) + " |")  # fmt: skip
    lines = [head, "|---|---|---:|---:|---:|" + "---:|" * len(INDICES)]
    for g in gains:
        for c in controllers:
            sel = [r for r in rows if r["controller"] == c and r["gains"] == g]
            if not sel:
                continue
            held = sum(1 for r in sel if r["held"]) / len(sel)
            cells = []
            for col, _ in INDICES:
                v = _values(sel, col)
                ok = v[np.isfinite(v)]
                cells.append("–" if not len(ok) else f"{_fmt(float(np.median(ok)))} / {_fmt(float(np.max(ok)))}")
            diverged = sum(1 for r in sel if r.get("diverged"))
            lines.append(f"| {c} | {g} | {len(sel)} | {100 * held:.0f} % | {diverged} | " + " | ".join(cells) + " |")
    return lines


def diverged_list(rows: list[dict[str, Any]], keys: list[str]) -> list[str]:
    """One line per diverged run: its controller, gains, the varied values and the reason."""
    out = []
    for r in rows:
        if r.get("diverged"):
            at = ", ".join(f"{k} = {r[k]:.4g}" for k in keys if isinstance(r.get(k), (int, float)))
            out.append(f"- {r['controller']} ({r['gains']}) at {at}: {r['diverged']}")
    return out


def nominal_value(opts: SweepOptions, key: str) -> float | None:
    """The scenario's own value of a varied key (what the firmware is designed for, for motor keys)."""
    from emulator.run.scenario import load_scenario

    cur: Any = load_scenario(opts.scenario).resolved_dict()
    for part in key.split("."):
        cur = cur.get(part) if isinstance(cur, dict) else None
    return float(cur) if isinstance(cur, (int, float)) and not isinstance(cur, bool) else None


def _line_figure(rows: list[dict[str, Any]], key: str, controllers: list[str], gains: list[str],
                 mc: bool, path: Path, nominal: float | None) -> Path:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(INDICES)
    cols = 3
    fig, axes = plt.subplots(math.ceil(n / cols), cols, figsize=(15, 4.2 * math.ceil(n / cols)), dpi=100, squeeze=False)
    for ax, (col, lab) in zip(axes.flat, INDICES, strict=False):
        for j, (g, c) in enumerate((g, c) for g in gains for c in controllers):
            sel = [r for r in rows if r["controller"] == c and r["gains"] == g]
            x, y = _values(sel, key), _values(sel, col)
            label = c if len(gains) == 1 else f"{c} ({g})"
            if mc:
                ax.scatter(x, y, s=12, label=label, color=f"C{j % 10}")
            else:  # the median over the other keys at each value of this one
                xs = np.unique(x[np.isfinite(x)])
                med = [np.nanmedian(y[x == v]) if np.any(np.isfinite(y[x == v])) else np.nan for v in xs]
                ax.plot(xs, med, marker="o", ms=4, label=label, color=f"C{j % 10}")
        if nominal is not None:
            ax.axvline(nominal, color="0.4", ls="--", lw=0.8)
        ax.set_xlabel(f"{key} [{SWEEP_KEYS[key].unit}]" + (f" (dashed: nominal {nominal:g})" if nominal is not None else ""))
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        if col in ("full_run.ISE_rpm", "full_run.IAE_rpm", "iq_tv_steady_A_per_s"):
            ax.set_yscale("symlog" if col == "iq_tv_steady_A_per_s" else "log")
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"each index against {key}" + (" (Monte-Carlo draws)" if mc else " (median over the other keys)"))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _heatmap(rows: list[dict[str, Any]], kx: str, ky: str, col: str, lab: str, controllers: list[str],
             gains: list[str], path: Path) -> Path:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = [(g, c) for g in gains for c in controllers]
    cols = min(3, len(pairs))
    nr = math.ceil(len(pairs) / cols)
    fig, axes = plt.subplots(nr, cols, figsize=(5.2 * cols, 4.2 * nr), dpi=100, squeeze=False)
    xs = np.unique(_values(rows, kx))
    ys = np.unique(_values(rows, ky))
    allv = _values(rows, col)
    fin = allv[np.isfinite(allv)]
    lo, hi = (float(fin.min()), float(fin.max())) if len(fin) else (0.0, 1.0)
    for ax, (g, c) in zip(axes.flat, pairs, strict=False):
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            if r["controller"] == c and r["gains"] == g and r.get(col) is not None:
                grid[np.searchsorted(ys, float(r[ky])), np.searchsorted(xs, float(r[kx]))] = float(r[col])
        im = ax.imshow(grid, origin="lower", aspect="auto", vmin=lo, vmax=hi, cmap="viridis",
                       extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))  # fmt: skip
        ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs], rotation=45, fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys], fontsize=7)
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        ax.set_title(c if len(gains) == 1 else f"{c} ({g})", fontsize=10)
        fig.colorbar(im, ax=ax, label=lab)
    for ax in list(axes.flat)[len(pairs):]:
        ax.axis("off")
    fig.suptitle(f"{lab} over {kx} × {ky}")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def write_report(opts: SweepOptions, rows: list[dict[str, Any]], where: str) -> Path:
    out = opts.out
    controllers = list(opts.controllers)
    gains = list(dict.fromkeys(r["gains"] for r in rows))
    keys = [v.key for v in opts.varies]
    mc = bool(opts.monte_carlo)
    figs = [_line_figure(rows, k, controllers, gains, mc, out / f"vs_{k.replace('.', '_')}.png", nominal_value(opts, k))
            for k in keys]  # fmt: skip
    if len(keys) == 2 and not mc:
        for col, lab in INDICES[:2]:
            figs.append(_heatmap(rows, keys[0], keys[1], col, lab, controllers, gains,
                                 out / f"heatmap_{col.replace('.', '_')}.png"))  # fmt: skip
    if mc:
        how = f"{opts.monte_carlo} Monte-Carlo draws (seed {opts.seed}), each key uniform in its range"
    else:
        how = "a grid: " + " × ".join(f"{len(v.grid())} values of {v.key}" for v in opts.varies)
    varied = [f"- `{v.key}` in [{v.lo:g}, {v.hi:g}] {SWEEP_KEYS[v.key].unit} (nominal {nominal_value(opts, v.key) if nominal_value(opts, v.key) is not None else '–'}): "
              f"{SWEEP_KEYS[v.key].doc}" for v in opts.varies]  # fmt: skip
    md = [
        f"# pmsm-hil sweep: {Path(opts.scenario).stem}",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M:%S %Z')} by `{opts.command}`, on {where}: "
        f"{len(rows)} lockstep runs, {how}.",
        "",
        "The plant varies; the firmware keeps its nominal design (`controller.motor` = the scenario's motor), "
        "so each controller meets a plant it was not designed for. Every row of `results.parquet` holds every "
        "metric and the `pmsm-hil run --lockstep` command that reproduces it.",
        "",
        *varied,
        "",
        "A run **holds** when |ω* − ω| stays inside the ±2 % band over every steady-state window (the last 50 ms "
        "before each load step and of the run) and the motor's |i_q| stays within ±Imax (+1 %).",
        "",
        *controller_table(rows, controllers, gains),
        "",
        *(["## Diverged runs", "", "A run diverges when the plant's or the law's state leaves the finite numbers; "
           "it holds nothing and has no indices.", "", *diverged_list(rows, keys), ""] if any(r.get("diverged") for r in rows) else []),
        "## Figures",
        "",
        *[f"![{p.stem}]({p.name})" for p in figs],
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    return path
