"""The bench report's tables and findings on small constructed results: the paper's layout and
bold-best logic with its values printed verbatim, values below a bound flagged (and values above it
not), rankings checked with the tolerance of ties (no margin inside it is a disagreement), rows
identical at printed precision, the signed load-step excursions beside ours."""

from __future__ import annotations

import pytest

from emulator.bench import findings, tables
from emulator.bench.paper import INDICES, PRINTED_INDICES, STATED_RANKINGS, TABLE_ORDER, Printed

BOUNDS = {"ISE": 319.0, "IAE": 0.68, "ITSE": 0.156, "ITAE": 4.5e-4}


def row(
    ctrl: str,
    scen: str,
    gains: str,
    ise: float,
    iae: float = 1.0,
    itse: float = 0.5,
    itae: float = 0.01,
    rise: float = 2e-3,
    settle: float = 3e-3,
) -> dict:
    r = {
        "controller": ctrl,
        "scenario": scen,
        "gains": gains,
        "rise_time_s": rise,
        "rise_time_s.bound": 1.56e-3,
        "settling_time_s": settle,
        "settling_time_s.bound": 1.92e-3,
        "overshoot_pct": 0.1,
    }
    for i, v in zip(INDICES, (ise, iae, itse, itae), strict=True):
        r[f"full_run.{i}_rpm"] = v
        r[f"full_run.{i}_rpm.bound"] = BOUNDS[i]
    return r


def test_index_table_is_laid_out_as_printed_with_the_best_in_bold():
    rows = {
        c: row(c, "paper_nodist", "tuned", 500.0 + n, iae=1.0 + n) for n, (c, _) in enumerate(TABLE_ORDER)
    }
    rows["adaptive"]["full_run.ISE_rpm"] = 400.0  # the best ISE
    text = tables.index_table(rows, "paper_nodist")
    lines = text.splitlines()
    assert lines[0] == (
        "| Controller | ISE ours | ISE paper | IAE ours | IAE paper | ITSE ours | ITSE paper | "
        "ITAE ours | ITAE paper |"
    )
    body = lines[2:-1]
    assert [ln.split("|")[1].strip() for ln in body] == [
        label for _, label in TABLE_ORDER
    ]  # the paper's order
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:-1]] for ln in body}
    assert cells["Adaptive"][0] == "**400**" and cells["Conventional"][0] == "500"
    assert cells["Conventional"][2] == "**1**"  # IAE: the conventional row is the smallest
    # the paper's columns print its values as printed (not at our 4 significant digits), its best in
    # bold (STSMC's 125.60 ISE, ASMC's 0.85 IAE)
    assert cells["Super-twisting"][1] == "**125.60**" and cells["Adaptive"][3] == "**0.85**"
    assert cells["Terminal"][1] == "749.25" and cells["Conventional"][1] == "1015.72"
    assert cells["Integral"][7] == "0.070" and cells["Conventional"][5] == "2.30"
    bound = lines[-1].split("|")[1:-1]
    assert bound[0].strip() == "*physical bound*" and bound[1].strip() == "*319*" and len(bound) == 9


def test_values_below_the_bound_are_flagged_and_values_above_are_not():
    rows = [row("conventional", s, "tuned", 500.0) for s in ("paper_nodist", "paper_dist")]
    found = findings.below_bound(rows)
    flagged = {(f["scenario"], f["controller"], f["metric"]) for f in found}
    printed = PRINTED_INDICES["paper_nodist"]
    for ctrl, values in printed.items():
        for i, v in zip(INDICES, values, strict=True):
            assert (("paper_nodist", ctrl, i) in flagged) == (v < BOUNDS[i]), (ctrl, i, v)
    assert ("paper_nodist", "super_twisting", "ISE") in flagged  # 125.60 < 319
    assert ("paper_nodist", "conventional", "ISE") not in flagged  # 1015.72 > 319
    assert ("paper_nodist", "adaptive", "rise") in flagged  # 1.33 ms < 1.56 ms
    assert ("paper_nodist", "super_twisting", "rise") not in flagged  # 2.39 ms
    # a higher bound flags more: nothing printed is beyond a bound of 1e9
    high = [dict(r, **{f"full_run.{i}_rpm.bound": 1e9 for i in INDICES}) for r in rows]
    assert {f["metric"] for f in findings.below_bound(high)} >= set(INDICES)


def test_rankings_are_checked_against_the_paper_and_against_ours():
    rows = [row(c, "paper_dist", "tuned", 500.0 + n, iae=1.0 + n) for n, (c, _) in enumerate(TABLE_ORDER)]
    rows[-1]["full_run.ISE_rpm"] = 100.0  # super-twisting: the lowest ISE of ours, 400 % ahead of the next
    rk = {(r["id"], r["scenario"]): r for r in findings.rankings(rows)}
    r = rk[("rank.dist.stsmc_ise", "paper_dist")]
    assert r["paper"]["verdict"] == "agree" and r["paper"]["best"] == ("super_twisting",)
    ours = r["ours"]["tuned"]
    assert (
        ours["verdict"] == "agree" and ours["best"] == ("super_twisting",) and ours["rival"] == "conventional"
    )
    assert ours["gap"] == pytest.approx(400.0) and ours["text"] == "agree (400 % ahead of CSMC)"
    # ASMC's lowest IAE with load: the paper's own table has STSMC lowest (1.32 < 1.93)
    r = rk[("rank.dist.asmc_iae", "paper_dist")]
    assert r["paper"]["verdict"] == "disagree" and r["paper"]["best"] == ("super_twisting",)
    assert r["ours"]["tuned"]["best"] == ("conventional",) and r["ours"]["tuned"]["verdict"] == "disagree"
    # a claim about a scenario nobody ran has no "ours"
    assert rk[("rank.nodist.stsmc_ise", "paper_nodist")]["ours"] == {}
    # the paper contradicts itself: STSMC's quickest rise, while its ASMC section prints 1.33 ms
    assert (
        rk[("rank.nodist.stsmc_rise", "paper_nodist")]["paper"]["text"]
        == "disagree (best: ASMC, 1.06 ms ahead)"
    )


