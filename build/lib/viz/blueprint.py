"""Default viewer layout for a run: speed and currents on top, internals and timing below.

Live: every plot shows a moving window of `window_s` seconds ending at the time cursor (the
cursor follows the newest data while the viewer is in "follow" mode). Saved recording: the whole
run. The viz process sends the live layout first and the whole-run layout at the end of the run,
so the recording.rrd opens on the whole run (the last activated blueprint wins).
"""

from __future__ import annotations

import rerun.blueprint as rrb

__all__ = ["PLOT_ORIGINS", "TICKS_PER_S", "plot_of", "run_blueprint"]

PLOT_ORIGINS = ("/speed", "/currents", "/controller", "/timing/plant", "/timing/ctrl", "/timing/misses",
                "/voltages", "/load", "/bus/raw", "/bus", "/plant")
"""Origins of the time-series plots of `run_blueprint` (more specific first)."""


def plot_of(path: str) -> str:
    """The origin of the plot that shows entity `path` ("" if none)."""
    return next((o for o in PLOT_ORIGINS if path == o or path.startswith(o + "/")), "")

TICKS_PER_S = 10_000  # Ts = 100 µs


def _window(window_s: float | None) -> list[rrb.VisibleTimeRange] | None:
    if window_s is None:
        return None
    return [
        rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
                             end=rrb.TimeRangeBoundary.cursor_relative()),
        rrb.VisibleTimeRange("tick", start=rrb.TimeRangeBoundary.cursor_relative(
            seq=-round(window_s * TICKS_PER_S)), end=rrb.TimeRangeBoundary.cursor_relative()),
    ]


def _plot(name: str, origin: str, window: list[rrb.VisibleTimeRange] | None,
          contents: list[str] | None = None) -> rrb.TimeSeriesView:
    kwargs: dict[str, object] = {"name": name, "origin": origin}
    if contents is not None:
        kwargs["contents"] = contents
    if window is not None:
        kwargs["time_ranges"] = window
    return rrb.TimeSeriesView(**kwargs)  # type: ignore[arg-type]


_NO_CLOCK = ["+ $origin/**", "- $origin/clock/**"]  # absolute clock readings (µs since T0) are not plotted


def run_blueprint(*, live: bool, window_s: float = 0.5, title: str | None = None) -> rrb.Blueprint:
    """The layout of one run; `live` selects the moving `window_s` window instead of the whole run."""
    w = _window(window_s if live else None)
    top = rrb.Horizontal(
        _plot("Speed [rad/s]", "/speed", w),
        _plot("Currents [A]", "/currents", w),
        name=title,
    )
    bottom = rrb.Horizontal(
        _plot("Controller internals", "/controller", w),
        rrb.Tabs(
            _plot("Plant timing [µs]", "/timing/plant", w, contents=_NO_CLOCK),
            _plot("Controller timing [µs]", "/timing/ctrl", w, contents=_NO_CLOCK),
            _plot("Misses [counts]", "/timing/misses", w),
            name="Timing",
        ),
        rrb.Tabs(
            _plot("Voltages [V]", "/voltages", w),
            _plot("Load [N·m]", "/load", w, contents=["+ $origin/**", "- $origin/raw/**"]),
            _plot("Bus [frames/s, %, counts]", "/bus", w, contents=["+ $origin/**", "- /bus/raw/**"]),
            _plot("Plant state", "/plant", w),
            _plot("Raw bus integers [LSB]", "/bus/raw", w),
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
