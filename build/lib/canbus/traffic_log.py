"""Bus traffic of a run → a log file any CAN tool opens (.blf default, .asc, candump .log).

The plant records every frame it sends or receives into a numpy structured array of
:data:`FRAME_DTYPE`; :func:`write_traffic` writes it with python-can's own writers
(``can.Logger`` picks BLFWriter / ASCWriter / CanutilsLogWriter by suffix), with the channel and
the direction (``is_rx``) of every frame set, so Vector tools, ``candump``-style tools, python-can
and cantools can read it back and decode it with ``canbus/pmsm_hil.dbc``.
"""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np

__all__ = ["FRAME_DTYPE", "SUFFIXES", "read_traffic", "write_traffic"]

#: One bus frame as the plant records it: ``t`` s since T0, ``id`` (11-bit; > 0x7FF means a
#: 29-bit extended ID), ``dlc`` payload length in bytes, ``data`` (8 bytes, zero-padded), ``rx``
#: 1 = received by the plant, 0 = sent by the plant.
FRAME_DTYPE = np.dtype([("t", "<f8"), ("id", "<u4"), ("dlc", "u1"), ("data", "u1", (8,)), ("rx", "u1")])

SUFFIXES = (".blf", ".asc", ".log")


def write_traffic(
    path: str | Path,
    frames: np.ndarray,
    *,
    t0_wall: float = 0.0,
    channel: int | str = 0,
) -> int:
    """Write ``frames`` (an array of :data:`FRAME_DTYPE`) to ``path``; returns the frame count.

    :param path: ``.blf`` (binary, Vector), ``.asc`` (text, Vector) or ``.log`` (candump -l).
    :param t0_wall: wall-clock time (Unix s) of T0; each frame is stamped ``t0_wall + t``.
    :param channel: channel recorded with each frame (python-can convention: BLF/ASC write
        integer ``n`` as channel ``n + 1``; candump logs write e.g. ``"vcan0"`` or ``can<n>``).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"traffic log {path}: suffix must be one of {', '.join(SUFFIXES)}, got {suffix!r}")
    frames = np.asarray(frames)
    missing = [n for n in FRAME_DTYPE.names if frames.dtype.names is None or n not in frames.dtype.names]
    if missing:
        raise ValueError(f"traffic log {path}: frames lack field(s) {', '.join(missing)} of FRAME_DTYPE")
    frames = frames[np.argsort(frames["t"], kind="stable")]
    ts = (float(t0_wall) + frames["t"].astype(np.float64)).tolist()
    ids = frames["id"].tolist()
    dlcs = np.minimum(frames["dlc"], 8).tolist()
    rxs = frames["rx"].tolist()
    raw = np.ascontiguousarray(frames["data"], dtype=np.uint8).tobytes()
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = can.Logger(str(path))
    try:
        for i, (t, fid, dlc, rx) in enumerate(zip(ts, ids, dlcs, rxs, strict=True)):
            writer.on_message_received(
                can.Message(
                    timestamp=t,
                    arbitration_id=fid,
                    is_extended_id=fid > 0x7FF,
                    dlc=dlc,
                    data=raw[8 * i : 8 * i + dlc],
                    is_rx=bool(rx),
                    channel=channel,
                )
            )
    finally:
        writer.stop()
    return len(ts)


def read_traffic(path: str | Path, *, t0_wall: float = 0.0) -> np.ndarray:
    """Read a log written by :func:`write_traffic` (or any python-can readable log) back."""
    rows = []
    for msg in can.LogReader(str(path)):
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        data = bytes(msg.data)[:8].ljust(8, b"\0")
        dlc = min(msg.dlc, 8)
        rows.append((msg.timestamp - t0_wall, msg.arbitration_id, dlc, tuple(data), int(msg.is_rx)))
    return np.array(rows, dtype=FRAME_DTYPE)
