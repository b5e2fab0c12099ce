"""The claims table on hand-made rows whose answer is known: each kind of claim (best, worst,
second, value, zero, nonzero, never, bound, compare-groups, all-of, cost, n/a) made to agree, to
disagree and, where a tolerance applies, to tie; the paper's own numbers checked against each other
(its self-contradictions found); missing keys are n/a, never a disagreement."""

from __future__ import annotations

import math

import pytest

from emulator.bench.claims import CLAIMS, claims_markdown, claims_table, largest_excursion, longest_recovery
from emulator.bench.paper import PAPER_LAWS, STATED_RANKINGS

NODIST, DIST = "paper_nodist", "paper_dist"
TESTS = {
    "best",
    "worst",
    "second",
    "value",
    "zero",
    "nonzero",
    "bound",
    "never",
    "compare-groups",
    "all-of",
    "n/a",
}


def base_row(scen: str, ctrl: str, f: float, gains: str = "g") -> dict:
    """A complete row; ``f`` scales every figure (f = 1 + spread · the law's index)."""
    r = {
        "controller": ctrl,
        "scenario": scen,
        "gains": gains,
        "full_run.ISE_rpm": 1000.0 * f,
        "full_run.IAE_rpm": 2.0 * f,
        "full_run.ITSE_rpm": 0.5 * f,
        "full_run.ITAE_rpm": 0.01 * f,
        "rise_time_s": 2e-3 * f,
        "settling_time_s": 3e-3 * f,
        "settling_time_s.bound": 1.92e-3,
        "overshoot_pct": 5.0 * f,
        "overshoot_whole_run_pct": 5.0 * f,
        "ess_rpm": 0.0,
        "settling_whole_run_s": 3e-3 * f if scen == NODIST else 0.6 + 0.01 * f,
        "chatter.steady.hf_rms_A": 0.01 * f,
        "chatter.run.hf_rms_A": 0.02 * f,
    }
    if scen == DIST:
        for j, t in ((1, 0.2), (2, 0.6)):
            r.update(
                {
                    f"load_step{j}.t_s": t,
                    f"load_step{j}.dip_rpm": 5.0 * f,
                    f"load_step{j}.recovery_s": 0.01 * f,
                    f"load_step{j}.exc_pos_rpm": 5.0 * f,
                    f"load_step{j}.exc_pos_t_s": 0.01,
                    f"load_step{j}.exc_neg_rpm": -3.0 * f,
                    f"load_step{j}.exc_neg_t_s": 0.03,
                }
            )
    return r


def make_rows(spread: float = 0.1, gains: str = "g", **over: float | None) -> list[dict]:
    """Every law in both scenarios; CSMC smallest at every figure, STSMC largest (``spread`` apart
    per law). ``over``: "scenario__controller__key" → value (key dots as "_dot_"; None: the value
    None; a key absent: use :func:`drop`)."""
    rows = [
        base_row(s, c, 1.0 + spread * n, gains)
        for s in (NODIST, DIST)
        for n, c in enumerate(PAPER_LAWS)
    ]
    idx = {(r["scenario"], r["controller"]): r for r in rows}
    for k, v in over.items():
        scen, ctrl, key = k.split("__")
        idx[(scen, ctrl)][key.replace("_dot_", ".")] = v
    return rows


def drop(rows: list[dict], key: str, scen: str | None = None, ctrl: str | None = None) -> list[dict]:
    for r in rows:
        if (scen is None or r["scenario"] == scen) and (ctrl is None or r["controller"] == ctrl):
            r.pop(key, None)
    return rows


def set_(rows: list[dict], scen: str, ctrl: str, **kv: float | None) -> list[dict]:
    for r in rows:
        if r["scenario"] == scen and r["controller"] == ctrl:
            r.update({k.replace("__", "."): v for k, v in kv.items()})
    return rows


def ours(cid: str, rows: list[dict], complexity: dict | None = None, gains: str = "g") -> dict:
    c = next(c for c in claims_table(rows, complexity) if c["id"] == cid)
    return c["ours"][gains]


def verdict(cid: str, rows: list[dict], complexity: dict | None = None) -> str:
    return ours(cid, rows, complexity)["verdict"]


def paper(cid: str) -> dict:
    return next(c for c in claims_table([]) if c["id"] == cid)["paper_verdict"]


