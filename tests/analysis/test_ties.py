"""The verdict logic of ties on hand-made values whose answer is known: exact ties, margins inside
and outside the 2 % tolerance, each kind's absolute floor, the statistical overlap, group claims,
quoted values, zeros, bounds and group comparisons."""

from __future__ import annotations

import math

import pytest

from emulator.bench.paper import Printed
from emulator.bench.ties import (
    TOLERANCES,
    Verdict,
    bound_verdict,
    combine,
    describe,
    groups_verdict,
    kind_of,
    rank_verdict,
    rank_verdict_ci,
    second_verdict,
    tolerance_markdown,
    value_verdict,
    zero_verdict,
)

A, T, D = Verdict.AGREE, Verdict.TIE, Verdict.DISAGREE


def test_an_exact_tie_is_a_tie_for_both_laws():
    vals = {"a": 100.0, "b": 100.0, "c": 150.0}
    for x in ("a", "b"):
        r = rank_verdict(vals, x, "ISE")
        assert r.verdict == T and set(r.within) == {"a", "b"} and set(r.best) == {"a", "b"}
    assert rank_verdict(vals, "c", "ISE").verdict == D


@pytest.mark.parametrize(
    "other, named, expected",
    [
        (101.5, "a", T),
        (101.5, "b", T),  # 1.5 % apart: inside 2 %, whichever law the claim names
        (102.0, "b", T),  # exactly 2 %: inside
        (103.0, "a", A),
        (103.0, "b", D),  # 3 % apart: outside
    ],
)
def test_a_margin_inside_the_tolerance_ties_and_outside_decides(other, named, expected):
    assert rank_verdict({"a": 100.0, "b": other, "c": 300.0}, named, "IAE").verdict == expected


def test_the_tolerance_is_relative_to_the_best_value():
    # 2 % of the best (1000) is 20: 1019 ties, 1021 does not
    assert rank_verdict({"a": 1000.0, "b": 1019.0}, "a", "ITSE").verdict == T
    assert rank_verdict({"a": 1000.0, "b": 1021.0}, "a", "ITSE").verdict == A


@pytest.mark.parametrize(
    "metric, best, inside, outside",
    [
        ("rise_time_s", 1.0e-3, 1.09e-3, 1.11e-3),  # one control period, 1e-4 s (2 % would be 2e-5 s)
        ("overshoot_pct", 0.0, 0.049, 0.051),  # 0.05 percentage points
        ("ess_rpm", 0.0, 0.049, 0.051),  # 0.05 r/min
        ("full_run.ITAE_rpm", 0.0, None, 1e-9),  # indices: no floor, only an exact tie is a tie at 0
    ],
)
def test_each_kind_has_its_absolute_floor(metric, best, inside, outside):
    if inside is not None:
        assert rank_verdict({"x": best, "y": inside}, "x", metric).verdict == T
    assert rank_verdict({"x": best, "y": outside}, "x", metric).verdict == A
    assert rank_verdict({"x": best, "y": outside}, "y", metric).verdict == D


def test_largest_claims_rank_the_largest_value_first():
    vals = {"stsmc": 12.99, "ismc": 10.82, "tsmc": 0.0005}
    assert rank_verdict(vals, "stsmc", "overshoot_pct", largest=True).verdict == A
    r = rank_verdict(vals, "ismc", "overshoot_pct", largest=True)
    assert r.verdict == D and r.best == ("stsmc",)
    assert describe(r).startswith("disagree (highest: stsmc")


def test_never_ranks_behind_every_time_and_two_nevers_tie():
    vals = {"a": 0.01, "b": math.inf, "c": 0.02}
    assert rank_verdict(vals, "a", "settling_time_s").verdict == A
    assert rank_verdict(vals, "b", "settling_time_s", largest=True).verdict == A  # the longest: never
    both = {"a": math.inf, "b": math.inf, "c": 0.02}
    assert rank_verdict(both, "a", "recovery_s", largest=True).verdict == T


def test_unmeasured_laws_are_left_out_and_an_unmeasured_claim_is_na():
    vals = {"a": 1.0, "b": None, "c": float("nan"), "d": 2.0}
    assert rank_verdict(vals, "a", "ISE").verdict == A
    r = rank_verdict(vals, "b", "ISE")
    assert r.verdict == Verdict.NA and r.missing == ("b",)
    assert describe(r, {"b": "ISMC"}) == "n/a (no value for ISMC)"
    assert rank_verdict({"a": 1.0}, "a", "ISE").verdict == Verdict.NA


