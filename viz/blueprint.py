"""Default viewer layout for a run: speed and currents on top, internals and timing below.

Each plot shows the series whose path is in its subtree (`plot_of`). A series is a field of its
ring's struct component (viz/layout.py), drawn by one ``SeriesLines`` visualizer whose
``Scalars:scalars`` input is mapped to that field; the visualizer carries the legend, the colour,
the zoom-out aggregation and the interpolation (a staircase for states and counters).

Live: every plot shows a moving window of `window_s` seconds ending at the time cursor (the
cursor follows the newest data while the viewer is in "follow" mode). Saved recording: the whole
run. The viz process sends the live layout first and the whole-run layout at the end of the run,
so the recording.rrd opens on the whole run (the last activated blueprint wins).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import rerun.blueprint as rrb
from rerun.blueprint.encodings import ComponentSourceKind, VisualizerComponentMapping

from viz.entities import PLOT_ORIGINS, plot_of

if TYPE_CHECKING:
    from viz.layout import RecordedSeries

__all__ = ["PLOT_ORIGINS", "plot_of", "run_blueprint", "visualizer"]

def _window(window_s: float | None) -> list[rrb.VisibleTimeRange] | None:
    if window_s is None:
        return None
    return [
        rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
                             end=rrb.TimeRangeBoundary.cursor_relative()),
    ]


def visualizer(rs: RecordedSeries, color: tuple[int, int, int] | None = None) -> object:
    """The ``SeriesLines`` visualizer that draws one recorded series (a struct field)."""
    from viz.send import series_lines

    return series_lines(rs.series, color).visualizer(mappings=[VisualizerComponentMapping(  # type: ignore[arg-type]
        target="Scalars:scalars", source_kind=ComponentSourceKind.SourceComponent,
        source_component=rs.component, selector=f".{rs.field}")])


def _plot(name: str, origin: str, window: list[rrb.VisibleTimeRange] | None,
          series: Sequence[RecordedSeries], colors: dict[str, tuple[int, int, int]]) -> rrb.TimeSeriesView:
    """The plot of the series whose path is in `origin`'s subtree (and in no more specific plot)."""
    mine = [rs for rs in series if plot_of(rs.series.path) == origin]
    overrides: dict[str, list[object]] = {}
    for rs in mine:
        overrides.setdefault(rs.entity, []).append(visualizer(rs, colors.get(rs.series.path)))
    kwargs: dict[str, object] = {"name": name, "origin": "/", "contents": list(overrides) or ["- /**"],
                                 "overrides": overrides}
    if window is not None:
        kwargs["time_ranges"] = window
    return rrb.TimeSeriesView(**kwargs)  # type: ignore[arg-type]


def run_blueprint(series: Sequence[RecordedSeries], *, live: bool, window_s: float = 0.5, title: str | None = None,
                  colors: dict[str, tuple[int, int, int]] | None = None) -> rrb.Blueprint:
    """The layout of one run's `series`; `live` selects the moving `window_s` window instead of the
    whole run; `colors`: series path -> colour."""
    w = _window(window_s if live else None)
    c = colors or {}

    def plot(name: str, origin: str) -> rrb.TimeSeriesView:
        return _plot(name, origin, w, series, c)

    top = rrb.Horizontal(plot("Speed [rad/s]", "/speed"), plot("Currents [A]", "/currents"), name=title)
    bottom = rrb.Horizontal(
        plot("Controller internals", "/controller"),
        rrb.Tabs(
            plot("Plant timing [µs]", "/timing/plant"),
            plot("Controller timing [µs]", "/timing/ctrl"),
            plot("Misses [counts]", "/timing/misses"),
            name="Timing",
        ),
        rrb.Tabs(
            plot("Voltages [V]", "/voltages"),
            plot("Load [N·m]", "/load"),
            plot("Bus [frames/s, %, counts]", "/bus"),
            plot("Plant state", "/plant"),
            plot("Raw bus integers [LSB]", "/bus/raw"),
            name="Plant and bus",
        ),
        rrb.TextLogView(name="Events", origin="/events", columns=rrb.TextLogColumns(
            timeline_columns=["sim_time"], text_log_columns=["loglevel", "body"])),
        column_shares=[3, 3, 3, 3],
    )
    return rrb.Blueprint(
        rrb.Vertical(top, bottom, row_shares=[3, 2]),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
