"""Findings computed from the numbers: the paper's printed values against the physical bounds, its
rows that the disturbance leaves unchanged at printed precision, and the rankings it states
against its own tables and against our runs (verdicts and tolerances: ties)."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from emulator.bench.claims import RANK_MEASURE, printed_metric
from emulator.bench.paper import (
    INDICES,
    PRINTED_EXCURSIONS,
    PRINTED_INDICES,
    PRINTED_SPECS,
    STATED_RANKINGS,
    TABLE_ORDER,
    same_at_printed_precision,
)
from emulator.bench.ties import Ranked, describe, rank_verdict, tolerance_markdown
from firmware_model import PAPER_NAMES

#: metric name → the results row's key (whole-run indices: what the paper's tables integrate)
ROW_KEY: dict[str, str] = {m: meas.name for m, meas in RANK_MEASURE.items()}


def bounds_of(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """scenario → metric → the physical lower bound our runs computed for it (r/min, s; a load
    step's excursion as "excursion{j}")."""
    out: dict[str, dict[str, float]] = {}
    for r in rows:
        b = out.setdefault(r["scenario"], {})
        for i in INDICES:
            v = r.get(f"full_run.{i}_rpm.bound")
            if v is not None:
                b[i] = v
        for m, k in (("rise", "rise_time_s.bound"), ("settling", "settling_time_s.bound")):
            if r.get(k) is not None:
                b[m] = r[k]
        for j in (1, 2):
            v = r.get(f"load_step{j}.exc_bound_rpm")
            if v is not None:
                b[f"excursion{j}"] = v
    return out


def below_bound(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every value the paper prints (index tables, time-domain figures, load-step excursions) that
    is smaller than the physical lower bound of that quantity for the same step at ±Imax:
    physically impossible. ``printed`` is the paper's text, ``printed_value`` its number."""
    bounds = bounds_of(rows)
    found = []

    def add(scen: str, ctrl: str, metric: str, printed: Any, bound: float, source: str) -> None:
        found.append(
            {
                "scenario": scen,
                "controller": ctrl,
                "metric": metric,
                "printed": str(printed),
                "printed_value": float(printed),
                "bound": bound,
                "source": source,
            }
        )

    for scen, table in PRINTED_INDICES.items():
        for ctrl, values in table.items():
            for idx, v in zip(INDICES, values, strict=True):
                b = bounds.get(scen, {}).get(idx)
                if b is not None and v < b:
                    add(scen, ctrl, idx, v, b, f"Table tab:perf_idx_{scen.split('_')[1]}")
    for scen, specs in PRINTED_SPECS.items():
        for ctrl, spec in specs.items():
            for m in ("rise", "settling"):
                v, b = spec.get(m), bounds.get(scen, {}).get(m)
                if isinstance(v, float) and b is not None and v < b:
                    add(scen, ctrl, m, v, b, f"section {PAPER_NAMES[ctrl]}")
    for ctrl, excursions in PRINTED_EXCURSIONS.items():
        for j in sorted({x.step for x in excursions}):
            b = bounds.get("paper_dist", {}).get(f"excursion{j}")
            biggest = max((x.e_rpm for x in excursions if x.step == j), key=abs)
            if b is not None and abs(biggest) < b:
                add(
                    "paper_dist",
                    ctrl,
                    f"|excursion| at load step {j}",
                    biggest,
                    b,
                    f"section {PAPER_NAMES[ctrl]}",
                )
    return found


def identical_rows() -> list[str]:
    """Controllers whose row is the same in both printed tables at printed precision: every index
    agrees once both values are rounded to the coarser of their two printed precisions (a
    disturbance that changed nothing the tables can show)."""
    nd, d = PRINTED_INDICES["paper_nodist"], PRINTED_INDICES["paper_dist"]
    return [
        c
        for c, _ in TABLE_ORDER
        if all(same_at_printed_precision(a, b) for a, b in zip(nd[c], d[c], strict=True))
    ]


def _how_same(ctrl: str) -> str:
    """How a row of :func:`identical_rows` is identical: digit for digit, or the pairs that agree
    only at the coarser printed precision ("0.632 / 0.63")."""
    pairs = zip(PRINTED_INDICES["paper_nodist"][ctrl], PRINTED_INDICES["paper_dist"][ctrl], strict=True)
    differ = [f"{a} / {b}" for a, b in pairs if a.text != b.text]
    return "at printed precision: " + ", ".join(differ) if differ else "digit for digit"


def _ranked(r: Ranked) -> dict[str, Any]:
    """A verdict as results.json holds it: the dataclass's fields and the cell's text."""
    out = asdict(r)
    out["text"] = describe(r, PAPER_NAMES)
    return out


def rankings(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each ranking the paper states, per scenario it is about, checked with ties.rank_verdict
    against its own printed numbers ("paper") and against our runs of every gain set ("ours")."""
    by: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["gains"], r["scenario"]), {})[r["controller"]] = r
    gain_sets = list(dict.fromkeys(g for g, _ in by))
    out = []
    for sr in STATED_RANKINGS:
        meas = RANK_MEASURE[sr.metric]
        for s in ["paper_nodist", "paper_dist"] if sr.scenario == "both" else [sr.scenario]:
            own = rank_verdict(printed_metric(s, sr.metric), sr.named, meas.name, largest=sr.largest)
            entry = {
                "id": sr.id,
                "claim": sr.claim,
                "section": sr.section,
                "scenario": s,
                "metric": sr.metric,
                "named": list(sr.named),
                "largest": sr.largest,
                "paper": _ranked(own),
                "ours": {},
            }
            for g in gain_sets:
                runs = by.get((g, s))
                if runs:
                    values = {c: meas.get(r) for c, r in runs.items()}
                    entry["ours"][g] = _ranked(rank_verdict(values, sr.named, meas.name, largest=sr.largest))
            out.append(entry)
    return out


def findings_markdown(rows: list[dict[str, Any]]) -> str:
    """The findings section, every line derived from the numbers."""
    names = PAPER_NAMES
    lines = [
        "## Findings",
        "",
        "Computed from the printed values and this run's results, not written by hand.",
        "",
    ]
    bb = below_bound(rows)
    lines.append(
        f"**Printed values below the physical bound** ({len(bb)}): the time-optimal response at ±Imax "
        "bounds every index and time from below; a printed value under it cannot be reached by any "
        "controller on this plant."
    )
    lines.append("")
    for f in bb:
        lines.append(
            f"- {names[f['controller']]}, {f['scenario']}, {f['metric']}: printed {f['printed']}, "
            f"bound {f['bound']:.4g} ({f['source']})"
        )
    if not bb:
        lines.append("- none")
    same = identical_rows()
    if same:
        desc = "; ".join(f"{names[c]} ({_how_same(c)})" for c in same)
        lines += [
            "",
            f"**Rows identical in both printed tables**: {desc}. The 1.2 N·m disturbance changes none "
            "of their four printed indices.",
        ]
    lines += [
        "",
        "**Tolerances**: two values count as equal within these (a ranking is a *tie* when the named "
        "law and another are within the tolerance of the best, *disagree* only beyond it).",
        "",
        tolerance_markdown(),
        "",
    ]
    lines.append("**Rankings the paper states**, checked against its own printed numbers and against ours:")
    lines.append("")
    rk = rankings(rows)
    gsets = list(dict.fromkeys(g for r in rk for g in r["ours"]))
    head = (
        "| claim (section) | scenario | the paper's own numbers | "
        + " | ".join(f"ours, {g}" for g in gsets)
        + " |"
    )
    lines += [head, "|" + "---|" * (3 + len(gsets))]
    for r in rk:
        cells = [r["ours"][g]["text"] if g in r["ours"] else "–" for g in gsets]
        lines.append(
            f"| {r['claim']} ({r['section']}) | {r['scenario']} | {r['paper']['text']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)