def test_no_ranking_cell_calls_a_margin_inside_the_tolerance_a_disagreement():
    # every law within 0.75 % of the others at every metric: every stated ranking is a tie
    rows = []
    for scen in ("paper_nodist", "paper_dist"):
        for n, (c, _) in enumerate(TABLE_ORDER):
            f = 1.0 + 0.0015 * n
            r = row(
                c,
                scen,
                "tuned",
                500.0 * f,
                iae=2.0 * f,
                itse=0.5 * f,
                itae=0.01 * f,
                rise=2e-3 * f,
                settle=3e-3 * f,
            )
            r["overshoot_pct"] = 5.0 * f
            rows.append(r)
    rk = findings.rankings(rows)
    assert len(rk) == sum(2 if sr.scenario == "both" else 1 for sr in STATED_RANKINGS)
    assert {r["ours"]["tuned"]["verdict"] for r in rk} == {"tie"}
    md = findings.findings_markdown(rows)
    table = md[md.index("**Rankings the paper states**") :]
    for line in table.splitlines()[4:]:
        assert "disagree" not in line.split("|")[4], line  # the "ours, tuned" column
    # two laws within 1 % and the rest far behind: the named one of the two ties, it does not disagree
    ise = {c: 2000.0 for c, _ in TABLE_ORDER} | {"integral": 1000.0, "super_twisting": 1009.0}
    rows = [row(c, "paper_dist", "tuned", v) for c, v in ise.items()]
    r = next(r for r in findings.rankings(rows) if r["id"] == "rank.dist.stsmc_ise")
    assert r["ours"]["tuned"]["text"] == "tie (ISMC, STSMC within 2 %)"


def test_identical_printed_rows_are_found_at_printed_precision():
    # FOSMC: 235.43, 11.26, 60.38, 5.47 in both tables; STSMC: 125.60, 1.32, 0.632, 0.432 without load
    # and 125.60, 1.32, 0.63, 0.43 with it (the same once rounded to the coarser precision)
    assert findings.identical_rows() == ["fractional", "super_twisting"]
    md = findings.findings_markdown([])
    assert "FOSMC (digit for digit); STSMC (at printed precision: 0.632 / 0.63, 0.432 / 0.43)" in md


def test_printed_values_keep_their_digits():
    for text, value, decimals in (
        ("1015.72", 1015.72, 2),
        ("0.070", 0.07, 3),
        ("125.60", 125.6, 2),
        ("+4.70", 4.7, 2),
        ("-5.19", -5.19, 2),
        ("10", 10.0, 0),
    ):
        p = Printed(text)
        assert str(p) == f"{p}" == tables.fmt(p) == text
        assert p == p.value == value and p.decimals == decimals
    assert PRINTED_INDICES["paper_nodist"]["integral"][3].text == "0.070"
    assert f"{Printed('0.070'):.3g}" == "0.07"  # a format spec formats the number
    with pytest.raises(AttributeError):
        Printed("1.0").text = "2.0"


def test_the_spec_table_shows_signed_excursions_beside_the_papers():
    rows = {c: row(c, "paper_dist", "tuned", 500.0) for c, _ in TABLE_ORDER}
    for r in rows.values():
        r.update(
            {
                "load_step1.t_s": 0.2,
                "load_step1.dip_rpm": 5.0,
                "load_step1.recovery_s": 0.012,
                "load_step1.exc_pos_rpm": 4.8123,
                "load_step1.exc_pos_t_s": 0.0192,
                "load_step1.exc_neg_rpm": -0.5,
                "load_step1.exc_neg_t_s": 0.05,
                "load_step1.exc_bound_rpm": 3.1,
                "load_step2.t_s": 0.6,
                "load_step2.dip_rpm": 5.0,
                "load_step2.recovery_s": None,
                "ess_rpm": -0.25,
                "settling_whole_run_s": None,
            }
        )
    text = tables.spec_table(rows, "paper_dist")
    tsmc = next(ln for ln in text.splitlines() if ln.startswith("| TSMC "))
    cells = [c.strip() for c in tsmc.split(" | ")]
    assert cells[7] == "+4.812 at 0.2192 s, -0.5 at 0.25 s (bound 3.1); recovery 0.012 s \\| +4.70 at 0.219 s"
    assert cells[8].startswith(
        "dip 5; recovery never \\| -5.19 at 0.650 s"
    )  # step 2 without excursions: the dip
    assert cells[6] == "-0.25 \\| 0" and cells[3] == "never \\| 0.00975 s"
    csmc = next(ln for ln in text.splitlines() if ln.startswith("| CSMC "))
    assert "\\| +15.97" in csmc and "\\| never" in csmc and "\\| 2.28" in csmc
    fosmc = next(ln for ln in text.splitlines() if ln.startswith("| FOSMC "))
    assert (
        "+3.15 (at the step), -2.39 (at the step)" in fosmc
        and "+6.72 (at the step), -1.98 (at the step)" in fosmc
    )


@pytest.mark.parametrize("v, text", [(None, "–"), (0.0, "0"), (1234.5678, "1235"), (1.5e-5, "1.5e-05")])
def test_number_format(v, text):
    assert tables.fmt(v) == text
