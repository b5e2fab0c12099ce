"""Frames that change what a run does carry a truncated MAC and a freshness counter, as AUTOSAR
SecOC protects a control frame.

RunControl (Start, Stop, Enable, Disable) changes what a drive does, and the status frames
(PlantStatus, ControllerStatus) are what a node believes of its peer; on a shared bus anyone
could send them. The host and the nodes of one run share a 128-bit run key, handed to each node
in its spec file (mode 0600) and never sent on the bus. Each such frame carries, in its ``Mac``
signal (bytes 4–7), the first 32 bits of BLAKE2s keyed with the run key over the frame's 11-bit ID
(2 bytes, little-endian) and its first four bytes, which hold its Counter. A receiver acts on the
frame only when the MAC matches and its Counter is ahead of the last one it accepted from that
frame ID (mod 256, by less than half the range), so a recorded frame replayed later, or a status
frame replayed under the other node's ID, is refused too. Without a key (lockstep, tools, tests
that play the host) every frame is accepted and the Mac is 0.

Cost: one keyed BLAKE2s of 6 bytes, ~2.2 µs to sign and ~2.5 µs to check in CPython on the
project's 2-core VM (benchmarks/frame_auth.py, docs/performance.md), at most 20 frames a second per node; the 10 kHz sample and command frames carry none (see docs/design.md: their
sequence window protects them, and a MAC there would take bytes the Q16.16 values need).
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import secrets
from typing import Any

from canbus import frames

KEY_BYTES = 16
MAC_OFFSET = 4  # the Mac signal: bytes 4..7 of every authenticated frame
BODY_BYTES = 4  # the bytes the MAC covers after the frame ID (Counter among them)
_ID_BYTES = {spec.frame_id: spec.frame_id.to_bytes(2, "little") for spec in frames.FRAMES.values()}


def new_run_key() -> str:
    """A fresh run key, hex (for the node specs)."""
    return secrets.token_hex(KEY_BYTES)


@functools.lru_cache(maxsize=16)
def _keyed(key: bytes) -> Any:
    """BLAKE2s with the key block already absorbed: each MAC copies it (half the cost of keying anew)."""
    return hashlib.blake2s(key=key, digest_size=4)


def frame_tag(key: bytes, frame_id: int, body: bytes | bytearray) -> bytes:
    """The 4-byte MAC of an authenticated frame: BLAKE2s over its ID and first four bytes."""
    h = _keyed(key).copy()
    h.update(_ID_BYTES[frame_id] if frame_id in _ID_BYTES else frame_id.to_bytes(2, "little"))
    h.update(body[:BODY_BYTES])
    return h.digest()


def frame_mac(key: bytes, frame_id: int, body: bytes | bytearray) -> int:
    """:func:`frame_tag` as the ``Mac`` signal's value (little-endian)."""
    return int.from_bytes(frame_tag(key, frame_id, body), "little")


def sign(data: bytearray, key: bytes | None, frame_id: int) -> None:
    """Write the Mac of an already packed frame into its bytes 4..7 (0 without a key)."""
    data[MAC_OFFSET : MAC_OFFSET + 4] = frame_tag(key, frame_id, data) if key else b"\0\0\0\0"


def pack_run_control(data: bytearray, key: bytes | None, command: int, counter: int, arg: int) -> None:
    """Fill a RunControl frame's 8 bytes, signed."""
    frames.RUN_CONTROL.struct.pack_into(data, 0, command, counter, arg, 0)
    sign(data, key, frames.RUN_CONTROL.frame_id)


class FrameGuard:
    """A receiver's check of one authenticated frame ID (see the module docstring)."""

    def __init__(self, frame_id: int, counter_byte: int, key_hex: str | None = None) -> None:
        self.frame_id = frame_id
        self.counter_byte = counter_byte
        self.key = bytes.fromhex(key_hex) if key_hex else None
        self.last_counter: int | None = None
        self.rejected = 0  #: frames refused: wrong length, wrong MAC, or not fresh

    def accept(self, data: bytes | bytearray, dlc: int) -> bool:
        """True when this frame comes from the run and is new."""
        if self.key is None:
            return dlc > self.counter_byte
        if dlc != 8:
            self.rejected += 1
            return False
        if not hmac.compare_digest(bytes(data[MAC_OFFSET : MAC_OFFSET + 4]), frame_tag(self.key, self.frame_id, data)):
            self.rejected += 1
            return False
        counter = data[self.counter_byte]
        if self.last_counter is not None and not 0 < (counter - self.last_counter) & 0xFF < 128:
            self.rejected += 1  # a replay of an older frame
            return False
        self.last_counter = counter
        return True


class RunControlGuard(FrameGuard):
    """A node's check of received RunControl frames (Counter in byte 1)."""

    def __init__(self, key_hex: str | None = None) -> None:
        super().__init__(frames.RUN_CONTROL.frame_id, 1, key_hex)


class StatusGuard(FrameGuard):
    """A check of one node's status frames, PlantStatus or ControllerStatus (Counter in byte 2)."""

    def __init__(self, frame_id: int, key_hex: str | None = None) -> None:
        super().__init__(frame_id, 2, key_hex)
