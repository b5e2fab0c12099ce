"""Fast wrappers around ``RecordingStream.send_columns`` for scalar series and text logs.

``rr.Scalars.columns(...)`` and ``rr.TimeColumn(...)`` re-validate and re-convert on every call
(~70 and ~40 µs each); a comparison sends one entity per signal and run with the same index, so
the index arrays are built once per batch and the scalar column is built straight as the Arrow
list array Rerun expects. Both objects implement the public ``TimeColumnLike`` / component-column
protocol that ``send_columns`` consumes (``timeline_name``/``as_arrow_array`` and
``component_descriptor``/``as_arrow_array``).

Timelines: ``tick`` (sequence, from column ``k``) and ``sim_time`` (duration, from ``t`` in s).
Used for the comparison recordings (viz/multi.py) and the event log; a run's ring series are
stored by viz/layout.py with the same column, list and timeline builders.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import rerun as rr

from viz.entities import Series, plot_of

__all__ = [
    "ColorPicker",
    "Column",
    "Index",
    "index_columns",
    "log_series_style",
    "send_scalars",
    "send_texts",
    "series_lines",
    "sim_time_index",
    "unit_lists",
]

_SCALARS = rr.Scalars.descriptor_scalars()
SIM_TIME = "sim_time"  # the duration timeline of every recording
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


class Column:
    """One component column (``component_descriptor`` / ``as_arrow_array``) for ``rr.send_columns``."""

    __slots__ = ("_array", "_descriptor")

    def __init__(self, descriptor: rr.ComponentDescriptor, array: pa.Array) -> None:
        self._descriptor = descriptor
        self._array = array

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self._descriptor

    def as_arrow_array(self) -> pa.Array:
        return self._array


def unit_lists(values: pa.Array) -> pa.ListArray:
    """`values` as a list array of one element per row (Rerun's component column shape)."""
    n = len(values)
    if len(_offsets[0]) < n + 1:
        _offsets[0] = pa.array(np.arange(2 * n + 1, dtype=np.int32))
    return pa.ListArray.from_arrays(_offsets[0].slice(0, n + 1), values)  # the offsets: zero-copy


def _scalars(values: np.ndarray) -> Column:
    """A column of one float64 scalar per row (``Scalars:scalars``); `values` should be contiguous
    (a strided view costs pyarrow a slow copy)."""
    return Column(_SCALARS, unit_lists(pa.array(values, pa.float64())))


def sim_time_index(t: np.ndarray) -> Index:
    """The ``sim_time`` timeline (a duration, ns) for rows at times `t` [s]."""
    ns = np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64).view("timedelta64[ns]")
    return Index(SIM_TIME, pa.array(ns, pa.duration("ns")))


def index_columns(k: np.ndarray, t: np.ndarray) -> list[Index]:
    """The two timelines for rows with tick indices `k` and times `t` [s]."""
    return [Index("tick", pa.array(np.rint(k).astype(np.int64), pa.int64())), sim_time_index(t)]


def send_scalars(rec: rr.RecordingStream, path: str, index: list[Index], values: np.ndarray) -> None:
    """Send one scalar per row of `index` to entity `path` (``Scalars``)."""
    rr.send_columns(path, indexes=index, columns=[_scalars(values)], recording=rec)  # type: ignore[list-item]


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
        self._used: dict[str, list[tuple[int, int, int]]] = {}
        self._fixed: dict[str, list[tuple[int, int, int]]] = {}
        for p, c in COLORS.items():
            self._fixed.setdefault(plot_of(p), []).append(c)

    def pick(self, path: str) -> tuple[int, int, int]:
        plot = plot_of(path)
        used = self._used.setdefault(plot, [])
        fixed = self._fixed.get(plot, [])
        color = COLORS.get(path) or next((c for c in PALETTE if c not in used and c not in fixed),
                                         PALETTE[len(used) % len(PALETTE)])
        used.append(color)
        return color


def series_lines(series: Series, color: tuple[int, int, int] | None = None) -> rr.SeriesLines:
    """How one series is drawn: legend name with unit, colour, zoom-out aggregation, staircase."""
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
    return rr.SeriesLines(**kwargs)  # type: ignore[arg-type]


def log_series_style(
    rec: rr.RecordingStream, series: Series, color: tuple[int, int, int] | None = None
) -> None:
    """Static ``SeriesLines`` (:func:`series_lines`) for a series that is an entity of its own."""
    rec.log(series.path, series_lines(series, color), static=True)
