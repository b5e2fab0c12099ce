"""Keep the plant's CPU for the plant: move the kernel's movable work off it for the run.

Why: on a kernel without full preemption (this VM: 6.18, PREEMPT_DYNAMIC booted as
``preempt=none``, debugfs locked so the mode cannot be changed) a SCHED_FIFO task that wakes while
a kernel thread runs on its CPU waits until that thread reaches a preemption point. Traced here
(ftrace sched_switch/sched_wakeup on the plant's CPU during a run): DAMON's ``kdamond.0`` (the
VM's pageout scheme, woken every ~512 ms) held the plant's CPU for 120–190 µs each time it woke
there, and the tick it delayed overran. Real-time practice (``tuna --isolate``, ``cset shield
--kthread``, tuned's realtime profile) is to move whatever may move to the other CPUs:

* kernel threads that are not bound to a CPU (PF_KTHREAD without PF_NO_SETAFFINITY): kdamond,
  kcompactd, khugepaged, unbound kworkers, ...;
* the unbound workqueues' CPU mask (``/sys/devices/virtual/workqueue/cpumask``);
* device interrupts (``/proc/irq/N/smp_affinity_list``). Managed interrupts (e.g. a virtio-blk
  queue's) refuse the change; they are reported as unmovable.

One per-CPU kernel thread cannot move and must not starve: ``ksoftirqd/N``. Once a burst of
softirq work outlasts its budget (2 ms, or 10 restarts), the kernel hands the rest to that CPU's
ksoftirqd, and (Linux ≤ 6.4, the vcan guest's 6.1) defers every later softirq to it while it is
runnable. ksoftirqd is SCHED_OTHER: under a SCHED_FIFO node that spins, with RT throttling lifted,
it never runs again, and whatever it owes is never done — on SocketCAN that is the delivery of
every frame the node's CPU sends (the per-CPU backlog fills and the kernel drops the rest;
measured in the vcan guest at a 1 ms period: 610 frames dropped on the plant's CPU, the
controller's feedback stopped, the drive tripped and the host never saw it). So the run raises
the ksoftirqd of each node's CPU to SCHED_FIFO one above the nodes (:func:`raise_softirq_threads`;
the RT practice for busy-polling applications), and puts its policy back after.

Everything moved is put back as it was by :func:`restore` (the orchestrator does so when the run
ends, Ctrl-C included). Before anything moves, what will move is written to a state file
(:data:`STATE_DIR`, one per CPU, with the owner's pid), and it is rewritten after each move; the
file goes when the moves are undone. A SIGKILLed orchestrator leaves the file behind: the next
run, and ``pmsm-hil doctor``, restore from it (:func:`restore_leftovers`) once its owner is gone.
Without root nothing can move: the report says so and the run goes on. User processes are left
where they are: a SCHED_FIFO plant preempts them at once.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from emulator.runtime.lifeline import process_alive, process_start, stat_fields

PF_KTHREAD = 0x00200000  # include/linux/sched.h: "I am a kernel thread"
PF_NO_SETAFFINITY = 0x04000000  # "Userland is not allowed to meddle with cpus_mask" (per-CPU kthreads)
WQ_CPUMASK = Path("/sys/devices/virtual/workqueue/cpumask")
PROC = Path("/proc")
STATE_DIR = Path("/run/pmsm-hil")  # root's: isolation needs root (a tmpfs, emptied at boot like the moves)


@dataclass
class Isolation:
    """What :func:`isolate_cpu` moved off ``cpu`` (and how to put it back)."""

    cpu: int
    housekeeping: list[int]
    threads: list[tuple[int, str, list[int]]] = field(default_factory=list)  # pid, comm, old CPUs
    irqs: list[tuple[int, str, str]] = field(default_factory=list)  # irq, name, old smp_affinity_list
    unmovable_irqs: list[tuple[int, str]] = field(default_factory=list)  # irq, name (managed)
    workqueue_mask: str | None = None  # old hex mask, if changed
    softirq: list[tuple[int, str, int, int]] = field(default_factory=list)  # pid, comm, old policy, old priority
    not_permitted: int = 0  # moves refused for want of privilege
    restored: bool = False
    owner: int = field(default_factory=os.getpid)  # the process that moved them
    owner_start: int | None = field(default_factory=lambda: process_start(os.getpid()))  # and when it started

    def report(self) -> dict[str, Any]:
        """A JSON-ready summary for timing.json."""
        return {
            "cpu": self.cpu,
            "housekeeping_cpus": self.housekeeping,
            "kernel_threads_moved": sorted({comm for _, comm, _ in self.threads}),
            "n_kernel_threads_moved": len(self.threads),
            "irqs_moved": [f"{n} {name}" for n, name, _ in self.irqs],
            "irqs_unmovable": [f"{n} {name}" for n, name in self.unmovable_irqs],
            "workqueue_cpumask_changed": self.workqueue_mask is not None,
            "softirq_threads_raised": [comm for _, comm, _, _ in self.softirq],
            "not_permitted": self.not_permitted,
            "restored": self.restored,
        }


def parse_cpu_list(text: str) -> list[int]:
    """``"0-2,5"`` -> ``[0, 1, 2, 5]`` (the kernel's cpulist format)."""
    out: list[int] = []
    for part in text.strip().split(","):
        if not part:
            continue
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def format_cpu_list(cpus: list[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2,5"``."""
    cpus = sorted(set(cpus))
    runs: list[str] = []
    i = 0
    while i < len(cpus):
        j = i
        while j + 1 < len(cpus) and cpus[j + 1] == cpus[j] + 1:
            j += 1
        runs.append(str(cpus[i]) if i == j else f"{cpus[i]}-{cpus[j]}")
        i = j + 1
    return ",".join(runs)


def cpu_mask_hex(cpus: list[int]) -> str:
    """The kernel's hex cpumask for ``cpus`` (``[0]`` -> ``"1"``)."""
    m = 0
    for c in cpus:
        m |= 1 << c
    return f"{m:x}"


def kernel_thread_flags(pid: int) -> int | None:
    """The task flags (``/proc/PID/stat`` field 9) of ``pid``, or None if it is gone."""
    fields = stat_fields(pid)
    return None if fields is None else int(fields[6])  # field 9 overall: state ppid pgrp session tty_nr tpgid flags


def movable_kernel_threads(cpu: int) -> list[tuple[int, str, list[int]]]:
    """Kernel threads that may run on ``cpu`` and whose affinity user space may change."""
    found: list[tuple[int, str, list[int]]] = []
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        pid = int(entry.name)
        flags = kernel_thread_flags(pid)
        if flags is None or not flags & PF_KTHREAD or flags & PF_NO_SETAFFINITY:
            continue
        try:
            cpus = sorted(os.sched_getaffinity(pid))
            comm = (entry / "comm").read_text().strip()
        except OSError:
            continue
        if cpu in cpus and len(cpus) > 1:
            found.append((pid, comm, cpus))
    return found


def _irqs() -> list[tuple[int, str, Path]]:
    """(number, name, directory) of every interrupt with an affinity file."""
    out: list[tuple[int, str, Path]] = []
    for d in (PROC / "irq").glob("[0-9]*"):
        if not (d / "smp_affinity_list").exists():
            continue
        names = [p.name for p in d.iterdir() if p.is_dir()]
        out.append((int(d.name), ",".join(names) or "?", d))
    return sorted(out)


def softirq_threads(cpus: list[int]) -> list[tuple[int, str, int, int]]:
    """(pid, comm, policy, priority) of the ``ksoftirqd/N`` thread of each CPU in ``cpus``."""
    wanted = {f"ksoftirqd/{c}" for c in cpus}
    found: list[tuple[int, str, int, int]] = []
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        comm = _read(entry / "comm")
        if comm not in wanted or not (kernel_thread_flags(int(entry.name)) or 0) & PF_KTHREAD:
            continue
        pid = int(entry.name)
        try:
            found.append((pid, comm, os.sched_getscheduler(pid), os.sched_getparam(pid).sched_priority))
        except OSError:
            continue
    return sorted(found, key=lambda t: t[1])


def raise_softirq_threads(iso: Isolation, threads: list[tuple[int, str, int, int]], priority: int) -> None:
    """Run each of ``threads`` at SCHED_FIFO ``priority``; the old policies go into ``iso``."""
    for pid, comm, policy, prio in threads:
        if policy == os.SCHED_FIFO and prio >= priority:
            continue
        try:
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
        except PermissionError:
            iso.not_permitted += 1
        except OSError:
            continue  # exited meanwhile
        else:
            iso.softirq.append((pid, comm, policy, prio))


def isolate_cpu(
    cpu: int,
    housekeeping: list[int],
    *,
    move_irqs: bool = True,
    softirq_cpus: list[int] | None = None,
    softirq_priority: int | None = None,
) -> Isolation:
    """Move the movable kernel work off ``cpu`` onto ``housekeeping`` CPUs; never raises for a
    refused move (it is counted). ``move_irqs=False``: kernel threads and workqueues only.
    ``softirq_priority``: the SCHED_FIFO priority for the ksoftirqd of each of ``softirq_cpus``
    (the CPUs of FIFO nodes; see the module docstring); None leaves them as they are."""
    iso = Isolation(cpu=cpu, housekeeping=sorted(housekeeping))
    if not housekeeping or cpu in housekeeping:
        return iso
    threads = movable_kernel_threads(cpu)
    wq_old = _read(WQ_CPUMASK)
    irqs = [(n, name, d, _read(d / "smp_affinity_list")) for n, name, d in (_irqs() if move_irqs else [])]
    softirq = softirq_threads(softirq_cpus or []) if softirq_priority is not None else []
    # the intent first: a kill between two moves leaves a record that covers both
    _save_state(iso, pending={"threads": [list(x) for x in threads], "workqueue_mask": wq_old,
                              "irqs": [[n, name, old] for n, name, _, old in irqs if old],
                              "softirq": [list(x) for x in softirq]})  # fmt: skip
    if softirq_priority is not None:
        raise_softirq_threads(iso, softirq, softirq_priority)
    for pid, comm, cpus in threads:
        target = [c for c in cpus if c != cpu]
        try:
            os.sched_setaffinity(pid, target)
        except PermissionError:
            iso.not_permitted += 1
        except OSError:
            continue  # exited meanwhile
        else:
            iso.threads.append((pid, comm, cpus))
    try:
        if wq_old is not None:  # None: no such knob (old kernel)
            new = cpu_mask_hex([c for c in _mask_cpus(wq_old) if c != cpu])
            if new != wq_old.lstrip("0") and new != "0":
                WQ_CPUMASK.write_text(new)
                iso.workqueue_mask = wq_old
    except PermissionError:
        iso.not_permitted += 1
    except OSError:
        pass  # a mask the kernel refuses
    for n, name, d, old in irqs:
        if old is None:  # gone meanwhile, or unreadable
            continue
        f = d / "smp_affinity_list"
        cpus = parse_cpu_list(old)
        eff = _effective(d)
        if cpu not in cpus and cpu not in eff:
            continue
        target = [c for c in cpus if c != cpu] or housekeeping
        try:
            f.write_text(format_cpu_list(target))
        except PermissionError:
            if os.geteuid() != 0:
                iso.not_permitted += 1
            else:
                iso.unmovable_irqs.append((n, name))  # managed: the kernel refuses (EPERM/EIO)
        except OSError:
            iso.unmovable_irqs.append((n, name))
        else:
            iso.irqs.append((n, name, old))
    _save_state(iso)
    return iso


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def state_file(cpu: int) -> Path:
    """Where the record of the moves off ``cpu`` lives while they are in force."""
    return STATE_DIR / f"isolation-cpu{cpu}.json"


def _save_state(iso: Isolation, pending: dict[str, Any] | None = None) -> None:
    """Write the record of ``iso`` (plus what is about to move); nothing when nothing can move
    (no privilege: there will be nothing to undo)."""
    if os.geteuid() != 0:
        return
    rec = asdict(iso)
    if pending is not None:
        rec["pending"] = pending
    try:
        STATE_DIR.mkdir(mode=0o700, parents=True, exist_ok=True)
        tmp = state_file(iso.cpu).with_suffix(".tmp")
        tmp.write_text(json.dumps(rec))
        tmp.replace(state_file(iso.cpu))
    except OSError:
        pass  # no /run: the moves are still undone at the end of a run that ends


def _from_record(rec: dict[str, Any]) -> Isolation:
    """The Isolation a state file describes; moves that were only pending are included (undoing a
    move that was not made writes the value that is already there)."""
    start = rec.get("owner_start")
    iso = Isolation(cpu=int(rec["cpu"]), housekeeping=list(rec.get("housekeeping", [])), owner=int(rec.get("owner", 0)),
                    owner_start=None if start is None else int(start))  # fmt: skip
    pending = rec.get("pending") or {}
    seen_pids = set()
    for pid, comm, cpus in list(rec.get("threads", [])) + list(pending.get("threads", [])):
        if pid not in seen_pids:
            seen_pids.add(pid)
            iso.threads.append((int(pid), str(comm), [int(c) for c in cpus]))
    seen_irqs = set()
    for n, name, old in list(rec.get("irqs", [])) + list(pending.get("irqs", [])):
        if n not in seen_irqs:
            seen_irqs.add(n)
            iso.irqs.append((int(n), str(name), str(old)))
    iso.workqueue_mask = rec.get("workqueue_mask") or pending.get("workqueue_mask")
    seen_pids = set()
    for pid, comm, policy, prio in list(rec.get("softirq", [])) + list(pending.get("softirq", [])):
        if pid not in seen_pids:
            seen_pids.add(pid)
            iso.softirq.append((int(pid), str(comm), int(policy), int(prio)))
    return iso


def _same_kthread(pid: int, comm: str) -> bool:
    """``pid`` is still the kernel thread ``comm`` (a kworker's name after its "-" is the work it
    runs now, so only the part before counts)."""
    now = _read(PROC / str(pid) / "comm")
    flags = kernel_thread_flags(pid) or 0
    return now is not None and bool(flags & PF_KTHREAD) and now.split("-")[0] == comm.split("-")[0]


def restore_leftovers() -> list[Isolation]:
    """Undo the moves recorded by runs whose process is gone (a SIGKILLed run); returns what
    was undone. Records of a live owner (a run going on now) are left alone."""
    done: list[Isolation] = []
    for f in sorted(STATE_DIR.glob("isolation-cpu*.json")) if STATE_DIR.is_dir() else []:
        try:
            rec = json.loads(f.read_text())
            iso = _from_record(rec)
        except (OSError, ValueError, KeyError, TypeError):
            f.unlink(missing_ok=True)  # unreadable: nothing can be undone from it
            continue
        if iso.owner and process_alive(iso.owner, iso.owner_start):  # this process included: it holds it now
            continue
        restore(iso)
        done.append(iso)
    return done


def _effective(d: Path) -> list[int]:
    try:
        return parse_cpu_list((d / "effective_affinity_list").read_text())
    except (OSError, ValueError):
        return []


def _mask_cpus(mask: str) -> list[int]:
    """The CPUs of a kernel hex cpumask (``"3"`` or ``"00000000,00000003"`` -> ``[0, 1]``)."""
    m = int(mask.replace(",", ""), 16)
    return [i for i in range(m.bit_length()) if m >> i & 1]


def restore(iso: Isolation) -> None:
    """Put back what :func:`isolate_cpu` moved (best effort: a thread may have exited; a pid
    that now names another process is left alone) and remove the state file."""
    if iso.restored:
        return
    for pid, comm, cpus in iso.threads:
        if not _same_kthread(pid, comm):
            continue
        try:
            os.sched_setaffinity(pid, cpus)
        except OSError:
            pass
    if iso.workqueue_mask is not None:
        try:
            WQ_CPUMASK.write_text(iso.workqueue_mask)
        except OSError:
            pass
    for n, _, old in iso.irqs:
        try:
            (PROC / "irq" / str(n) / "smp_affinity_list").write_text(old)
        except OSError:
            pass
    for pid, comm, policy, prio in iso.softirq:
        if not _same_kthread(pid, comm):
            continue
        try:
            os.sched_setscheduler(pid, policy, os.sched_param(prio))
        except OSError:
            pass
    iso.restored = True
    f = state_file(iso.cpu)
    try:
        if json.loads(f.read_text()).get("owner") == iso.owner:
            f.unlink()
    except (OSError, ValueError):
        pass
