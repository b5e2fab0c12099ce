"""The nodes of a ``unixcan`` channel: its folder of sockets, and the filters each node publishes.

Every node binds ``<root>/<channel>/<pid>-<n>.sock``. A node opened with ``can_filters`` also
publishes them next to its socket (``<pid>-<n>.sock.filters``, JSON, written before the bind and
replaced atomically on a change), and every sender applies them before it sends: a frame no
filter of a node accepts is never queued there, as the kernel does for a SocketCAN raw socket's
CAN_RAW_FILTER. So a node that listens to a few IDs (the host: the status frames) costs the
others nothing and never fills up with traffic it would throw away.

:class:`PeerTable` keeps one connected, non-blocking socket per other node, with what it accepts,
rescanning the folder when it changed (a ``stat`` of the folder, a listing only then) and
unlinking sockets left by dead processes (``ECONNREFUSED`` on connect).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
import threading
import time
from pathlib import Path
from typing import Any

_SOCK_RE = re.compile(r"^(\d+)-(\d+)\.sock$")
FILTERS_SUFFIX = ".filters"
STD_IDS = range(0x800)  # every 11-bit identifier


def filters_path(sock_path: str) -> str:
    return sock_path + FILTERS_SUFFIX


def unlink_socket(sock_path: str) -> None:
    """Remove a dead node's socket file and its filter file (raises OSError for the socket)."""
    os.unlink(sock_path)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(filters_path(sock_path))


def write_filters(sock_path: str, filters: list[dict[str, Any]] | None) -> None:
    """Publish (or, with None, withdraw) a node's receive filters, atomically."""
    path = filters_path(sock_path)
    if not filters:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        return
    rows = [{"can_id": int(f["can_id"]), "can_mask": int(f["can_mask"]), "extended": f.get("extended")}
            for f in filters]  # fmt: skip
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        json.dump(rows, fh)
    os.replace(tmp, path)


class Acceptance:
    """What one peer accepts: a set of standard IDs (the fast path) and its filter list."""

    __slots__ = ("filters", "std")

    def __init__(self, filters: list[dict[str, Any]]) -> None:
        self.filters = filters
        self.std = frozenset(i for i in STD_IDS if self.matches(i, False))

    def matches(self, can_id: int, extended: bool) -> bool:
        """python-can's rule: some filter has (id ^ can_id) & can_mask == 0 and, if it says, the same kind."""
        for f in self.filters:
            ext = f.get("extended")
            if ext is not None and bool(ext) != extended:
                continue
            if (can_id ^ f["can_id"]) & f["can_mask"] == 0:
                return True
        return False


def _read_acceptance(sock_path: str) -> tuple[int, Acceptance | None]:
    """(mtime of the peer's filters file or 0, its acceptance or None: it takes every frame)."""
    path = filters_path(sock_path)
    try:
        mtime = os.stat(path).st_mtime_ns
        with open(path) as fh:
            rows = json.load(fh)
    except (OSError, ValueError):
        return 0, None
    if not isinstance(rows, list) or not rows:
        return mtime, None
    try:
        return mtime, Acceptance([dict(r) for r in rows])
    except (TypeError, KeyError):
        return mtime, None