def test_every_claim_is_data_with_a_unique_id_and_every_stated_ranking_is_one():
    ids = [c.id for c in CLAIMS]
    assert len(ids) == len(set(ids))
    assert {sr.id for sr in STATED_RANKINGS} <= set(ids)
    for c in CLAIMS:
        assert c.test in TESTS and c.text and c.section and c.paper, c.id
        assert set(c.scenarios) <= {NODIST, DIST}
    must = {
        "rank.nodist.fosmc_rise",
        "fosmc.dist.settling_1p5ms",
        "csmc_tsmc.nodist.zero_overshoot",
        "ismc.zero_ess",
        "ismc.dist.longest_recovery",
        "csmc.dist.bias",
        "csmc.dist.no_reentry",
        "tsmc.dist.within_band",
        "asmc.dist.overshoot",
        "fosmc.dist.bias",
        "stsmc.dist.most_resilient",
        "tradeoff.smooth_vs_ripple",
        "rank.nodist.stsmc_overshoot",
        "rank.nodist.tsmc_settling",
        "rank.nodist.stsmc_rise",
        "cost.fosmc_costliest",
        "cost.csmc_ismc_cheapest",
        "cost.feasible_100us",
    }
    assert must <= set(ids)


def test_best():
    rows = set_(make_rows(), DIST, "super_twisting", full_run__ISE_rpm=500.0)
    assert verdict("rank.dist.stsmc_ise", rows) == "agree"
    assert verdict("rank.dist.stsmc_ise", set_(rows, DIST, "integral", full_run__ISE_rpm=400.0)) == "disagree"
    assert verdict("rank.dist.stsmc_ise", set_(rows, DIST, "integral", full_run__ISE_rpm=505.0)) == "tie"
    o = ours("rank.dist.stsmc_ise", rows)
    assert (
        o["why"] == "tie (STSMC, ISMC within 2 %)"
        and o["values"]["paper_dist/integral/full_run.ISE_rpm"] == 505.0
    )


def test_best_in_both_cases_combines_the_cases():
    rows = set_(
        set_(make_rows(), DIST, "super_twisting", full_run__ISE_rpm=500.0),
        NODIST,
        "super_twisting",
        full_run__ISE_rpm=500.0,
    )
    assert verdict("rank.both.stsmc_ise", rows) == "agree"
    set_(rows, NODIST, "integral", full_run__ISE_rpm=501.0)
    assert verdict("rank.both.stsmc_ise", rows) == "tie"
    set_(rows, DIST, "integral", full_run__ISE_rpm=100.0)
    o = ours("rank.both.stsmc_ise", rows)
    assert (
        o["verdict"] == "disagree"
        and o["why"].startswith("paper_nodist: tie")
        and "paper_dist: disagree" in o["why"]
    )


def test_worst_and_never():
    rows = make_rows()  # STSMC has the largest overshoot, 5.0·1.5 = 7.5 against ASMC's 7.0
    assert verdict("rank.nodist.stsmc_overshoot", rows) == "agree"
    assert verdict("rank.nodist.stsmc_overshoot", set_(rows, NODIST, "integral", overshoot_pct=7.45)) == "tie"
    assert (
        verdict("rank.nodist.stsmc_overshoot", set_(rows, NODIST, "integral", overshoot_pct=9.0))
        == "disagree"
    )
    # the longest recovery: ISMC's made the longest, then CSMC never recovers (longer than any)
    rows = set_(make_rows(), DIST, "integral", load_step2__recovery_s=0.5)
    assert verdict("ismc.dist.longest_recovery", rows) == "agree"
    assert (
        verdict("ismc.dist.longest_recovery", set_(rows, DIST, "conventional", load_step1__recovery_s=None))
        == "disagree"
    )


def test_second():
    rows = set_(
        make_rows(), NODIST, "super_twisting", full_run__IAE_rpm=1.5
    )  # CSMC 2.0 first: STSMC is not second
    assert verdict("stsmc.nodist.second_iae", rows) == "disagree"  # first by far
    set_(rows, NODIST, "adaptive", full_run__IAE_rpm=1.0)
    assert verdict("stsmc.nodist.second_iae", rows) == "agree"  # ASMC 1.0, STSMC 1.5, CSMC 2.0
    set_(rows, NODIST, "conventional", full_run__IAE_rpm=1.51)
    assert verdict("stsmc.nodist.second_iae", rows) == "tie"


