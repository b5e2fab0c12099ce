"""The benchmark's experiments beyond the paper's two cases: the readings and choices the paper
leaves open or calls optional, each varied alone on the paper's scenarios.

* ``units_rpm`` — the power laws evaluated in r/min instead of rad/s (the paper does not say;
  CSMC, ISMC, TSMC, STSMC), the paper's gains;
* ``eso_off`` — the extended state observer off (the paper's benchmark diagram calls it
  optional; its text says "in all cases"), both gain sets;
* ``eso_bw`` — the observer's bandwidth swept around the default, the tuned gains;
* ``memory`` — FOSMC's Grünwald–Letnikov memory N, both gain sets, beside the printed law in double
  precision with every sample since t0 in its sums (emulator/bench/float_loop.py).

Every run is a job of the study engine (emulator/study/jobs.py); its row carries ``stage`` and
the varied value, and the tables below are built from those rows alone.
"""

from __future__ import annotations

from typing import Any

from emulator.bench.paper import PAPER_LAWS
from emulator.bench.tables import fmt
from emulator.study.jobs import RunJob
from firmware_model import PAPER_NAMES

UNITS_LAWS = ("conventional", "integral", "terminal", "super_twisting")  # the laws with a `units` reading
ESO_BANDWIDTHS = (250.0, 500.0, 2000.0, 4000.0)  # [rad/s]; the default 1000 is the paper stage's
MEMORIES = (256, 1024, 2048, 4096)  # [samples]; the default 10000 is the paper stage's
SCENARIOS = ("paper_nodist", "paper_dist")


def _job(scen: str, name: str, gains: Any, label: str, tags: dict[str, Any], **ov: Any) -> RunJob:
    over = {"controller.name": name, "controller.gains": gains, **ov}
    return RunJob(scen, over, label, tags={"stage": tags.pop("stage"), **tags})


def experiment_jobs(sets: tuple[str, ...], duration: float | None) -> list[RunJob]:
    """Every experiment's runs (the paper stage holds their defaults)."""
    d = {} if duration is None else {"duration": duration}
    jobs = []
    for s in SCENARIOS:
        for n in UNITS_LAWS:
            jobs.append(_job(s, n, {"base": "paper", "units": "rpm"}, "paper", {"stage": "units_rpm"}, **d))
    for g in sets:
        for n in PAPER_LAWS:
            jobs.append(_job("paper_dist", n, g, g, {"stage": "eso_off"}, **{"controller.eso.enabled": False}, **d))
    for bw in ESO_BANDWIDTHS:
        for n in PAPER_LAWS:
            jobs.append(_job("paper_dist", n, "tuned", "tuned", {"stage": "eso_bw", "eso_bw": bw},
                             **{"controller.eso.bandwidth": bw}, **d))  # fmt: skip
    for s in SCENARIOS:
        for g in sets:
            for m in MEMORIES:
                jobs.append(_job(s, "fractional", {"base": g, "memory": m}, g, {"stage": "memory", "memory": m}, **d))
    return jobs


def float_jobs(sets: tuple[str, ...], duration: float | None) -> list[tuple[str, dict[str, Any], str]]:
    """The FOSMC reference runs in double precision with full memory: (scenario, overrides, label)."""
    d = {} if duration is None else {"duration": duration}
    return [(s, {"controller.name": "fractional", "controller.gains": g, **d}, g) for s in SCENARIOS for g in sets]


KEYS = (("full_run.ISE_rpm", "ISE"), ("full_run.IAE_rpm", "IAE"), ("overshoot_pct", "overshoot %"),
        ("rise_time_s", "rise [ms]"), ("load_step1.dip_rpm", "dip 1 [r/min]"), ("chatter.run.hf_rms_A", "chatter [A]"))  # fmt: skip


def _cell(r: dict[str, Any] | None, k: str) -> str:
    if r is None:
        return "–"
    v = r.get(k)
    if k == "rise_time_s" and v is not None:
        return fmt(v * 1e3, 3)
    return fmt(v, 4)


def _pct(a: float | None, b: float | None) -> str:
    if a is None or b is None or b == 0:
        return "–"
    return f"{100.0 * (a - b) / abs(b):+.1f} %"


def _printed(scenario: str, controller: str, key: str) -> float | None:
    """The paper's printed value of a row key where it prints one (its tables and its text)."""
    from emulator.bench.claims import printed_metric

    metric = key.removeprefix("full_run.").removesuffix("_rpm") if key.startswith("full_run.") else \
        {"rise_time_s": "rise", "overshoot_pct": "overshoot"}.get(key)  # fmt: skip
    if metric is None or scenario not in ("paper_nodist", "paper_dist"):
        return None
    v = printed_metric(scenario, metric).get(controller)
    return None if v is None else float(v)


def closer(a: float | None, b: float | None, printed: float | None) -> str | None:
    """Which of two values (rad/s reading a, r/min reading b) is nearer the printed one, on a log
    scale (a factor, not a difference: the values span decades); None where it cannot be said."""
    import math

    if a is None or b is None or printed is None or min(a, b, printed) <= 0.0:
        return None
    da, db = abs(math.log(a / printed)), abs(math.log(b / printed))
    return "r/min" if db < da else "rad/s"


