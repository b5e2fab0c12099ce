"""Read a .rrd back with Rerun's own reader (``rerun.chunk.RrdReader``), for tests and tools.

    read_scalars(path)  -> {series: (tick int64 array, values float64 array)}   (rows as stored)
    latest_at(ticks, values, at) -> the value of a series at every tick of ``at``
    read_texts(path)    -> {entity_path: (tick array, [text], [level])}
    read_labels(path)   -> {series: legend name}
    blueprint_count(path) -> number of blueprint stores in the file

A series is named by its series path when it is a field of a ring's struct component (the
entity's manifest says which, viz/layout.py; its ``tick`` is sim_time / Ts), and by its entity
path when it is a ``Scalars`` entity of its own (comparison recordings, viz/multi.py).

Chunks are streamed (works on files with or without the footer/manifest); rows of one entity are
concatenated and ordered by the chosen sequence timeline (``tick`` by default).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

if TYPE_CHECKING:
    from rerun.chunk import Chunk

__all__ = ["blueprint_count", "latest_at", "read_labels", "read_scalars", "read_texts"]

_SCALARS = "Scalars:scalars"
_MANIFEST = "pmsm_hil:manifest"
_TEXT = "TextLog:text"
_LEVEL = "TextLog:level"
_NAMES = "SeriesLines:names"


def _chunks(path: str | Path) -> Iterable[Chunk]:
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no recording at {p}")
    return RrdReader(p).stream()


def _flat_single(col: pa.ChunkedArray | pa.Array, what: str) -> np.ndarray:
    """A list<double> column with one value per row -> float64 array."""
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    lengths = arr.value_lengths().to_numpy(zero_copy_only=False)
    if not np.all(lengths == 1):
        raise ValueError(f"{what}: expected one scalar per row, got lengths {np.unique(lengths)}")
    return arr.flatten().to_numpy(zero_copy_only=False).astype(np.float64)


def _manifest(rb: pa.RecordBatch) -> dict | None:
    """The manifest (viz/layout.py RingLayout.manifest) a static chunk holds, if any."""
    return json.loads(rb.column(_MANIFEST).to_pylist()[-1][0]) if _MANIFEST in rb.schema.names else None


def _scan(path: str | Path) -> tuple[dict[str, dict], list[tuple[str, pa.RecordBatch]]]:
    """One pass over the file: (entity -> its manifest, [(entity, record batch) of each temporal chunk])."""
    found: dict[str, dict] = {}
    temporal: list[tuple[str, pa.RecordBatch]] = []
    for chunk in _chunks(path):
        rb = chunk.to_record_batch()
        if not chunk.is_static:
            temporal.append((chunk.entity_path, rb))
        elif (man := _manifest(rb)) is not None:
            found[chunk.entity_path] = man
    return found, temporal


def _index(rb: pa.RecordBatch, timeline: str, period_ns: int | None) -> np.ndarray | None:
    """The rows' index on `timeline` as int64 (``tick`` from sim_time / Ts for a ring entity)."""
    names = rb.schema.names
    if timeline in names:
        idx = rb.column(timeline).to_numpy(zero_copy_only=False)
    elif timeline == "tick" and period_ns and "sim_time" in names:
        ns = rb.column("sim_time").to_numpy(zero_copy_only=False).astype("timedelta64[ns]").astype(np.int64)
        ticks = np.rint(ns / period_ns).astype(np.int64)
        if not np.array_equal(ticks * period_ns, ns):
            raise ValueError(f"sim_time is not a whole number of periods of {period_ns} ns")
        return ticks
    else:
        return None
    if idx.dtype.kind == "m":
        idx = idx.astype("timedelta64[ns]").astype(np.int64)
    return idx.astype(np.int64)


def read_scalars(path: str | Path, timeline: str = "tick") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every series of the recording: (index on `timeline`, values), ordered by index."""
    layout, temporal = _scan(path)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for ent, rb in temporal:
        man = layout.get(ent)
        idx = _index(rb, timeline, man["period_ns"] if man else None)
        if idx is None:
            continue
        if _SCALARS in rb.schema.names:
            parts.setdefault(ent, []).append((idx, _flat_single(rb.column(_SCALARS), ent)))
        for component, fields in (man["components"] if man else {}).items():
            if component not in rb.schema.names:
                continue
            structs = rb.column(component)
            structs = structs.combine_chunks() if isinstance(structs, pa.ChunkedArray) else structs
            if not np.all(structs.value_lengths().to_numpy(zero_copy_only=False) == 1):
                raise ValueError(f"{ent} {component}: expected one struct per row")
            flat = structs.flatten()
            for f in fields:
                vals = flat.field(f["field"]).to_numpy(zero_copy_only=False).astype(np.float64)
                parts.setdefault(f["path"], []).append((idx, vals))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key, lst in parts.items():
        idx = np.concatenate([a for a, _ in lst])
        vals = np.concatenate([v for _, v in lst])
        order = np.argsort(idx, kind="stable")
        out[key] = (idx[order], vals[order])
    return out


def latest_at(ticks: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The series (``ticks`` ascending, ``values``) at every tick of ``at``: the value of its latest
    row at or before that tick (NaN before its first row): Rerun's latest-at semantics, with which
    its viewer reads a series at a time (a ring series has a row at every tick of its ring; a
    per-batch one, a bus rate, is read this way)."""
    pos = np.searchsorted(ticks, at, side="right") - 1
    out = np.full(len(at), np.nan)
    ok = pos >= 0
    out[ok] = values[pos[ok]]
    return out


def read_texts(
    path: str | Path, timeline: str = "tick"
) -> dict[str, tuple[np.ndarray, list[str], list[str]]]:
    """Every ``TextLog`` entity: (index on `timeline`, texts, levels), ordered by index."""
    parts: dict[str, list[tuple[np.ndarray, list[str], list[str]]]] = {}
    for chunk in _chunks(path):
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if chunk.is_static or _TEXT not in names or timeline not in names:
            continue
        idx = rb.column(timeline).to_numpy(zero_copy_only=False).astype(np.int64)
        texts = [x[0] if x else "" for x in rb.column(_TEXT).to_pylist()]
        levels = ([x[0] if x else "" for x in rb.column(_LEVEL).to_pylist()] if _LEVEL in names
                  else [""] * len(texts))
        parts.setdefault(chunk.entity_path, []).append((idx, texts, levels))
    out: dict[str, tuple[np.ndarray, list[str], list[str]]] = {}
    for ent, lst in parts.items():
        idx = np.concatenate([a for a, _, _ in lst])
        texts = [s for _, t, _ in lst for s in t]
        levels = [s for _, _, lv in lst for s in lv]
        order = np.argsort(idx, kind="stable")
        out[ent] = (idx[order], [texts[i] for i in order], [levels[i] for i in order])
    return out


def read_labels(path: str | Path) -> dict[str, str]:
    """Legend of every series: from the manifests, and the static ``SeriesLines`` names of entities."""
    out: dict[str, str] = {}
    for chunk in _chunks(path):
        if not chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if _NAMES in rb.schema.names:
            vals = rb.column(_NAMES).to_pylist()
            if vals and vals[-1]:
                out[chunk.entity_path] = vals[-1][0]
        if (man := _manifest(rb)) is not None:
            out.update({f["path"]: f["label"] for fields in man["components"].values() for f in fields})
    return out


def blueprint_count(path: str | Path) -> int:
    """Number of blueprint stores in the file (a recording sent with rr.send_blueprint has >= 1)."""
    from rerun.chunk import RrdReader

    return len(RrdReader(Path(path)).blueprints())
