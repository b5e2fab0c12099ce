"""CPUs claimed like bus channels: a real-time run (and the timing check) claims the CPUs its
paced processes spin on, for as long as it runs.

Two real-time pairs on one CPU both spin at SCHED_FIFO 80 with throttling lifted: each starves
the other, one run fails and the other completes with hundreds of skipped periods, and neither
could say why. So a run takes the lock ``cpu-<n>`` (canbus/claim.py: an flock in this user's
private lock folder, dropped by the kernel however its holder dies) for every CPU it paces on;
a second real-time run is refused with one line naming the holder, or with ``--wait`` waits for
it. The CPUs are claimed in ascending order, so two waiting runs never hold one CPU each and wait
for the other's. Lockstep runs pace nothing and claim nothing. As with channels, the claim is
between the runs of one user (root's runs, the ones that isolate CPUs, see each other).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from canbus.claim import Claim, ClaimBusyError


class CpuBusyError(ClaimBusyError):
    """A CPU the run would pace on is claimed by another run; ``str()`` is one line."""


class CpuClaim(Claim):
    """The exclusive claim of one real-time run on one CPU."""

    error = CpuBusyError

    def __init__(self, cpu: int, *, wait: bool = False, on_wait: Callable[[str], None] | None = None) -> None:
        super().__init__("cpu", str(cpu), f"CPU {cpu} is in use by another pmsm-hil real-time run (pid {{pid}}): "
                         "run this one after it, or pass --wait to wait for it", wait=wait, on_wait=on_wait)  # fmt: skip
        self.cpu = cpu


def claim_cpus(cpus: Iterable[int | None], *, wait: bool = False,
               on_wait: Callable[[int, str], None] | None = None) -> list[CpuClaim]:  # fmt: skip
    """Claim every CPU of ``cpus`` (None entries skipped), in ascending order; all or none.
    ``on_wait(cpu, holder_pid)`` is called before a wait. Raises CpuBusyError."""
    claims: list[CpuClaim] = []
    try:
        for cpu in sorted({c for c in cpus if c is not None}):
            told = (lambda pid, cpu=cpu: on_wait(cpu, pid)) if on_wait is not None else None
            claims.append(CpuClaim(cpu, wait=wait, on_wait=told))
    except BaseException:
        release_cpus(claims)
        raise
    return claims


def release_cpus(claims: list[CpuClaim]) -> None:
    """End every claim of ``claims`` (idempotent)."""
    for c in claims:
        c.release()
