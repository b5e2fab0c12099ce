"""The run's small shared-memory blocks besides the telemetry rings.

* :class:`StartTime` — one int64: T0, the CLOCK_MONOTONIC start of tick 0, written by the host
  before it sends RunControl Start. It is the pair's time sync: the only state the two nodes
  share outside the bus (only the host writes it).
* :class:`FrameLog` — the plant's trace of its bus: every frame it sent or received, appended as
  fixed 24-byte records (``<dIBB2x8s``: t since T0 [s], CAN ID, DLC, direction 1 = rx, data).
  The host turns it into bus.blf with python-can's writer after the run, so a crash of the plant
  loses nothing written so far and the real-time loop never touches a file.
"""

from __future__ import annotations

import struct
from multiprocessing import shared_memory

import numpy as np

try:  # Python ≥ 3.13 has track=False; on 3.11 attachers must unregister from the resource tracker
    from multiprocessing import resource_tracker
except ImportError:  # pragma: no cover
    resource_tracker = None


def _attach(name: str) -> shared_memory.SharedMemory:
    shm = shared_memory.SharedMemory(name=name)
    if resource_tracker is not None:
        try:
            resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
        except Exception:
            pass
    return shm


class StartTime:
    """T0 [ns, CLOCK_MONOTONIC] in shared memory: 0 until the host sets it."""

    SIZE = 8

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self.shm = shm
        self.owner = owner
        self._a = np.ndarray((1,), dtype=np.int64, buffer=shm.buf)

    @classmethod
    def create(cls, name: str) -> StartTime:
        t = cls(shared_memory.SharedMemory(name=name, create=True, size=cls.SIZE), owner=True)
        t._a[0] = 0
        return t

    @classmethod
    def attach(cls, name: str) -> StartTime:
        return cls(_attach(name), owner=False)

    @property
    def t0_ns(self) -> int:
        return int(self._a[0])

    @t0_ns.setter
    def t0_ns(self, value: int) -> None:
        self._a[0] = value

    def close(self) -> None:
        del self._a
        self.shm.close()
        if self.owner:
            self.shm.unlink()


FRAME_RECORD = struct.Struct("<dIBB2x8s")
FRAME_LOG_HEADER = 8  # int64 count


class FrameLog:
    """Append-only log of CAN frames in shared memory (fixed capacity; overflow is counted)."""

    def __init__(self, shm: shared_memory.SharedMemory, capacity: int, owner: bool) -> None:
        self.shm = shm
        self.capacity = capacity
        self.owner = owner
        self.buf = shm.buf
        self._count = np.ndarray((1,), dtype=np.int64, buffer=shm.buf)
        self.n = int(self._count[0])
        self.overflow = 0
        self._pack = FRAME_RECORD.pack_into

    @classmethod
    def create(cls, name: str, capacity: int) -> FrameLog:
        shm = shared_memory.SharedMemory(name=name, create=True, size=FRAME_LOG_HEADER + capacity * 24)
        log = cls(shm, capacity, owner=True)
        log._count[0] = 0
        return log

    @classmethod
    def attach(cls, name: str) -> FrameLog:
        shm = _attach(name)
        return cls(shm, (shm.size - FRAME_LOG_HEADER) // 24, owner=False)

    def append(self, t_s: float, can_id: int, data: bytes | bytearray, rx: int) -> None:
        """Record one frame (t since T0 [s]); never blocks, never raises on overflow."""
        n = self.n
        if n >= self.capacity:
            self.overflow += 1
            return
        self._pack(self.buf, FRAME_LOG_HEADER + 24 * n, t_s, can_id, len(data), rx, data)
        self.n = n + 1
        self._count[0] = n + 1

    def prefault(self) -> None:
        """Touch every page past the header (rewriting its bytes) so appends never page-fault."""
        raw = np.ndarray((self.shm.size,), dtype=np.uint8, buffer=self.buf)
        raw[FRAME_LOG_HEADER::4096] = raw[FRAME_LOG_HEADER::4096]

    def read(self) -> np.ndarray:
        """All records so far as a structured array (t, id, dlc, rx, data[8])."""
        n = int(self._count[0])
        dt = np.dtype(
            [("t", "<f8"), ("id", "<u4"), ("dlc", "u1"), ("rx", "u1"), ("pad", "V2"), ("data", "u1", (8,))]
        )
        return np.frombuffer(self.buf, dtype=dt, count=n, offset=FRAME_LOG_HEADER).copy()

    def close(self) -> None:
        del self._count
        self.buf = None
        self.shm.close()
        if self.owner:
            self.shm.unlink()
