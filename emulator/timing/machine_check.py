"""What the kernel and the machine say about their fitness for a 100 µs loop, each finding with the
fix a user can apply (the first stage of ``pmsm-hil timing``). Everything is read from /proc and
/sys; nothing is changed.

A finding is ``ok``, ``warn`` (it costs latency or misses; the fix is named) or ``bad`` (the
pair cannot run as designed: no SCHED_FIFO, no memory locking); ``info`` states a fact.
"""

from __future__ import annotations

import os
import re
import resource
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

CAP_SYS_NICE = 23
CAP_IPC_LOCK = 14


@dataclass(frozen=True)
class Finding:
    name: str
    value: str
    status: str  # ok | warn | bad | info
    fix: str = ""

    def as_dict(self) -> dict[str, str]:
        return asdict(self)


def _read(path: str) -> str | None:
    try:
        return Path(path).read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return None


def _caps() -> int:
    text = _read("/proc/self/status") or ""
    m = re.search(r"^CapEff:\s*([0-9a-f]+)", text, re.M)
    return int(m.group(1), 16) if m else 0


def preemption() -> Finding:
    version = os.uname().version
    rt = _read("/sys/kernel/realtime") == "1" or "PREEMPT_RT" in version
    cmdline = _read("/proc/cmdline") or ""
    m = re.search(r"\bpreempt=(\w+)", cmdline)
    dyn = _read("/sys/kernel/debug/sched/preempt")
    chosen = re.search(r"\((\w+)\)", dyn).group(1) if dyn and "(" in dyn else (m.group(1) if m else None)
    if rt:
        return Finding("preemption model", "PREEMPT_RT", "ok")
    if "PREEMPT_DYNAMIC" in version:
        built = _config_preempt()
        model = chosen or (f"{built} (the build's default, /proc/config.gz; no preempt= on the command line)" if built
                           else "the build's default (neither debugfs nor /proc/config.gz says which)")  # fmt: skip
        status = "ok" if chosen == "full" else "warn"
        return Finding("preemption model", f"PREEMPT_DYNAMIC, {model}", status,
                       "" if status == "ok" else "boot with preempt=full, or a PREEMPT_RT kernel")  # fmt: skip
    if "PREEMPT" in version:
        return Finding("preemption model", "PREEMPT (full)", "ok")
    return Finding("preemption model", "none or voluntary", "warn", "a PREEMPT_RT kernel, or one built with CONFIG_PREEMPT")


def _config_preempt() -> str | None:
    """The preemption model the kernel was built with (its default under PREEMPT_DYNAMIC), from /proc/config.gz."""
    import gzip

    try:
        text = gzip.decompress(Path("/proc/config.gz").read_bytes()).decode("ascii", "replace")
    except OSError:
        return None
    for key, name in (("CONFIG_PREEMPT_RT", "rt"), ("CONFIG_PREEMPT", "full"), ("CONFIG_PREEMPT_LAZY", "lazy"),
                      ("CONFIG_PREEMPT_VOLUNTARY", "voluntary"), ("CONFIG_PREEMPT_NONE", "none")):  # fmt: skip
        if re.search(rf"^{key}=y$", text, re.M):
            return name
    return None


def rt_throttling() -> Finding:
    runtime = _read("/proc/sys/kernel/sched_rt_runtime_us")
    period = _read("/proc/sys/kernel/sched_rt_period_us")
    if runtime is None:
        return Finding("RT throttling", "unknown", "info")
    if runtime == "-1":
        return Finding("RT throttling", "off (sched_rt_runtime_us = -1)", "ok")
    if runtime == "0":
        return Finding("RT throttling", "sched_rt_runtime_us = 0: no SCHED_FIFO time at all", "bad",
                       "echo 950000 > /proc/sys/kernel/sched_rt_runtime_us")  # fmt: skip
    return Finding("RT throttling", f"{runtime} µs per {period} µs", "warn",
                   "a loop that spins beside other FIFO work is throttled: a real-time run with the spinning plant "
                   "sets -1 for its length and puts it back (root); by hand: echo -1 > /proc/sys/kernel/sched_rt_runtime_us")  # fmt: skip


