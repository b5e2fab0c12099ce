"""RunControl is accepted only from the run's host: a truncated MAC and a freshness counter, as
AUTOSAR SecOC protects a control frame.

Start, Stop, Enable and Disable change what a drive does; on a shared bus anyone could send them.
The host and the nodes of one run share a 128-bit run key, handed to each node in its spec file
(mode 0600) and never sent on the bus. Each RunControl carries, in its ``Mac`` signal, the first
32 bits of BLAKE2s keyed with the run key over its Command, Counter and Arg bytes; a node acts on
a RunControl only when the MAC matches and its Counter is ahead of the last one accepted (mod 256,
by less than half the range), so a recorded frame replayed later is refused too. Without a key
(lockstep, tools, tests that play the host) every RunControl is accepted.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

from canbus import frames

KEY_BYTES = 16


def new_run_key() -> str:
    """A fresh run key, hex (for the node specs)."""
    return secrets.token_hex(KEY_BYTES)


def mac(key: bytes, command: int, counter: int, arg: int) -> int:
    """The 32-bit MAC of one RunControl's content."""
    body = bytes((command & 0xFF, counter & 0xFF, arg & 0xFF, (arg >> 8) & 0xFF))
    return int.from_bytes(hashlib.blake2s(body, key=key, digest_size=4).digest(), "little")


def pack_run_control(data: bytearray, key: bytes | None, command: int, counter: int, arg: int) -> None:
    """Fill a RunControl frame's 8 bytes (Mac 0 without a key)."""
    frames.RUN_CONTROL.struct.pack_into(data, 0, command, counter, arg, mac(key, command, counter, arg) if key else 0)


class RunControlGuard:
    """A node's check of received RunControl frames (see the module docstring)."""

    def __init__(self, key_hex: str | None = None) -> None:
        self.key = bytes.fromhex(key_hex) if key_hex else None
        self.last_counter: int | None = None
        self.rejected = 0  #: RunControl frames refused: wrong length, wrong MAC, or not fresh

    def accept(self, data: bytes | bytearray, dlc: int) -> bool:
        """True when this RunControl comes from the run's host and is new."""
        if self.key is None:
            return dlc >= 1
        if dlc != frames.RUN_CONTROL.dlc:
            self.rejected += 1
            return False
        command, counter, arg, tag = frames.RUN_CONTROL.struct.unpack_from(data)
        if not hmac.compare_digest(tag.to_bytes(4, "little"), mac(self.key, command, counter, arg).to_bytes(4, "little")):
            self.rejected += 1
            return False
        if self.last_counter is not None and not 0 < (counter - self.last_counter) & 0xFF < 128:
            self.rejected += 1  # a replay of an older frame
            return False
        self.last_counter = counter
        return True
