"""The held-out evaluation: every law and gain set on the scenarios the tuner never saw
(emulator/bench/suite.py), Monte-Carlo draws of plant and noise, means with 95 % intervals, and
rankings in which overlapping intervals are ties."""

from __future__ import annotations

from typing import Any

from emulator.bench.claims import largest_excursion
from emulator.bench.stats import mean_ci, ranking
from emulator.bench.suite import HELDOUT, draw
from emulator.bench.tables import fmt
from emulator.study.jobs import RunJob
from firmware_model import PAPER_NAMES

#: The metrics judged on held-out scenarios: (row key, label, unit, scale for display).
METRICS: tuple[tuple[str, str, str, float], ...] = (
    ("full_run.IAE_rpm", "IAE", "r/min·s", 1.0),
    ("full_run.ISE_rpm", "ISE", "(r/min)²·s", 1.0),
    ("overshoot_pct", "overshoot", "%", 1.0),
    ("exc_max_rpm", "largest load-step excursion", "r/min", 1.0),
    ("chatter.run.hf_rms_A", "chattering (iq* − its 2 ms median, RMS)", "A", 1.0),
)


def heldout_jobs(controllers: tuple[str, ...], sets: tuple[str, ...], reps: int, seed: int,
                 nominal: dict[str, float], duration: float | None = None) -> list[RunJob]:  # fmt: skip
    """Every law × gain set × held-out scenario × draw (``duration`` replaces the scenarios' own)."""
    jobs = []
    for h in HELDOUT:
        for rep in range(reps):
            ov = {**h.overrides, **draw(seed, h.name, rep, nominal)}
            if duration is not None:
                ov["duration"] = duration
            for g in sets:
                for n in controllers:
                    jobs.append(RunJob(h.base, {**ov, "controller.name": n, "controller.gains": g}, g,
                                       tags={"stage": "heldout", "heldout": h.name, "rep": rep}))  # fmt: skip
    return jobs


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per held-out scenario × gain set × metric: each law's mean and interval, the share
    of draws it held (±2 % band after each transient, within ±Imax), and the ranking."""
    out = []
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault((r["heldout"], r["gains"]), {}).setdefault(r["controller"], []).append(r)
    for (h, g), by_law in groups.items():
        for key, label, unit, _ in METRICS:
            cis = {}
            for law, rs in by_law.items():
                vals = [largest_excursion(r) if key == "exc_max_rpm" else r.get(key) for r in rs]
                ci = mean_ci(vals)
                ci["held"] = sum(1 for r in rs if r.get("in_band") and r.get("in_current")) / len(rs)
                cis[law] = ci
            out.append({"heldout": h, "gains": g, "metric": key, "label": label, "unit": unit,
                        "laws": cis, "ranking": ranking(cis)})  # fmt: skip
    return out


def heldout_markdown(agg: list[dict[str, Any]], reps: int) -> str:
    """Per gain set and metric, a table of held-out scenario × law (mean [lo, hi]), the best in bold
    and the laws tied with it marked; then how often each law held."""
    if not agg:
        return "No held-out runs (`--quick`)."
    laws = list(dict.fromkeys(law for a in agg for law in a["laws"]))
    md = []
    for g in dict.fromkeys(a["gains"] for a in agg):
        for key, label, unit, _ in METRICS:
            recs = [a for a in agg if a["gains"] == g and a["metric"] == key]
            if not recs:
                continue
            md += [f"#### {label} [{unit}], {g} gains", "",
                   "| held-out scenario | " + " | ".join(PAPER_NAMES[n] for n in laws) + " | best (tied) |",
                   "|---|" + "---:|" * len(laws) + "---|"]  # fmt: skip
            for a in recs:
                rk = a["ranking"]
                cells = []
                for n in laws:
                    c = a["laws"].get(n, {})
                    if c.get("mean") is None:
                        cells.append("–")
                        continue
                    text = f"{fmt(c['mean'], 3)} [{fmt(c['lo'], 3)}, {fmt(c['hi'], 3)}]"
                    if n == rk["best"]:
                        text = f"**{text}**"
                    elif n in rk["tied"]:
                        text = f"*{text}*"
                    cells.append(text)
                tied = ", ".join(PAPER_NAMES[n] for n in rk["tied"] if n != rk["best"])
                best = PAPER_NAMES[rk["best"]] if rk["best"] else "–"
                md.append(f"| {a['heldout']} | " + " | ".join(cells) + f" | {best}" + (f" ({tied})" if tied else "") + " |")
            md.append("")
    md += ["#### Draws held (±2 % band after each transient and |i_q| within ±Imax)", "",
           "| held-out scenario | gains | " + " | ".join(PAPER_NAMES[n] for n in laws) + " |",
           "|---|---|" + "---:|" * len(laws)]  # fmt: skip
    for a in agg:
        if a["metric"] != METRICS[0][0]:
            continue
        cells = [f"{100 * a['laws'][n]['held']:.0f} %" if n in a["laws"] else "–" for n in laws]
        md.append(f"| {a['heldout']} | {a['gains']} | " + " | ".join(cells) + " |")
    md += ["", f"Each cell: the mean over {reps} draws [its 95 % interval, Student's t]; **bold** the best "
           "mean, *italic* the laws whose interval overlaps the best's (a tie). Every law meets the same "
           "draws, so the overlap test is conservative."]  # fmt: skip
    return "\n".join(md)


def scenario_list() -> list[dict[str, str]]:
    """The held-out scenarios as results.json states them."""
    return [{"name": h.name, "description": h.description, "base": h.base} for h in HELDOUT]
