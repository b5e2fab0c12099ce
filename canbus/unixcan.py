"""``unixcan``: a python-can interface that broadcasts SocketCAN frames over AF_UNIX datagrams.

Why: this machine's kernel has no CAN (no vcan), python-can's ``virtual`` bus is in-process only
and ``udp_multicast`` costs more per frame.  ``unixcan`` gives several OS processes one shared
"bus" with the kernel's AF_UNIX datagram path (a few µs per frame when both ends share a CPU).

Model (like a CAN bus): every node of a channel binds one ``SOCK_DGRAM`` socket in the channel
folder ``<root>/<channel>/<pid>-<n>.sock`` (root = ``$PMSM_HIL_CAN_DIR`` or
``/tmp/pmsm-hil-can``); :meth:`UnixCanBus.send` writes the frame to every *other* node's socket.
Each datagram is exactly SocketCAN's ``struct can_frame`` (16 bytes, ``<IB3x8s``: ``can_id`` with
``CAN_EFF_FLAG``/``CAN_RTR_FLAG``/``CAN_ERR_FLAG`` as Linux sets them, ``len``, padding, data) or,
on an FD bus, ``struct canfd_frame`` (72 bytes, ``<IBB2x64s``).

Sending never blocks and never raises for a missing or slow peer: ``EAGAIN`` (the receiver's queue
is full — ``net.unix.max_dgram_qlen`` is 10 here), ``ECONNREFUSED`` (the peer died) and any other
``OSError`` of a copy are counted in :attr:`UnixCanBus.tx_dropped` (one count per undelivered
copy) and by name in :attr:`UnixCanBus.tx_errors`, like frames lost on a real bus.  Peers are
discovered by rescanning the folder at most every ``rescan_interval`` s (50 ms) while sending — a
cheap ``stat`` of the folder, a listing only when it changed — at once after a send error, and at
once when a newcomer's one-off hello datagram (neither 16 nor 72 bytes) is received; sockets
left by dead processes (``ECONNREFUSED`` on connect) are unlinked.

Received messages carry ``timestamp = time.time()`` taken at reception (as socketcan's kernel
timestamps are wall-clock) and ``timestamp_monotonic = time.monotonic()`` (same instant, for the
tick clock); the bus also keeps :attr:`UnixCanBus.last_rx_monotonic`.  Datagrams of a wrong size
or with an impossible length field are ignored and counted in :attr:`UnixCanBus.rx_bad`.

Usage: ``can.Bus(interface="unixcan", channel="pmsm0")`` (entry point in pyproject.toml).
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import os
import re
import select
import socket
import struct
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import can
from can import BusABC, CanProtocol, Message

__all__ = [
    "CANFD_FRAME",
    "CAN_EFF_FLAG",
    "CAN_ERR_FLAG",
    "CAN_FRAME",
    "CAN_RTR_FLAG",
    "DEFAULT_ROOT",
    "UnixCanBus",
    "UnixCanMessage",
    "channel_folder",
]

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
_CAN_FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_FD_ROUND_UP = [next(n for n in _CAN_FD_LENGTHS if n >= i) for i in range(65)]

# Byte 6 (__res0 of can_frame / __res1 of canfd_frame) marks the copy a node sends to itself when
# receive_own_messages=True, so it comes back with is_rx=False as on socketcan.  Copies sent to
# other nodes always carry 0 there (the SocketCAN layout is unchanged on the wire).
_OWN_OFFSET = 6
_OWN_MARK = 0x01

DEFAULT_ROOT = "/tmp/pmsm-hil-can"
_CHANNEL_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_SOCK_RE = re.compile(r"^(\d+)-(\d+)\.sock$")
_SUN_PATH_MAX = 107  # sizeof(sockaddr_un.sun_path) - 1
_node_counter = itertools.count()
_SELECT_FD_LIMIT = 1024
_FLAGS_MASK = CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG | 0x1FFFF800  # anything beyond an 11-bit ID
_unpack_cc = CAN_FRAME.unpack
_RX_SIZE = CANFD_MTU + 1  # +1: an oversized datagram shows as such
_DONTWAIT = socket.MSG_DONTWAIT
# Sent once by a new node to the nodes it found, so they add it at once instead of within
# rescan_interval.  Its size (neither 16 nor 72) keeps it apart from frames.
_HELLO = b"\x00unixcan-hello\x00"
# Sent by shutdown() to its own socket to wake a thread blocked in recv(); ignored silently.
_WAKE = b"\x00unixcan-wake\x00"
_new_message = Message.__new__


class UnixCanMessage(Message):
    """A received :class:`can.Message` that also carries the monotonic reception time."""

    __slots__ = ("timestamp_monotonic",)


def channel_folder(channel: str, root: str | os.PathLike | None = None) -> Path:
    """The folder holding the node sockets of ``channel``."""
    base = Path(root if root is not None else os.environ.get("PMSM_HIL_CAN_DIR", DEFAULT_ROOT))
    return base / channel


def _errname(err: OSError) -> str:
    return errno.errorcode.get(err.errno or 0, str(err.errno))


class UnixCanBus(BusABC):
    """python-can bus over AF_UNIX datagram sockets (see the module docstring).

    :param channel: channel name (``[A-Za-z0-9_.-]``, e.g. ``"pmsm0"``); nodes on the same channel
        see each other's frames.
    :param receive_own_messages: deliver this node's own sent frames back to it (``is_rx=False``).
    :param fd: allow CAN FD frames (72-byte ``canfd_frame``); a non-FD node ignores FD frames
        (counted in ``rx_fd_ignored``) as a SocketCAN raw socket without CAN_RAW_FD_FRAMES does.
    :param socket_dir: root folder of the channels (default ``$PMSM_HIL_CAN_DIR`` or
        ``/tmp/pmsm-hil-can``).
    :param rescan_interval: seconds between peer-folder checks while sending (default 0.05).
    :param rcvbuf: optional SO_RCVBUF in bytes.
    """

    def __init__(
        self,
        channel: Any = "pmsm0",
        can_filters: Any = None,
        receive_own_messages: bool = False,
        fd: bool = False,
        socket_dir: str | os.PathLike | None = None,
        rescan_interval: float = 0.05,
        rcvbuf: int | None = None,
        **kwargs: object,
    ) -> None:
        channel = "pmsm0" if channel is None else str(channel)
        if not _CHANNEL_RE.match(channel):
            raise can.CanInitializationError(
                f"unixcan: channel {channel!r} must be 1-64 characters of [A-Za-z0-9_.-]"
            )
        self.channel = channel
        self.fd = bool(fd)
        self.receive_own_messages = bool(receive_own_messages)
        self.rescan_interval = float(rescan_interval)
        self._can_protocol = CanProtocol.CAN_FD if self.fd else CanProtocol.CAN_20
        self.folder = channel_folder(channel, socket_dir)
        self._n = next(_node_counter)
        self.path = str(self.folder / f"{os.getpid()}-{self._n}.sock")
        if len(os.fsencode(self.path)) > _SUN_PATH_MAX:
            raise can.CanInitializationError(
                f"unixcan: socket path {self.path!r} exceeds {_SUN_PATH_MAX} bytes; use a shorter socket_dir"
            )
        try:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            if rcvbuf:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(rcvbuf))
            for attempt in range(3):
                self.folder.mkdir(parents=True, exist_ok=True)
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.path)  # left by a dead process that had our pid
                try:
                    sock.bind(self.path)
                    break
                except FileNotFoundError:  # the last node removed the empty folder meanwhile
                    if attempt == 2:
                        raise
        except OSError as exc:
            raise can.CanInitializationError(
                f"unixcan: cannot bind {self.path}: {exc.strerror or exc}", exc.errno
            ) from exc
        self._sock = sock
        # poll(0) says "nothing queued" in ~0.8 µs; a non-blocking recv raising BlockingIOError
        # takes ~2.5 µs. The real-time loops drain with recv(0.0) every tick, mostly to find it empty.
        self._poll0 = select.poll()
        self._poll0.register(sock.fileno(), select.POLLIN)
        self._ino = os.stat(self.path).st_ino
        self._self_sock: socket.socket | None = None
        if self.receive_own_messages:
            self._self_sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._self_sock.connect(self.path)
            self._self_sock.setblocking(False)
        self.channel_info = f"unixcan channel {channel!r} ({self.path})"

        # counters (read them any time; they never reset)
        self.tx_frames = 0  #: frames passed to send()
        self.tx_dropped = 0  #: undelivered copies (one per peer and frame)
        self.tx_errors: Counter[str] = Counter()  #: undelivered copies by errno name
        self.rx_frames = 0  #: valid frames received
        self.rx_bad = 0  #: datagrams ignored: wrong size or impossible length field
        self.rx_fd_ignored = 0  #: FD frames ignored by a non-FD node
        self.stale_removed = 0  #: socket files of dead nodes unlinked
        self.rescans = 0  #: folder listings done
        self.last_rx_monotonic: float | None = None

        self._peers: dict[str, socket.socket] = {}
        self._peer_socks: list[socket.socket] = []
        self._peer_of: dict[socket.socket, str] = {}  # connected socket -> peer path
        self._scan_lock = threading.Lock()
        self._dir_mtime = -1
        self._next_scan = 0.0
        self._rescan(force=True)
        self.hellos = 0  #: announcements of newcomers received (each triggers a rescan)
        for peer in self._peer_socks:  # announce ourselves: existing nodes rescan at once
            with contextlib.suppress(OSError):
                peer.send(_HELLO)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    # ------------------------------------------------------------------ peers
    @property
    def peers(self) -> list[str]:
        """Socket paths of the nodes this one currently sends to."""
        return list(self._peers)

    def refresh_peers(self) -> None:
        """Rescan the channel folder now (normally done every ``rescan_interval`` s by send())."""
        self._rescan(force=True)

    def _rescan(self, force: bool = False) -> None:
        """Update the peer list from the folder; connect to new nodes, forget vanished ones."""
        with self._scan_lock:
            self._next_scan = time.monotonic() + self.rescan_interval
            try:
                mtime = os.stat(self.folder).st_mtime_ns
            except OSError:
                return
            # Directory mtimes have coarse (jiffy) resolution: list again while the last change is
            # recent, so two changes in one tick are not missed.
            recent = time.time_ns() - mtime < 1_000_000_000
            if not force and mtime == self._dir_mtime and not recent:
                return
            self._dir_mtime = mtime
            self.rescans += 1
            try:
                names = os.listdir(self.folder)
            except OSError:
                return
            own = os.path.basename(self.path)
            present = {str(self.folder / n) for n in names if n != own and _SOCK_RE.match(n)}
            peers = dict(self._peers)
            for path in list(peers):
                if path not in present:
                    self._close_peer(peers.pop(path))
            for path in present - peers.keys():
                sock = self._connect(path)
                if sock is not None:
                    peers[path] = sock
            self._peers = peers
            self._peer_of = {s: p for p, s in peers.items()}
            self._peer_socks = list(peers.values())

    def _connect(self, path: str) -> socket.socket | None:
        """Connected, non-blocking socket to a peer, or None (unlinks stale sockets)."""
        try:
            ino = os.stat(path).st_ino
        except OSError:
            return None
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.connect(path)
        except ConnectionRefusedError:  # nobody bound: the node died without unlinking
            sock.close()
            self._unlink_stale(path, ino)
            return None
        except OSError:
            sock.close()
            return None
        sock.setblocking(False)
        return sock

    def _unlink_stale(self, path: str, ino: int | None) -> None:
        try:
            if ino is None or os.stat(path).st_ino == ino:  # not replaced by a new node meanwhile
                os.unlink(path)
                self.stale_removed += 1
        except OSError:
            pass

    @staticmethod
    def _close_peer(sock: socket.socket) -> None:
        with contextlib.suppress(OSError):
            sock.close()

    def _on_send_error(self, sock: socket.socket, exc: OSError) -> None:
        """Count an undelivered copy; forget a dead peer and rescan at once."""
        self.tx_dropped += 1
        self.tx_errors[_errname(exc)] += 1
        if isinstance(exc, BlockingIOError):
            return  # peer alive but its queue is full: keep it
        path = self._peer_of.get(sock)
        with self._scan_lock:
            if path is not None and self._peers.get(path) is sock:
                peers = dict(self._peers)
                del peers[path]
                self._peers = peers
                self._peer_socks = list(peers.values())
                self._peer_of = {s: p for p, s in peers.items()}
        self._close_peer(sock)
        if path is not None and isinstance(exc, ConnectionRefusedError):
            self._unlink_stale(path, None)
        self._rescan(force=True)

    # ------------------------------------------------------------------ send
    def send(self, msg: Message, timeout: float | None = None) -> None:
        """Broadcast ``msg`` to every other node of the channel; never blocks.

        ``timeout`` is accepted for API compatibility and ignored (sends are non-blocking).
        Lost copies are counted (``tx_dropped``), not raised.
        """
        if self._is_shutdown:
            raise can.CanOperationError("unixcan: send on a bus that was shut down")
        can_id = msg.arbitration_id
        data = msg.data
        if not (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd or len(data) > 8):
            # the common case, a classical standard-ID data frame (~0.2 µs less than the general path)
            frame = CAN_FRAME.pack(can_id, len(data), data)
        else:
            frame = self._build_frame(msg, can_id, data)
        if time.monotonic() >= self._next_scan:
            self._rescan()
        self.tx_frames += 1
        for sock in self._peer_socks:
            try:
                sock.send(frame)
            except OSError as exc:
                self._on_send_error(sock, exc)
        if self._self_sock is not None:
            own = bytearray(frame)
            own[_OWN_OFFSET] = _OWN_MARK
            try:
                self._self_sock.send(own)
            except OSError as exc:
                self.tx_dropped += 1
                self.tx_errors["self_" + _errname(exc)] += 1

    def _build_frame(self, msg: Message, can_id: int, data: bytearray) -> bytes:
        """The datagram of any frame: extended IDs, remote and error frames, CAN FD."""
        if msg.is_extended_id:
            can_id |= CAN_EFF_FLAG
        if msg.is_remote_frame:
            can_id |= CAN_RTR_FLAG
        if msg.is_error_frame:
            can_id |= CAN_ERR_FLAG
        if msg.is_fd:
            if not self.fd:
                raise can.CanOperationError("unixcan: CAN FD frame on a classical bus (open it with fd=True)")
            if len(data) > 64:
                raise can.CanOperationError(f"unixcan: FD payload of {len(data)} bytes (max 64)")
            flags = CANFD_FDF
            if msg.bitrate_switch:
                flags |= CANFD_BRS
            if msg.error_state_indicator:
                flags |= CANFD_ESI
            frame = CANFD_FRAME.pack(can_id, _FD_ROUND_UP[len(data)], flags, bytes(data))
        else:
            if len(data) > 8:
                raise can.CanOperationError(f"unixcan: classical payload of {len(data)} bytes (max 8)")
            frame = CAN_FRAME.pack(can_id, msg.dlc if msg.is_remote_frame else len(data), bytes(data))
        return frame

    # ------------------------------------------------------------------ receive
    def _wait(self, timeout: float | None) -> bool:
        """Wait until the socket is readable or ``timeout`` s passed; True when readable."""
        fd = self._sock.fileno()
        if fd < _SELECT_FD_LIMIT:
            r, _, _ = select.select([fd], [], [], timeout)
            return bool(r)
        poller = select.poll()
        poller.register(fd, select.POLLIN)
        ms = None if timeout is None else max(0, int(timeout * 1000.0 + 0.999))
        return bool(poller.poll(ms))

    def recv(self, timeout: float | None = None) -> Message | None:
        """Next frame, or None after ``timeout`` s (None: wait forever); see BusABC.recv."""
        if self._filters is None:  # skip BusABC's filter loop (~1.5 µs per frame)
            return self._recv_internal(timeout)[0]
        deadline = None if timeout is None else time.monotonic() + timeout
        left = timeout
        while True:
            msg = self._recv_internal(left)[0]
            if msg is None:  # timeout, or shut down while waiting
                return None
            if self._matches_filters(msg):
                return msg
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return None

    def _recv_internal(self, timeout: float | None) -> tuple[Message | None, bool]:
        if timeout == 0.0 and not self._poll0.poll(0):
            return None, False
        # The receiving socket is blocking (sends go through the per-peer sockets): timeout None
        # is one blocking recv; otherwise select() (µs resolution, unlike poll's ms) then a
        # non-blocking recv.
        deadline = None if timeout is None else time.monotonic() + timeout
        sock = self._sock
        while True:
            try:
                if deadline is None:
                    frame = sock.recv(_RX_SIZE)
                else:
                    left = deadline - time.monotonic()
                    if left > 0.0 and not self._wait(left):
                        return None, False
                    frame = sock.recv(_RX_SIZE, _DONTWAIT)
            except BlockingIOError:
                if deadline is not None and time.monotonic() >= deadline:
                    return None, False
                continue
            except OSError as exc:
                if self._is_shutdown:
                    return None, False
                raise can.CanOperationError(f"unixcan: receive failed: {exc.strerror}", exc.errno) from exc
            t_wall = time.time()
            t_mono = time.monotonic()
            msg = self._parse(frame, t_wall, t_mono)
            if msg is not None:
                self.rx_frames += 1
                self.last_rx_monotonic = t_mono
                return msg, False
            if self._is_shutdown:
                return None, False

    def _parse(self, frame: bytes, t_wall: float, t_mono: float) -> UnixCanMessage | None:
        """Message from one datagram, or None (counted) when it is not a valid frame."""
        size = len(frame)
        if size == CAN_MTU:
            can_id, length, payload = _unpack_cc(frame)
            if length > 8:
                self.rx_bad += 1
                return None
            flags = 0
            is_fd = False
        elif size == CANFD_MTU:
            can_id, length, flags, payload = CANFD_FRAME.unpack(frame)
            if not self.fd:
                self.rx_fd_ignored += 1
                return None
            if length not in _CAN_FD_LENGTHS:
                self.rx_bad += 1
                return None
            is_fd = True
        else:
            if frame == _HELLO:
                self.hellos += 1
                self._rescan(force=True)
            elif frame == _WAKE:
                pass
            else:
                self.rx_bad += 1
            return None
        # Build the Message without its __init__ (~0.8 µs saved per frame); every slot of
        # can.Message is set as Message(..., check=False) would set it.
        msg = _new_message(UnixCanMessage)
        msg.timestamp = t_wall
        msg.timestamp_monotonic = t_mono
        msg.channel = self.channel
        msg.dlc = length
        msg.is_fd = is_fd
        msg.is_rx = frame[_OWN_OFFSET] != _OWN_MARK
        if can_id & _FLAGS_MASK:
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

    # ------------------------------------------------------------------ misc
    def fileno(self) -> int:
        """The receiving socket's file descriptor (readable when a frame is queued)."""
        return self._sock.fileno()

    @property
    def stats(self) -> dict[str, int]:
        """All counters in one dict (for run summaries)."""
        return {
            "tx_frames": self.tx_frames,
            "tx_dropped": self.tx_dropped,
            "rx_frames": self.rx_frames,
            "rx_bad": self.rx_bad,
            "rx_fd_ignored": self.rx_fd_ignored,
            "stale_removed": self.stale_removed,
            "hellos": self.hellos,
            "peers": len(self._peers),
            **{f"tx_err_{k}": v for k, v in sorted(self.tx_errors.items())},
        }

    def shutdown(self) -> None:
        """Stop periodic tasks, close the sockets and unlink this node's socket file."""
        if self._is_shutdown:
            return
        super().shutdown()
        with contextlib.suppress(OSError):  # wake a thread blocked in recv(None)
            waker = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            waker.setblocking(False)
            waker.sendto(_WAKE, self.path)
            waker.close()
        for sock in self._peer_socks:
            self._close_peer(sock)
        self._peers, self._peer_socks, self._peer_of = {}, [], {}
        if self._self_sock is not None:
            self._close_peer(self._self_sock)
        try:
            if os.stat(self.path).st_ino == self._ino:  # still ours, not a successor's
                os.unlink(self.path)
        except OSError:
            pass
        with contextlib.suppress(OSError):
            os.rmdir(self.folder)  # only succeeds when this was the channel's last node
        self._close_peer(self._sock)

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        root = channel_folder("x").parent
        try:
            names = sorted(p.name for p in root.iterdir() if p.is_dir())
        except OSError:
            return []
        return [{"interface": "unixcan", "channel": n} for n in names]
