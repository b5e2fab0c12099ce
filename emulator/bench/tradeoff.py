"""What the laws can reach and what their output is made of: the Pareto fronts of tracking against
chattering, and each law's term shares (emulator/analysis/term_shares.py)."""

from __future__ import annotations

from typing import Any

from emulator.bench.paper import PAPER_LAWS
from emulator.bench.tables import fmt
from emulator.study.pareto import OBJECTIVES
from firmware_model import PAPER_NAMES


def shares_table(rows: list[dict[str, Any]]) -> str:
    """Per law and gain set (paper_dist): the share of i_q* that is linear, fractional, nonlinear
    and switching, and the share of samples the switching function spent in its boundary layer."""
    sel = [r for r in rows if r.get("share.linear") is not None]
    lines = ["| law | gains | linear | fractional | nonlinear | switching | in the boundary layer | reads as |",
             "|---|---|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for r in sorted(sel, key=lambda r: (r["gains"], PAPER_LAWS.index(r["controller"]))):
        sh = {k: r[f"share.{k}"] for k in ("linear", "fractional", "nonlinear", "switching", "layer")}
        lines.append(f"| {PAPER_NAMES[r['controller']]} | {r['gains']} | " +
                     " | ".join(f"{100 * sh[k]:.1f} %" for k in ("linear", "fractional", "nonlinear", "switching", "layer")) +
                     f" | {reading(sh)} |")  # fmt: skip
    return "\n".join(lines)


def reading(sh: dict[str, float]) -> str:
    """What the shares say the law is doing, in a few words (thresholds stated in the report)."""
    if sh["switching"] < 0.05 and sh["layer"] > 0.9:
        return "continuous in effect: switching < 5 %, inside its layer > 90 %"
    if sh["switching"] < 0.05:
        return "little switching (< 5 %)"
    if sh["layer"] > 0.9:
        return "switching as a gain: inside its layer > 90 %"
    return "sliding: switching ≥ 5 %"


def dominated(point: dict[str, Any], front: list[dict[str, Any]]) -> bool:
    """Whether a front point is at least as good in both objectives and better in one."""
    return any(p["tracking"] <= point["tracking"] and p["chattering"] <= point["chattering"]
               and (p["tracking"] < point["tracking"] or p["chattering"] < point["chattering"]) for p in front)  # fmt: skip


def pareto_summary(fronts: list[dict[str, Any]]) -> str:
    """One line: how many laws' fronts dominate the paper's and the tuned gains."""
    paper = [f for f in fronts if any(p["trial"] == 0 and dominated(p, f["front"]) for p in f["anchors"])]
    tuned = [f for f in fronts if any(p["trial"] == 1 and dominated(p, f["front"]) for p in f["anchors"])]
    names = lambda fs: ", ".join(PAPER_NAMES[f["controller"]] for f in fs) or "none"  # noqa: E731
    return (f"On the training scenario the paper's gains are dominated (another trial of the same law "
            f"tracks and chatters no worse, and one of them better) for {len(paper)} of {len(fronts)} laws "
            f"({names(paper)}); the tuned gains for {len(tuned)} ({names(tuned)}).")  # fmt: skip


def pareto_table(fronts: list[dict[str, Any]]) -> str:
    """Per law: the front's size, its two ends, and where the paper's and the tuned gains sit."""
    lines = ["| law | trials (pruned) | front points | best tracking (its chattering) | least chattering (its tracking) | "
             "paper gains: tracking / chattering | tuned gains: tracking / chattering |",
             "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for f in fronts:
        fr = f["front"]
        a = {p["trial"]: p for p in f["anchors"]}
        pa, tu = a.get(0), a.get(1)
        if not fr:
            lines.append(f"| {PAPER_NAMES[f['controller']]} | {len(f['trials'])} ({f['pruned']}) | 0 | – | – | – | – |")
            continue
        lo_t = min(fr, key=lambda p: p["tracking"])
        lo_c = min(fr, key=lambda p: p["chattering"])

        def pt(p: dict[str, Any] | None) -> str:
            return "–" if p is None else f"{fmt(p['tracking'], 3)} / {fmt(p['chattering'], 3)}"

        lines.append(f"| {PAPER_NAMES[f['controller']]} | {len(f['trials'])} ({f['pruned']}) | {len(fr)} | "
                     f"{fmt(lo_t['tracking'], 3)} ({fmt(lo_t['chattering'], 3)} A) | {fmt(lo_c['chattering'], 3)} A "
                     f"({fmt(lo_c['tracking'], 3)}) | {pt(pa)} | {pt(tu)} |")  # fmt: skip
    return "\n".join(lines)


def pareto_note(fronts: list[dict[str, Any]]) -> str:
    """The objectives and the budget, from the studies themselves."""
    if not fronts:
        return ""
    b = fronts[0]["budget"]
    each = "" if b["duration_s"] is None else f", {b['duration_s']:g} s each"
    return (f"Objectives (both minimised, summed over {', '.join(b['scenarios'])}{each}): {OBJECTIVES[0]}; "
            f"{OBJECTIVES[1]}. "
            f"Each law: {b['sampler']}, population {b['population']}, {b['generations']} generations, seed "
            f"{b['seed']}, over the search space a tune searches; the paper's and the tuned gains are its first two "
            "trials.")  # fmt: skip
