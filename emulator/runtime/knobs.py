"""Kernel knobs a real-time run sets for its length, and puts back: RT throttling, halt-polling.

Why, measured on this VM (docs/performance.md, "The pair at the machine's floor"):

* ``/proc/sys/kernel/sched_rt_runtime_us`` → -1. The plant spins through its whole period at
  SCHED_FIFO (``realtime.plant_shape: spin``) so that no wake-up from sleep lands in its tick.
  With the default (950000: FIFO tasks get at most 950 ms of each second) such a loop is stopped
  for 50 ms once the CPUs' FIFO budget is spent, i.e. as soon as the controller runs FIFO work
  too. The plant's CPU is isolated for the run (emulator/runtime/isolation.py), so it starves
  only what was moved off it.
* ``/sys/module/haltpoll/parameters/guest_halt_poll_ns`` → ``realtime.halt_poll_us``. A guest
  vCPU with nothing to run halts, and the hypervisor may give its core away; waking it (the
  controller's timer, a frame) then takes tens of µs to ms. With halt-polling the idle vCPU polls
  this long before it halts, so the controller, which sleeps between samples, wakes on a running
  vCPU, and the viz still gets every idle µs. This VM boots with ``haltpoll.guest_halt_poll_ns=0``.

Like the isolation, a change is recorded before it is made: a state file per hold in
:data:`~emulator.runtime.isolation.STATE_DIR` names the knob, the value to put back and the
owner's pid and start time (a pid is reused; the pair names one process). The value goes back
when the last hold on that knob ends (:func:`release`); the holds of a run that was killed are dropped by the next run and by ``pmsm-hil doctor``
(:func:`release_leftovers`) once their owner is gone. Without root nothing changes and the
reason is reported.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from emulator.runtime import isolation
from emulator.runtime.lifeline import process_alive, process_start


@dataclass(frozen=True)
class Knob:
    """A kernel setting in one file."""

    name: str  # names its state files: letters, digits, "-"
    path: Path


RT_RUNTIME = Knob("rt-runtime", Path("/proc/sys/kernel/sched_rt_runtime_us"))
HALT_POLL = Knob("halt-poll", Path("/sys/module/haltpoll/parameters/guest_halt_poll_ns"))
KNOBS = (RT_RUNTIME, HALT_POLL)
UNTHROTTLED = -1  # sched_rt_runtime_us: no RT throttling


@dataclass
class Hold:
    """One run's hold on a knob: ``old`` is the value to put back, ``value`` the one it set."""

    knob: Knob
    value: int
    old: int | None
    held: bool  # a state file is in force (this hold wrote the value)
    reason: str = ""  # why it was not set (empty when it was, or already had the value)
    released: bool = False
    owner: int = field(default_factory=os.getpid)
    token: str = field(default_factory=lambda: secrets.token_hex(4))  # one process may hold a knob twice

    @property
    def in_force(self) -> bool:
        """The knob has the wanted value for this run."""
        return self.held or self.old == self.value

    def report(self) -> dict[str, Any]:
        """A JSON-ready summary for timing.json."""
        return {"file": str(self.knob.path), "before": self.old, "set_to": self.value, "in_force": self.in_force,
                "reason": self.reason or None, "put_back": self.released}


def _read(path: Path) -> int | None:
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def state_file(h: Hold) -> Path:
    """The record of hold `h` (knob, owner pid, token)."""
    return isolation.STATE_DIR / f"knob-{h.knob.name}-{h.owner}-{h.token}.json"


def _records(knob: Knob) -> list[tuple[Path, dict[str, Any]]]:
    out: list[tuple[Path, dict[str, Any]]] = []
    d = isolation.STATE_DIR
    for f in sorted(d.glob(f"knob-{knob.name}-*.json")) if d.is_dir() else []:
        try:
            rec = json.loads(f.read_text())
            start = rec.get("owner_start")
            out.append((f, {"owner": int(rec["owner"]), "owner_start": None if start is None else int(start),
                            "old": int(rec["old"]), "value": int(rec["value"])}))  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError):
            f.unlink(missing_ok=True)  # unreadable: nothing can be undone from it
    return out


def _alive(rec: dict[str, Any]) -> bool:
    """The record's owner still runs: its pid, started when the record says (not a reused pid)."""
    return process_alive(rec["owner"], rec["owner_start"])


def hold(knob: Knob, value: int) -> Hold:
    """Set `knob` to `value` for this run; never raises (the reason is reported)."""
    now = _read(knob.path)
    if now is None:
        return Hold(knob, value, None, False, f"{knob.path} is not there or not readable")
    live = [rec for _, rec in _records(knob) if _alive(rec)]
    if now == value and not live:
        return Hold(knob, value, now, False)  # already so, and nothing to put back
    if os.geteuid() != 0:
        return Hold(knob, value, now, False, "needs root")
    h = Hold(knob, value, live[0]["old"] if live else now, True)  # held already: put back what was there first
    try:  # the intent first: a kill right after the write leaves a record of what to put back
        isolation.STATE_DIR.mkdir(mode=0o700, parents=True, exist_ok=True)
        tmp = state_file(h).with_suffix(".tmp")
        tmp.write_text(json.dumps({"knob": knob.name, "owner": h.owner, "owner_start": process_start(h.owner),
                                   "old": h.old, "value": value}))  # fmt: skip
        tmp.replace(state_file(h))
    except OSError as exc:
        return Hold(knob, value, now, False, f"cannot record it in {isolation.STATE_DIR}: {exc.strerror}")
    try:
        knob.path.write_text(str(value))
    except OSError as exc:
        state_file(h).unlink(missing_ok=True)
        return Hold(knob, value, now, False, f"cannot write {knob.path}: {exc.strerror}")
    return h


def hold_for_pair(*, spin: bool, halt_poll_us: float) -> tuple[list[Hold], bool]:
    """Hold what a pair whose plant has a CPU of its own runs with: guest halt-polling at
    `halt_poll_us` [µs] (0: left alone) and, for a plant that is to `spin`, RT throttling lifted.
    Returns (the holds, whether the plant may spin: the throttling is off)."""
    holds = [hold(HALT_POLL, round(halt_poll_us * 1000))] if halt_poll_us > 0 else []
    if not spin:
        return holds, False
    holds.append(hold(RT_RUNTIME, UNTHROTTLED))
    return holds, holds[-1].in_force


def _put_back(knob: Knob, value: int, old: int) -> None:
    if _read(knob.path) == value and old != value:  # a change made by someone else since is left alone
        try:
            knob.path.write_text(str(old))
        except OSError:
            pass


def release(h: Hold) -> None:
    """End hold `h`; the old value goes back when no other live hold on the knob remains."""
    if h.released or not h.held:
        return
    state_file(h).unlink(missing_ok=True)
    if not any(_alive(rec) for _, rec in _records(h.knob)) and h.old is not None:
        _put_back(h.knob, h.value, h.old)
    h.released = True


def release_leftovers(knobs: tuple[Knob, ...] = KNOBS) -> list[Hold]:
    """Drop the holds of runs whose process is gone and, for a knob no live run holds any more,
    put back the value they recorded; returns the holds dropped. This process's holds are live."""
    done: list[Hold] = []
    for knob in knobs:
        live = False
        dead: list[Hold] = []
        for f, rec in _records(knob):
            if _alive(rec):
                live = True
                continue
            f.unlink(missing_ok=True)
            dead.append(Hold(knob, rec["value"], rec["old"], True, released=True, owner=rec["owner"]))
        if dead and not live:
            _put_back(knob, dead[0].value, int(dead[0].old))  # type: ignore[arg-type]
        done += dead
    return done
