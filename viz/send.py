"""Fast wrappers around ``RecordingStream.send_columns`` for scalar series and text logs.

``rr.Scalars.columns(...)`` and ``rr.TimeColumn(...)`` re-validate and re-convert on every call
(~70 and ~40 µs each); a comparison sends one entity per signal and run with the same index, so
the index arrays are built once per batch and the scalar column is built straight as the Arrow
list array Rerun expects. Both objects implement the public ``TimeColumnLike`` / component-column
protocol that ``send_columns`` consumes (``timeline_name``/``as_arrow_array`` and
``component_descriptor``/``as_arrow_array``).

Timelines: ``tick`` (sequence, from column ``k``) and ``sim_time`` (duration, from ``t`` in s).
Used for the comparison recordings (viz/multi.py) and the event log; a run's ring series are
stored by viz/layout.py.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import rerun as rr

from viz.entities import Series

__all__ = ["ColorPicker", "Index", "index_columns", "log_series_style", "send_scalars", "send_texts"]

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
