"""One recording comparing several runs (controllers) side by side, laid out like a paper's figure.

    write_comparison(path, {"conventional": cols, "adaptive": cols, ...}, title="700 r/min, load step")

`cols` is a dict of equal-length 1-D arrays named like the ring / signals.parquet columns (SI):
``t`` [s] is required, ``k`` optional (else 0..n-1); the signals below are taken when present.
Entities: ``/compare/<controller>/<signal>``, plus ``/compare/reference/{speed,T_L}`` from the
first run that has ``w_ref`` / ``T_L``. Blueprint: one plot per signal with every controller in
it (same colour per controller in every plot), whole run.
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from viz.entities import Series
from viz.send import index_columns, log_series_style, send_scalars

__all__ = ["SIGNALS", "write_comparison", "write_grouped_comparison"]

# (entity leaf, candidate columns in order of preference, plot title with unit)
SIGNALS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("speed", ("w", "w_meas"), "Speed ω [rad/s]"),
    ("iq_ref", ("iq_ref", "iq_cmd"), "Current command iq* [A]"),
    ("i_q", ("i_q", "i_q_meas"), "q-axis current i_q [A]"),
    ("error", ("e",), "Speed error e = ω_ref − ω [rad/s]"),
    ("T_L_hat", ("T_L_hat",), "Load torque T_L and ESO estimates [N·m]"),
    ("u_mag", ("u_mag",), "Voltage |u| [V]"),
)
_UNITS = {"speed": "rad/s", "iq_ref": "A", "i_q": "A", "error": "rad/s", "T_L_hat": "N·m", "u_mag": "V"}
PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207)]
REFERENCE_COLOR = (150, 150, 150)


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")
    if not s:
        raise ValueError(f"controller name {name!r} has no usable characters")
    return s


def _pick(cols: Mapping[str, np.ndarray], candidates: tuple[str, ...]) -> str | None:
    return next((c for c in candidates if c in cols), None)


def write_comparison(path: str | Path, runs: Mapping[str, Mapping[str, object]], *,
                     title: str | None = None) -> Path:
    """Write ONE .rrd at `path` with every run of `runs` (name -> columns); returns the path.

    Raises ValueError (one line) on an empty `runs`, a run without ``t`` or columns of unequal length.
    """
    return write_grouped_comparison(path, {"": runs}, title=title)


def _columns(name: str, cols: Mapping[str, object]) -> dict[str, np.ndarray]:
    arrs = {str(c): np.asarray(v, dtype=np.float64).ravel() for c, v in cols.items()}
    if "t" not in arrs:
        raise ValueError(f"write_comparison: run {name!r} has no 't' column")
    n = len(arrs["t"])
    bad = sorted(c for c, a in arrs.items() if len(a) != n)
    if bad:
        raise ValueError(f"write_comparison: run {name!r}: columns {bad} differ in length from t ({n})")
    arrs.setdefault("k", np.arange(n, dtype=np.float64))
    if "e" not in arrs and "w_ref" in arrs and "w" in arrs:
        arrs["e"] = arrs["w_ref"] - arrs["w"]
    return arrs


def write_grouped_comparison(path: str | Path, groups: Mapping[str, Mapping[str, Mapping[str, object]]], *,
                             title: str | None = None) -> Path:
    """Write ONE .rrd at `path` with groups of runs (group -> name -> columns), each group under
    ``/compare/<group>/…`` with its own tab of the same plots (a group "" is the top level, no tab).
    Colours are per run name, the same in every group. Returns the path."""
    if not groups or not any(groups.values()):
        raise ValueError("write_comparison: no runs given")
    names: list[str] = []
    data: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for group, runs in groups.items():
        g = "/".join(_slug(p) for p in group.split("/")) if group else ""
        cleaned = {_slug(name): _columns(name, cols) for name, cols in runs.items()}
        if len(cleaned) != len(runs):
            raise ValueError(f"write_comparison: controller names collide after cleaning: {list(runs)}")
        data[g] = cleaned
        names += [n for n in cleaned if n not in names]
    colors = {n: PALETTE[i % len(PALETTE)] for i, n in enumerate(names)}

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("pmsm-hil-compare", recording_id=uuid.uuid4())
    rec.set_sinks(rr.FileSink(str(out)))
    rec.send_recording_name(title or "controller comparison")
    layouts = []
    try:
        for g, runs in data.items():
            base = f"/compare/{g}" if g else "/compare"
            present: dict[str, list[str]] = {leaf: [] for leaf, _, _ in SIGNALS}
            for ctrl, arrs in runs.items():
                index = index_columns(arrs["k"], arrs["t"])
                for leaf, candidates, _title in SIGNALS:
                    col = _pick(arrs, candidates)
                    if col is None:
                        continue
                    ent = f"{base}/{ctrl}/{leaf}"
                    rec.log(ent, rr.SeriesLines(names=f"{ctrl} [{_UNITS[leaf]}]", colors=[colors[ctrl]]), static=True)
                    send_scalars(rec, ent, index, arrs[col])
                    present[leaf].append(ent)
            ref_src = next((a for a in runs.values() if "w_ref" in a), None)
            if ref_src is not None:
                _reference(rec, f"{base}/reference/speed", "ω_ref [rad/s]", ref_src, "w_ref")
                present["speed"].insert(0, f"{base}/reference/speed")
            tl_src = next((a for a in runs.values() if "T_L" in a), None)
            if tl_src is not None:
                _reference(rec, f"{base}/reference/T_L", "T_L [N·m]", tl_src, "T_L")
                present["T_L_hat"].insert(0, f"{base}/reference/T_L")
            layouts.append((g, _comparison_layout(present, base)))
        if len(layouts) == 1 and not layouts[0][0]:
            rows, shares = layouts[0][1]
            root: rrb.Container = rrb.Vertical(*rows, row_shares=shares)
        else:
            root = rrb.Tabs(*[rrb.Vertical(*rows, row_shares=shares, name=g) for g, (rows, shares) in layouts])
        rec.send_blueprint(rrb.Blueprint(
            root,
            rrb.TimePanel(timeline="sim_time", state="collapsed"),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
        ))  # fmt: skip
    finally:
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return out


def _reference(rec: rr.RecordingStream, ent: str, label: str, arrs: dict[str, np.ndarray], col: str) -> None:
    log_series_style(rec, Series(col, ent, label, "step"))
    rec.log(ent, rr.SeriesLines(colors=[REFERENCE_COLOR]), static=True)
    send_scalars(rec, ent, index_columns(arrs["k"], arrs["t"]), arrs[col])


def _comparison_layout(present: dict[str, list[str]], origin: str = "/compare") -> tuple[list, list[int]]:
    """The plots of one group of runs: speed on top, the other signals two by two; (rows, shares)."""
    titles = {leaf: title for leaf, _, title in SIGNALS}
    views = {leaf: rrb.TimeSeriesView(  # one legend (in the speed plot): colours are per controller
        name=titles[leaf], origin=origin, contents=ents,
        plot_legend=rrb.PlotLegend(corner="RightBottom", visible=leaf == "speed"))
        for leaf, ents in present.items() if ents}
    speed = views.pop("speed", None)
    rest = list(views.values())
    rows: list[rrb.Container | rrb.View] = [speed] if speed is not None else []
    for a in range(0, len(rest), 2):
        rows.append(rrb.Horizontal(*rest[a : a + 2]))
    shares = ([2] if speed is not None else []) + [1] * (len(rows) - (1 if speed is not None else 0))
    return rows, shares
