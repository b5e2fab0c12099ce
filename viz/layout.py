"""How one ring's series are stored in the recording: one entity per ring, one struct per row.

Every series of a ring is a field of one component, a struct per row, on the ring's entity
(``/plant``, ``/controller``, else ``/rings/<name>``), indexed by the one timeline ``sim_time``
(t_k = k·Ts as a duration; the tick k = sim_time / Ts, and Ts is in the manifest). The per-batch
bus rates are a second struct component with a row per batch. A field holds float64, or int32 for
the series that are integers by construction (counters, ticks, flags and states, raw bus
integers).

Why this shape: Rerun stores a row id, the index and a list offset for every row of every
component; one shared row per tick pays them once instead of once per series. The rrd's LZ4
compresses each struct field as its own buffer, so a field that rarely changes costs almost
nothing without leaving rows out, and every tick reads back exactly. The viewer plots a field
through a ``SeriesLines`` visualizer whose ``Scalars:scalars`` input is mapped to
``<component>`` with the selector ``.<field>`` (viz/blueprint.py).

The manifest (a static JSON string, component ``pmsm_hil:manifest`` on the entity) lists each
field's series path, legend and style, so that readers (viz/rrd_read.py) name the fields by
series path.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import rerun as rr

from viz.entities import Role, Series
from viz.send import SIM_TIME, Column, sim_time_index, unit_lists

__all__ = ["MANIFEST", "RecordedSeries", "RingLayout", "entity_of", "field_of"]

MANIFEST = "pmsm_hil:manifest"
_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1  # a tick counter reaches it after 59 h at 10 kHz
_ENTITIES = {"plant": "/plant", "ctrl": "/controller"}


def entity_of(role: Role, ring_name: str) -> str:
    """The entity of a ring of `role` (``/plant``, ``/controller``, else ``/rings/<name>``)."""
    return _ENTITIES.get(role) or "/rings/" + (re.sub(r"[^A-Za-z0-9_-]+", "_", ring_name).strip("_") or "ring")


def field_of(path: str) -> str:
    """The struct field of the series at `path`: the path without its leading ``/``, ``/`` → ``__``."""
    return path.strip("/").replace("/", "__")


@dataclass(frozen=True)
class RecordedSeries:
    """One series as stored: entity, component, struct field, and how it is drawn."""

    series: Series
    entity: str
    component: str
    field: str


class _Struct:
    """The fields of one struct component: names, and which are int32."""

    def __init__(self, component: str, series: list[Series]) -> None:
        self.component = component
        self.descriptor = rr.ComponentDescriptor(component)
        self.series = series
        self.fields = [field_of(s.path) for s in series]
        self.integer = [s.integer for s in series]
        self.inexact = 0  # values of integer fields that were not integers or beyond int32 (stored rounded, clipped)

    def column(self, values: list[np.ndarray]) -> Column:
        arrays = []
        for v, integer in zip(values, self.integer, strict=True):
            if integer:
                r = np.clip(np.rint(np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0)), _I32_MIN, _I32_MAX)
                self.inexact += int(np.count_nonzero(r != v))
                arrays.append(pa.array(r.astype(np.int32)))
            else:
                arrays.append(pa.array(v, pa.float64()))
        return Column(self.descriptor, unit_lists(pa.StructArray.from_arrays(arrays, self.fields)))


class RingLayout:
    """The recording layout of one ring: its entity, its series struct and its bus-rate struct."""

    def __init__(self, role: Role, ring_name: str, series: list[Series], rates: list[Series],
                 period_s: float) -> None:
        """`series`: one value per ring row each; `rates`: one value per batch each (may be empty)."""
        self.entity = entity_of(role, ring_name)
        prefix = {"ctrl": "controller"}.get(role, role)
        self.signals = _Struct(f"{prefix}:signals", series)
        self.rates = _Struct(f"{prefix}:bus_rates", rates)
        self.period_ns = round(period_s * 1e9)
        fields = self.signals.fields + self.rates.fields
        if len(set(fields)) != len(fields):
            raise ValueError(f"ring {ring_name!r}: two series share a field: {fields}")

    def recorded(self) -> list[RecordedSeries]:
        """Every series of this ring as stored, signals first."""
        return [RecordedSeries(s, self.entity, st.component, f)
                for st in (self.signals, self.rates) for s, f in zip(st.series, st.fields, strict=True)]

    def manifest(self) -> str:
        """The JSON manifest: period and, per component, each field's series path, legend, style."""
        return json.dumps({
            "period_ns": self.period_ns,
            "timeline": SIM_TIME,
            "components": {st.component: [{"field": f, "path": s.path, "label": s.label, "style": s.style,
                                           "integer": s.integer} for s, f in zip(st.series, st.fields, strict=True)]
                           for st in (self.signals, self.rates) if st.series},
        }, ensure_ascii=False)

    def log_manifest(self, rec: rr.RecordingStream) -> None:
        """Log the manifest as static data of the entity."""
        rec.log(self.entity, rr.DynamicArchetype("pmsm_hil", components={"manifest": [self.manifest()]}),
                static=True)

    def send_signals(self, rec: rr.RecordingStream, t_s: np.ndarray, values: list[np.ndarray]) -> None:
        """One row per element of `t_s` [s]: `values` holds one array per series, in order."""
        if self.signals.series and len(t_s):
            rr.send_columns(self.entity, indexes=[sim_time_index(t_s)], columns=[self.signals.column(values)],  # type: ignore[list-item]
                            recording=rec)

    def send_rates(self, rec: rr.RecordingStream, t_s: float, values: list[float]) -> None:
        """One row of bus rates at time `t_s` [s], one value per rate series, in order."""
        if self.rates.series:
            rr.send_columns(self.entity, indexes=[sim_time_index(np.array([t_s]))],  # type: ignore[list-item]
                            columns=[self.rates.column([np.array([v], dtype=np.float64) for v in values])],
                            recording=rec)
