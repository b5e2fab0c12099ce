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
from emulator.bench.tables import effort_table, index_table, spec_table, timing_table
from emulator.study.cases import CaseResult

SCHEMA = "pmsm-hil/bench/2"
META_COLUMNS = ("stage", "scenario", "gains", "controller", "law", "duration_s", "heldout", "rep")


def rows_of(results: list[CaseResult]) -> list[dict[str, Any]]:
    return [r.metrics for r in results]


def _gain_sets(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict]]:
    """label → controller → the resolved gains of the named sets among the rows."""
    from firmware_model import gain_set

    out = {}
    for g in dict.fromkeys(r["gains"] for r in rows):
        if g in ("paper", "tuned"):
            out[g] = {c: v for c, v in gain_set(g).items() if any(r["controller"] == c for r in rows)}
    return out


def context(results: list[CaseResult], study: dict[str, Any], complexity: dict[str, Any] | None = None) -> dict[str, Any]:
    """The generated sections' data: assumptions, why, claims, findings (no timestamps)."""
    from emulator.bench import assumptions, claims, paper, why
    from emulator.run.scenario import load_scenario

    rows = rows_of(results)
    gsets = _gain_sets(rows)
    scen_names = list(dict.fromkeys(r["scenario"] for r in rows))
    scenarios = {}
    for s in scen_names:
        c = next(r for r in results if r.case.scenario_name == s)
        scenarios[s] = load_scenario(c.case.scenario, {"controller.name": c.case.controller,
                                                       "controller.gains": c.case.gains_spec})  # fmt: skip
    split = study.get("split") or {}
    hashes = {**split.get("training", {}), **split.get("heldout", {})} if split else None
    items = assumptions.assumptions(scenarios, gsets, training=list(study.get("training") or []),
                                    heldout=list(study.get("heldout_scenarios") or []), protocol=study.get("protocol"),
                                    hashes=hashes)  # fmt: skip
    why_sc = scenarios.get("paper_nodist") or next(iter(scenarios.values()))
    why_rows = [r for r in rows if r["scenario"] == why_sc.name or r["scenario"] == "paper_nodist"]
    why_items = why.why(gsets, why_sc, why_rows, paper.PRINTED_SPECS.get("paper_nodist", {}),
                        printed_indices=paper.PRINTED_INDICES) if gsets else []  # fmt: skip
    table = claims.claims_table(rows, complexity)
    return {"assumptions": items, "why": why_items, "claims": table}