def test_values():
    rows = set_(
        set_(make_rows(), DIST, "integral", settling_whole_run_s=0.62),
        NODIST,
        "integral",
        settling_time_s=0.05,
    )
    assert verdict("ismc.dist.settling_ratio", rows) == "agree"  # 12.4×
    assert (
        verdict("ismc.dist.settling_ratio", set_(rows, DIST, "integral", settling_whole_run_s=0.3))
        == "disagree"
    )
    assert verdict("ismc.dist.settling_ratio", drop(rows, "settling_time_s", NODIST, "integral")) == "n/a"
    # FOSMC's 1.5 ms: below the 1.92 ms bound our rows compute, unreachable; without a bound, a value
    rows = make_rows()
    assert verdict("fosmc.dist.settling_1p5ms", rows) == "unreachable"
    drop(rows, "settling_time_s.bound")
    assert (
        verdict("fosmc.dist.settling_1p5ms", set_(rows, DIST, "fractional", settling_time_s=1.55e-3))
        == "agree"
    )
    assert (
        verdict("fosmc.dist.settling_1p5ms", set_(rows, DIST, "fractional", settling_time_s=3e-3))
        == "disagree"
    )
    # ASMC's 0.28 % with load: the whole run's overshoot
    rows = set_(make_rows(), DIST, "adaptive", overshoot_whole_run_pct=0.29)
    assert verdict("asmc.dist.overshoot", rows) == "agree"
    assert (
        verdict("asmc.dist.overshoot", set_(rows, DIST, "adaptive", overshoot_whole_run_pct=1.0))
        == "disagree"
    )
    o = ours("asmc.dist.overshoot", drop(rows, "overshoot_whole_run_pct"))
    assert o["verdict"] == "n/a" and "overshoot_whole_run_pct" in o["why"]


def test_zero_and_bias():
    rows = set_(make_rows(), DIST, "integral", ess_rpm=0.01)
    assert verdict("ismc.zero_ess", rows) == "agree"
    assert verdict("ismc.zero_ess", set_(rows, DIST, "integral", ess_rpm=1.0)) == "disagree"
    assert (
        verdict(
            "csmc_tsmc.nodist.zero_overshoot",
            set_(
                set_(make_rows(), NODIST, "conventional", overshoot_pct=0.003),
                NODIST,
                "terminal",
                overshoot_pct=0.0,
            ),
        )
        == "agree"
    )
    assert verdict("csmc_tsmc.nodist.zero_overshoot", make_rows()) == "disagree"  # 5 % and 6 %
    assert verdict("csmc.dist.bias", set_(make_rows(), DIST, "conventional", ess_rpm=15.0)) == "agree"
    assert verdict("csmc.dist.bias", set_(make_rows(), DIST, "conventional", ess_rpm=-15.0)) == "agree"
    assert verdict("csmc.dist.bias", set_(make_rows(), DIST, "conventional", ess_rpm=0.001)) == "disagree"
    assert verdict("fosmc.dist.bias", set_(make_rows(), DIST, "fractional", ess_rpm=-2.7)) == "agree"


def test_never_reenters():
    rows = set_(make_rows(), DIST, "conventional", settling_whole_run_s=None)
    assert verdict("csmc.dist.no_reentry", rows) == "agree"
    assert (
        verdict("csmc.dist.no_reentry", set_(rows, DIST, "conventional", settling_whole_run_s=0.7))
        == "disagree"
    )
    assert verdict("csmc.dist.no_reentry", drop(rows, "settling_whole_run_s")) == "n/a"  # not measured


def test_bounds_and_missing_excursions_are_not_measured():
    rows = make_rows()  # TSMC: +5.6 and -3.36 r/min (f = 1.2) inside ±14 r/min
    assert verdict("tsmc.dist.within_band", rows) == "agree"
    assert (
        verdict("tsmc.dist.within_band", set_(rows, DIST, "terminal", load_step2__exc_neg_rpm=-20.0))
        == "disagree"
    )
    assert (
        verdict("tsmc.dist.within_band", set_(rows, DIST, "terminal", load_step2__exc_neg_rpm=-14.1)) == "tie"
    )
    assert (
        verdict("tsmc.dist.excursions_under_1pct", set_(make_rows(), DIST, "terminal")) == "agree"
    )  # 5.6 < 7
    o = ours("tsmc.dist.within_band", drop(make_rows(), "load_step1.exc_pos_rpm"))
    assert o["verdict"] == "n/a" and "exc_pos_rpm" in o["why"]
    assert (
        verdict(
            "fosmc.dist.settles_under_50ms", set_(make_rows(), DIST, "fractional", settling_whole_run_s=0.03)
        )
        == "agree"
    )
    assert verdict("fosmc.dist.settles_under_50ms", make_rows()) == "disagree"  # 0.613 s over the whole run