def cpu_frequency() -> list[Finding]:
    govs = {g for g in (_read(f"/sys/devices/system/cpu/cpu{c}/cpufreq/scaling_governor") for c in _cpus()) if g}
    out = []
    if not govs:
        out.append(Finding("CPU frequency governor", "none exposed (a VM, or no cpufreq driver)", "info"))
    else:
        ok = govs == {"performance"}
        out.append(Finding("CPU frequency governor", ", ".join(sorted(govs)), "ok" if ok else "warn",
                           "" if ok else "cpupower frequency-set -g performance"))  # fmt: skip
    states = sorted(Path("/sys/devices/system/cpu/cpu0/cpuidle").glob("state*"))
    deep = []
    for st in states:
        name = _read(str(st / "name")) or st.name
        latency = int(_read(str(st / "latency")) or 0)
        disabled = _read(str(st / "disable")) == "1"
        if latency > 10 and not disabled:
            deep.append(f"{name} ({latency} µs)")
    driver = _read("/sys/devices/system/cpu/cpuidle/current_driver") or "none"
    if deep:
        out.append(Finding("CPU idle states", f"driver {driver}; enabled with exit latency > 10 µs: {', '.join(deep)}",
                           "warn", "disable them for the run (/sys/devices/system/cpu/cpu*/cpuidle/state*/disable), "
                           "or boot with idle=poll / processor.max_cstate=1"))  # fmt: skip
    else:
        out.append(Finding("CPU idle states", f"driver {driver}; none deeper than 10 µs enabled", "ok"))
    poll_ns = _read("/sys/module/haltpoll/parameters/guest_halt_poll_ns")
    if poll_ns is not None:  # a KVM guest's cpuidle-haltpoll: an idle vCPU polls this long before it halts
        if int(poll_ns) < 100_000:
            out.append(Finding("guest halt-polling", f"guest_halt_poll_ns = {poll_ns}: an idle vCPU halts at once and "
                               "the hypervisor may give its core away", "warn",
                               "a real-time run holds it at realtime.halt_poll_us (200 µs) and puts it back; by hand: "
                               "echo 200000 > /sys/module/haltpoll/parameters/guest_halt_poll_ns"))  # fmt: skip
        else:
            out.append(Finding("guest halt-polling", f"guest_halt_poll_ns = {poll_ns}", "ok"))
    return out


def _cpus() -> list[int]:
    return sorted(os.sched_getaffinity(0))


def smt() -> Finding:
    active = _read("/sys/devices/system/cpu/smt/active")
    siblings = {_read(f"/sys/devices/system/cpu/cpu{c}/topology/thread_siblings_list") for c in _cpus()}
    shared = [s for s in siblings if s and ("," in s or "-" in s)]
    if active == "1" or shared:
        return Finding("SMT siblings", f"on ({'; '.join(sorted(shared)) or 'smt/active = 1'})", "warn",
                       "put the plant on a core whose sibling is idle, or echo off > /sys/devices/system/cpu/smt/control")  # fmt: skip
    return Finding("SMT siblings", "none (each CPU its own core)", "ok")


def isolation() -> list[Finding]:
    iso = _read("/sys/devices/system/cpu/isolated") or ""
    nohz = _read("/sys/devices/system/cpu/nohz_full") or ""
    out = [Finding("isolcpus", iso or "none", "ok" if iso else "warn",
                   "" if iso else "boot with isolcpus=N (the plant's CPU); the run isolates what it can without it")]  # fmt: skip
    out.append(Finding("nohz_full", nohz or "none", "ok" if nohz else "info",
                       "" if nohz else "boot with nohz_full=N for a tickless plant CPU"))  # fmt: skip
    running = _process_running("irqbalance")
    out.append(Finding("irqbalance", "running" if running else "not running", "warn" if running else "ok",
                       "systemctl stop irqbalance (it moves IRQs back onto isolated CPUs)" if running else ""))  # fmt: skip
    return out


