"""The tune's cost, search space and design conditions, against the formulas they state."""

from __future__ import annotations

import math

import pytest

from emulator.study.cost import BUILTIN_COSTS, DIVERGED_COST, TERMS, CostError, load_cost
from emulator.study.space import LOG_FLOOR, PAPER_WINDOWS, search_space, searchable
from firmware_model import gain_set
from firmware_model.laws import CONTROLLER_NAMES, law_params, reaching_problems

ROW = {
    "full_run.ISE_rpm": 640.0, "full_run.ISE_rpm.bound": 320.0,
    "full_run.IAE_rpm": 2.0, "full_run.IAE_rpm.bound": 0.5,
    "full_run.ITSE_rpm": 1.0, "full_run.ITSE_rpm.bound": 4.0,
    "full_run.ITAE_rpm": 0.2, "full_run.ITAE_rpm.bound": 0.1,
    "overshoot_pct": 5.5, "iq_tv_steady_A_per_s": 250.0,
    "iq_at_limit_s": 0.0036, "rise_time_s.bound": 0.0016,
    "settling_time_s": 0.01, "settling_time_s.bound": 0.004, "finite": True,
}  # fmt: skip


def test_every_term_is_its_stated_formula():
    c = BUILTIN_COSTS["paper"]
    t = c.terms(ROW)
    assert set(t) == set(TERMS)
    assert t["ise"] == pytest.approx(2.0) and t["iae"] == pytest.approx(4.0)
    assert t["itse"] == pytest.approx(0.25) and t["itae"] == pytest.approx(2.0)
    assert t["overshoot"] == pytest.approx(5.5 - 2.0)  # above the 2 % allowance
    assert t["chatter"] == pytest.approx(250.0 / 1000.0)
    assert t["limit"] == pytest.approx((0.0036 - 0.0016) * 1e3)  # ms beyond the fastest rise
    assert t["settling"] == pytest.approx(2.5)
    cost, summed, diverged = c.of_runs([ROW, ROW])
    expect = 2 * (1 * 2.0 + 1 * 4.0 + 2 * 3.5 + 1 * 0.25 + 0.1 * 2.0)
    assert cost == pytest.approx(expect) and not diverged
    assert sum(summed.values()) == pytest.approx(expect)


def test_a_run_without_an_index_costs_the_divergence_penalty():
    c = BUILTIN_COSTS["paper"]
    bad = dict(ROW, **{"full_run.ISE_rpm": None})
    assert c.of_runs([ROW, bad])[0] == DIVERGED_COST
    assert c.of_runs([dict(ROW, finite=False)])[2] is True


def test_a_cost_file_is_read_and_its_unknown_terms_refused(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("weights: {iae: 3, chatter: 0.5}\nchatter_scale_A_per_s: 10\n")
    c = load_cost(str(f))
    assert c.weights == {"iae": 3.0, "chatter": 0.5}
    assert c.of_runs([ROW])[0] == pytest.approx(3 * 4.0 + 0.5 * 25.0)
    for text, word in (("weights: {iae: 1, wobble: 2}\n", "wobble"), ("weights: {iae: -1}\n", "iae"),
                       ("weights: {iae: 1}\nextra: 1\n", "extra"), ("weights: {iae: 0}\n", "at least one"),
                       ("weights: [1]\n", "weights")):  # fmt: skip
        f.write_text(text)
        with pytest.raises(CostError, match=word) as exc:
            load_cost(str(f))
        assert str(f) in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(CostError, match="neither a built-in cost"):
        load_cost(str(tmp_path / "missing.yaml"))


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_the_search_space_is_the_allowed_range_log_scaled_where_it_spans_decades(name):
    spec = law_params(name)
    for d in search_space(name):
        p = spec[d.name]
        lo, hi = PAPER_WINDOWS.get((name, d.name), (p.lo, p.hi))
        assert p.lo <= d.lo < d.hi <= p.hi
        if lo == 0.0:
            assert d.log and d.lo == pytest.approx(hi * LOG_FLOOR) and d.hi == hi
            paper = gain_set("paper")[name][d.name]
            widened = {x.name: x for x in search_space(name, [d.name], keep=(gain_set("paper")[name],))}[d.name]
            assert widened.lo == pytest.approx(min(hi * LOG_FLOOR, paper / 10 if paper > 0 else math.inf))
        else:
            assert (d.lo, d.hi) == (lo, hi) and d.log == (hi / lo >= 100)
    assert all(spec[n].kind in ("gain", "option") and not spec[n].integer for n in searchable(name))
    assert all(p.name in searchable(name) for p in spec.values() if p.kind == "gain")


def test_the_paper_windows_and_the_unknown_parameter():
    dims = {d.name: d for d in search_space("fractional")}
    assert (dims["alpha"].lo, dims["alpha"].hi) == (0.6, 0.9) and not dims["alpha"].log
    assert "memory" not in dims  # an integer option keeps the start's value
    with pytest.raises(ValueError, match="allowed: "):
        search_space("conventional", ["lam"])


def test_the_paper_design_conditions():
    st = dict(gain_set("paper")["super_twisting"])
    assert reaching_problems("super_twisting", st) == []  # 8² > 4·3
    assert any("k1² > 4·k2" in p for p in reaching_problems("super_twisting", dict(st, k1=3.0, k2=3.0)))
    assert reaching_problems("super_twisting", dict(st, k1=math.sqrt(4 * 3.0) + 1e-9, k2=3.0)) == []
    ad = dict(gain_set("paper")["adaptive"])
    assert reaching_problems("adaptive", ad) == []
    assert reaching_problems("adaptive", dict(ad, omega_r=60.0, H=50.0))
    fo = dict(gain_set("paper")["fractional"])
    assert reaching_problems("fractional", fo) == []
    assert any("beta" in p for p in reaching_problems("fractional", dict(fo, beta=0.5)))
    te = dict(gain_set("paper")["terminal"])
    assert any("alpha" in p for p in reaching_problems("terminal", dict(te, alpha=0.4)))
    cs = dict(gain_set("paper")["conventional"])
    assert reaching_problems("conventional", dict(cs, eps=0.0, k=0.0)) and not reaching_problems("conventional", cs)
