"""The report's tables, as Markdown: the paper's index tables laid out as printed with ours beside
the printed values and the bound, the time-domain figures of its text, control effort."""

from __future__ import annotations

import math
from typing import Any

from emulator.analysis.numbers import sig
from emulator.bench.claims import load_steps, row_value
from emulator.bench.paper import (
    INDICES,
    PRINTED_EXCURSIONS,
    PRINTED_INDICES,
    PRINTED_SPECS,
    TABLE_ORDER,
    Printed,
)
from firmware_model import PAPER_NAMES


def fmt(v: Any, digits: int = 4) -> str:
    """One of our numbers with ``digits`` significant digits (–: none); a printed value of the
    paper (a ``Printed``) or a string as it is."""
    return str(v) if isinstance(v, Printed) else sig(v, digits)


def signed(v: Any, digits: int = 4) -> str:
    """One of our numbers with its sign always shown ("+4.812", "-5.3"); a printed value as printed."""
    if isinstance(v, (str, Printed)) or v is None or not math.isfinite(v):
        return fmt(v, digits)
    return f"{v:+.{digits}g}"


def secs(v: Any, digits: int = 4) -> str:
    """A time [s] with its unit: ours with ``digits`` significant digits, a printed value as printed
    ("never": not reached before the end of the run; –: none)."""
    if v is None:
        return "–"
    if isinstance(v, str):
        return v
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return f"{fmt(v, digits)} s"


def _bold_min(cells: dict[str, float | None]) -> set[str]:
    vals = [v for v in cells.values() if v is not None]
    if not vals:
        return set()
    m = min(vals)
    return {c for c, v in cells.items() if v == m}


def index_table(rows: dict[str, dict[str, Any]], scenario: str) -> str:
    """The paper's Table tab:perf_idx_{nodist,dist} as printed (its controller order, ISE, IAE,
    ITSE, ITAE over the whole run in r/min units), each column ours (4 significant digits) beside
    the printed value (its digits verbatim), the best of each in bold, and the physical lower bound
    as the last row. ``rows``: controller → row."""
    printed = PRINTED_INDICES.get(scenario, {})
    head = "| Controller | " + " | ".join(f"{i} ours | {i} paper" for i in INDICES) + " |"
    lines = [head, "|---|" + "---:|" * (2 * len(INDICES))]
    ours = {i: {c: r.get(f"full_run.{i}_rpm") for c, r in rows.items()} for i in INDICES}
    paper = {i: {c: v[k] for c, v in printed.items()} for k, i in enumerate(INDICES)}
    best_ours = {i: _bold_min(ours[i]) for i in INDICES}
    best_paper = {i: _bold_min(paper[i]) for i in INDICES}
    for ctrl, label in TABLE_ORDER:
        if ctrl not in rows:
            continue
        cells = []
        for i in INDICES:
            a = fmt(ours[i][ctrl])
            b = fmt(paper[i].get(ctrl)) if printed else "–"
            cells.append(f"**{a}**" if ctrl in best_ours[i] else a)
            cells.append(f"**{b}**" if ctrl in best_paper.get(i, ()) else b)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    any_row = next(iter(rows.values()))
    bounds = [fmt(any_row.get(f"full_run.{i}_rpm.bound")) for i in INDICES]
    lines.append("| *physical bound* | " + " | ".join(f"*{b}* | " for b in bounds) + " |")
    return "\n".join(lines)


def _excursions_ours(r: dict[str, Any], j: int) -> str:
    """Our signed excursions of e after load step j at their times [s from the start], the bound
    no causal loop beats, and the recovery; the unsigned dip where the excursions are not measured."""
    pre = f"load_step{j}"
    rec = f"recovery {secs(row_value(r, pre + '.recovery_s'))}"
    if f"{pre}.exc_pos_rpm" not in r and f"{pre}.exc_neg_rpm" not in r:
        return f"dip {fmt(r.get(pre + '.dip_rpm'))}; {rec}"
    t0 = r.get(f"{pre}.t_s") or 0.0
    parts = []
    for side in ("pos", "neg"):
        v, t = r.get(f"{pre}.exc_{side}_rpm"), r.get(f"{pre}.exc_{side}_t_s")
        if v is not None:
            parts.append(signed(v) + ("" if t is None else f" at {fmt(t0 + t)} s"))
    bound = r.get(f"{pre}.exc_bound_rpm")
    tail = "" if bound is None else f" (bound {fmt(bound)})"
    return f"{', '.join(parts) or '–'}{tail}; {rec}"


def _excursions_paper(ctrl: str, j: int) -> str:
    xs = [x for x in PRINTED_EXCURSIONS.get(ctrl, ()) if x.step == j]
    return (
        ", ".join(f"{x.e_rpm}" + (f" at {x.t_s} s" if x.t_s is not None else " (at the step)") for x in xs)
        or "–"
    )