def _process_running(comm: str) -> bool:
    """A process named ``comm`` runs (read from /proc: no procps needed)."""
    return any(d.name.isdigit() and _read(str(d / "comm")) == comm for d in Path("/proc").iterdir())


def memory() -> list[Finding]:
    swaps = (_read("/proc/swaps") or "").splitlines()[1:]
    out = [Finding("swap", f"{len(swaps)} device(s)" if swaps else "none", "warn" if swaps else "ok",
                   "the run locks its memory (mlockall); swapoff -a removes the rest of the risk" if swaps else "")]  # fmt: skip
    thp = _read("/sys/kernel/mm/transparent_hugepage/enabled") or ""
    m = re.search(r"\[(\w+)\]", thp)
    mode = m.group(1) if m else "unknown"
    out.append(Finding("transparent huge pages", mode, "warn" if mode == "always" else "ok",
                       "echo madvise > /sys/kernel/mm/transparent_hugepage/enabled (compaction stalls)" if mode == "always" else ""))  # fmt: skip
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    can_lock = soft == resource.RLIM_INFINITY or os.geteuid() == 0 or bool(_caps() >> CAP_IPC_LOCK & 1)
    shown = "unlimited" if soft == resource.RLIM_INFINITY else f"{soft // 1024} KiB"
    out.append(Finding("memory locking", f"RLIMIT_MEMLOCK {shown}{', CAP_IPC_LOCK' if can_lock and soft != resource.RLIM_INFINITY else ''}",
                       "ok" if can_lock else "bad", "" if can_lock else "ulimit -l unlimited (or run as root)"))  # fmt: skip
    return out


def privileges() -> list[Finding]:
    nice = os.geteuid() == 0 or bool(_caps() >> CAP_SYS_NICE & 1)
    slack = _read("/proc/self/timerslack_ns")
    return [
        Finding("SCHED_FIFO", "allowed (root or CAP_SYS_NICE)" if nice else "not allowed", "ok" if nice else "bad",
                "" if nice else "run as root, or setcap cap_sys_nice+ep on the interpreter"),
        Finding("timer slack", f"{slack} ns (the nodes set 1 ns for themselves)" if slack else "unknown", "info"),
    ]  # fmt: skip


def _steal() -> tuple[int, int]:
    first = (_read("/proc/stat") or "cpu 0").splitlines()[0].split()[1:]
    vals = [int(x) for x in first]
    return (vals[7] if len(vals) > 7 else 0), sum(vals)


def hypervisor(sample_s: float = 1.0) -> Finding:
    flags = _read("/proc/cpuinfo") or ""
    vm = " hypervisor" in flags
    s0, t0 = _steal()
    time.sleep(sample_s)
    s1, t1 = _steal()
    share = 100.0 * (s1 - s0) / max(1, t1 - t0)
    if not vm:
        return Finding("hypervisor", f"none seen; steal {share:.2f} %", "ok")
    return Finding("hypervisor", f"a guest (cpuinfo flag); steal {share:.2f} % over {sample_s:g} s", "warn",
                   "a dedicated host or pinned vCPUs: a hypervisor preempts a vCPU for up to ms, whatever the guest does")  # fmt: skip


def check_machine(sample_s: float = 1.0) -> list[Finding]:
    """Every finding, in the order the report lists them."""
    return [preemption(), rt_throttling(), *cpu_frequency(), smt(), *isolation(), *memory(), *privileges(),
            hypervisor(sample_s)]  # fmt: skip


def verdict(findings: list[Finding]) -> tuple[bool, str]:
    """(fit, one line): fit unless a finding is ``bad``."""
    bad = [f.name for f in findings if f.status == "bad"]
    warn = [f.name for f in findings if f.status == "warn"]
    if bad:
        return False, f"not fit: {', '.join(bad)}"
    return True, "fit" + (f", with {len(warn)} warning{'s' if len(warn) > 1 else ''}: {', '.join(warn)}" if warn else "")


def as_json(findings: list[Finding]) -> list[dict[str, Any]]:
    return [f.as_dict() for f in findings]
