"""A child process of a run dies with its parent: no node or viz outlives a killed host.

Linux's ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` asks the kernel to send the child SIGTERM when the
thread that forked it dies, whatever killed it (SIGKILL included). It is set between fork and exec
(``subprocess.Popen(preexec_fn=...)``) and survives the exec; a parent that died before the call
would never signal, so the child then checks that its parent is still the one that forked it.
Every node handles SIGTERM like Ctrl-C (it stops within a period and writes its report).
"""

from __future__ import annotations

import ctypes
import os
import signal
from collections.abc import Callable

PR_SET_PDEATHSIG = 1  # include/uapi/linux/prctl.h
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # each means "stop now, cleanly"

_prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved in the parent: the child only calls it


def die_with_parent() -> Callable[[], None]:
    """A ``preexec_fn`` for :class:`subprocess.Popen`: the child gets SIGTERM when this process dies."""
    parent = os.getpid()

    def preexec() -> None:
        stop_when_parent_dies(parent)

    return preexec


def stop_when_parent_dies(parent: int) -> None:
    """From now on this process gets SIGTERM when ``parent`` (its parent) dies; it exits at once
    if ``parent`` is already gone (then it would never be signalled)."""
    _prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def stat_fields(pid: int) -> list[str] | None:
    """The fields of ``/proc/PID/stat`` from field 3 (state) on, or None if ``pid`` is gone. The
    command name (field 2) may hold spaces and parentheses, so the split starts after its last ")"."""
    try:
        stat = open(f"/proc/{pid}/stat").read()  # noqa: SIM115 - one short read
    except OSError:
        return None
    return stat[stat.rindex(")") + 2 :].split()


def process_start(pid: int) -> int | None:
    """When process ``pid`` started, in clock ticks since boot (``/proc/PID/stat`` field 22), or
    None if it is gone: with the pid, it names one process (a pid is reused, the pair is not)."""
    fields = stat_fields(pid)
    return None if fields is None else int(fields[19])


def process_alive(pid: int, start: int | None = None) -> bool:
    """True while process ``pid`` exists (someone else's included) and, given ``start`` (from
    :func:`process_start`), is the process that had that pid then, not a later one."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return start is None or process_start(pid) == start
