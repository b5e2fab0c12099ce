"""The output contract of every verb that writes a folder (run, bench, tune, sweep, timing).

An output folder that cannot be made or written (a file where the folder should be, /proc, a
read-only mount, no permission) is found before any work starts: :func:`claim_out_dir` makes the
folder and writes and removes a probe file in it. A write that fails later (a full disk, an I/O
error) inside :class:`OutputGuard` removes every file the verb had created in the folder — except
the ones named to keep, such as a tune's study storage, which holds what was measured — and the
folder itself when the verb made it, then raises :class:`OutputError`: the command line prints its
one line and exits with status 4. Nothing half-written is left.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
from pathlib import Path
from types import TracebackType

from emulator.runtime.exit_status import EXIT_OUTPUT

__all__ = ["EXIT_OUTPUT", "OutputError", "OutputGuard", "claim_out_dir"]

#: the errors of a write that the folder, not the verb, is to blame for
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO, errno.EACCES, errno.EPERM})

PROBE_BYTES = 4096  # one page: a full disk refuses it (a 0-byte file may still be created)


class OutputError(Exception):
    """The output folder cannot be made or written (a file for a folder, /proc, read-only, a full
    disk); ``str()`` is the one line shown to the user."""


def _why(exc: OSError) -> str:
    return exc.strerror or errno.errorcode.get(exc.errno or 0, "") or type(exc).__name__


def claim_out_dir(out: Path, flag: str = "--out") -> bool:
    """Make the output folder ``out`` (and its parents) and prove it writable with a probe file.
    Returns whether the folder was made here. Raises OutputError, leaving nothing made."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{flag} {out}: is a file, not a folder")
    made = _first_missing(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".pmsm-hil-probe-{os.getpid()}"
        try:
            with probe.open("wb") as f:
                f.write(b"\0" * PROBE_BYTES)
                f.flush()
                os.fsync(f.fileno())
        finally:
            with contextlib.suppress(OSError):
                probe.unlink()
    except OSError as exc:
        if made is not None:
            shutil.rmtree(made, ignore_errors=True)
        raise OutputError(f"{flag} {out}: cannot write there: {_why(exc)}") from None
    return made is not None


def _first_missing(out: Path) -> Path | None:
    """The outermost folder of ``out`` that does not exist yet (what mkdir -p would make)."""
    missing = None
    p = out.absolute()
    while not p.exists():
        missing = p
        if p.parent == p:
            break
        p = p.parent
    return missing


class OutputGuard:
    """Writes into an output folder, all or nothing: a write error raised inside (WRITE_ERRNOS: a
    full disk, a read-only or failing device, no permission) removes what was
    created in the folder since the guard was entered (but the names in ``keep``), and the folder
    when ``made`` says the verb made it and nothing kept remains; it is raised again as
    OutputError naming the file and the reason."""

    def __init__(self, out: Path, made: bool, keep: tuple[str, ...] = ()) -> None:
        self.out = Path(out)
        self.made = made
        self.keep = set(keep)
        self._before: set[Path] = set()

    def __enter__(self) -> OutputGuard:
        self._before = set(self._entries())
        return self

    def _entries(self) -> list[Path]:
        if not self.out.is_dir():
            return []
        return list(self.out.rglob("*"))

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, _tb: TracebackType | None) -> bool:
        if not isinstance(exc, OSError) or exc.errno not in WRITE_ERRNOS:
            return False
        self.discard_new()
        where = exc.filename or self.out
        raise OutputError(f"{where}: cannot be written: {_why(exc)}; nothing partial is left in {self.out}") from None

    def discard_new(self, keep: set[str] | None = None) -> None:
        """Remove the files created since the guard was entered (but those named in ``keep``, by
        default the guard's own), and the folder when it was made here and holds nothing else."""
        kept = self.keep if keep is None else keep
        new = [p for p in self._entries() if p not in self._before and p.name not in kept]
        for p in new:
            if not p.is_dir():
                with contextlib.suppress(OSError):
                    p.unlink()
        for d in sorted((p for p in new if p.is_dir()), key=lambda p: -len(p.parts)):
            with contextlib.suppress(OSError):
                d.rmdir()  # a new folder goes once empty (what is kept stays, with its folder)
        if self.made:
            with contextlib.suppress(OSError):
                self.out.rmdir()