def units_table(base: list[dict[str, Any]], rows: list[dict[str, Any]]) -> str:
    """The r/min reading beside the rad/s reading (the paper's gains), and which of the two lands
    nearer the value the paper prints (a factor on a log scale)."""
    ref = {(r["scenario"], r["controller"]): r for r in base if r["gains"] == "paper"}
    head = "| law | scenario | " + " | ".join(f"{h} rad/s → r/min (paper)" for _, h in KEYS[:4]) + " | nearer the paper |"
    lines = [head, "|---|---|" + "---:|" * 4 + "---|"]
    for r in sorted(rows, key=lambda r: (PAPER_LAWS.index(r["controller"]), r["scenario"])):
        a = ref.get((r["scenario"], r["controller"]))
        cells, votes = [], []
        for k, _ in KEYS[:4]:
            p = _printed(r["scenario"], r["controller"], k)
            shown = "–" if p is None else fmt(p * 1e3, 3) if k == "rise_time_s" else fmt(p, 4)
            cells.append(f"{_cell(a, k)} → {_cell(r, k)} ({shown})")
            c = closer((a or {}).get(k), r.get(k), p)
            if c:
                votes.append(c)
        tally = ", ".join(f"{u} {votes.count(u)}" for u in ("r/min", "rad/s") if votes.count(u)) or "–"
        lines.append(f"| {PAPER_NAMES[r['controller']]} | {r['scenario']} | " + " | ".join(cells) + f" | {tally} |")
    return "\n".join(lines)


def eso_off_table(base: list[dict[str, Any]], rows: list[dict[str, Any]]) -> str:
    """Each law with and without the ESO on paper_dist."""
    ref = {(r["gains"], r["controller"]): r for r in base if r["scenario"] == "paper_dist"}
    head = "| law | gains | " + " | ".join(f"{h} on → off" for _, h in KEYS) + " | held off |"
    lines = [head, "|---|---|" + "---:|" * (len(KEYS) + 1)]
    for r in sorted(rows, key=lambda r: (r["gains"], PAPER_LAWS.index(r["controller"]))):
        a = ref.get((r["gains"], r["controller"]))
        cells = [f"{_cell(a, k)} → {_cell(r, k)}" for k, _ in KEYS]
        held = "yes" if r.get("in_band") and r.get("in_current") else "no"
        lines.append(f"| {PAPER_NAMES[r['controller']]} | {r['gains']} | " + " | ".join(cells) + f" | {held} |")
    return "\n".join(lines)


def eso_bw_table(base: list[dict[str, Any]], rows: list[dict[str, Any]]) -> str:
    """IAE and the first load step's dip against the ESO bandwidth (tuned gains, paper_dist)."""
    bws = sorted({*ESO_BANDWIDTHS, 1000.0})
    by: dict[tuple[str, float], dict[str, Any]] = {(r["controller"], r["eso_bw"]): r for r in rows}
    for r in base:
        if r["scenario"] == "paper_dist" and r["gains"] == "tuned":
            by[(r["controller"], 1000.0)] = r
    head = "| law | " + " | ".join(f"ω_o = {bw:g} rad/s: IAE / dip 1" for bw in bws) + " |"
    lines = [head, "|---|" + "---:|" * len(bws)]
    for n in PAPER_LAWS:
        cells = [f"{_cell(by.get((n, bw)), 'full_run.IAE_rpm')} / {_cell(by.get((n, bw)), 'load_step1.dip_rpm')}"
                 for bw in bws]  # fmt: skip
        lines.append(f"| {PAPER_NAMES[n]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def memory_table(base: list[dict[str, Any]], rows: list[dict[str, Any]], floats: list[dict[str, Any]]) -> str:
    """FOSMC's indices against its memory N, each beside the double-precision printed law with
    every sample since t0 in its sums (the last column), and the difference from it."""
    default = {(r["scenario"], r["gains"]): r for r in base if r["controller"] == "fractional"}
    ref = {(r["scenario"], r["gains"]): r for r in floats}
    lines = ["| scenario | gains | N | overshoot % | IAE | ISE | IAE vs full memory |", "|---|---|---:|---:|---:|---:|---:|"]
    keyed = [(r["scenario"], r["gains"], r["memory"], r) for r in rows]
    keyed += [(s, g, r["memory"], r) for (s, g), r in default.items() if r.get("memory") is not None]
    for s, g, m, r in sorted(keyed, key=lambda x: (x[0], x[1], x[2])):
        f = ref.get((s, g))
        lines.append(f"| {s} | {g} | {m} | {_cell(r, 'overshoot_pct')} | {_cell(r, 'full_run.IAE_rpm')} | "
                     f"{_cell(r, 'full_run.ISE_rpm')} | {_pct(r.get('full_run.IAE_rpm'), (f or {}).get('full_run.IAE_rpm'))} |")  # fmt: skip
    for (s, g), f in sorted(ref.items()):
        lines.append(f"| {s} | {g} | full, double precision | {_cell(f, 'overshoot_pct')} | "
                     f"{_cell(f, 'full_run.IAE_rpm')} | {_cell(f, 'full_run.ISE_rpm')} | 0 |")  # fmt: skip
    return "\n".join(lines)