class PeerTable:
    """The other nodes of one channel folder, as the sender ``own`` sees them."""

    def __init__(self, folder: Path, own: str, rescan_interval: float) -> None:
        self.folder = folder
        self.own = os.path.basename(own)
        self.rescan_interval = rescan_interval
        self.targets: list[tuple[socket.socket, Acceptance | None]] = []  # what send() iterates
        self.stale_removed = 0  #: socket files of dead nodes unlinked
        self.rescans = 0  #: folder listings done
        self._peers: dict[str, socket.socket] = {}
        self._accept: dict[str, tuple[int, Acceptance | None]] = {}
        self._path_of: dict[socket.socket, str] = {}
        self._lock = threading.Lock()
        self._dir_mtime = -1
        self.next_scan = 0.0

    @property
    def paths(self) -> list[str]:
        return list(self._peers)

    def rescan(self, force: bool = False) -> None:
        """Update the peers from the folder: connect to new nodes, forget vanished ones, re-read filters."""
        with self._lock:
            self.next_scan = time.monotonic() + self.rescan_interval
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
            present = {str(self.folder / n) for n in names if n != self.own and _SOCK_RE.match(n)}
            peers = dict(self._peers)
            for path in list(peers):
                if path not in present:
                    self._close(peers.pop(path))
                    self._accept.pop(path, None)
            for path in present - peers.keys():
                sock = self._connect(path)
                if sock is not None:
                    peers[path] = sock
            for path in peers:
                seen = self._accept.get(path)
                try:
                    mtime_f = os.stat(filters_path(path)).st_mtime_ns
                except OSError:
                    mtime_f = 0
                if seen is None or seen[0] != mtime_f:
                    self._accept[path] = _read_acceptance(path)
            self._install(peers)

    def socket_of(self, path: str) -> socket.socket | None:
        """The connected socket to the peer bound at ``path`` (None: not known)."""
        return self._peers.get(path)

    def drop(self, sock: socket.socket) -> str | None:
        """Forget a peer whose socket failed; returns its path."""
        with self._lock:
            path = self._path_of.get(sock)
            if path is not None and self._peers.get(path) is sock:
                peers = dict(self._peers)
                del peers[path]
                self._accept.pop(path, None)
                self._install(peers)
        self._close(sock)
        return path

    def _install(self, peers: dict[str, socket.socket]) -> None:
        self._peers = peers
        self._path_of = {s: p for p, s in peers.items()}
        self.targets = [(s, self._accept.get(p, (0, None))[1]) for p, s in peers.items()]

    def close_all(self) -> None:
        for sock in self._peers.values():
            self._close(sock)
        self._peers, self._path_of, self.targets = {}, {}, []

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
            self.unlink_stale(path, ino)
            return None
        except OSError:
            sock.close()
            return None
        sock.setblocking(False)
        return sock

    def unlink_stale(self, path: str, ino: int | None) -> None:
        try:
            if ino is None or os.stat(path).st_ino == ino:  # not replaced by a new node meanwhile
                unlink_socket(path)
                self.stale_removed += 1
        except OSError:
            pass

    @staticmethod
    def _close(sock: socket.socket) -> None:
        with contextlib.suppress(OSError):
            sock.close()


STALE_FILTERS_S = 10.0  # [s] a filter file without its socket for this long belongs to a dead node


def remove_stale_channels(root: Path) -> list[str]:
    """Unlink the sockets (and their filter files) of dead nodes under ``root`` and remove the
    channel folders left empty: what SIGKILLed nodes leave behind. Returns one line per folder
    cleaned; live nodes' sockets are left alone."""
    done: list[str] = []
    try:
        folders = [d for d in root.iterdir() if d.is_dir() and not d.is_symlink()]
    except OSError:
        return done
    for folder in folders:
        stale = 0
        for sock_path in folder.glob("*.sock"):
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            try:
                probe.connect(str(sock_path))
            except ConnectionRefusedError:  # nobody bound: its node died without unlinking
                with contextlib.suppress(OSError):
                    unlink_socket(str(sock_path))
                    stale += 1
            except OSError:
                pass
            finally:
                probe.close()
        for leftover in folder.glob("*.filters"):  # a filter file whose socket is gone (for a while:
            try:  # a node writes its filters just before it binds)
                if not leftover.with_suffix("").exists() and time.time() - leftover.stat().st_mtime > STALE_FILTERS_S:
                    leftover.unlink()
            except OSError:
                pass
        with contextlib.suppress(OSError):
            folder.rmdir()  # only when empty
            done.append(f"removed the unixcan channel {folder.name} ({stale} stale sockets) in {root}")
            continue
        if stale:
            done.append(f"removed {stale} stale sockets of unixcan channel {folder.name} in {root}")
    return done
