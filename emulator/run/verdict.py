"""A run's verdict: what happened, said truthfully, from what was recorded.

Run statuses (summary.md, timing.json ``verdict``, the exit code):

=======================  ====  ==========================================================
status                   exit  when
=======================  ====  ==========================================================
completed                0     every tick ran, nothing below went wrong
completed-with-faults    0/1   every tick ran, with faults (the reasons list them); exit 1
                               when one is beyond its threshold (:data:`THRESHOLDS`) and
                               the policy says faults fail (``--fail-on-faults``)
failed                   3/4   a node died or stopped before the last tick (3); the run
                               folder could not be written whole (4)
interrupted              130   Ctrl-C, SIGTERM or SIGHUP of the run
=======================  ====  ==========================================================

Exit 2 (bad input) never gets here: nothing runs. The thresholds are loose on purpose: a noisy
machine trips the 1 ms command watchdog now and then, and that is a fault to report, not a
failed run; a drive that was off a fifth of the run, or a recording that does not hold the run,
is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from canbus.e2e import SEQ_CONFIRM
from canbus.faults import injected_count
from canbus.frames import NodeState
from emulator.runtime.exit_status import (  # noqa: F401  (the run's statuses, re-exported here)
    EXIT_BAD_INPUT,
    EXIT_COMPLETED,
    EXIT_FAILED,
    EXIT_FAULTS,
    EXIT_INTERRUPTED,
    EXIT_OUTPUT,
)

FAIL_POLICIES = ("auto", "always", "never")  # auto: beyond-threshold faults fail real-time runs only

THRESHOLDS: dict[str, float] = {
    "drive_off_share": 0.20,  # ticks with the drive safe or gated off, of the ticks after it first ran
    "late_command_share": 0.20,  # ticks that applied no command answering the previous sample
    "stale_sample_share": 0.20,  # speed samples the controller took as stale, of those it received
    "skipped_period_share": 0.05,  # periods the plant skipped (a freeze: no tick ran), of the run's periods
}


@dataclass
class Verdict:
    """The run's status, its exit code and the reasons, each marked failing or not."""

    status: str
    exit_code: int
    reasons: list[str] = field(default_factory=list)
    failing: list[str] = field(default_factory=list)  # the reasons beyond a threshold
    processes: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def message(self) -> str:
        """One line: the status and its reasons."""
        if not self.reasons:
            return self.status
        return f"{self.status}: {'; '.join(self.reasons)}"

    def as_dict(self) -> dict[str, Any]:
        return {"status": self.status, "exit_code": self.exit_code, "reasons": self.reasons,
                "failing": self.failing, "processes": self.processes, "thresholds": THRESHOLDS}  # fmt: skip


def _share(mask: np.ndarray) -> float:
    return float(mask.mean()) if len(mask) else 0.0


