""":class:`UnixCanBus`: one node's end of a ``unixcan`` channel (see the package docstring)."""

from __future__ import annotations

import collections
import contextlib
import errno
import itertools
import os
import re
import select
import socket
import time
from collections import Counter
from pathlib import Path
from typing import Any

import can
from can import BusABC, CanProtocol, Message

from canbus.claim import PrivateFolderError, private_folder, user_runtime_folder
from canbus.unixcan import peers as peer_folder
from canbus.unixcan import wire
from canbus.unixcan.peers import PeerTable

ROOT_NAME = "pmsm-hil-can"
_CHANNEL_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_SUN_PATH_MAX = 107  # sizeof(sockaddr_un.sun_path) - 1
_SELECT_FD_LIMIT = 1024
_DONTWAIT = socket.MSG_DONTWAIT
_node_counter = itertools.count()


def default_root() -> Path:
    """This user's private root of the channels: ``$PMSM_HIL_CAN_DIR``, else
    ``$XDG_RUNTIME_DIR/pmsm-hil-can`` (systemd's per-user runtime folder), else
    ``/tmp/pmsm-hil-can-<uid>``. Never a folder shared with other users: a channel is a bus that
    anyone who can enter its folder can speak on."""
    env = os.environ.get("PMSM_HIL_CAN_DIR")
    return Path(env) if env else user_runtime_folder(ROOT_NAME)


def private_root(root: Path) -> Path:
    """Create ``root`` 0700 if needed and check that it is this user's own private folder (one
    that someone else created or opened could be used to eavesdrop on or speak on every channel
    in it); raises CanInitializationError."""
    try:
        return private_folder(root)
    except PrivateFolderError as exc:
        raise can.CanInitializationError(f"unixcan: socket folder {exc}, or set PMSM_HIL_CAN_DIR to a private folder") from None


def channel_folder(channel: str, root: str | os.PathLike | None = None) -> Path:
    """The folder holding the node sockets of ``channel``."""
    return Path(root if root is not None else default_root()) / channel


def _errname(err: OSError) -> str:
    return errno.errorcode.get(err.errno or 0, str(err.errno))


