"""Moving the kernel's movable work off the plant's CPU for a run (emulator.runtime.isolation), read back
from /proc and /sys independently, and put back afterwards — after a Ctrl-C too."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from emulator.runtime import isolation as iso_mod
from tests.pair.test_pair import _start, _wait_running, channel

CPUS = sorted(os.sched_getaffinity(0))
needs_root_and_two_cpus = pytest.mark.skipif(
    os.geteuid() != 0 or len(CPUS) < 2, reason="moving kernel threads and IRQs needs root and two CPUs"
)


@given(st.sets(st.integers(0, 300), max_size=40))
def test_cpu_lists_round_trip_through_the_kernel_format(cpus):
    text = iso_mod.format_cpu_list(sorted(cpus))
    assert iso_mod.parse_cpu_list(text) == sorted(cpus)
    assert int(iso_mod.cpu_mask_hex(sorted(cpus)), 16) == sum(1 << c for c in cpus)
    assert iso_mod._mask_cpus(iso_mod.cpu_mask_hex(sorted(cpus))) == sorted(cpus)
    assert iso_mod._mask_cpus("00000000,00000003") == [0, 1]  # the kernel's comma-grouped form


def test_cpu_list_format_matches_the_kernel_examples():
    assert iso_mod.parse_cpu_list("0-2,5\n") == [0, 1, 2, 5]
    assert iso_mod.format_cpu_list([5, 0, 1, 2]) == "0-2,5"


def _allowed_list(pid: int) -> list[int] | None:
    """Cpus_allowed_list of /proc/PID/status (independent of os.sched_getaffinity)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("Cpus_allowed_list:"):
                return iso_mod.parse_cpu_list(line.split(":", 1)[1])
    except OSError:
        return None
    return None


def _snapshot() -> tuple[dict[int, list[int]], dict[int, str], str]:
    """Every kernel thread's allowed CPUs, every IRQ's affinity and the workqueue mask."""
    threads = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            flags = iso_mod.kernel_thread_flags(int(entry.name))
            if flags is not None and flags & iso_mod.PF_KTHREAD:
                cpus = _allowed_list(int(entry.name))
                if cpus is not None:
                    threads[int(entry.name)] = cpus
    irqs = {}
    for d in Path("/proc/irq").glob("[0-9]*"):
        try:
            irqs[int(d.name)] = (d / "smp_affinity_list").read_text().strip()
        except OSError:
            pass
    try:
        wq = iso_mod.WQ_CPUMASK.read_text().strip()
    except OSError:
        wq = ""
    return threads, irqs, wq