def test_the_excursion_and_recovery_measures():
    r = base_row(DIST, "terminal", 1.0)
    r["load_step2.exc_neg_rpm"] = -7.5
    assert largest_excursion(r) == 7.5
    assert longest_recovery(r) == pytest.approx(0.01)
    r["load_step1.recovery_s"] = None
    assert longest_recovery(r) == math.inf
    assert largest_excursion(base_row(NODIST, "terminal", 1.0)) is None  # no load step


def test_compare_groups():
    rows = make_rows()  # CSMC/TSMC (f 1.0, 1.2) below STSMC/ASMC (1.5, 1.4): the claim is reversed
    assert verdict("tradeoff.smooth_vs_ripple", rows) == "disagree"
    rows = make_rows()
    for s in (NODIST, DIST):
        for c, v in (
            ("super_twisting", 0.01),
            ("adaptive", 0.011),
            ("conventional", 0.1),
            ("terminal", 0.05),
        ):
            set_(rows, s, c, chatter__steady__hf_rms_A=v, chatter__run__hf_rms_A=2 * v)
    assert verdict("tradeoff.smooth_vs_ripple", rows) == "agree"
    for s in (NODIST, DIST):
        set_(rows, s, "terminal", chatter__steady__hf_rms_A=0.0111)
    assert verdict("tradeoff.smooth_vs_ripple", rows) == "tie"
    assert (
        verdict("tradeoff.smooth_vs_ripple", drop(make_rows(), "chatter.run.hf_rms_A")) == "disagree"
    )  # steady only
    assert (
        verdict(
            "tradeoff.smooth_vs_ripple",
            drop(drop(make_rows(), "chatter.run.hf_rms_A"), "chatter.steady.hf_rms_A"),
        )
        == "n/a"
    )
    rows = set_(make_rows(), NODIST, "super_twisting", overshoot_pct=13.0)
    assert verdict("stsmc.nodist.overshoot_above_ismc_tsmc", rows) == "agree"


def test_most_resilient_needs_both_parts():
    rows = set_(make_rows(), DIST, "super_twisting", full_run__ISE_rpm=500.0)
    for j in (1, 2):
        set_(
            rows,
            DIST,
            "super_twisting",
            **{f"load_step{j}__exc_pos_rpm": 2.0, f"load_step{j}__exc_neg_rpm": -1.0},
        )
    assert verdict("stsmc.dist.most_resilient", rows) == "agree"
    set_(rows, DIST, "integral", full_run__ISE_rpm=505.0)
    assert verdict("stsmc.dist.most_resilient", rows) == "tie"
    set_(rows, DIST, "super_twisting", load_step1__exc_pos_rpm=30.0)
    assert verdict("stsmc.dist.most_resilient", rows) == "disagree"


COST = {
    "conventional": 100.0,
    "integral": 110.0,
    "terminal": 120.0,
    "adaptive": 150.0,
    "super_twisting": 140.0,
    "fractional": 300.0,
}


def test_cost_claims_need_the_complexity_rows_in_either_shape():
    flat = {c: {"ops_total": v} for c, v in COST.items()}
    rows = make_rows()
    for cx in (flat, {"g": flat}):
        assert verdict("cost.fosmc_costliest", rows, cx) == "agree"
        assert verdict("cost.csmc_ismc_cheapest", rows, cx) == "agree"
        assert verdict("impl.csmc_tsmc_cheapest", rows, cx) == "disagree"  # ISMC is cheaper than TSMC
        assert verdict("cost.tsmc_above_csmc_ismc", rows, cx) == "agree"
        assert verdict("cost.asmc_stsmc_above_baseline", rows, cx) == "agree"
        assert verdict("tradeoff.fosmc_asmc_costliest", rows, cx) == "agree"
    tie = {c: {"ops_total": v} for c, v in (COST | {"integral": 121.0}).items()}
    assert verdict("impl.csmc_tsmc_cheapest", rows, tie) == "tie"
    o = ours("cost.fosmc_costliest", rows)
    assert o["verdict"] == "n/a" and "not computed here" in o["why"]
    assert verdict("cost.fosmc_costliest", rows, {"other_gains": flat}) == "n/a"


