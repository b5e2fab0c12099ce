"""Where each ring column goes in the Rerun entity tree, and how it is drawn.

The declarations are viz/signals.py's (one per signal: entity path, legend with unit, style).
Columns a ring has beyond them go under ``/controller/<name>`` (under ``/controller/<role>/<name>``
if that path is already taken). ``k`` and ``t`` are the timelines (``tick`` and ``sim_time``),
not series.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from viz.signals import Style, signal

__all__ = ["ESO_DISTURBANCE", "Series", "map_columns", "ring_role"]

ESO_DISTURBANCE = "eso_d"
"""The controller's raw ESO disturbance estimate d̂ [rad/s²]: with the run's inertia the viz shows
T̂_L = −J·d̂ [N·m] against T_L (viz/derived.py)."""


@dataclass(frozen=True)
class Series:
    """One ring column shown as one scalar series."""

    column: str
    path: str
    label: str
    style: Style = "line"
    visible: bool = True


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

    `taken` (updated in place) holds entity paths already used by other rings, so that two rings
    never write the same path. `torque_from_eso`: the caller derives T̂_L [N·m] from the raw ESO
    estimate (viz/derived.py); without it the raw one [rad/s²] is plotted under /load.
    """
    taken = set() if taken is None else taken
    out: list[Series] = []
    for c in columns:
        if c in ("k", "t"):
            continue
        decl = signal(role, c)
        if decl is not None and decl.path is not None:
            path, label, style, visible = decl.path, decl.legend, decl.style, decl.visible
            if c == ESO_DISTURBANCE and not torque_from_eso:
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
        out.append(Series(c, path, label, style, visible))
    return out
