"""The bench report's tables and findings on small constructed results: the paper's layout and
bold-best logic, values below a bound flagged (and values above it not), rankings checked."""

from __future__ import annotations

import pytest

from emulator.bench import findings, tables
from emulator.bench.paper import INDICES, PRINTED_INDICES, TABLE_ORDER

BOUNDS = {"ISE": 319.0, "IAE": 0.68, "ITSE": 0.156, "ITAE": 4.5e-4}


def row(ctrl: str, scen: str, gains: str, ise: float, iae: float = 1.0, itse: float = 0.5, itae: float = 0.01,
        rise: float = 2e-3, settle: float = 3e-3) -> dict:  # fmt: skip
    r = {"controller": ctrl, "scenario": scen, "gains": gains, "rise_time_s": rise, "rise_time_s.bound": 1.56e-3,
         "settling_time_s": settle, "settling_time_s.bound": 1.92e-3, "overshoot_pct": 0.1}  # fmt: skip
    for i, v in zip(INDICES, (ise, iae, itse, itae), strict=True):
        r[f"full_run.{i}_rpm"] = v
        r[f"full_run.{i}_rpm.bound"] = BOUNDS[i]
    return r


def test_index_table_is_laid_out_as_printed_with_the_best_in_bold():
    rows = {c: row(c, "paper_nodist", "tuned", 500.0 + n, iae=1.0 + n) for n, (c, _) in enumerate(TABLE_ORDER)}
    rows["adaptive"]["full_run.ISE_rpm"] = 400.0  # the best ISE
    text = tables.index_table(rows, "paper_nodist")
    lines = text.splitlines()
    assert lines[0] == ("| Controller | ISE ours | ISE paper | IAE ours | IAE paper | ITSE ours | ITSE paper | "
                        "ITAE ours | ITAE paper |")  # fmt: skip
    body = lines[2:-1]
    assert [ln.split("|")[1].strip() for ln in body] == [label for _, label in TABLE_ORDER]  # the paper's order
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:-1]] for ln in body}
    assert cells["Adaptive"][0] == "**400**" and cells["Conventional"][0] == "500"
    assert cells["Conventional"][2] == "**1**"  # IAE: the conventional row is the smallest
    # the paper's columns print its values, its best in bold (STSMC's 125.60 ISE, ASMC's 0.85 IAE)
    assert cells["Super-twisting"][1] == "**125.6**" and cells["Adaptive"][3] == "**0.85**"
    assert cells["Terminal"][1] == "749.2"
    bound = lines[-1].split("|")[1:-1]
    assert bound[0].strip() == "*physical bound*" and bound[1].strip() == "*319*" and len(bound) == 9


def test_values_below_the_bound_are_flagged_and_values_above_are_not():
    rows = [row("conventional", s, "tuned", 500.0) for s in ("paper_nodist", "paper_dist")]
    found = findings.below_bound(rows)
    flagged = {(f["scenario"], f["controller"], f["metric"]) for f in found}
    printed = PRINTED_INDICES["paper_nodist"]
    for ctrl, values in printed.items():
        for i, v in zip(INDICES, values, strict=True):
            assert ((("paper_nodist", ctrl, i) in flagged) == (v < BOUNDS[i])), (ctrl, i, v)
    assert ("paper_nodist", "super_twisting", "ISE") in flagged  # 125.60 < 319
    assert ("paper_nodist", "conventional", "ISE") not in flagged  # 1015.72 > 319
    assert ("paper_nodist", "adaptive", "rise") in flagged  # 1.33 ms < 1.56 ms
    assert ("paper_nodist", "super_twisting", "rise") not in flagged  # 2.39 ms
    # a higher bound flags more: nothing printed is beyond a bound of 1e9
    high = [dict(r, **{f"full_run.{i}_rpm.bound": 1e9 for i in INDICES}) for r in rows]
    assert {f["metric"] for f in findings.below_bound(high)} >= set(INDICES)


def test_rankings_are_checked_against_the_paper_and_against_ours():
    rows = [row(c, "paper_dist", "tuned", 500.0 + n, iae=1.0 + n) for n, (c, _) in enumerate(TABLE_ORDER)]
    rows[-1]["full_run.ISE_rpm"] = 100.0  # super-twisting: the lowest ISE of ours
    rk = {(r["claim"], r["scenario"]): r for r in findings.rankings(rows)}
    r = rk[("STSMC consistently achieves the lowest ISE", "paper_dist")]
    assert r["paper_consistent"] and r["paper_best"] == ["super_twisting"]
    assert r["ours"]["tuned"] == {"best": ["super_twisting"], "agrees": True, "margin": pytest.approx(4.0)}
    # "ASMC ... offering the lowest IAE" with load: the paper's own table has STSMC lowest (1.32 < 1.93)
    r = rk[("ASMC ... offering the lowest IAE", "paper_dist")]
    assert not r["paper_consistent"] and r["paper_best"] == ["super_twisting"]
    assert r["ours"]["tuned"]["best"] == ["conventional"] and not r["ours"]["tuned"]["agrees"]
    # a claim about a scenario nobody ran has no "ours"
    assert rk[("STSMC again shows the lowest ISE", "paper_nodist")]["ours"] == {}


def test_identical_printed_rows_are_found():
    assert findings.identical_rows() == ["fractional"]  # 235.43, 11.26, 60.38, 5.47 in both tables


@pytest.mark.parametrize("v, text", [(None, "–"), (0.0, "0"), (1234.5678, "1235"), (1.5e-5, "1.5e-05")])
def test_number_format(v, text):
    assert tables.fmt(v) == text
