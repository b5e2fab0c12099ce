"""Bus load of the recorded traffic on a nominal CAN bit rate (worst-case bit stuffing).

Classical CAN (Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN) schedulability
analysis: Refuted, revisited and revised", Real-Time Systems 35(3), 2007, eq. 1), including the
3-bit interframe space, for a payload of n bytes::

    standard (11-bit) ID:  47 + 8n + floor((34 + 8n - 1) / 4)   bits   (8 bytes: 135, 111 unstuffed)
    extended (29-bit) ID:  67 + 8n + floor((54 + 8n - 1) / 4)   bits

CAN FD (frame format of ISO 11898-1:2015, worst-case dynamic stuffing counted the same way as
above; a derivation, stated here so it can be checked)::

    nominal-rate bits  A = 17 + floor((17 - 1) / 4) + 13
        17: SOF, 11-bit ID, RRS, IDE, FDF, res, BRS (up to the BRS sample point), with up to 4
        stuff bits; 13: CRC delimiter, ACK slot, ACK delimiter, 7 EOF, 3 IFS.
        (29-bit ID: 36 + floor((36 - 1) / 4) + 13.)
    data-rate bits     D = 5 + 8n + S_dyn + 4 + CRC + F
        ESI + 4-bit DLC + payload; S_dyn = floor((17 + 5 + 8n - 1) / 4) - floor((17 - 1) / 4)
        dynamic stuff bits of the data phase; 4-bit stuff count; CRC = 17 bits (n <= 16) or 21
        (n > 16); F = ceil((4 + CRC) / 4) fixed stuff bits (6 or 7).
    frame time = A / nominal_bitrate + D / data_bitrate

(8-byte FD frame: A = 34, D = 113; 147 bits when both rates are equal.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping

__all__ = ["bus_load", "classical_frame_bits", "fd_frame_bits", "frame_time_s"]

_FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def classical_frame_bits(n_bytes: int, *, extended: bool = False, stuffing: bool = True) -> int:
    """Bits on the wire of a classical CAN data frame with ``n_bytes`` (0–8) of payload."""
    if not 0 <= n_bytes <= 8:
        raise ValueError(f"classical CAN payload must be 0..8 bytes, got {n_bytes}")
    g = 54 if extended else 34  # bits exposed to stuffing before the payload
    bits = g + 13 + 8 * n_bytes
    if stuffing:
        bits += (g + 8 * n_bytes - 1) // 4
    return bits


def fd_frame_bits(n_bytes: int, *, extended: bool = False, stuffing: bool = True) -> tuple[int, int]:
    """(nominal-rate bits, data-rate bits) of a CAN FD frame with ``n_bytes`` of payload.

    ``n_bytes`` is rounded up to the next valid FD length (0–8, 12, 16, 20, 24, 32, 48, 64).
    """
    if not 0 <= n_bytes <= 64:
        raise ValueError(f"CAN FD payload must be 0..64 bytes, got {n_bytes}")
    n = next(v for v in _FD_LENGTHS if v >= n_bytes)
    arb = 36 if extended else 17  # SOF .. BRS
    tail = 13  # CRC delimiter, ACK slot, ACK delimiter, EOF, IFS
    dyn_data = 5 + 8 * n  # ESI, DLC, payload
    crc = 17 if n <= 16 else 21
    fixed = math.ceil((4 + crc) / 4)
    a = arb + tail
    d = dyn_data + 4 + crc + fixed
    if stuffing:
        s_arb = (arb - 1) // 4
        s_all = (arb + dyn_data - 1) // 4
        a += s_arb
        d += s_all - s_arb
    return a, d


def frame_time_s(
    n_bytes: int,
    *,
    bitrate: float = 1e6,
    fd: bool = False,
    data_bitrate: float | None = None,
    extended: bool = False,
    stuffing: bool = True,
) -> float:
    """Transmission time of one frame in seconds."""
    if fd:
        a, d = fd_frame_bits(n_bytes, extended=extended, stuffing=stuffing)
        return a / bitrate + d / (data_bitrate or bitrate)
    return classical_frame_bits(n_bytes, extended=extended, stuffing=stuffing) / bitrate


def bus_load(
    counts_by_id: Mapping[int, int],
    dlc_by_id: Mapping[int, int],
    duration_s: float,
    bitrate: float = 1e6,
    fd: bool = False,
    *,
    data_bitrate: float | None = None,
    stuffing: bool = True,
) -> dict:
    """Frames/s, bits/s and busy fraction per ID and in total.

    :param counts_by_id: frames seen per arbitration ID over ``duration_s``.
    :param dlc_by_id: payload bytes per ID (IDs > 0x7FF are taken as 29-bit extended IDs).
    :param bitrate: nominal (arbitration) bit rate, bit/s.
    :param fd: CAN FD frames; ``data_bitrate`` (bit/s) is the data-phase rate (default: nominal).
    :returns: ``{"per_id": {id: {frames_per_s, bits_per_frame, frame_time_s, bits_per_s, load}},
        "frames_per_s", "bits_per_s", "load" (fraction of bus time), "load_percent",
        "overloaded" (load > 100 %), "bitrate", "data_bitrate", "fd", "stuffing", "duration_s"}``.
        For FD, ``bits_per_s`` counts bits at both rates; ``load`` is the time-based figure.
    """
    if duration_s <= 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    if bitrate <= 0 or (data_bitrate is not None and data_bitrate <= 0):
        raise ValueError("bit rates must be > 0")
    dbr = (data_bitrate or bitrate) if fd else None
    per_id: dict[int, dict[str, float]] = {}
    tot_fps = tot_bps = tot_load = 0.0
    for fid, count in sorted(counts_by_id.items()):
        if fid not in dlc_by_id:
            raise ValueError(f"no DLC given for ID 0x{fid:X}")
        n = int(dlc_by_id[fid])
        ext = fid > 0x7FF
        if fd:
            a, d = fd_frame_bits(n, extended=ext, stuffing=stuffing)
            bits = a + d
        else:
            bits = classical_frame_bits(n, extended=ext, stuffing=stuffing)
        t_frame = frame_time_s(n, bitrate=bitrate, fd=fd, data_bitrate=dbr, extended=ext, stuffing=stuffing)
        fps = count / duration_s
        per_id[fid] = {
            "frames_per_s": fps,
            "bits_per_frame": bits,
            "frame_time_s": t_frame,
            "bits_per_s": fps * bits,
            "load": fps * t_frame,
        }
        tot_fps += fps
        tot_bps += fps * bits
        tot_load += fps * t_frame
    return {
        "per_id": per_id,
        "frames_per_s": tot_fps,
        "bits_per_s": tot_bps,
        "load": tot_load,
        "load_percent": 100.0 * tot_load,
        "overloaded": tot_load > 1.0,
        "bitrate": bitrate,
        "data_bitrate": dbr,
        "fd": fd,
        "stuffing": stuffing,
        "duration_s": duration_s,
    }
