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
from canbus.frames import NodeState

EXIT_COMPLETED, EXIT_FAULTS, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OUTPUT, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
FAIL_POLICIES = ("auto", "always", "never")  # auto: beyond-threshold faults fail real-time runs only

THRESHOLDS: dict[str, float] = {
    "drive_off_share": 0.20,  # ticks with the drive safe or gated off, of the ticks after it first ran
    "late_command_share": 0.20,  # ticks that applied no command answering the previous sample
    "stale_sample_share": 0.20,  # speed samples the controller took as stale, of those it received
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
            add(f"drive safe or gated off {100 * share:.1f} % of the run ({trips} watchdog trip"
                f"{'s' if trips != 1 else ''})", share > THRESHOLDS["drive_off_share"])  # fmt: skip
    elif len(state):
        add("the drive never ran", True)
    if not lockstep and "late" in sig and len(sig["late"]):
        share = _share(np.asarray(sig["late"]) > 0)
        if share > THRESHOLDS["late_command_share"]:
            add(f"late commands {100 * share:.1f} % of the ticks", True)
    samples = int(ctrl.get("samples", 0))
    stale = int(ctrl.get("stale_samples", 0))
    if stale and samples:
        share = stale / (stale + samples)
        add(f"stale speed samples {100 * share:.1f} %", share > THRESHOLDS["stale_sample_share"])
    rejected = _rejected_frames(plant, ctrl)
    if rejected:
        who = "injected faults" if faults_injected else "foreign, malformed or out of the sequence window"
        add(f"{rejected} frames rejected ({who})", not faults_injected)
    if faults_injected:
        injected = sum(sum(c.values()) for c in (plant.get("faults_injected", {}), ctrl.get("faults_injected", {})))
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


FOREIGN_PLANT_COUNTERS = ("rx_unknown_id", "rx_malformed", "rx_cmd_future", "rx_impostor", "rx_run_control_rejected")


def _rejected_frames(plant: dict[str, Any], ctrl: dict[str, Any]) -> int:
    """Frames a node refused as not of this run: at the plant, unknown IDs, malformed commands,
    commands for samples not yet published, frames with its own IDs and unsigned RunControl; at
    the controller, malformed frames, unsigned RunControl and the out-of-window sequences that no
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
