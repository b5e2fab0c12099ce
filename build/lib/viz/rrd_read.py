"""Read a .rrd back with Rerun's own reader (``rerun.chunk.RrdReader``), for tests and tools.

    read_scalars(path)  -> {entity_path: (tick int64 array, values float64 array)}   (rows as stored)
    latest_at(ticks, values, at) -> the value of a series at every tick of ``at``
    read_texts(path)    -> {entity_path: (tick array, [text], [level])}
    read_labels(path)   -> {entity_path: legend name}   (static SeriesLines names)
    blueprint_count(path) -> number of blueprint stores in the file

Chunks are streamed (works on files with or without the footer/manifest); rows of one entity are
concatenated and ordered by the chosen sequence timeline (``tick`` by default).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

if TYPE_CHECKING:
    from rerun.chunk import Chunk

__all__ = ["blueprint_count", "latest_at", "read_labels", "read_scalars", "read_texts"]

_SCALARS = "Scalars:scalars"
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


def read_scalars(path: str | Path, timeline: str = "tick") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every ``Scalars`` entity of the recording: (index on `timeline`, values), ordered by index."""
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in _chunks(path):
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if _SCALARS not in names or timeline not in names:
            continue
        idx = rb.column(timeline).to_numpy(zero_copy_only=False)
        if idx.dtype.kind == "m":
            idx = idx.astype("timedelta64[ns]").astype(np.int64)
        vals = _flat_single(rb.column(_SCALARS), chunk.entity_path)
        parts.setdefault(chunk.entity_path, []).append((idx.astype(np.int64), vals))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for ent, lst in parts.items():
        idx = np.concatenate([a for a, _ in lst])
        vals = np.concatenate([v for _, v in lst])
        order = np.argsort(idx, kind="stable")
        out[ent] = (idx[order], vals[order])
    return out


def latest_at(ticks: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The series (``ticks`` ascending, ``values``) at every tick of ``at``: the value of its latest
    row at or before that tick (NaN before its first row): Rerun's latest-at semantics, with which
    its viewer reads a series at a time; the viz thins series on that basis (viz.send.rows_to_send)."""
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
    """Legend name (static ``SeriesLines`` names) of every entity that has one."""
    out: dict[str, str] = {}
    for chunk in _chunks(path):
        if not chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if _NAMES in rb.schema.names:
            vals = rb.column(_NAMES).to_pylist()
            if vals and vals[-1]:
                out[chunk.entity_path] = vals[-1][0]
    return out


def blueprint_count(path: str | Path) -> int:
    """Number of blueprint stores in the file (a recording sent with rr.send_blueprint has >= 1)."""
    from rerun.chunk import RrdReader

    return len(RrdReader(Path(path)).blueprints())