class UnixCanBus(BusABC):
    """python-can bus over AF_UNIX datagram sockets.

    :param channel: channel name (``[A-Za-z0-9_.-]``, e.g. ``"pmsm0"``); nodes on the same channel
        see each other's frames.
    :param can_filters: python-can receive filters; published to the channel's other nodes, which
        send this node only the frames they accept (canbus/unixcan/peers.py).
    :param receive_own_messages: deliver this node's own sent frames back to it (``is_rx=False``).
    :param fd: allow CAN FD frames (72-byte ``canfd_frame``); a non-FD node ignores FD frames
        (counted in ``rx_fd_ignored``) as a SocketCAN raw socket without CAN_RAW_FD_FRAMES does.
    :param socket_dir: root folder of the channels (default :func:`default_root`); it must be
        this user's and 0700 (:func:`private_root` creates it so).
    :param rescan_interval: seconds between peer-folder checks while sending (default 0.05).
    :param send_wait: seconds one send() may wait, in all, for peers whose queue is full to take
        the frame (default 0.1): a peer that still has not taken it loses that copy (counted) and
        is not waited for again until it takes one. The real-time nodes pass 0: a stalled peer
        never delays them.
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
        send_wait: float = 0.1,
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
        self.send_wait = max(0.0, float(send_wait))
        self._stalled: set[socket.socket] = set()  # peers that let a wait run out, not waited for again
        self.receive_own_messages = bool(receive_own_messages)
        self._can_protocol = CanProtocol.CAN_FD if self.fd else CanProtocol.CAN_20
        self.folder = channel_folder(channel, socket_dir)
        self.path = str(self.folder / f"{os.getpid()}-{next(_node_counter)}.sock")
        if len(os.fsencode(self.path)) > _SUN_PATH_MAX:
            raise can.CanInitializationError(
                f"unixcan: socket path {self.path!r} exceeds {_SUN_PATH_MAX} bytes; use a shorter socket_dir"
            )
        self._sock = self._bind(rcvbuf, can_filters)
        # poll(0) says "nothing queued" in ~0.8 µs; a non-blocking recv raising BlockingIOError
        # takes ~2.5 µs. The real-time loops drain with recv(0.0) every tick, mostly to find it empty.
        self._poll0 = select.poll()
        self._poll0.register(self._sock.fileno(), select.POLLIN)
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
        self.hellos = 0  #: announcements of newcomers received (each triggers a rescan)
        self.last_rx_monotonic: float | None = None

        self.welcomes = 0  #: peers that answered this node's hello
        self._early: collections.deque[Message] = collections.deque()  # frames that came with the welcomes

        self._table = PeerTable(self.folder, self.path, float(rescan_interval))
        self._table.rescan(force=True)
        hello = wire.HELLO + os.path.basename(self.path).encode()
        for peer, _ in self._table.targets:  # announce ourselves: existing nodes rescan at once
            with contextlib.suppress(OSError):  # a full queue (a peer not receiving): it rescans at its next send
                peer.send(hello)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        self._await_welcomes(len(self._table.targets), time.monotonic() + float(rescan_interval))

    def _await_welcomes(self, expected: int, deadline: float) -> None:
        """Return once every announced peer has answered, or at ``deadline``: a peer that is not
        receiving rescans at its next send once ``rescan_interval`` has passed, and the deadline is
        that long after this node's bind. Either way, a frame any peer sends after the constructor
        returns reaches this node, as on SocketCAN. Frames that arrive meanwhile are kept for recv."""
        sock = self._sock
        while self.welcomes < expected:
            left = deadline - time.monotonic()
            if left <= 0.0 or not self._wait(left):
                return
            try:
                frame = sock.recv(wire.RX_SIZE, _DONTWAIT)
            except BlockingIOError:
                continue
            except OSError:
                return
            msg = self._take(frame)
            if msg is not None:
                self._early.append(msg)

    def _bind(self, rcvbuf: int | None, can_filters: Any) -> socket.socket:
        """This node's socket in the channel folder (its filters published first)."""
        try:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            if rcvbuf:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(rcvbuf))
            private_root(self.folder.parent)
            for attempt in range(3):
                self.folder.mkdir(mode=0o700, exist_ok=True)
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.path)  # left by a dead process that had our pid
                try:
                    peer_folder.write_filters(self.path, can_filters)  # before the bind: no peer sees us unfiltered
                    sock.bind(self.path)
                    return sock
                except FileNotFoundError:  # the last node removed the empty folder meanwhile
                    if attempt == 2:
                        raise
        except OSError as exc:
            raise can.CanInitializationError(
                f"unixcan: cannot bind {self.path}: {exc.strerror or exc}", exc.errno
            ) from exc
        raise AssertionError("unreachable")

    # ------------------------------------------------------------------ peers
    @property
    def peers(self) -> list[str]:
        """Socket paths of the nodes this one currently sends to."""
        return self._table.paths

    @property
    def stale_removed(self) -> int:
        """Socket files of dead nodes unlinked."""
        return self._table.stale_removed

    @property
    def rescans(self) -> int:
        """Folder listings done."""
        return self._table.rescans

    def refresh_peers(self) -> None:
        """Rescan the channel folder now (normally done every ``rescan_interval`` s by send())."""
        self._table.rescan(force=True)

    def _apply_filters(self, filters: Any) -> None:
        """python-can's hook of set_filters(): publish them (the peers read them at their next rescan)."""
        if not self._is_shutdown:
            peer_folder.write_filters(self.path, filters)

    def _on_send_error(self, sock: socket.socket, exc: OSError) -> None:
        """Count an undelivered copy; forget a dead peer and rescan at once."""
        self.tx_dropped += 1
        self.tx_errors[_errname(exc)] += 1
        if isinstance(exc, BlockingIOError):
            return  # peer alive but its queue is full: keep it
        self._stalled.discard(sock)
        path = self._table.drop(sock)
        if path is not None and isinstance(exc, ConnectionRefusedError):
            self._table.unlink_stale(path, None)
        self._table.rescan(force=True)

    # ------------------------------------------------------------------ send
    def _wait_to_send(self, sock: socket.socket, frame: bytes, deadline: float) -> bool:
        """Retry ``frame`` to a peer whose queue is full until ``deadline``: True once it took it.
        A peer that lets the wait run out is marked stalled and not waited for again until it
        takes a frame."""
        if sock in self._stalled:
            return False
        poller = select.poll()
        poller.register(sock.fileno(), select.POLLOUT)  # a datagram peer is writable when its queue has room
        while (left := deadline - time.monotonic()) > 0.0:
            poller.poll(max(1, int(left * 1000.0)))
            try:
                sock.send(frame)
                return True
            except BlockingIOError:
                continue
        self._stalled.add(sock)
        return False

    def send(self, msg: Message, timeout: float | None = None) -> None:
        """Send ``msg`` to every other node of the channel that accepts it.

        A peer whose queue is full is waited for, up to ``timeout`` s in all (None: the bus's
        ``send_wait``; 0: never wait), then loses that copy. Lost copies are counted
        (``tx_dropped``), never raised.
        """
        if self._is_shutdown:
            raise can.CanOperationError("unixcan: send on a bus that was shut down")
        frame = wire.encode(msg, self.fd)
        table = self._table
        if time.monotonic() >= table.next_scan:
            table.rescan()
        self.tx_frames += 1
        can_id = msg.arbitration_id
        standard = not msg.is_extended_id
        deadline = 0.0
        stalled = self._stalled
        for sock, accept in table.targets:
            if accept is not None and not (can_id in accept.std if standard else accept.matches(can_id, True)):
                continue
            try:
                sock.send(frame)
                if stalled:
                    stalled.discard(sock)  # it takes frames again
            except BlockingIOError as exc:
                if not deadline:
                    wait = self.send_wait if timeout is None else max(0.0, float(timeout))
                    deadline = time.monotonic() + wait if wait > 0.0 else -1.0
                if deadline < 0.0 or not self._wait_to_send(sock, frame, deadline):
                    self._on_send_error(sock, exc)
            except OSError as exc:
                self._on_send_error(sock, exc)
        if self._self_sock is not None:
            own = bytearray(frame)
            own[wire.OWN_OFFSET] = wire.OWN_MARK
            try:
                self._self_sock.send(own)
            except OSError as exc:
                self.tx_dropped += 1
                self.tx_errors["self_" + _errname(exc)] += 1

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
        if self._early:
            return self._early.popleft(), False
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
                    frame = sock.recv(wire.RX_SIZE)
                else:
                    left = deadline - time.monotonic()
                    if left > 0.0 and not self._wait(left):
                        return None, False
                    frame = sock.recv(wire.RX_SIZE, _DONTWAIT)
            except BlockingIOError:
                if deadline is not None and time.monotonic() >= deadline:
                    return None, False
                continue
            except OSError as exc:
                if self._is_shutdown:
                    return None, False
                raise can.CanOperationError(f"unixcan: receive failed: {exc.strerror}", exc.errno) from exc
            msg = self._take(frame)
            if msg is not None:
                return msg, False
            if self._is_shutdown:
                return None, False

    def _take(self, frame: bytes) -> Message | None:
        """One received datagram: its message, or None after handling what is not a frame (a
        newcomer's hello is answered with a welcome once it is added)."""
        t_mono = time.monotonic()
        msg = wire.decode(frame, self.channel, self.fd, time.time(), t_mono)
        if not isinstance(msg, str):
            self.rx_frames += 1
            self.last_rx_monotonic = t_mono
            return msg
        if msg == "hello":
            self.hellos += 1
            self._table.rescan(force=True)
            name = frame[len(wire.HELLO) :].decode(errors="replace")
            peer = self._table.socket_of(str(self.folder / name)) if name else None
            if peer is not None:
                with contextlib.suppress(OSError):
                    peer.send(wire.WELCOME)
        elif msg == "welcome":
            self.welcomes += 1
        elif msg == "bad":
            self.rx_bad += 1
        elif msg == "fd_ignored":
            self.rx_fd_ignored += 1
        return None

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
            "peers": len(self.peers),
            **{f"tx_err_{k}": v for k, v in sorted(self.tx_errors.items())},
        }

    def shutdown(self) -> None:
        """Stop periodic tasks, close the sockets and unlink this node's socket (and filters) file."""
        if self._is_shutdown:
            return
        super().shutdown()
        with contextlib.suppress(OSError):  # wake a thread blocked in recv(None)
            waker = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            waker.setblocking(False)
            waker.sendto(wire.WAKE, self.path)
            waker.close()
        self._table.close_all()
        if self._self_sock is not None:
            with contextlib.suppress(OSError):
                self._self_sock.close()
        try:
            if os.stat(self.path).st_ino == self._ino:  # still ours, not a successor's
                os.unlink(self.path)
                peer_folder.write_filters(self.path, None)
        except OSError:
            pass
        with contextlib.suppress(OSError):
            os.rmdir(self.folder)  # only succeeds when this was the channel's last node
        with contextlib.suppress(OSError):
            self._sock.close()

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        root = channel_folder("x").parent
        try:
            names = sorted(p.name for p in root.iterdir() if p.is_dir())
        except OSError:
            return []
        return [{"interface": "unixcan", "channel": n} for n in names]
