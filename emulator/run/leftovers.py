"""What a killed run leaves behind, found and undone: by the next run and by ``pmsm-hil doctor``.

A run whose host was SIGKILLed cannot clean up after itself. Its nodes die with it
(emulator/runtime/lifeline.py), but these outlive them:

* the CPU isolation (kernel threads, IRQs and the workqueue mask moved off the plant's CPU):
  recorded in a state file while in force, restored from it (emulator/runtime/isolation.py);
* the kernel knobs held for the run (RT throttling lifted, guest halt-polling): recorded the
  same way, put back once no live run holds them (emulator/runtime/knobs.py);
* its shared-memory segments and recording spool in /dev/shm, named ``pmsmhil-<host pid>-…``:
  removed once that pid is gone;
* the unixcan sockets of its SIGKILLed nodes (and their channel folders): unlinked once nobody
  is bound to them (live runs' sockets are left alone);
* the spec files of its nodes in the run folder (harmless; left for the post-mortem).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from canbus.claim import remove_stale_locks
from canbus.unixcan import default_root
from canbus.unixcan.peers import remove_stale_channels
from emulator.runtime import knobs
from emulator.runtime.isolation import restore_leftovers
from emulator.runtime.lifeline import process_alive

SHM_DIR = Path("/dev/shm")
_OWNED = re.compile(r"^pmsmhil-(\d+)-")


def stale_segments() -> list[Path]:
    """Shared-memory files of runs whose host process is gone (this user's only)."""
    out = []
    try:
        entries = list(SHM_DIR.iterdir())
    except OSError:
        return out
    for p in entries:
        m = _OWNED.match(p.name)
        try:
            mine = p.stat().st_uid == os.geteuid()
        except OSError:
            continue
        if m and mine and not process_alive(int(m.group(1))):
            out.append(p)
    return out


def clean_leftovers() -> list[str]:
    """Undo what killed runs left; one line per thing undone."""
    done = []
    for iso in restore_leftovers():
        done.append(f"restored the isolation of CPU {iso.cpu} left by run process {iso.owner}: "
                    f"{len(iso.threads)} kernel threads, {len(iso.irqs)} IRQs"
                    f"{', the workqueue mask' if iso.workqueue_mask else ''}")  # fmt: skip
    for h in knobs.release_leftovers():
        done.append(f"dropped the hold of run process {h.owner} on {h.knob.path} "
                    f"({h.old} goes back once no run holds it)")
    for p in stale_segments():
        try:
            size = p.stat().st_size
            p.unlink()
        except OSError:
            continue
        done.append(f"removed {p} ({size / 1e6:.1f} MB) left by a killed run")
    root = default_root()
    if root.is_dir() and not root.is_symlink() and root.stat().st_uid == os.geteuid():
        done += remove_stale_channels(root)
    locks = remove_stale_locks()
    if locks:
        done.append(f"removed {locks} bus lock file{'s' if locks != 1 else ''} that no run holds")
    return done
