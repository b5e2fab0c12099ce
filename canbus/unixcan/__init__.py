"""``unixcan``: a python-can interface that broadcasts SocketCAN frames over AF_UNIX datagrams.

Why: this machine's kernel has no CAN (no vcan), python-can's ``virtual`` bus is in-process only
and ``udp_multicast`` costs more per frame. ``unixcan`` gives several OS processes one shared
"bus" with the kernel's AF_UNIX datagram path (a few µs per frame when both ends share a CPU).

Model (like a CAN bus): every node of a channel binds one ``SOCK_DGRAM`` socket in the channel
folder ``<root>/<channel>/<pid>-<n>.sock`` (root: this user's private folder, 0700 and checked:
``$PMSM_HIL_CAN_DIR``, ``$XDG_RUNTIME_DIR/pmsm-hil-can`` or ``/tmp/pmsm-hil-can-<uid>``);
:meth:`UnixCanBus.send` writes the frame to every *other* node's socket whose receive filters
accept it (peers.py). Each datagram is exactly SocketCAN's ``struct can_frame`` or
``struct canfd_frame`` (wire.py).

Sending never raises for a missing or slow peer. A receiver's queue holds only
``net.unix.max_dgram_qlen`` datagrams (10 here): a send waits, at most ``send_wait`` s in all
(0.1 s; the pair's real-time nodes pass 0 and never wait), for a peer whose queue is full, and a
peer that lets that wait run out is not waited for again until it takes a frame. What is still
undelivered — ``EAGAIN``, ``ECONNREFUSED`` (the peer died), any other ``OSError`` of a copy — is
counted in :attr:`UnixCanBus.tx_dropped` (one count per undelivered copy) and by name in
:attr:`UnixCanBus.tx_errors`, like frames lost on a real bus. Peers are
discovered by rescanning the folder at most every ``rescan_interval`` s (50 ms) while sending — a
cheap ``stat`` of the folder, a listing only when it changed — at once after a send error, and at
once when a newcomer's one-off hello datagram is received; sockets left by dead processes
(``ECONNREFUSED`` on connect) are unlinked. A peer that receives the hello answers with a welcome
once it has added the newcomer, and the newcomer's constructor returns when every peer has
answered or, at the latest, one rescan interval after its bind (by then a peer that never reads
rescans at its next send): as on SocketCAN, a bus receives every frame sent after its
constructor returns, so python-can's own tools (``python -m can.logger -i unixcan -c CHANNEL``)
can join a running pair. Frames that arrive with the welcomes are kept for ``recv``.

Received messages carry ``timestamp = time.time()`` taken at reception (as socketcan's kernel
timestamps are wall-clock) and ``timestamp_monotonic = time.monotonic()`` (same instant, for the
tick clock); the bus also keeps :attr:`UnixCanBus.last_rx_monotonic`. Datagrams of a wrong size
or with an impossible length field are ignored and counted in :attr:`UnixCanBus.rx_bad`.

Usage: ``can.Bus(interface="unixcan", channel="pmsm0")`` (entry point in pyproject.toml).
"""

from canbus.unixcan.bus import UnixCanBus, channel_folder, default_root, private_root
from canbus.unixcan.wire import (
    CAN_EFF_FLAG,
    CAN_ERR_FLAG,
    CAN_FRAME,
    CAN_RTR_FLAG,
    CANFD_FRAME,
    UnixCanMessage,
)

__all__ = [
    "CANFD_FRAME",
    "CAN_EFF_FLAG",
    "CAN_ERR_FLAG",
    "CAN_FRAME",
    "CAN_RTR_FLAG",
    "UnixCanBus",
    "UnixCanMessage",
    "channel_folder",
    "default_root",
    "private_root",
]
