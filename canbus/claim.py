"""One run per channel (and per CPU, per study storage): a run claims what it must not share for
as long as it runs.

Two runs on one channel read each other's feedback and commands and wreck each other. A run takes
an exclusive ``flock`` on ``<lock folder>/<interface>-<channel>.lock`` (this user's private
folder: ``$XDG_RUNTIME_DIR/pmsm-hil-locks`` or ``/tmp/pmsm-hil-locks-<uid>``, 0700 and checked)
and holds it until it ends; a second run on the same channel is refused with the holder's pid.
The kernel drops the lock when its holder dies, however it dies: a killed run never leaves a
channel claimed. A run that ends removes its lock file while it still holds the lock; a claimer
that locked a file removed meanwhile tries again on the new one, so two runs never hold one
channel. (A killed run's file stays, unlocked, and is reused or removed by ``pmsm-hil doctor``.)
A name of any length or alphabet makes a valid file name (a long one is shortened with a hash
of the whole). Runs of other users, and other programs on a SocketCAN interface, are not seen:
the claim is between the runs of this project. The same lock, under other names, claims the CPUs
of a real-time run and the storage of a tune (emulator/runtime/cpu_claim.py, emulator/study/tune.py).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import re
import stat
from collections.abc import Callable
from pathlib import Path


class ClaimBusyError(RuntimeError):
    """The resource is claimed by another run; ``str()`` is one line for the user."""


class ChannelBusyError(ClaimBusyError):
    """The channel is claimed by another run."""


class PrivateFolderError(RuntimeError):
    """A folder that must be this user's private one is not; ``str()`` says which and why."""


def private_folder(path: Path) -> Path:
    """Create ``path`` 0700 if needed and check it is this user's own private folder: a real
    folder (not a symlink), owned by the effective uid, no access for group or others."""
    with contextlib.suppress(FileExistsError):
        os.makedirs(path, mode=0o700)
    st = os.lstat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise PrivateFolderError(f"{path} is not a folder (a symlink or a file)")
    if st.st_uid != os.geteuid() or st.st_mode & 0o077:
        raise PrivateFolderError(
            f"{path} is owned by uid {st.st_uid} with mode {stat.S_IMODE(st.st_mode):04o}; it must be "
            f"yours (uid {os.geteuid()}) and 0700: remove it"
        )
    return path


def user_runtime_folder(name: str) -> Path:
    """``$XDG_RUNTIME_DIR/<name>`` where there is one, else ``/tmp/<name>-<uid>`` (not created)."""
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and os.path.isdir(xdg):
        return Path(xdg) / name
    return Path("/tmp") / f"{name}-{os.geteuid()}"


class Claim:
    """The exclusive claim of one run on a named resource (a bus channel, a CPU, a study's
    storage); :meth:`release` ends it. ``busy`` is the line a second claimer is refused with, its
    ``{pid}`` the holder's; ``wait`` blocks until the holder ends instead (``on_wait`` is told
    the holder's pid first)."""

    error: type[ClaimBusyError] = ClaimBusyError

    def __init__(self, kind: str, key: str | None, busy: str, folder: Path | None = None, *, wait: bool = False,
                 on_wait: Callable[[str], None] | None = None) -> None:  # fmt: skip
        self.name = f"{kind}/{key}"
        root = private_folder(folder or user_runtime_folder("pmsm-hil-locks"))
        self.path = root / f"{lock_name(kind, key)}.lock"
        self._fd: int | None = None
        for _ in range(100):  # each retry follows a holder that ended between our open and our lock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                if not wait:
                    os.close(fd)
                    raise self.error(busy.format(pid=holder)) from None
                if on_wait is not None:
                    on_wait(holder)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX)  # until the holder ends (a signal interrupts it)
                except BaseException:
                    os.close(fd)
                    raise
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                break
            os.close(fd)  # we locked a file its last holder removed: claim the one there now
        if self._fd is None:
            raise self.error(f"{self.name}: its lock file keeps changing; try again")
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        """End the claim: the lock file goes (while still locked), then the lock."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self._fd)  # closing drops the flock
            self._fd = None


class ChannelClaim(Claim):
    """The exclusive claim of one run on ``interface``/``channel``."""

    error = ChannelBusyError

    def __init__(self, interface: str, channel: str | None, folder: Path | None = None) -> None:
        super().__init__(interface, channel, f"bus {interface}/{channel} is in use by another pmsm-hil run (pid {{pid}}): "
                         "give this run another --channel, or leave it to choose its own", folder)  # fmt: skip


def lock_name(interface: str, channel: str | None) -> str:
    """The lock file's name for a bus: its characters outside [A-Za-z0-9_.-] made "_", and a
    name over 80 characters cut to 60 plus 16 hex digits of the SHA-256 of the whole (unique)."""
    full = f"{interface}-{channel}"
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", full)
    if len(safe) <= 80:
        return safe
    return f"{safe[:60]}-{hashlib.sha256(full.encode()).hexdigest()[:16]}"


def remove_stale_locks(folder: Path | None = None) -> int:
    """Remove the lock files no run holds (left by killed runs); returns how many. A file is
    removed only while this process holds its lock, so a run claiming it meanwhile is not hurt."""
    root = folder or user_runtime_folder("pmsm-hil-locks")
    try:
        private_folder(root)
        paths = sorted(root.glob("*.lock"))
    except (OSError, PrivateFolderError):
        return 0
    removed = 0
    for path in paths:
        try:
            fd = os.open(path, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)  # a live run's
            continue
        with contextlib.suppress(OSError):
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                os.unlink(path)
                removed += 1
        os.close(fd)
    return removed