def test_the_cells_say_agree_disagree_tie_with_their_margin():
    names = {"i": "ISMC", "t": "TSMC", "s": "STSMC"}
    assert (
        describe(rank_verdict({"i": 100.0, "s": 156.0}, "s", "ISE"), names)
        == "disagree (best: ISMC, 56 % ahead)"
    )
    assert (
        describe(rank_verdict({"i": 100.0, "t": 101.0, "s": 200.0}, "i", "ISE"), names)
        == "tie (ISMC, TSMC within 2 %)"
    )
    assert (
        describe(rank_verdict({"i": 100.0, "s": 112.0}, "i", "ISE"), names) == "agree (12 % ahead of STSMC)"
    )
    # a time whose tolerance is the floor: the gap in ms, the tolerance as the floor
    assert (
        describe(rank_verdict({"i": 1.0e-3, "t": 1.05e-3}, "t", "rise"), names)
        == "tie (ISMC, TSMC within 0.1 ms)"
    )
    assert (
        describe(rank_verdict({"i": 1.0e-3, "t": 2.0e-3}, "t", "rise"), names)
        == "disagree (best: ISMC, 1 ms ahead)"
    )


@pytest.mark.parametrize(
    "stats, named, expected",
    [
        ({"a": (10.0, 9.0, 11.0), "b": (11.5, 10.8, 12.2)}, "a", T),  # b's interval reaches into a's
        ({"a": (10.0, 9.0, 11.0), "b": (11.5, 10.8, 12.2)}, "b", T),
        ({"a": (10.0, 9.0, 11.0), "b": (12.0, 11.5, 12.5)}, "a", A),  # no overlap
        ({"a": (10.0, 9.0, 11.0), "b": (12.0, 11.5, 12.5)}, "b", D),
        ({"a": (10.0, 9.9, 10.1), "b": (10.05, 9.95, 10.15), "c": (20.0, 19.0, 21.0)}, "c", D),
    ],
)
def test_the_statistical_verdict_ties_when_the_intervals_overlap(stats, named, expected):
    assert rank_verdict_ci(stats, named).verdict == expected


def test_statistical_verdict_for_largest_and_missing():
    stats = {"a": (13.0, 12.0, 14.0), "b": (10.0, 9.0, 11.0), "c": None}
    assert rank_verdict_ci(stats, "a", largest=True).verdict == A
    assert rank_verdict_ci(stats, "c").verdict == Verdict.NA
    assert "overlapping 95 % intervals" in describe(rank_verdict_ci({"a": (1, 0, 2), "b": (1.5, 1, 3)}, "a"))


def test_a_group_claim_holds_when_each_member_beats_the_laws_not_named():
    cost = {"csmc": 1.0, "ismc": 1.2, "tsmc": 1.3, "fosmc": 3.0}
    assert rank_verdict(cost, ("csmc", "ismc"), "ops_total").verdict == A
    r = rank_verdict(cost, ("csmc", "tsmc"), "ops_total")  # ISMC (1.2) is cheaper than TSMC (1.3)
    assert r.verdict == D and [p.verdict for p in r.parts] == [A, D]
    assert rank_verdict({**cost, "tsmc": 1.21}, ("csmc", "tsmc"), "ops_total").verdict == T
    assert rank_verdict(cost, ("fosmc", "tsmc"), "ops_total", largest=True).verdict == A


def test_second_best():
    iae = {"asmc": 0.85, "stsmc": 1.32, "tsmc": 2.09, "csmc": 3.15}
    assert second_verdict(iae, "stsmc", "IAE").verdict == A
    assert second_verdict(iae, "tsmc", "IAE").verdict == D
    assert second_verdict(iae, "asmc", "IAE").verdict == D  # first, by far: not second
    assert second_verdict({**iae, "stsmc": 0.86}, "asmc", "IAE").verdict in (
        A,
        T,
    )  # first within 2 % of second
    assert second_verdict({**iae, "tsmc": 1.33}, "stsmc", "IAE").verdict == T


