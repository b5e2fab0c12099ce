"""Findings computed from the numbers: the paper's printed values against the physical bounds,
the rankings the paper states against its own tables and against our runs."""

from __future__ import annotations

from typing import Any

from emulator.bench.paper import INDICES, PRINTED_INDICES, PRINTED_SPECS, STATED_RANKINGS, TABLE_ORDER
from firmware_model import PAPER_NAMES

#: metric name → the results row's key (whole-run indices: what the paper's tables integrate)
ROW_KEY: dict[str, str] = {
    **{i: f"full_run.{i}_rpm" for i in INDICES},
    "rise": "rise_time_s",
    "settling": "settling_time_s",
    "overshoot": "overshoot_pct",
}


def bounds_of(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """scenario → metric → the physical lower bound our runs computed for it (r/min, s)."""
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
    return out


def below_bound(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every value the paper prints (index tables, time-domain figures) that is smaller than the
    physical lower bound of that quantity for the same step at ±Imax: physically impossible."""
    bounds = bounds_of(rows)
    found = []
    for scen, table in PRINTED_INDICES.items():
        for ctrl, values in table.items():
            for idx, v in zip(INDICES, values, strict=True):
                b = bounds.get(scen, {}).get(idx)
                if b is not None and v < b:
                    found.append({"scenario": scen, "controller": ctrl, "metric": idx, "printed": v,
                                  "bound": b, "source": f"Table tab:perf_idx_{scen.split('_')[1]}"})  # fmt: skip
    for scen, specs in PRINTED_SPECS.items():
        for ctrl, spec in specs.items():
            for m in ("rise", "settling"):
                v, b = spec.get(m), bounds.get(scen, {}).get(m)
                if isinstance(v, float) and b is not None and v < b:
                    found.append({"scenario": scen, "controller": ctrl, "metric": m, "printed": v,
                                  "bound": b, "source": f"section {PAPER_NAMES[ctrl]}"})  # fmt: skip
    return found


def identical_rows() -> list[str]:
    """Controllers whose row is the same in both printed tables (a disturbance that changed
    nothing, to the last digit, in all four indices)."""
    nd, d = PRINTED_INDICES["paper_nodist"], PRINTED_INDICES["paper_dist"]
    return [c for c, _ in TABLE_ORDER if nd[c] == d[c]]


def _best(values: dict[str, float | None], largest: bool) -> list[str]:
    vals = {c: v for c, v in values.items() if v is not None}
    if not vals:
        return []
    target = max(vals.values()) if largest else min(vals.values())
    return sorted(c for c, v in vals.items() if v == target)


def _margin(values: dict[str, float | None], largest: bool) -> float | None:
    """How far the runner-up is from the best, relative to the best (None: fewer than two)."""
    vals = sorted((v for v in values.values() if v is not None), reverse=largest)
    if len(vals) < 2 or vals[0] == 0:
        return None
    return abs(vals[1] - vals[0]) / abs(vals[0])


def _printed(scen: str, metric: str) -> dict[str, float | None]:
    if metric in INDICES:
        i = INDICES.index(metric)
        return {c: v[i] for c, v in PRINTED_INDICES[scen].items()}
    out: dict[str, float | None] = {}
    for c, spec in PRINTED_SPECS[scen].items():
        v = spec.get(metric)
        out[c] = v if isinstance(v, float) else None
    return out


def rankings(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each ranking the paper states, checked against its own printed numbers and against our runs
    of every gain set (per scenario the claim is about)."""
    by: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["gains"], r["scenario"]), {})[r["controller"]] = r
    gain_sets = sorted({g for g, _ in by})
    out = []
    for claim, scen, metric, named, section in STATED_RANKINGS:
        largest = metric.startswith("-")
        m = metric.lstrip("-")
        for s in (["paper_nodist", "paper_dist"] if scen == "both" else [scen]):
            printed_best = _best(_printed(s, m), largest)
            entry = {"claim": claim, "section": section, "scenario": s, "metric": m, "named": list(named),
                     "largest": largest, "paper_best": printed_best,
                     "paper_consistent": set(named) <= set(printed_best), "ours": {}}  # fmt: skip
            for g in gain_sets:
                runs = by.get((g, s))
                if not runs:
                    continue
                values = {c: r.get(ROW_KEY[m]) for c, r in runs.items()}
                ours = _best(values, largest)
                entry["ours"][g] = {"best": ours, "agrees": set(named) <= set(ours), "margin": _margin(values, largest)}
            out.append(entry)
    return out


def findings_markdown(rows: list[dict[str, Any]]) -> str:
    """The findings section, every line derived from the numbers."""
    names = PAPER_NAMES
    lines = ["## Findings", "", "Computed from the printed values and this run's results, not written by hand.", ""]
    bb = below_bound(rows)
    lines.append(f"**Printed values below the physical bound** ({len(bb)}): the time-optimal response at ±Imax "
                 "bounds every index and time from below; a printed value under it cannot be reached by any "
                 "controller on this plant.")  # fmt: skip
    lines.append("")
    for f in bb:
        lines.append(f"- {names[f['controller']]}, {f['scenario']}, {f['metric']}: printed {f['printed']:g}, "
                     f"bound {f['bound']:.4g} ({f['source']})")  # fmt: skip
    if not bb:
        lines.append("- none")
    same = identical_rows()
    if same:
        lines += ["", f"**Rows identical in both printed tables**: {', '.join(names[c] for c in same)} (the "
                  "1.2 N·m disturbance changes none of its four printed indices, to the last digit)."]  # fmt: skip
    lines.append("")
    lines.append("**Rankings the paper states**, checked against its own printed numbers and against ours:")
    lines.append("")
    gsets = sorted({g for r in rankings(rows) for g in r["ours"]})
    head = "| claim (section) | scenario | the paper's own numbers | " + " | ".join(f"ours, {g}" for g in gsets) + " |"
    lines += [head, "|" + "---|" * (3 + len(gsets))]
    for r in rankings(rows):
        own = ("agree" if r["paper_consistent"] else "disagree") + f" (best: {', '.join(names[c] for c in r['paper_best']) or '–'})"
        cells = []
        for g in gsets:
            o = r["ours"].get(g)
            if o is None:
                cells.append("–")
                continue
            by = f", {100 * o['margin']:.1f} % ahead" if o.get("margin") is not None else ""
            cells.append(("agrees" if o["agrees"] else "disagrees") + f" (best: {', '.join(names[c] for c in o['best'])}{by})")
        lines.append(f"| {r['claim']} ({r['section']}) | {r['scenario']} | {own} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