def _sched(pid: int) -> tuple[int, int]:
    """(policy, rt_priority) of ``pid`` from /proc/PID/stat fields 41 and 40 (independent of
    os.sched_getscheduler)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat[stat.rindex(")") + 2 :].split()  # field 3 onwards
    return int(fields[38]), int(fields[37])


def _softirq_pids() -> dict[str, int]:
    """ksoftirqd/N -> pid, found by name in /proc."""
    out = {}
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            comm = (entry / "comm").read_text().strip()
        except OSError:
            continue
        if comm.startswith("ksoftirqd/"):
            out[comm] = int(entry.name)
    return out


def _gone(pids: set[int]) -> set[int]:
    return {pid for pid in pids if not Path(f"/proc/{pid}").exists()}


def _same_where_both_exist(a, b) -> None:
    """Kernel threads and IRQs may come and go; the ones present in both must be unchanged."""
    for i in (0, 1):
        common = a[i].keys() & b[i].keys()
        assert common
        assert {k: a[i][k] for k in common} == {k: b[i][k] for k in common}
    assert a[2] == b[2]


@needs_root_and_two_cpus
def test_isolation_moves_every_movable_kernel_thread_and_irq_and_restores_them(kthreadd_on_every_cpu):
    cpu, others = CPUS[-1], CPUS[:-1]
    before = _snapshot()
    movable = {pid for pid, cpus in before[0].items()
               if cpu in cpus and len(cpus) > 1
               and not (iso_mod.kernel_thread_flags(pid) or 0) & iso_mod.PF_NO_SETAFFINITY}  # fmt: skip
    softirq = _softirq_pids()
    sched_before = {comm: _sched(pid) for comm, pid in softirq.items()}
    iso = iso_mod.isolate_cpu(cpu, others, softirq_cpus=[cpu, others[-1]], softirq_priority=81)
    try:
        # the softirq threads of the two node CPUs run SCHED_FIFO 81 (above the nodes), no other
        for comm, pid in softirq.items():
            raised = comm in (f"ksoftirqd/{cpu}", f"ksoftirqd/{others[-1]}")
            assert _sched(pid) == ((os.SCHED_FIFO, 81) if raised else sched_before[comm]), comm
        assert iso.report()["softirq_threads_raised"] == sorted({f"ksoftirqd/{cpu}", f"ksoftirqd/{others[-1]}"})
        assert kthreadd_on_every_cpu in {pid for pid, _comm, _old in iso.threads}
        assert movable <= {pid for pid, _comm, _old in iso.threads} | _gone(movable)
        for pid, _comm, _old in iso.threads:
            now = _allowed_list(pid)
            assert now is None or cpu not in now  # None: exited meanwhile
        assert iso_mod.movable_kernel_threads(cpu) == []  # new kthreads inherit kthreadd's (moved) CPUs
        for n, _name, _old in iso.irqs:
            assert cpu not in iso_mod.parse_cpu_list(Path(f"/proc/irq/{n}/smp_affinity_list").read_text())
        for n, _name in iso.unmovable_irqs:  # the kernel really refuses these (managed interrupts)
            old = Path(f"/proc/irq/{n}/smp_affinity_list").read_text().strip()
            with pytest.raises(OSError):
                Path(f"/proc/irq/{n}/smp_affinity_list").write_text(iso_mod.format_cpu_list(others))
            assert Path(f"/proc/irq/{n}/smp_affinity_list").read_text().strip() == old
        rep = iso.report()
        assert rep["n_kernel_threads_moved"] == len(iso.threads)
        assert rep["not_permitted"] == 0
        json.dumps(rep)
    finally:
        iso_mod.restore(iso)
    assert iso.report()["restored"] is True
    _same_where_both_exist(before, _snapshot())
    assert {comm: _sched(pid) for comm, pid in softirq.items()} == sched_before


@needs_root_and_two_cpus
def test_a_killed_owner_s_raised_softirq_threads_are_put_back_by_the_next_run():
    """The record is written before the change: a SIGKILLed owner's raise is undone from it."""
    cpu, others = CPUS[-1], CPUS[:-1]
    softirq = _softirq_pids()
    sched_before = {comm: _sched(pid) for comm, pid in softirq.items()}
    code = ("import os, signal\n"
            "from emulator.runtime.isolation import isolate_cpu\n"
            f"isolate_cpu({cpu}, {others}, move_irqs=False, softirq_cpus=[{cpu}], softirq_priority=81)\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=Path(__file__).resolve().parents[2])  # fmt: skip
    assert out.returncode == -signal.SIGKILL, out.stderr
    assert _sched(softirq[f"ksoftirqd/{cpu}"]) == (os.SCHED_FIFO, 81)  # left behind by the kill
    undone = iso_mod.restore_leftovers()
    assert any(f"ksoftirqd/{cpu}" in [c for _, c, _, _ in iso.softirq] for iso in undone)
    assert {comm: _sched(pid) for comm, pid in softirq.items()} == sched_before


@needs_root_and_two_cpus
def test_without_privilege_nothing_moves_and_the_refusals_are_counted(tmp_path):
    code = (
        "import json, os\n"
        "from emulator.runtime.isolation import isolate_cpu\n"
        "os.setgid(65534); os.setuid(65534)\n"
        f"iso = isolate_cpu({CPUS[-1]}, {CPUS[:-1]})\n"
        "print(json.dumps(iso.report()))\n"
    )
    before = _snapshot()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=Path(__file__).resolve().parents[2])  # fmt: skip
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert rep["not_permitted"] > 0
    assert rep["n_kernel_threads_moved"] == 0 and rep["irqs_moved"] == []
    _same_where_both_exist(before, _snapshot())


@needs_root_and_two_cpus
def test_a_run_isolates_the_plant_cpu_while_it_runs_and_restores_it_after_ctrl_c(tmp_path, kthreadd_on_every_cpu):
    before = _snapshot()
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "20", "--viz", "off", "--channel", channel(),
                        "--interface", "unixcan")  # fmt: skip
    run_dir = _wait_running(out_dir)
    plant_cpu = CPUS[-1]
    during = _snapshot()
    softirq_during = {comm: _sched(pid) for comm, pid in _softirq_pids().items()}
    os.killpg(p.pid, signal.SIGINT)
    p.communicate(timeout=60)
    assert p.returncode == 130
    # while the run was on, no kernel thread that was movable before could run on the plant's CPU
    movable_before = {pid for pid, cpus in before[0].items()
                      if plant_cpu in cpus and len(cpus) > 1
                      and not (iso_mod.kernel_thread_flags(pid) or 0) & iso_mod.PF_NO_SETAFFINITY}  # fmt: skip
    still = [pid for pid in movable_before if pid in during[0] and plant_cpu in during[0][pid]]
    assert kthreadd_on_every_cpu in movable_before and not still
    assert softirq_during[f"ksoftirqd/{plant_cpu}"] == (os.SCHED_FIFO, 81), softirq_during
    _same_where_both_exist(before, _snapshot())
    timing = json.loads((run_dir / "timing.json").read_text())
    assert timing["isolation"]["cpu"] == plant_cpu
    assert timing["isolation"]["restored"] is True
    assert timing["isolation"]["n_kernel_threads_moved"] > 0
    # the softirq threads of both nodes' CPUs ran above the nodes while the run was on, and are back
    assert timing["isolation"]["softirq_threads_raised"] == sorted({f"ksoftirqd/{plant_cpu}", f"ksoftirqd/{CPUS[-2]}"})
    assert all(_sched(pid) == (0, 0) for pid in _softirq_pids().values())
