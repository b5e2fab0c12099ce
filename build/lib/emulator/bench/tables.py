"""The report's tables, as Markdown: the paper's index tables laid out as printed with ours beside
the printed values and the bound, the time-domain figures of its text, control effort."""

from __future__ import annotations

import math
from typing import Any

from emulator.bench.paper import INDICES, PRINTED_INDICES, PRINTED_SPECS, TABLE_ORDER
from firmware_model import PAPER_NAMES


def fmt(v: Any, digits: int = 4) -> str:
    """A number with ``digits`` significant digits (–: none)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, str):
        return v
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


def ms(v: Any) -> str:
    """Seconds as milliseconds (–: none; "never": the text's "does not re-enter the band")."""
    if isinstance(v, str):
        return v
    return "–" if v is None else f"{v * 1e3:.3g} ms"


def _bold_min(cells: dict[str, float | None]) -> set[str]:
    vals = [v for v in cells.values() if v is not None]
    if not vals:
        return set()
    m = min(vals)
    return {c for c, v in cells.items() if v == m}


def index_table(rows: dict[str, dict[str, Any]], scenario: str) -> str:
    """The paper's Table tab:perf_idx_{nodist,dist} as printed (its controller order, ISE, IAE,
    ITSE, ITAE over the whole run in r/min units), each column ours beside the printed value, the
    best of each in bold, and the physical lower bound as the last row. ``rows``: controller → row."""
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


def spec_table(rows: dict[str, dict[str, Any]], scenario: str) -> str:
    """The time-domain figures the paper quotes in its text, ours beside them (ours | paper):
    rise 10–90 %, 2 % settling (step window; for the disturbed case also over the whole run, as
    its text measures it), overshoot, steady-state error [r/min], each load step's dip and recovery."""
    printed = PRINTED_SPECS.get(scenario, {})
    nsteps = max((int(k.split(".")[0][9:]) for r in rows.values() for k in r if k.startswith("load_step")
                  and k.endswith(".dip_rpm")), default=0)  # fmt: skip
    head = ["Controller", "rise", "settling (step)", "settling (whole run)", "overshoot", "ss error [r/min]"]
    head += [f"load step {j + 1}: dip [r/min] / recovery" for j in range(nsteps)]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for ctrl, _label in TABLE_ORDER:
        r = rows.get(ctrl)
        if r is None:
            continue
        p = printed.get(ctrl, {})
        whole = p.get("settling") if scenario != "paper_nodist" else None
        cells = [
            f"{ms(r.get('rise_time_s'))} \\| {ms(p.get('rise'))}",
            f"{ms(r.get('settling_time_s'))} \\| {ms(p.get('settling')) if scenario == 'paper_nodist' else '–'}",
            f"{ms(r.get('settling_whole_run_s')) if r.get('settling_whole_run_s') is not None else 'never'} \\| {ms(whole)}",
            f"{fmt(r.get('overshoot_pct'), 3)} % \\| {fmt(p.get('overshoot'), 3)}" + (" %" if p.get("overshoot") is not None else ""),
            f"{fmt(r.get('ess_rpm'), 3)} \\| {fmt(p.get('ess'), 3)}",
        ]  # fmt: skip
        for j in range(nsteps):
            pre = f"load_step{j + 1}"
            pt = p.get("dip_0.2" if j == 0 else "dip_0.6")
            cells.append(f"{fmt(r.get(pre + '.dip_rpm'), 3)} / {ms(r.get(pre + '.recovery_s'))} \\| {fmt(pt, 3)}")
        lines.append(f"| {PAPER_NAMES[ctrl]} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Each cell: ours \\| the paper's text (– where it gives none).")
    return "\n".join(lines)


def effort_table(rows: dict[str, dict[str, Any]]) -> str:
    """Control effort and chattering of iq*: peak and RMS |iq*|, total variation, the steady-state
    ripple (peak-to-peak over the last 50 ms before each load step and of the run), the share of
    samples at the ±Imax limit."""
    head = ["Controller", "peak \\|iq*\\| [A]", "RMS iq* [A]", "total variation [A]", "ripple p-p [A]", "at ±Imax"]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for ctrl, _label in TABLE_ORDER:
        r = rows.get(ctrl)
        if r is None:
            continue
        share = r.get("iq_at_limit_share")
        lines.append(
            f"| {PAPER_NAMES[ctrl]} | {fmt(r.get('iq_peak_A'), 3)} | {fmt(r.get('iq_rms_A'), 3)} | "
            f"{fmt(r.get('iq_tv_A'), 4)} | {fmt(r.get('iq_ripple_pp_A'), 3)} | "
            f"{'–' if share is None else f'{100 * share:.2f} %'} |"
        )
    return "\n".join(lines)


def timing_table(rows: dict[str, dict[str, Any]]) -> str:
    """The real pair's timing beside its indices (``--realtime``)."""
    head = ["Controller", "plant overruns", "late commands", "controller exec p50 / p99 [µs]",
            "controller lateness p50 / p99 [µs]"]  # fmt: skip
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
