"""The benchmark's report folder: report.md and its self-contained report.html, results.json and
results.csv (one row per controller × gains × scenario), the figures and comparison.rrd."""

from __future__ import annotations

import base64
import csv
import json
import re
from pathlib import Path
from typing import Any

from emulator.bench.findings import below_bound, findings_markdown, identical_rows, rankings
from emulator.bench.matrix import CaseResult
from emulator.bench.tables import effort_table, index_table, spec_table, timing_table

SCHEMA = "pmsm-hil/bench/1"
META_COLUMNS = ("scenario", "gains", "controller", "law", "duration_s")


def rows_of(results: list[CaseResult]) -> list[dict[str, Any]]:
    return [r.metrics for r in results]


def results_json(results: list[CaseResult], matrix: dict[str, Any], complexity: dict[str, Any]) -> dict[str, Any]:
    """Everything measured, in a form that is identical for identical runs (no timestamps; the
    complexity's op counts and bytes but not its µs, which are timings)."""
    rows = rows_of(results)
    return {
        "schema": SCHEMA,
        "matrix": matrix,
        "units": {
            "indices": "r/min (…_rpm) and rad/s (…_rad_s), whole run (full_run) and step window (tracking)",
            "times": "s",
            "currents": "A",
            "overshoot": "% of the step",
        },
        "runs": rows,
        "complexity": complexity,
        "findings": {
            "below_bound": below_bound(rows),
            "identical_printed_rows": identical_rows(),
            "rankings": rankings(rows),
        },
    }


def write_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    keys = list(META_COLUMNS) + sorted({k for r in rows for k in r} - set(META_COLUMNS))
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys})
    return path


def _by(results: list[CaseResult]) -> dict[tuple[str, str], dict[str, dict[str, Any]]]:
    out: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for r in results:
        out.setdefault((r.case.gains, r.case.scenario_name), {})[r.case.controller] = r.metrics
    return out


def report_markdown(results: list[CaseResult], matrix: dict[str, Any], complexity_md: str,
                    figures: dict[str, list[Path]], header: str) -> str:  # fmt: skip
    """report.md: findings, the paper's index tables (per gain set), its time-domain figures,
    control effort, cost per step, timing (real-time runs), figures, files."""
    by = _by(results)
    gsets = list(dict.fromkeys(r.case.gains for r in results))
    scens = list(dict.fromkeys(r.case.scenario_name for r in results))
    md = [header, "", findings_markdown(rows_of(results)), ""]
    md += ["## Integral indices (the paper's Tables tab:perf_idx_nodist and tab:perf_idx_dist)", "",
           "ISE, IAE, ITSE, ITAE over the whole run in r/min units, laid out as the paper prints them; each "
           "column ours beside the paper's printed value, the best of each in bold; the last row is the "
           "physical lower bound of the index (the time-optimal response to the step at ±Imax).", ""]  # fmt: skip
    for g in gsets:
        for s in scens:
            if (g, s) in by:
                md += [f"### {s}, {g} gains", "", index_table(by[(g, s)], s), ""]
    md += ["## Time-domain specifications (the paper's text)", ""]
    for g in gsets:
        for s in scens:
            if (g, s) in by:
                md += [f"### {s}, {g} gains", "", spec_table(by[(g, s)], s), ""]
    md += ["## Control effort and chattering", ""]
    for g in gsets:
        for s in scens:
            if (g, s) in by:
                md += [f"### {s}, {g} gains", "", effort_table(by[(g, s)]), ""]
    md += ["## Cost per step (the paper's Tables tab: complexity and tab:complexity_bar)", "", complexity_md, ""]
    if matrix.get("realtime"):
        md += ["## Timing of the real pair (`--realtime`)", ""]
        for g in gsets:
            for s in scens:
                if (g, s) in by:
                    md += [f"### {s}, {g} gains", "", timing_table(by[(g, s)]), ""]
    md += ["## Figures", ""]
    for paths in figures.values():
        for p in paths:
            md += [f"![{p.stem}]({p.name})", ""]
    md += ["## Files", "", "- `results.json`, `results.csv`: every metric of every run (SI and r/min)",
           "- `comparison.rrd`: every run side by side in Rerun (`rerun comparison.rrd`), a tab per scenario and "
           "gain set", "- `report.html`: this report with its figures inlined", ""]  # fmt: skip
    return "\n".join(md)


HTML_STYLE = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;line-height:1.45}
table{border-collapse:collapse;margin:1em 0;font-size:0.85em}th,td{border:1px solid #ccc;padding:3px 6px}
th{background:#f3f3f3}td{text-align:right}td:first-child{text-align:left}img{max-width:100%}code{background:#f5f5f5}"""


def report_html(markdown: str, folder: Path) -> str:
    """The report as one self-contained HTML page (Markdown rendered by markdown-it-py, every
    figure inlined as a data URI)."""
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark").enable("table").render(markdown)

    def inline(m: re.Match[str]) -> str:
        p = folder / m.group(1)
        if not p.is_file():
            return m.group(0)
        return f'src="data:image/png;base64,{base64.b64encode(p.read_bytes()).decode()}"'

    body = re.sub(r'src="([^":]+\.png)"', inline, body)
    return (f"<!doctype html><html><head><meta charset=\"utf-8\"><title>pmsm-hil bench</title>"
            f"<style>{HTML_STYLE}</style></head><body>{body}</body></html>\n")  # fmt: skip


def write_json(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(json.dumps(data, indent=1, sort_keys=False, allow_nan=False, default=float) + "\n", encoding="utf-8")
    return path