def test_quoted_values():
    assert value_verdict(1.05, Printed("1.0")).verdict == A  # 5 % off, inside 10 %
    assert value_verdict(1.2, Printed("1.0")).verdict == D
    assert (
        value_verdict(1.2, Printed("1.0"), rel=0.25).verdict == A
    )  # the tolerance is stated, and can be changed
    assert (
        value_verdict(2.0, Printed("1.5"), bound=1.92).verdict == Verdict.UNREACHABLE
    )  # printed below the bound
    assert value_verdict(None, Printed("1.5")).verdict == Verdict.NA
    assert value_verdict(None, Printed("1.5"), bound=1.92).verdict == Verdict.UNREACHABLE
    assert value_verdict(0.04, Printed("0"), floor=0.05).verdict == A  # a quoted zero: the kind's floor
    assert value_verdict(0.06, Printed("0"), floor=0.05).verdict == D
    assert "12.41 × vs 12.4 ×" in value_verdict(12.41, Printed("12.4"), unit="×").why


def test_zero_and_nonzero():
    assert zero_verdict(0.049, "ess_rpm").verdict == A
    assert zero_verdict(-0.051, "ess_rpm").verdict == D
    assert zero_verdict(0.04, "overshoot_pct").verdict == A
    assert zero_verdict(15.97, "ess_rpm", expect_zero=False).verdict == A  # a bias
    assert zero_verdict(0.0, "ess_rpm", expect_zero=False).verdict == D
    assert zero_verdict(None, "ess_rpm").verdict == Verdict.NA


def test_bounds_tie_within_the_tolerance_of_the_limit():
    assert bound_verdict(5.19, 14.0, "load_step1.exc_pos_rpm").verdict == A  # width 2 % of 14 = 0.28
    assert bound_verdict(20.0, 14.0, "load_step1.exc_pos_rpm").verdict == D
    assert bound_verdict(14.2, 14.0, "load_step1.exc_pos_rpm").verdict == T
    assert bound_verdict(15.97, 14.0, "ess_rpm", below=False).verdict == A
    assert (
        bound_verdict(math.inf, 0.05, "settling_whole_run_s").verdict == D
    )  # never settles: above any limit


def test_group_comparisons():
    ch = {"stsmc": 0.01, "asmc": 0.012, "csmc": 0.1, "tsmc": 0.08}
    better, worse = ("stsmc", "asmc"), ("csmc", "tsmc")
    assert groups_verdict(ch, better, worse, "chatter.steady.hf_rms_A").verdict == A
    assert groups_verdict(ch, worse, better, "chatter.steady.hf_rms_A").verdict == D
    assert groups_verdict({**ch, "tsmc": 0.0121}, better, worse, "chatter.steady.hf_rms_A").verdict == T
    assert (
        groups_verdict({**ch, "asmc": None}, better, worse, "chatter.steady.hf_rms_A").verdict == Verdict.NA
    )
    assert groups_verdict({"s": 13.0, "i": 10.8}, ("s",), ("i",), "overshoot_pct", largest=True).verdict == A


def test_combine():
    assert combine([A, A]) == A
    assert combine([A, T]) == T
    assert combine([T, D, A]) == D
    assert combine([Verdict.NA, A]) == A
    assert combine([Verdict.NA]) == Verdict.NA
    assert combine([D, Verdict.UNREACHABLE]) == Verdict.UNREACHABLE


def test_kinds_and_the_table():
    assert kind_of("full_run.ISE_rpm") == "index" and kind_of("ITAE") == "index"
    assert kind_of("rise_time_s") == kind_of("load_step2.recovery_s") == kind_of("settling") == "time"
    assert kind_of("overshoot_whole_run_pct") == "overshoot"
    assert kind_of("ess_rpm") == kind_of("load_step1.exc_neg_rpm") == "speed error"
    assert kind_of("chatter.run.tv_excess_A") == kind_of("iq_tv_steady_A_per_s") == "current"
    assert kind_of("ops_total") == kind_of("relative_cost") == "cost"
    with pytest.raises(ValueError):
        kind_of("mystery")
    md = tolerance_markdown()
    assert md.count("\n| ") == len(TOLERANCES)
    assert "| time | 2 % of the best | 0.1 ms |" in md and "| index | 2 % of the best | none |" in md
    assert "| overshoot | 2 % of the best | 0.05 percentage points |" in md
    assert "| speed error | 2 % of the best | 0.05 r/min |" in md
