"""``loopback``: a python-can bus for nodes stepped in lockstep in one process.

Every bus opened on a channel name sees what every other bus on it sends, in send order, at once:
a send puts a copy of the frame (its sender may reuse the object) into each peer's queue; a
receive takes the oldest one, or returns None at once when there is none (nothing can arrive while
the caller waits: the peers run in the same thread). No locks, no threads, no wall clock: the
frame keeps its sender's timestamp. It does what python-can's ``virtual`` bus does for lockstep
without its per-frame deepcopy and queue locking, which cost ~5 µs a frame there (30,000 frames
per simulated second): the benchmark's runs are bit for bit those of ``pmsm-hil run --lockstep``
(a test), three times faster.
"""

from __future__ import annotations

from collections import deque
from typing import Any, ClassVar

import can

_new = object.__new__


class Received(can.Message):
    """A received classical data frame: a can.Message whose flags are those of every such frame
    (not FD, not remote, not an error frame, no channel, received), held by the class, so that a
    copy sets five fields instead of twelve."""

    __slots__ = ()
    is_rx = True
    is_fd = False
    bitrate_switch = False
    error_state_indicator = False
    is_remote_frame = False
    is_error_frame = False
    channel = None


def _copy(msg: can.Message) -> can.Message:
    """A received copy of ``msg`` with its own bytes (no __init__ checks)."""
    if not (msg.is_fd or msg.is_remote_frame or msg.is_error_frame or msg.channel is not None):
        r = _new(Received)
        r.timestamp = msg.timestamp
        r.arbitration_id = msg.arbitration_id
        r.is_extended_id = msg.is_extended_id
        r.dlc = msg.dlc
        r.data = bytearray(msg.data)
        return r
    c = _new(can.Message)
    c.timestamp = msg.timestamp
    c.arbitration_id = msg.arbitration_id
    c.is_extended_id = msg.is_extended_id
    c.is_remote_frame = msg.is_remote_frame
    c.is_error_frame = msg.is_error_frame
    c.channel = msg.channel
    c.dlc = msg.dlc
    c.data = bytearray(msg.data)
    c.is_fd = msg.is_fd
    c.is_rx = True
    c.bitrate_switch = msg.bitrate_switch
    c.error_state_indicator = msg.error_state_indicator
    return c


class LoopbackBus(can.BusABC):
    """One node's end of an in-process lockstep channel (python-can interface ``loopback``)."""

    _channels: ClassVar[dict[str, list[LoopbackBus]]] = {}

    def __init__(self, channel: Any = "loopback", **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f"loopback channel {channel}"
        self._queue: deque[can.Message] = deque()
        self._peers = self._channels.setdefault(str(channel), [])
        self._peers.append(self)
        self._name = str(channel)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        for bus in self._peers:
            if bus is not self:
                bus._queue.append(_copy(msg))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        q = self._queue
        return (q.popleft() if q else None), False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The oldest frame sent by a peer, or None at once (no filters: python-can's path)."""
        if self._filters is not None:
            return super().recv(0.0)
        q = self._queue
        return q.popleft() if q else None

    def shutdown(self) -> None:
        if self in self._peers:
            self._peers.remove(self)
        if not self._peers:
            self._channels.pop(self._name, None)
        super().shutdown()
