"""Thin, fast wrappers around ``RecordingStream.send_columns`` for scalar series and text logs.

``rr.Scalars.columns(...)`` and ``rr.TimeColumn(...)`` re-validate and re-convert on every call
(~70 and ~40 µs each); a batch of one ring sends ~30 entities with the same two index columns, so
the index arrays are built once per batch and the scalar column is built straight as the Arrow
list array Rerun expects. Both objects implement the public ``TimeColumnLike`` / component-column
protocol that ``send_columns`` consumes (``timeline_name``/``as_arrow_array`` and
``component_descriptor``/``as_arrow_array``).

Timelines: ``tick`` (sequence, from column ``k``) and ``sim_time`` (duration, from ``t`` in s).

Lossless thinning (:func:`rows_to_send`): a row that equals both its neighbours is left out. Rerun
answers a query at any tick with the latest value at or before it, and draws a line between the
rows it has, so a run of equal values kept at its two ends reads exactly as before and draws the
same at full resolution (zoomed out, a pixel that averages over a step weighs its sides by rows). Most
counters, states and flags (overruns, drive state, T_L, ω_ref, late, …) then cost a few rows per
run instead of one per tick: a third of the scalar rows of a run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import rerun as rr

from viz.entities import Series

__all__ = ["ColorPicker", "Index", "index_columns", "log_series_style", "rows_to_send", "send_scalars",
           "send_texts", "subset"]

_SCALARS = rr.Scalars.descriptor_scalars()
_offsets: list[pa.Array] = [pa.array(np.arange(8193, dtype=np.int32))]  # list offsets 0..n: sliced, grown on demand

_STYLE = {  # entities.Style -> (aggregation policy, interpolation mode)
    "line": (None, None),
    "step": ("Max", "StepAfter"),
    "spiky": ("Max", None),
    "chatter": ("MinMax", None),
}
COLORS: dict[str, tuple[int, int, int]] = {
    "/speed/reference": (110, 110, 110),
    "/speed/true": (31, 119, 180),
    "/speed/measured": (255, 127, 14),
    "/speed/eso": (44, 160, 44),
    "/currents/iq_ref": (214, 39, 40),
    "/currents/iq_applied": (255, 152, 150),
    "/currents/i_q": (31, 119, 180),
    "/currents/i_d": (148, 103, 189),
    "/load/T_L": (110, 110, 110),
    "/load/eso": (44, 160, 44),
    "/load/eso_raw": (44, 160, 44),
    "/voltages/u_limit": (110, 110, 110),
}


class Index:
    """One timeline column (``TimeColumnLike``), built once and shared by many send_columns calls."""

    __slots__ = ("_array", "_name")

    def __init__(self, name: str, array: pa.Array) -> None:
        self._name = name
        self._array = array

    def timeline_name(self) -> str:
        return self._name

    def as_arrow_array(self) -> pa.Array:
        return self._array


class _Scalars:
    """A column of one float64 scalar per row (component ``Scalars:scalars``); `values` should be
    contiguous (a strided view costs pyarrow a slow copy)."""

    __slots__ = ("_array",)

    def __init__(self, values: np.ndarray) -> None:
        n = len(values)
        if len(_offsets[0]) < n + 1:
            _offsets[0] = pa.array(np.arange(2 * n + 1, dtype=np.int32))
        offsets = _offsets[0].slice(0, n + 1)  # zero-copy
        self._array = pa.ListArray.from_arrays(offsets, pa.array(values, pa.float64()))

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return _SCALARS

    def as_arrow_array(self) -> pa.Array:
        return self._array


def index_columns(k: np.ndarray, t: np.ndarray) -> list[Index]:
    """The two timelines for rows with tick indices `k` and times `t` [s]."""
    tick = pa.array(np.rint(k).astype(np.int64), pa.int64())
    ns = np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64).view("timedelta64[ns]")
    return [Index("tick", tick), Index("sim_time", pa.array(ns, pa.duration("ns")))]


def rows_to_send(values: np.ndarray, prev: float | None) -> np.ndarray | None:
    """Mask of the rows of one series' batch that must be sent, or None when all of them must.

    A row is left out when it equals the row before it and the row after it; ``prev`` is the
    previous batch's last value of the series (None after a gap or at the start: then the first
    row is always sent). The last row of a batch is always sent (its successor is not known yet),
    so the newest value is in the recording at once. Rows are compared bit for bit (float64
    patterns), so −0.0 stays −0.0 and a run of one NaN is thinned like any other run.
    """
    n = len(values)
    if n == 0:
        return None
    bits = np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)
    same_prev = np.empty(n, dtype=bool)
    same_prev[0] = prev is not None and bits[0] == np.float64(prev).view(np.uint64)
    np.equal(bits[1:], bits[:-1], out=same_prev[1:])
    same_next = np.zeros(n, dtype=bool)
    same_next[:-1] = same_prev[1:]
    keep = ~(same_prev & same_next)
    return None if keep.all() else keep


def subset(index: list[Index], keep: np.ndarray) -> list[Index]:
    """The rows ``keep`` (bool mask) of every timeline column of ``index``."""
    mask = pa.array(keep, pa.bool_())
    return [Index(ix.timeline_name(), ix.as_arrow_array().filter(mask)) for ix in index]


def send_scalars(rec: rr.RecordingStream, path: str, index: list[Index], values: np.ndarray) -> None:
    """Send one scalar per row of `index` to entity `path` (``Scalars``)."""
    rr.send_columns(path, indexes=index, columns=[_Scalars(values)], recording=rec)  # type: ignore[list-item]


def send_texts(rec: rr.RecordingStream, path: str, index: list[Index], texts: Sequence[str],
               levels: Sequence[str]) -> None:
    """Send one ``TextLog`` line per row of `index` to entity `path`."""
    rr.send_columns(path, indexes=index, columns=rr.TextLog.columns(text=list(texts), level=list(levels)),
                    recording=rec)


PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127)]


class ColorPicker:
    """Distinct colours within one plot: the fixed COLORS first, then the palette in order."""

    def __init__(self) -> None:
        from viz.blueprint import plot_of

        self._plot_of = plot_of
        self._used: dict[str, list[tuple[int, int, int]]] = {}
        self._fixed: dict[str, list[tuple[int, int, int]]] = {}
        for p, c in COLORS.items():
            self._fixed.setdefault(plot_of(p), []).append(c)

    def pick(self, path: str) -> tuple[int, int, int]:
        plot = self._plot_of(path)
        used = self._used.setdefault(plot, [])
        fixed = self._fixed.get(plot, [])
        color = COLORS.get(path) or next((c for c in PALETTE if c not in used and c not in fixed),
                                         PALETTE[len(used) % len(PALETTE)])
        used.append(color)
        return color


def log_series_style(
    rec: rr.RecordingStream, series: Series, color: tuple[int, int, int] | None = None
) -> None:
    """Static ``SeriesLines`` for one series: legend name with unit, colour, zoom-out aggregation."""
    agg, interp = _STYLE[series.style]
    kwargs: dict[str, object] = {"names": series.label}
    if agg is not None:
        kwargs["aggregation_policy"] = agg
    if interp is not None:
        kwargs["interpolation_mode"] = interp
    if color is not None or series.path in COLORS:
        kwargs["colors"] = [color or COLORS[series.path]]
    if not series.visible:
        kwargs["visible_series"] = [False]
    rec.log(series.path, rr.SeriesLines(**kwargs), static=True)  # type: ignore[arg-type]
