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

CurrentCommand, the frame the plant applies every sample, carries a 24-bit MAC in its last three
bytes (AUTOSAR SecOC's 24-bit-MAC profile): BLAKE2s keyed with the run key, 3-byte digest, over
the frame ID, the *full* tick index k of the sample it answers (4 bytes, little-endian: the
freshness value, of which Seq carries the low 16 bits) and IqRef's 3 bytes. The plant knows the
full k of every sample it published, so a recorded command replayed later, even 65 536 samples
later when Seq repeats, fails its MAC; a forged one must guess 24 bits, and every refused one is
counted (``rx_cmd_forged``) and named in the verdict. IqRef is Q16.16 A in 24 bits (±128 A):
the firmware clamps it to ±i_max ≤ 100 A before it is sent, so the value is carried exactly.

Cost: one keyed BLAKE2s, ~2.2 µs to sign and ~2.5 µs to check in CPython on the project's 2-core
VM (benchmarks/frame_auth.py, docs/performance.md): a status frame at most 20 times a second per
node, a command 10 000 times a second (the controller signs, the plant checks). The sample
frames (SpeedFeedback, CurrentFeedback) carry none: their 8 bytes hold the Q16.16 speed and the
Q4.11 currents bit-exact with the firmware, and their sequence window (canbus/e2e.py) is what
guards them (docs/design.md).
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


COMMAND_MAC_OFFSET = 5  # CurrentCommand's Mac: bytes 5..7
COMMAND_MAC_BYTES = 3
_COMMAND_ID = frames.CURRENT_COMMAND.frame_id.to_bytes(2, "little")


@functools.lru_cache(maxsize=16)
def _keyed(key: bytes, digest_size: int = 4) -> Any:
    """BLAKE2s with the key block already absorbed: each MAC copies it (half the cost of keying anew)."""
    return hashlib.blake2s(key=key, digest_size=digest_size)


def frame_tag(key: bytes, frame_id: int, body: bytes | bytearray) -> bytes:
    """The 4-byte MAC of an authenticated frame: BLAKE2s over its ID and first four bytes."""
    h = _keyed(key).copy()
    h.update(_ID_BYTES[frame_id] if frame_id in _ID_BYTES else frame_id.to_bytes(2, "little"))
    h.update(body[:BODY_BYTES])
    return h.digest()


def sign(data: bytearray, key: bytes | None, frame_id: int) -> None:
    """Write the Mac of an already packed frame into its bytes 4..7 (0 without a key)."""
    data[MAC_OFFSET : MAC_OFFSET + 4] = frame_tag(key, frame_id, data) if key else b"\0\0\0\0"


def command_tag(key: bytes, k: int, data: bytes | bytearray) -> bytes:
    """The 3-byte MAC of a CurrentCommand answering sample ``k`` (its IqRef in ``data[2:5]``)."""
    h = _keyed(key, COMMAND_MAC_BYTES).copy()
    h.update(_COMMAND_ID + (k & 0xFFFFFFFF).to_bytes(4, "little") + data[2:5])
    return h.digest()


def pack_command(data: bytearray, key: bytes | None, k: int, iqref_q16: int) -> None:
    """Fill a CurrentCommand's 8 bytes: Seq of sample ``k``, IqRef (Q16.16 A, within ±128 A), Mac
    (0 without a key)."""
    frames.CURRENT_COMMAND.struct.pack_into(data, 0, k & frames.SEQ_MASK, iqref_q16 & 0xFFFF, iqref_q16 >> 16, 0, 0)
    if key:
        data[COMMAND_MAC_OFFSET:] = command_tag(key, k, data)


class CommandGuard:
    """The plant's check of a received CurrentCommand against the sample it answers."""

    def __init__(self, key_hex: str | None = None) -> None:
        self.key = bytes.fromhex(key_hex) if key_hex else None
        self.rejected = 0  #: commands whose MAC does not match (forged, corrupted or replayed)

    def accept(self, data: bytes | bytearray, k: int) -> bool:
        """True when the command (8 bytes, Seq already unwrapped to ``k``) is the run's controller's."""
        key = self.key
        if key is None or hmac.compare_digest(bytes(data[COMMAND_MAC_OFFSET:8]), command_tag(key, k, data)):
            return True
        self.rejected += 1
        return False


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