def fault_reasons(
    sig: dict[str, np.ndarray], reports: dict[str, Any], *, faults_injected: bool, lockstep: bool
) -> tuple[list[str], list[str]]:
    """(reasons, failing reasons) of a run that ran to its last tick."""
    reasons: list[str] = []
    failing: list[str] = []

    def add(text: str, beyond: bool) -> None:
        reasons.append(text)
        if beyond:
            failing.append(text)

    plant = reports.get("plant", {}).get("counters", {})
    ctrl = reports.get("ctrl", {}).get("counters", {})
    state = np.asarray(sig.get("drive_state", []), dtype=np.int64)
    ran = np.nonzero(state == NodeState.RUNNING)[0]
    if len(ran):
        off = np.isin(state[ran[0]:], (NodeState.SAFE, NodeState.FAULT))
        trips = int(np.count_nonzero(np.diff(off.astype(np.int8)) == 1) + (1 if off[:1].any() else 0))
        if off.any():
            share = _share(off)
            worst = worst_window(off, np.asarray(sig["t"], dtype=np.float64)[ran[0]:])
            where = ""
            if worst is not None and worst[0] > THRESHOLDS["drive_off_share"] >= share:
                where = f"; {100 * worst[0]:.1f} % from t = {worst[1]:.3g} s to {worst[2]:.3g} s"
            add(f"drive safe or gated off {100 * share:.1f} % of the run ({trips} watchdog trip"
                f"{'s' if trips != 1 else ''}{where})",
                share > THRESHOLDS["drive_off_share"] or bool(where))  # fmt: skip
    elif len(state):
        add("the drive never ran", True)
    if not lockstep:
        skipped = skipped_periods(sig)
        if skipped is not None:
            total, longest_ms, at_s, share = skipped
            add(f"the plant skipped {total} period{'s' if total != 1 else ''} ({100 * share:.2g} % of the run; the longest freeze "
                f"{longest_ms:.3g} ms, at t = {at_s:.3g} s)", share > THRESHOLDS["skipped_period_share"])  # fmt: skip
    if not lockstep and "late" in sig and len(sig["late"]):
        share = _share(np.asarray(sig["late"]) > 0)
        if share > THRESHOLDS["late_command_share"]:
            add(f"late commands {100 * share:.1f} % of the ticks", True)
    samples = int(ctrl.get("samples", 0))
    stale = int(ctrl.get("stale_samples", 0))
    if stale and samples:
        share = stale / (stale + samples)
        add(f"stale speed samples {100 * share:.1f} %", share > THRESHOLDS["stale_sample_share"])
    refused_beats = sum(int(h.get("rejected", 0)) for h in (reports.get("host", {}).get("heartbeats") or {}).values())
    if refused_beats:  # status frames without the run key's MAC (or replayed): the host believed none of them
        add(f"foreign frames seen by the host: {refused_beats} status frame{'s' if refused_beats != 1 else ''} "
            "without the run key's MAC or replayed, not acted on", not faults_injected)  # fmt: skip
    forged = int(plant.get("rx_cmd_forged", 0))
    if forged:  # commands without the run key's MAC for the sample they name: the plant applied none
        add(f"foreign frames seen by the plant: {forged} current command{'s' if forged != 1 else ''} "
            "without the run key's MAC, not applied", not faults_injected)  # fmt: skip
    rejected = _rejected_frames(plant, ctrl)
    if rejected:
        who = "injected faults" if faults_injected else "foreign, malformed or out of the sequence window"
        add(f"{rejected} frames rejected ({who})", not faults_injected)
    if faults_injected:
        injected = sum(injected_count(c) for c in (plant.get("faults_injected", {}), ctrl.get("faults_injected", {})))
        if injected:
            add(f"{injected} frame faults injected (the scenario's faults)", False)
    viz = reports.get("viz")
    if viz and not viz.get("finished"):
        if viz.get("rebuilt"):
            add(f"the viz exited early (status {viz.get('exit_code')}): recording.rrd rebuilt from the rings "
                "after the run", False)  # fmt: skip
        else:
            add(f"recording.rrd incomplete: the viz exited early (status {viz.get('exit_code')})", True)
    for name in ("controller", "plant"):
        how = reports.get("stopped_by", {}).get(name)
        if how:
            add(f"the {name} did not stop at the host's Stop ({how})", True)
    return reasons, failing