def results_json(results: list[CaseResult], matrix: dict[str, Any], complexity: dict[str, Any],
                 study: dict[str, Any], ctx: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """Everything measured, in a form that is identical for identical runs (no timestamps, no
    wall times; the complexity's op counts and bytes but not its µs, which are timings)."""
    rows = rows_of(results)
    return {
        "schema": SCHEMA,
        "matrix": matrix,
        "units": {
            "indices": "r/min (…_rpm) and rad/s (…_rad_s), whole run (full_run) and step window (tracking)",
            "times": "s",
            "currents": "A",
            "overshoot": "% of the step",
            "shares": "fractions in [0, 1] (share.*)",
            "tracking (pareto)": "IAE / its ±Imax bound, summed over the scenarios",
            "chattering (pareto)": "RMS of iq* − its 2 ms running median [A], summed",
        },
        "runs": rows,
        "complexity": complexity,
        "findings": {
            "below_bound": below_bound(rows),
            "identical_printed_rows": identical_rows(),
            "rankings": rankings(rows),
        },
        "claims": ctx["claims"],
        "assumptions": ctx["assumptions"],
        "why": ctx["why"],
        "study": {
            "training": study.get("training"),
            "heldout_scenarios": study.get("heldout_scenarios"),
            "split": study.get("split"),
            "protocol": study.get("protocol"),
            "heldout_summary": study.get("heldout_summary"),
            "pareto": study.get("pareto"),
        },
        "heldout_runs": study.get("heldout_rows"),
        "experiments": study.get("experiments"),
        "float_reference": study.get("float_reference"),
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


WINDOWS = ("Windows (the paper's): ISE, IAE, ITSE, ITAE over the whole run from the step (its tables); rise "
           "(10–90 %) and 2 % settling in the step window up to the first load step; for the disturbed "
           "case, overshoot and settling over the whole run as its text quotes them, and each load step's "
           "signed excursions of e = ω* − ω in the window up to the next load step; the steady-state error is "
           "the mean of the last 50 ms.")  # fmt: skip


def summary_markdown(study: dict[str, Any], ctx: dict[str, Any]) -> str:
    """Which law is better, at what, and how sure: generated from the held-out summary (ties named)
    and the claims' verdicts."""
    md = ["## Summary: which law is better, at what, and how sure", ""]
    agg = study.get("heldout_summary") or []
    if agg:
        from emulator.bench.heldout import METRICS
        from firmware_model import PAPER_NAMES

        md.append("On the held-out scenarios (means over the draws; a law is tied with the best when their 95 % "
                  "intervals overlap):")  # fmt: skip
        md.append("")
        for g in dict.fromkeys(a["gains"] for a in agg):
            for key, label, _unit, _ in METRICS:
                recs = [a for a in agg if a["gains"] == g and a["metric"] == key]
                wins: dict[str, int] = {}
                alone = 0
                for a in recs:
                    for n in a["ranking"]["tied"]:
                        wins[n] = wins.get(n, 0) + 1
                    alone += len(a["ranking"]["tied"]) == 1
                if not recs:
                    continue
                best = ", ".join(f"{PAPER_NAMES[n]} {k}/{len(recs)}" for n, k in sorted(wins.items(), key=lambda x: -x[1]))
                md.append(f"- {g} gains, {label}: best or tied for best in — {best}; a single winner in {alone} of "
                          f"{len(recs)} scenarios, a tie in the rest.")  # fmt: skip
        md.append("")
    fronts = study.get("pareto") or []
    if fronts:
        from emulator.bench.tradeoff import pareto_summary

        md += ["Trade-offs: " + pareto_summary(fronts), ""]
    verdicts: dict[str, int] = {}
    for c in ctx.get("claims") or []:
        for v in (c.get("ours") or {}).values():
            verdict = v.get("verdict") if isinstance(v, dict) else None
            if verdict:
                verdicts[verdict] = verdicts.get(verdict, 0) + 1
    if verdicts:
        md.append("The paper's claims against our runs (every gain set): " +
                  ", ".join(f"{k} {v}" for k, v in sorted(verdicts.items())) + " (the claims table below).")  # fmt: skip
    return "\n".join(md)


def report_markdown(results: list[CaseResult], matrix: dict[str, Any], complexity_md: str,
                    figures: list[Path], header: str, study: dict[str, Any], ctx: dict[str, Any]) -> str:  # fmt: skip
    """report.md: summary, assumptions, why the numbers differ, findings and claims, the paper's
    tables, the held-out evaluation, trade-offs and term shares, experiments, cost per step,
    timing (real-time runs), figures, files."""
    from emulator.bench import assumptions, claims, experiments, heldout, tradeoff, why

    by = _by(results)
    gsets = list(dict.fromkeys(r.case.gains for r in results))
    scens = list(dict.fromkeys(r.case.scenario_name for r in results))
    rows = rows_of(results)
    figs = {p.stem: p for p in figures}

    def fig(*stems: str) -> list[str]:
        return [f"![{s}]({figs[s].name})\n" for s in stems if s in figs]

    md = [header, "", summary_markdown(study, ctx), ""]
    md += [assumptions.assumptions_markdown(ctx["assumptions"]), ""]
    if ctx["why"]:
        md += [why.why_markdown(ctx["why"]), ""]
    md += [findings_markdown(rows), ""]
    md += ["## The paper's claims, computed", "", claims.claims_markdown(ctx["claims"]), ""]
    md += ["## Integral indices (the paper's Tables tab:perf_idx_nodist and tab:perf_idx_dist)", "", WINDOWS, "",
           "ISE, IAE, ITSE, ITAE in r/min units, laid out as the paper prints them; each column ours beside the "
           "paper's printed value (as printed), the best of each in bold; the last row is the physical lower bound "
           "(the time-optimal response to the step at ±Imax).", ""]  # fmt: skip
    for g in gsets:
        for s in scens:
            if (g, s) in by:
                md += [f"### {s}, {g} gains", "", index_table(by[(g, s)], s), ""]
    md += ["## Time-domain specifications (the paper's text)", "", WINDOWS, ""]
    for g in gsets:
        for s in scens:
            if (g, s) in by:
                md += [f"### {s}, {g} gains", "", spec_table(by[(g, s)], s), ""]
    md += ["## Control effort and chattering", ""]
    for g in gsets:
        for s in scens:
            if (g, s) in by:
                md += [f"### {s}, {g} gains", "", effort_table(by[(g, s)]), ""]
    held = study.get("heldout_summary") or []
    md += ["## Held-out evaluation", ""]
    if held:
        split = study.get("split") or {}
        md += [f"Tuned on {', '.join(study.get('training') or [])}; judged here on scenarios the tuner never saw "
               f"({len(study.get('heldout_scenarios') or [])}), each over {matrix['reps']} seeded draws (seed "
               f"{matrix['seed']}) of a mismatched plant and sensor noise, the firmware designed for the nominal motor "
               f"(emulator/bench/suite.py). Training and held-out scenarios share no content signature: "
               f"{'disjoint' if split.get('disjoint') else 'NOT disjoint: ' + ', '.join(split.get('shared', []))}.", ""]  # fmt: skip
        md += ["| held-out scenario | what |", "|---|---|"]
        md += [f"| {h['name']} | {h['description']} |" for h in study.get("heldout_scenarios") or []]
        from emulator.bench.suite import MISMATCH, NOISE

        md += ["", "Plant draws (uniform, × nominal): " + ", ".join(f"{k} {lo:g}–{hi:g}" for k, (lo, hi) in MISMATCH.items())
               + "; noise: " + ", ".join(f"{k} {v:g}" for k, v in NOISE.items()) + ".", ""]  # fmt: skip
        md += [heldout.heldout_markdown(held, matrix["reps"]), ""]
        md += fig(*(f"heldout_{k.replace('.', '_')}" for k, *_ in heldout.METRICS))
    else:
        md += ["Not run (`--quick`): the tuned set's numbers above are in-sample (it was tuned on these scenarios).", ""]
    fronts = study.get("pareto") or []
    md += ["## Trade-offs: what each law can reach", ""]
    if fronts:
        md += [tradeoff.pareto_note(fronts), "", tradeoff.pareto_table(fronts), "", *fig("pareto")]
    md += ["### What the laws' i_q* is made of (paper_dist)", "",
           "Each law's output replayed through its float twin and split by kind of term (RMS shares; the ESO's and "
           "the reference's feed-forward apart), and the share of samples its switching function spent inside its "
           "boundary layer, where sat(s/φ) is a linear gain. A switching share below 5 % with the layer above "
           "90 % reads as a continuous law (linear, or smooth and nonlinear) with the ESO's feed-forward, not a "
           "sliding mode (emulator/analysis/term_shares.py).", "",
           tradeoff.shares_table(rows), ""]  # fmt: skip
    ex = study.get("experiments") or {}
    if ex.get("robustness"):
        from emulator.bench.robustness import VARIES, robustness_table

        grid = "; ".join(f"{v.key} {v.lo:g}–{v.hi:g} ({v.n} points)" for v in VARIES)
        md += ["## Robustness: plants the firmware was not designed for", "",
               f"The sweep engine's grid on paper_dist ({grid}), the firmware designed for the nominal motor "
               "(`controller.motor`); every row of results.json carries the command that reproduces it.", "",
               robustness_table(ex["robustness"]), "", *fig("robustness")]  # fmt: skip
    ex = {k: v for k, v in ex.items() if k != "robustness"}
    if ex:
        md += ["## Experiments: what the paper leaves open", ""]
        if ex.get("units_rpm"):
            md += ["### The power laws in r/min (the paper's gains)", "", experiments.units_table(rows, ex["units_rpm"]), ""]
        if ex.get("eso_off"):
            md += ["### The ESO off (paper_dist)", "", experiments.eso_off_table(rows, ex["eso_off"]), ""]
        if ex.get("eso_bw"):
            md += ["### The ESO's bandwidth (tuned gains, paper_dist)", "", experiments.eso_bw_table(rows, ex["eso_bw"]), ""]
        if ex.get("memory"):
            mem = experiments.memory_table(rows, ex["memory"], study.get("float_reference") or [])
            md += ["### FOSMC memory", "", mem, "", *fig("fosmc_memory")]
    md += ["## Cost per step (the paper's Tables tab: complexity and tab:complexity_bar)", "", complexity_md, ""]
    if matrix.get("realtime"):
        md += ["## Timing of the real pair (`--realtime`)", ""]
        for g in gsets:
            for s in scens:
                if (g, s) in by:
                    md += [f"### {s}, {g} gains", "", timing_table(by[(g, s)]), ""]
    md += ["## Figures", "", "### Each controller in the paper's layout", ""]
    md += fig(*(p.stem for p in figures if p.stem.startswith("controller_")))
    md += ["### Reaching and sliding", "", *fig(*(p.stem for p in figures if p.stem.startswith("sliding_")))]
    md += ["### All six side by side", ""]
    md += fig(*(p.stem for p in figures if p.stem.split("_")[0] in ("speed", "iq", "radar", "indices")))
    md += ["## Files", "", "- `results.json` (schema `" + SCHEMA + "`, docs/bench/README.md), `results.csv`: every "
           "metric of every run, with its stage", "- `comparison.rrd`: the paper stage's runs side by side in Rerun "
           "(`rerun comparison.rrd`), a tab per scenario and gain set", "- `report.html`: this report with its "
           "figures inlined", ""]  # fmt: skip
    return "\n".join(md)


HTML_STYLE = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;line-height:1.45}
table{border-collapse:collapse;margin:1em 0;font-size:0.85em}th,td{border:1px solid #ccc;padding:3px 6px}
th{background:#f3f3f3}td{text-align:left;vertical-align:top}img{max-width:100%}code{background:#f5f5f5}"""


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