def spec_table(rows: dict[str, dict[str, Any]], scenario: str) -> str:
    """The time-domain figures the paper quotes in its text, ours beside them (ours \\| paper):
    rise 10–90 %, 2 % settling and overshoot over the step window and over the whole run (the
    paper's text measures the disturbed case over the whole run), steady-state error [r/min], and
    after each load step the signed excursions of e = ω* − ω [r/min] at their times [s], the
    excursion bound and the recovery. Ours with 4 significant digits, the paper's as printed."""
    printed = PRINTED_SPECS.get(scenario, {})
    steps = sorted({j for r in rows.values() for j in load_steps(r)})
    head = [
        "Controller",
        "rise",
        "settling (step)",
        "settling (whole run)",
        "overshoot (step) [%]",
        "overshoot (whole run) [%]",
        "ss error [r/min]",
    ]
    head += [f"load step {j}: e [r/min] at t; recovery" for j in steps]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    nodist = scenario == "paper_nodist"
    for ctrl, _label in TABLE_ORDER:
        r = rows.get(ctrl)
        if r is None:
            continue
        p = printed.get(ctrl, {})
        step_p = p if nodist else {}  # the paper's figures over the step window: the no-load case
        whole_p = {} if nodist else p  # and over the whole run: the disturbed case
        cells = [
            f"{secs(row_value(r, 'rise_time_s'))} \\| {secs(p.get('rise'))}",
            f"{secs(row_value(r, 'settling_time_s'))} \\| {secs(step_p.get('settling'))}",
            f"{secs(row_value(r, 'settling_whole_run_s'))} \\| {secs(whole_p.get('settling'))}",
            f"{fmt(r.get('overshoot_pct'))} \\| {fmt(step_p.get('overshoot'))}",
            f"{fmt(r.get('overshoot_whole_run_pct'))} \\| {fmt(whole_p.get('overshoot'))}",
            f"{signed(r.get('ess_rpm'))} \\| {fmt(p.get('ess'))}",
        ]
        cells += [f"{_excursions_ours(r, j)} \\| {_excursions_paper(ctrl, j)}" for j in steps]
        lines.append(f"| {PAPER_NAMES[ctrl]} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "Each cell: ours \\| the paper's text (– where it gives none). Excursions are signed (e > 0: "
        "the speed below the reference), at times from the start of the run."
    )
    return "\n".join(lines)


CHATTER = (
    ("chatter.run.hf_rms_A", "chattering RMS, run [A]"),
    ("chatter.transient.hf_rms_A", "chattering RMS, transient [A]"),
    ("chatter.steady.hf_rms_A", "chattering RMS, steady [A]"),
    ("chatter.run.tv_excess_A", "excess total variation [A]"),
)


def effort_table(rows: dict[str, dict[str, Any]]) -> str:
    """Control effort and chattering of iq*: peak and RMS |iq*|, total variation, the steady-state
    ripple (peak-to-peak over the last 50 ms before each load step and of the run), the share of
    samples at the ±Imax limit, and where the rows hold them the chattering figures (RMS of iq*
    minus its 2 ms running median over the run, the transient and the steady state; the total
    variation beyond the net change)."""
    chatter = [(k, label) for k, label in CHATTER if any(k in r for r in rows.values())]
    head = [
        "Controller",
        "peak \\|iq*\\| [A]",
        "RMS iq* [A]",
        "total variation [A]",
        "ripple p-p [A]",
        "at ±Imax",
    ]
    head += [label for _, label in chatter]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for ctrl, _label in TABLE_ORDER:
        r = rows.get(ctrl)
        if r is None:
            continue
        share = r.get("iq_at_limit_share")
        extra = "".join(f" {fmt(r.get(k))} |" for k, _ in chatter)
        lines.append(
            f"| {PAPER_NAMES[ctrl]} | {fmt(r.get('iq_peak_A'), 3)} | {fmt(r.get('iq_rms_A'), 3)} | "
            f"{fmt(r.get('iq_tv_A'), 4)} | {fmt(r.get('iq_ripple_pp_A'), 3)} | "
            f"{'–' if share is None else f'{100 * share:.2f} %'} |{extra}"
        )
    return "\n".join(lines)


def timing_table(rows: dict[str, dict[str, Any]]) -> str:
    """The real pair's timing beside its indices (``--realtime``)."""
    head = [
        "Controller",
        "plant overruns",
        "late commands",
        "controller exec p50 / p99 [µs]",
        "controller lateness p50 / p99 [µs]",
    ]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for ctrl, _label in TABLE_ORDER:
        r = rows.get(ctrl)
        if r is None or "rt.overrun_pct" not in r:
            continue
        lines.append(
            f"| {PAPER_NAMES[ctrl]} | {fmt(r['rt.overrun_pct'], 3)} % | {fmt(r['rt.late_pct'], 3)} % | "
            f"{fmt(r.get('rt.ctrl_exec_p50_us'), 3)} / {fmt(r.get('rt.ctrl_exec_p99_us'), 3)} | "
            f"{fmt(r.get('rt.response_p50_us'), 3)} / {fmt(r.get('rt.response_p99_us'), 3)} |"
        )
    return "\n".join(lines)