def worst_window(off: np.ndarray, t: np.ndarray) -> tuple[float, float, float] | None:
    """(share, start [s], end [s]) of the window with the most ticks in ``off``, the run cut into
    consecutive windows of max(1 s, a tenth of it); None for a run shorter than two windows. A
    long run's share can stay under its threshold while one stretch of it is far beyond."""
    if len(t) < 2:
        return None
    span = float(t[-1] - t[0]) + float(t[1] - t[0])
    width = max(1.0, span / 10.0)
    if span < 2.0 * width:
        return None
    edges = t[0] + width * np.arange(int(span // width) + 1)
    idx = np.searchsorted(t, edges)
    best = None
    for a, b, t0 in zip(idx[:-1], idx[1:], edges[:-1], strict=True):
        if b > a:
            share = float(off[a:b].mean())
            if best is None or share > best[0]:
                best = (share, float(t0), float(t0 + width))
    return best


def skipped_periods(sig: dict[str, np.ndarray]) -> tuple[int, float, float, float] | None:
    """(periods skipped, the longest freeze [ms], the time of the tick after it [s], the skipped
    share of all periods) from the plant's cumulative ``missed_periods``; None when none were.
    A freeze of j skipped periods is j + 1 periods without a tick."""
    mp = np.asarray(sig.get("missed_periods", []), dtype=np.float64)
    t = np.asarray(sig.get("t", []), dtype=np.float64)
    if len(mp) < 2 or not np.isfinite(mp[-1]) or mp[-1] <= 0:
        return None
    jumps = np.diff(mp, prepend=0.0)
    i = int(np.argmax(jumps))
    ts = float(t[1] - t[0])
    total = int(mp[-1])
    return total, (float(jumps[i]) + 1.0) * ts * 1e3, float(t[i]), total / (total + len(mp))


FOREIGN_PLANT_COUNTERS = ("rx_unknown_id", "rx_malformed", "rx_cmd_future", "rx_cmd_forged", "rx_impostor",
                          "rx_run_control_rejected", "rx_status_rejected")


def _rejected_frames(plant: dict[str, Any], ctrl: dict[str, Any]) -> int:
    """Frames a node refused as not of this run: at the plant, unknown IDs, malformed commands,
    commands for samples not yet published or without the run key's MAC, frames with its own IDs, unsigned RunControl and
    unsigned status frames; at the controller, malformed frames, unsigned RunControl and status
    frames, and the out-of-window sequences that no
    re-synchronisation accounts for (canbus/e2e.py: each resync takes ``confirm - 1`` of them).
    Commands that arrive too late to use are the pair's own, not foreign."""
    n = sum(int(plant.get(c, 0)) for c in FOREIGN_PLANT_COUNTERS)
    n += int(ctrl.get("rx_bad", 0)) + int(ctrl.get("rx_run_control_rejected", 0))
    for checks in (ctrl.get("sequence_checks") or {}).values():
        n += max(0, int(checks.get("out_of_window", 0)) - (SEQ_CONFIRM - 1) * int(checks.get("resyncs", 0)))
    return n


def judge(
    status: tuple[int, str],
    sig: dict[str, np.ndarray],
    reports: dict[str, Any],
    *,
    n_expected: int,
    faults_injected: bool,
    lockstep: bool,
    policy: str = "auto",
) -> Verdict:
    """The verdict of a run from the host's status, the recorded signals and the node reports."""
    code, message = status
    n = len(sig.get("k", []))
    procs = {name: {"exit_code": reports.get("exit_codes", {}).get(name),
                    "reason": reports.get(key, {}).get("reason", "no report")}
             for name, key in (("plant", "plant"), ("controller", "ctrl"))}  # fmt: skip
    if reports.get("viz"):
        procs["viz"] = dict(reports["viz"])
    if code == EXIT_INTERRUPTED:
        return Verdict("interrupted", EXIT_INTERRUPTED, [f"{message} at tick {n} of {n_expected}"], processes=procs)
    if code == EXIT_OUTPUT:
        return Verdict("failed", EXIT_OUTPUT, [message], processes=procs)
    if code != EXIT_COMPLETED:
        return Verdict("failed", EXIT_FAILED, [message], processes=procs)
    if n < n_expected:
        why = procs["plant"]["reason"]
        return Verdict("failed", EXIT_FAILED, [f"the plant stopped at tick {n} of {n_expected} ({why})"],
                       processes=procs)  # fmt: skip
    reasons, failing = fault_reasons(sig, reports, faults_injected=faults_injected, lockstep=lockstep)
    if not reasons:
        return Verdict("completed", EXIT_COMPLETED, processes=procs)
    fail = policy == "always" or (policy == "auto" and not lockstep and failing)
    return Verdict("completed-with-faults", EXIT_FAULTS if fail else EXIT_COMPLETED, reasons, failing, procs)
