"""The datagrams of ``unixcan``: SocketCAN's own frame structs, and the two control datagrams.

Each frame datagram is exactly SocketCAN's ``struct can_frame`` (16 bytes, ``<IB3x8s``: ``can_id``
with ``CAN_EFF_FLAG``/``CAN_RTR_FLAG``/``CAN_ERR_FLAG`` as Linux sets them, ``len``, padding,
data) or, on an FD bus, ``struct canfd_frame`` (72 bytes, ``<IBB2x64s``). Two more datagrams,
whose sizes keep them apart from frames: a newcomer's hello with its socket's name (its peers rescan
at once and answer with a welcome) and the wake-up a shutting-down node sends itself.
"""

from __future__ import annotations

import struct

import can
from can import Message

CAN_EFF_FLAG = 0x80000000  # extended frame format (29-bit ID)
CAN_RTR_FLAG = 0x40000000  # remote transmission request
CAN_ERR_FLAG = 0x20000000  # error frame
CANFD_BRS = 0x01
CANFD_ESI = 0x02
CANFD_FDF = 0x04

CAN_FRAME = struct.Struct("<IB3x8s")  # struct can_frame, 16 bytes (CAN_MTU)
CANFD_FRAME = struct.Struct("<IBB2x64s")  # struct canfd_frame, 72 bytes (CANFD_MTU)
CAN_MTU = CAN_FRAME.size
CANFD_MTU = CANFD_FRAME.size
RX_SIZE = CANFD_MTU + 1  # +1: an oversized datagram shows as such
CAN_FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_FD_ROUND_UP = [next(n for n in CAN_FD_LENGTHS if n >= i) for i in range(65)]
FLAGS_MASK = CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG | 0x1FFFF800  # anything beyond an 11-bit ID

# Byte 6 (__res0 of can_frame / __res1 of canfd_frame) marks the copy a node sends to itself when
# receive_own_messages=True, so it comes back with is_rx=False as on socketcan. Copies sent to
# other nodes always carry 0 there (the SocketCAN layout is unchanged on the wire).
OWN_OFFSET = 6
OWN_MARK = 0x01

HELLO = b"\x00unixcan-hello\x00"  # a new node to the nodes it found: add me now (its socket's name follows)
WELCOME = b"\x00unixcan-welcome\x00"  # the answer: you are added, my frames reach you from now on
WAKE = b"\x00unixcan-wake\x00"  # shutdown() to its own socket: wake a thread blocked in recv()

_unpack_cc = CAN_FRAME.unpack
_new_message = Message.__new__


class UnixCanMessage(Message):
    """A received :class:`can.Message` that also carries the monotonic reception time."""

    __slots__ = ("timestamp_monotonic",)


def encode(msg: Message, fd: bool) -> bytes:
    """The datagram of ``msg`` (``fd``: the bus carries CAN FD); raises CanOperationError."""
    can_id = msg.arbitration_id
    data = msg.data
    if not (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd or len(data) > 8):
        return CAN_FRAME.pack(can_id, len(data), data)  # the common case (~0.2 µs less)
    if msg.is_extended_id:
        can_id |= CAN_EFF_FLAG
    if msg.is_remote_frame:
        can_id |= CAN_RTR_FLAG
    if msg.is_error_frame:
        can_id |= CAN_ERR_FLAG
    if msg.is_fd:
        if not fd:
            raise can.CanOperationError("unixcan: CAN FD frame on a classical bus (open it with fd=True)")
        if len(data) > 64:
            raise can.CanOperationError(f"unixcan: FD payload of {len(data)} bytes (max 64)")
        flags = CANFD_FDF
        if msg.bitrate_switch:
            flags |= CANFD_BRS
        if msg.error_state_indicator:
            flags |= CANFD_ESI
        return CANFD_FRAME.pack(can_id, _FD_ROUND_UP[len(data)], flags, bytes(data))
    if len(data) > 8:
        raise can.CanOperationError(f"unixcan: classical payload of {len(data)} bytes (max 8)")
    return CAN_FRAME.pack(can_id, msg.dlc if msg.is_remote_frame else len(data), bytes(data))


def decode(frame: bytes, channel: str, fd: bool, t_wall: float, t_mono: float) -> UnixCanMessage | str:
    """The message of one frame datagram, or why it is none: "bad" (wrong size or impossible length
    field), "fd_ignored" (an FD frame on a classical node), "hello", "welcome" or "wake"."""
    size = len(frame)
    if size == CAN_MTU:
        can_id, length, payload = _unpack_cc(frame)
        if length > 8:
            return "bad"
        flags = 0
        is_fd = False
    elif size == CANFD_MTU:
        can_id, length, flags, payload = CANFD_FRAME.unpack(frame)
        if not fd:
            return "fd_ignored"
        if length not in CAN_FD_LENGTHS:
            return "bad"
        is_fd = True
    else:
        if frame.startswith(HELLO):
            return "hello"
        return "welcome" if frame == WELCOME else "wake" if frame == WAKE else "bad"
    # Build the Message without its __init__ (~0.8 µs saved per frame); every slot of
    # can.Message is set as Message(..., check=False) would set it.
    msg = _new_message(UnixCanMessage)
    msg.timestamp = t_wall
    msg.timestamp_monotonic = t_mono
    msg.channel = channel
    msg.dlc = length
    msg.is_fd = is_fd
    msg.is_rx = frame[OWN_OFFSET] != OWN_MARK
    if can_id & FLAGS_MASK:
        is_ext = bool(can_id & CAN_EFF_FLAG)
        msg.arbitration_id = can_id & (0x1FFFFFFF if is_ext else 0x7FF)
        msg.is_extended_id = is_ext
        msg.is_remote_frame = is_rtr = bool(can_id & CAN_RTR_FLAG)
        msg.is_error_frame = bool(can_id & CAN_ERR_FLAG)
        msg.data = bytearray() if is_rtr else bytearray(payload[:length])
    else:  # the common case: standard-ID data frame
        msg.arbitration_id = can_id
        msg.is_extended_id = False
        msg.is_remote_frame = False
        msg.is_error_frame = False
        msg.data = bytearray(payload[:length])
    msg.bitrate_switch = bool(flags & CANFD_BRS)
    msg.error_state_indicator = bool(flags & CANFD_ESI)
    return msg
