"""Telemetry ring buffer in POSIX shared memory (one writer, any number of readers).

Written by the real-time loops (one row per tick), read by the viz process and the orchestrator.
The block is self-describing, so a reader needs only its name:

    offset  field         type        meaning
    0       magic         8 bytes     b"PMSMRNG1"  (written last by `create`)
    8       version       u32         layout version (1)
    12      ncols         u32         number of columns
    16      capacity      i64         rows the block holds
    24      count         i64         rows committed (the writer bumps it after the row is written)
    32      claim         i64         rows started   (the writer bumps it before writing the row)
    40      closed        i64         1 once the writer called `close_writer()`
    48      data_offset   i64         byte offset of the row store (64-byte aligned)
    56      names_len     i64         bytes of the UTF-8 JSON list of column names at offset 64
    data_offset ...       float64[capacity, ncols], row n at slot n % capacity

Every value is a float64 (SI units as documented per column in docs/interfaces.md; integers up to
2**53 are exact). Column 0 is always ``k``, the tick index.

Consistency without locks (x86-64 stores are not reordered with stores, loads not with loads):
the writer stores ``claim = n+1``, the row, then ``count = n+1``. A reader loads ``count``, copies
rows, then loads ``claim``: any copied row with index < ``claim - capacity`` may have been
overwritten while being copied, so it is discarded and counted as lost. Hence every returned row is
intact, and ``len(rows) + lost`` equals the rows written between two cursors, exactly.

Python's resource_tracker: a process that *creates* a block registers it (so a crashed creator
does not leak it). A process that *attaches* must not register it, or its tracker would unlink
the block when that process exits (and warn about a "leaked" object). Python >= 3.13 has
``SharedMemory(track=False)``; on 3.11/3.12 registration is suppressed while attaching (a
module lock serialises it), which, unlike calling ``unregister`` afterwards, also works in
multiprocessing children that share their parent's tracker.
"""

from __future__ import annotations

import _posixshmem
import contextlib
import json
import struct
import sys
import threading
from collections.abc import Callable
from multiprocessing import resource_tracker, shared_memory
from typing import ClassVar

import numpy as np

__all__ = ["RingError", "TelemetryRing"]

MAGIC = b"PMSMRNG1"
VERSION = 1
# magic, version, ncols, capacity, count, claim, closed, data_offset, names_len
_HDR = struct.Struct("<8sIIqqqqqq")
_NAMES_OFFSET = 64
# int64 slot indices in the header when viewed as an array of int64
_I_CAPACITY, _I_COUNT, _I_CLAIM, _I_CLOSED = 2, 3, 4, 5
_ATTACH_LOCK = threading.Lock()


class RingError(RuntimeError):
    """A ring could not be created, attached or written as asked (one-line message)."""


def _create_shm(name: str, size: int, track: bool) -> shared_memory.SharedMemory:
    """Create a block of `size` bytes, registered with the resource_tracker only if `track`."""
    if track:
        return shared_memory.SharedMemory(name=name, create=True, size=size)
    if sys.version_info >= (3, 13):
        return shared_memory.SharedMemory(name=name, create=True, size=size, track=False)  # type: ignore[call-arg]
    with _ATTACH_LOCK:
        original = resource_tracker.register
        resource_tracker.register = lambda *_a, **_k: None  # type: ignore[assignment]
        try:
            return shared_memory.SharedMemory(name=name, create=True, size=size)
        finally:
            resource_tracker.register = original  # type: ignore[assignment]


def _open_untracked(name: str) -> shared_memory.SharedMemory:
    """Attach an existing block without registering it with this process's resource_tracker."""
    if sys.version_info >= (3, 13):
        return shared_memory.SharedMemory(name=name, track=False)  # type: ignore[call-arg]
    with _ATTACH_LOCK:
        original = resource_tracker.register
        resource_tracker.register = lambda *_a, **_k: None  # type: ignore[assignment]
        try:
            return shared_memory.SharedMemory(name=name)
        finally:
            resource_tracker.register = original  # type: ignore[assignment]


def _closed_writer(k: float, values: object) -> None:
    raise RingError("write_row on a closed ring handle")