def test_the_dsp_feasibility_is_not_computable_here():
    o = ours("cost.feasible_100us", make_rows())
    assert o["verdict"] == "n/a" and "MCU build" in o["why"]
    assert paper("cost.feasible_100us")["verdict"] == "n/a"


def test_the_papers_own_numbers():
    # its own per-law figures contradict its discussion
    assert paper("rank.nodist.stsmc_rise") == {
        "verdict": "disagree",
        "why": "disagree (best: ASMC, 1.06 ms ahead)",
        "values": paper("rank.nodist.stsmc_rise")["values"],
    }
    assert paper("rank.nodist.fosmc_rise")["verdict"] == "disagree"  # ASMC 1.33 ms, FOSMC 5.8 ms
    assert paper("rank.nodist.tsmc_settling")["verdict"] == "disagree"  # ASMC 2.37 ms
    p = paper("fosmc.dist.settling_1p5ms")
    assert p["verdict"] == "disagree" and "0.0448 s" in p["why"]  # 1.5 ms against its own 44.8 ms
    assert paper("fosmc.nodist.bias")["verdict"] == "disagree"  # its section: ≈ 0 without load
    assert paper("impl.csmc_tsmc_cheapest")["verdict"] == "disagree"  # its own table: ISMC 1.2× < TSMC 1.3×
    assert paper("ismc.dist.longest_recovery")["verdict"] == "disagree"  # CSMC never re-enters the band
    assert paper("rank.dist.asmc_iae")["verdict"] == "disagree"  # STSMC 1.32 < ASMC 1.93
    # and agree where they do
    for cid in (
        "rank.dist.stsmc_ise",
        "rank.nodist.stsmc_overshoot",
        "csmc_tsmc.nodist.zero_overshoot",
        "csmc.dist.bias",
        "csmc.dist.no_reentry",
        "ismc.zero_ess",
        "ismc.dist.settling_ratio",
        "tsmc.dist.within_band",
        "tsmc.dist.excursions_under_1pct",
        "asmc.dist.within_band",
        "fosmc.dist.within_band",
        "fosmc.dist.settles_under_50ms",
        "fosmc.dist.bias",
        "stsmc.nodist.overshoot_above_ismc_tsmc",
        "stsmc.nodist.second_iae",
        "cost.fosmc_costliest",
        "cost.csmc_ismc_cheapest",
        "tradeoff.fosmc_asmc_costliest",
    ):
        assert paper(cid)["verdict"] == "agree", cid
    assert paper("asmc.dist.overshoot")["verdict"] == "n/a"  # no overshoot with load in its ASMC section
    assert paper("tradeoff.smooth_vs_ripple")["verdict"] == "n/a"


def test_no_ranking_says_disagree_when_the_laws_are_within_one_percent():
    rows = make_rows(spread=0.0015)  # every law within 0.75 % of every other, at every figure
    cx = {c: {"ops_total": 100.0 * (1 + 0.0015 * n)} for n, c in enumerate(PAPER_LAWS)}
    for c in claims_table(rows, cx):
        if c["test"] in ("best", "worst", "second", "compare-groups", "all-of"):
            assert c["ours"]["g"]["verdict"] == "tie", (c["id"], c["ours"]["g"])


def test_every_gain_set_is_evaluated_on_its_own_rows():
    rows = set_(make_rows(gains="paper"), DIST, "super_twisting", full_run__ISE_rpm=500.0)
    rows += make_rows(gains="tuned")
    c = next(c for c in claims_table(rows) if c["id"] == "rank.dist.stsmc_ise")
    assert c["ours"]["paper"]["verdict"] == "agree" and c["ours"]["tuned"]["verdict"] == "disagree"


def test_the_markdown_has_one_row_per_claim():
    table = claims_table(make_rows(gains="paper") + make_rows(gains="tuned"))
    md = claims_markdown(table).splitlines()
    assert (
        md[0]
        == "| claim (section) | the paper's numbers | the paper's own numbers | ours, paper | ours, tuned |"
    )
    assert len(md) == 2 + len(CLAIMS)
    for line in md[2:]:
        assert line.replace("\\|", "").count("|") == 6, line  # a | inside a cell is escaped
    stsmc_rise = next(ln for ln in md if "`rank.nodist.stsmc_rise`" in ln)
    assert (
        "STSMC 0.00239 s, printed best ASMC 0.00133 s" in stsmc_rise
        and "**disagree** (best: ASMC" in stsmc_rise
    )
