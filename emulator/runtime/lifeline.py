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


def process_alive(pid: int) -> bool:
    """True while process ``pid`` exists (someone else's included)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