class TelemetryRing:
    """One shared-memory ring of float64 rows; see the module docstring for the layout.

    Writer side: `write_row` (one writer per ring). Reader side: `read_since`. Any handle can do both.
    """

    HEADER_BYTES: ClassVar[int] = _NAMES_OFFSET

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        """Use `create` or `attach`; this wraps an opened block and validates its header."""
        self._shm = shm
        self._owner = owner
        self._tracked = False  # registered with this process's resource_tracker (set by `create`)
        buf = shm.buf
        if len(buf) < _NAMES_OFFSET:
            self._fail(f"block of {len(buf)} bytes is too small for a header")
        magic, version, ncols, capacity, _c, _cl, _closed, data_offset, names_len = _HDR.unpack_from(buf, 0)
        if magic != MAGIC:
            self._fail(f"not a telemetry ring (magic {magic!r}, want {MAGIC!r})")
        if version != VERSION:
            self._fail(f"layout version {version}, this code reads {VERSION}")
        names = json.loads(bytes(buf[_NAMES_OFFSET : _NAMES_OFFSET + names_len]).decode("utf-8"))
        need = data_offset + capacity * ncols * 8
        if len(names) != ncols or len(buf) < need:
            self._fail(f"corrupt header ({ncols} columns, {len(buf)} < {need} bytes)")
        self.columns: tuple[str, ...] = tuple(names)
        self.capacity: int = int(capacity)
        self.ncols: int = int(ncols)
        self._data_offset = int(data_offset)
        self._row_bytes = 8 * self.ncols
        self._hdr = buf[: _NAMES_OFFSET].cast("q")  # int64 view of the header fields
        self._data = np.ndarray((self.capacity, self.ncols), dtype=np.float64, buffer=buf,
                                offset=self._data_offset)
        self._pack_into = struct.Struct(f"<{self.ncols}d").pack_into
        self._buf = buf
        self.write_row = self._make_writer()  # type: ignore[method-assign]

    def _fail(self, what: str) -> None:
        name = self.name
        self._shm.close()
        self._shm = None  # type: ignore[assignment]
        raise RingError(f"ring {name!r}: {what}")

    # ----------------------------------------------------------------- create / attach / close
    @classmethod
    def create(cls, name: str, columns: list[str], capacity: int, *, track: bool = True) -> TelemetryRing:
        """Create a new ring named `name` with `columns` (first must be ``k``) and `capacity` rows.

        `track=True` registers the block with this process's resource_tracker, which unlinks it if
        this process exits without calling `unlink()`; pass False for a block that must outlive it.
        Raises RingError if the name exists or the arguments are invalid.
        """
        cols = [str(c) for c in columns]
        if not cols or cols[0] != "k":
            raise RingError(f"ring {name!r}: the first column must be 'k' (got {cols[:1]})")
        if len(set(cols)) != len(cols):
            dup = sorted({c for c in cols if cols.count(c) > 1})
            raise RingError(f"ring {name!r}: duplicate column names {dup}")
        if int(capacity) < 1:
            raise RingError(f"ring {name!r}: capacity must be >= 1 (got {capacity})")
        names = json.dumps(cols).encode("utf-8")
        data_offset = (_NAMES_OFFSET + len(names) + 63) // 64 * 64
        size = data_offset + int(capacity) * len(cols) * 8
        try:
            shm = _create_shm(name, size, track)
        except FileExistsError:
            raise RingError(f"ring {name!r} already exists (unlink it first)") from None
        except OSError as exc:
            raise RingError(f"ring {name!r}: cannot create {size} bytes of shared memory: {exc}") from None
        buf = shm.buf
        _HDR.pack_into(buf, 0, b"\0" * 8, VERSION, len(cols), int(capacity), 0, 0, 0, data_offset, len(names))
        buf[_NAMES_OFFSET : _NAMES_OFFSET + len(names)] = names
        buf[0:8] = MAGIC  # last: a reader never sees a half-written header as valid
        ring = cls(shm, owner=True)
        ring._tracked = track
        return ring

    @classmethod
    def attach(cls, name: str) -> TelemetryRing:
        """Attach an existing ring by name (not registered with the resource_tracker; see module doc)."""
        try:
            shm = _open_untracked(name)
        except FileNotFoundError:
            raise RingError(f"ring {name!r} does not exist (no /dev/shm/{name})") from None
        return cls(shm, owner=False)

    def close(self) -> None:
        """Release this handle's mapping (the block itself stays until `unlink`)."""
        if getattr(self, "_shm", None) is None:
            return
        self._data = None  # type: ignore[assignment]
        self.write_row = _closed_writer  # type: ignore[method-assign]  (drops the closure's buffer refs)
        self._hdr.release()
        self._buf = None  # type: ignore[assignment]
        self._pack_into = None  # type: ignore[assignment]
        self._shm.close()
        self._shm = None  # type: ignore[assignment]

    def unlink(self) -> None:
        """Remove the block's name (mappings stay valid until closed). Idempotent; any handle may call it."""
        name = self.name
        try:
            if self._tracked and self._shm is not None:
                self._shm.unlink()  # also unregisters it from this process's tracker
                self._tracked = False
            else:
                _posixshmem.shm_unlink("/" + name)
        except FileNotFoundError:
            pass

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    def __enter__(self) -> TelemetryRing:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def name(self) -> str:
        """The block's name (without the leading slash)."""
        return self._shm.name.lstrip("/") if self._shm is not None else "<closed>"

    # ----------------------------------------------------------------- writer
    def write_row(self, k: float, values: object) -> None:
        """Append the row ``(k, *values)``; `values` holds the ``ncols - 1`` columns after ``k``.

        Never blocks and allocates no buffer: packs straight into the shared block (a tuple or list
        is fastest; a float64 numpy array of length ncols-1 is copied by numpy). Overwrites the
        oldest row when the ring is full. One writer per ring. ~1.2 µs for 30 columns here.
        (Replaced per instance by a closure built in `_make_writer`; this body documents it.)
        """
        self.write_row(k, values)  # pragma: no cover - the instance attribute shadows this method

    def _make_writer(self) -> Callable[[float, object], None]:
        """Build the writer closure: all state in cells, so a call costs a pack plus two stores."""
        hdr, buf, data, pack = self._hdr, self._buf, self._data, self._pack_into
        cap, off0, row_bytes, ncols = self.capacity, self._data_offset, self._row_bytes, self.ncols
        ndarray = np.ndarray
        name = self.name
        n = int(hdr[_I_COUNT])  # continue after rows already in the ring

        def write_row(k: float, values: object) -> None:
            nonlocal n
            hdr[4] = n + 1  # claim (index _I_CLAIM)
            try:
                if values.__class__ is ndarray:
                    row = data[n % cap]
                    row[0] = k
                    row[1:] = values
                else:
                    pack(buf, off0 + (n % cap) * row_bytes, k, *values)
            except (struct.error, ValueError, TypeError):
                hdr[4] = n
                raise RingError(f"ring {name!r}: write_row needs {ncols - 1} numbers after k, "
                                f"got {values!r:.80}") from None
            n += 1
            hdr[3] = n  # count (index _I_COUNT): the row is visible from here on

        return write_row

    def prefault(self) -> None:
        """Touch every page of the row store (rewriting what is there) so that the real-time writer
        never takes a page fault mid-run. Safe while readers read: no visible value changes."""
        flat = self._data.reshape(-1)
        step = 4096 // 8
        flat[::step] = flat[::step]

    def close_writer(self) -> None:
        """Mark the ring closed: readers stop once they have drained every row."""
        self._hdr[_I_CLOSED] = 1

    # ----------------------------------------------------------------- reader
    @property
    def count(self) -> int:
        """Rows ever written (committed)."""
        return int(self._hdr[_I_COUNT])

    @property
    def closed(self) -> bool:
        """True once the writer called `close_writer()`."""
        return bool(self._hdr[_I_CLOSED])

    def read_since(self, cursor: int) -> tuple[int, np.ndarray, int]:
        """Rows written since `cursor` (a previous return value, 0 at start).

        Returns ``(new_cursor, rows, lost)``: `rows` is a new float64 array (n, ncols) in write order,
        `lost` the rows overwritten before they could be read; ``len(rows) + lost == new_cursor - cursor``.
        """
        hdr = self._hdr
        cap = self.capacity
        end = int(hdr[_I_COUNT])
        if cursor > end or cursor < 0:
            raise RingError(f"ring {self.name!r}: cursor {cursor} outside [0, {end}]")
        start = max(cursor, end - cap)
        n = end - start
        if n == 0:
            return end, np.empty((0, self.ncols)), 0
        s0 = start % cap
        if s0 + n <= cap:
            rows = self._data[s0 : s0 + n].copy()
        else:
            rows = np.concatenate((self._data[s0:], self._data[: s0 + n - cap]))
        safe_from = int(hdr[_I_CLAIM]) - cap  # rows below this may have been overwritten mid-copy
        if safe_from > start:
            drop = min(safe_from - start, n)
            rows = rows[drop:]
            start += drop
        return end, rows, start - cursor

    def latest(self, column: int) -> float | None:
        """The value in column index ``column`` of the last committed row (None: no row yet). A
        reader's glance, not a read: a row being overwritten meanwhile needs a lapped ring, which
        the newest row of a ring with more than one slot never is."""
        end = int(self._hdr[_I_COUNT])
        if end == 0:
            return None
        return float(self._data[(end - 1) % self.capacity, column])

    def column_index(self, name: str) -> int:
        """Index of column `name` (RingError if absent)."""
        try:
            return self.columns.index(name)
        except ValueError:
            raise RingError(f"ring {self.name!r} has no column {name!r}") from None

    def __repr__(self) -> str:
        return f"TelemetryRing({self.name!r}, {self.ncols} columns, capacity {self.capacity})"
