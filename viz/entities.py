"""Which series a ring's columns become, where they are plotted, and how they are drawn.

The declarations are telemetry/signals.py's (one per signal: series path, legend with unit, style).
Columns a ring has beyond them go under ``/controller/<name>`` (under ``/controller/<role>/<name>``
if that path is already taken). ``k`` and ``t`` are the timeline (``sim_time``), not series;
signals declared ``recorded=False`` (absolute clocks) stay in signals.parquet only. Where a series
is stored in the recording is viz/layout.py's job.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from telemetry.signals import Style, signal

__all__ = ["ESO_DISTURBANCE", "PLOT_ORIGINS", "Series", "map_columns", "plot_of", "ring_role"]

PLOT_ORIGINS = ("/speed", "/currents", "/controller", "/timing/plant", "/timing/ctrl", "/timing/misses",
                "/voltages", "/load", "/bus/raw", "/bus", "/plant")
"""Origins of the time-series plots of viz/blueprint.py's `run_blueprint` (more specific first)."""


def plot_of(path: str) -> str:
    """The origin of the plot that shows the series at `path` ("" if none)."""
    return next((o for o in PLOT_ORIGINS if path == o or path.startswith(o + "/")), "")


ESO_DISTURBANCE = "eso_d"
"""The controller's raw ESO disturbance estimate d̂ [rad/s²]: with the run's inertia the viz shows
T̂_L = −J·d̂ [N·m] against T_L (viz/derived.py)."""


@dataclass(frozen=True)
class Series:
    """One ring column shown as one scalar series."""

    column: str  # the ring column it comes from
    path: str  # series path: its plot (plot_of) and its name in readers
    label: str  # legend, with its unit
    style: Style = "line"
    visible: bool = True
    integer: bool = False  # integer by construction: stored as int32


Role = Literal["plant", "ctrl", "other"]


def ring_role(ring_name: str, columns: tuple[str, ...] | list[str]) -> Role:
    """Role of a ring from its name suffix (``-plant``, ``-ctrl``), else from its columns."""
    low = ring_name.lower()
    if low.endswith(("-plant", "_plant")):
        return "plant"
    if low.endswith(("-ctrl", "_ctrl", "-controller")):
        return "ctrl"
    cols = set(columns)
    if "w_ref" in cols or "iq_ref" in cols:
        return "ctrl"
    if "w" in cols and "i_q" in cols:
        return "plant"
    return "other"


def map_columns(
    role: Role, columns: tuple[str, ...] | list[str], taken: set[str] | None = None, *,
    torque_from_eso: bool = False,
) -> list[Series]:
    """Series for every column of a ring of `role` except the timelines ``k`` and ``t``.

    `taken` (updated in place) holds series paths already used by other rings, so that two rings
    never share a path. `torque_from_eso`: the caller derives T̂_L [N·m] from the raw ESO estimate
    (viz/derived.py), which is then not recorded itself; without it the raw one [rad/s²] is
    plotted under /load.
    """
    taken = set() if taken is None else taken
    out: list[Series] = []
    for c in columns:
        if c in ("k", "t"):
            continue
        decl = signal(role, c)
        integer = False
        if decl is not None and decl.path is not None:
            if not decl.recorded or (c == ESO_DISTURBANCE and torque_from_eso):
                continue
            path, label, style, visible, integer = decl.path, decl.legend, decl.style, decl.visible, decl.integer
            if c == ESO_DISTURBANCE:
                path = "/load/eso_raw"
        else:
            path, label, style, visible = f"/controller/{c}", c, "line", True
        if path in taken:
            path = f"/controller/{role}/{c}" if path.startswith("/controller/") else f"{path}/{role}"
        n = 2
        base = path
        while path in taken:
            path = f"{base}_{n}"
            n += 1
        taken.add(path)
        out.append(Series(c, path, label, style, visible, integer))
    return out
