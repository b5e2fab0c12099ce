"""The benchmark's study parts on known answers: the term shares add up to the law's output, the
confidence intervals against a hand computation, the held-out draws are reproducible and disjoint
from the training scenarios."""

from __future__ import annotations

import math

import pytest

from emulator.bench.stats import mean_ci, ranking
from emulator.bench.suite import HELDOUT, MISMATCH, draw, signature
from emulator.run.scenario import load_scenario
from firmware_model import CONTROLLER_NAMES, make_controller
from tests.firmware.plant_sim import IMAX, MOTOR, TS, closed_loop


@pytest.mark.parametrize("gains", ["paper", "tuned"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_float_laws_terms_add_up_to_its_output(name, gains):
    """Σ terms + the feed-forward = i_q* before the clamp, every sample (STSMC: its increment)."""
    ctl = make_controller(name, {"gains": gains}, MOTOR, TS, IMAX, arithmetic="float")
    run = closed_loop(ctl, fixed=False, n=1500, load=(700, 1500))
    ctl.reset()
    prev = 0.0
    for wref, w, iq in run["seq"][:1500]:
        u = ctl.step(wref, w, iq)
        total = sum(ctl.terms.values())
        if name == "super_twisting":  # i_q* integrates u: the terms are its increment
            assert ctl.iq_unsat - prev == pytest.approx(total, rel=1e-9, abs=1e-12)
        else:
            assert ctl.iq_unsat == pytest.approx(total + ctl.iq_ff, rel=1e-9, abs=1e-12)
        prev = u


def test_the_interval_is_students_t_on_the_mean():
    vals = [1.0, 2.0, 3.0, 4.0]
    ci = mean_ci(vals)
    sd = math.sqrt(sum((v - 2.5) ** 2 for v in vals) / 3)
    half = 3.182446305284263 * sd / 2.0  # t(0.975, 3) · s / √n
    assert ci["mean"] == 2.5 and ci["n"] == 4 and ci["missing"] == 0
    assert ci["lo"] == pytest.approx(2.5 - half) and ci["hi"] == pytest.approx(2.5 + half)
    assert mean_ci([1.0, None, float("nan")])["missing"] == 2


def test_overlapping_intervals_are_ties_and_separate_ones_are_not():
    cis = {"a": {"mean": 1.0, "lo": 0.9, "hi": 1.1}, "b": {"mean": 1.15, "lo": 1.05, "hi": 1.25},
           "c": {"mean": 2.0, "lo": 1.9, "hi": 2.1}}  # fmt: skip
    r = ranking(cis)
    assert r["order"] == ["a", "b", "c"] and r["best"] == "a" and r["tied"] == ["a", "b"]
    assert ranking(cis, largest=True)["tied"] == ["c"]


def test_draws_are_a_function_of_seed_scenario_and_rep_and_stay_in_their_ranges():
    nominal = load_scenario("paper_dist").motor.model_dump()
    a, b = draw(1, "step_300rpm", 3, nominal), draw(1, "step_300rpm", 3, nominal)
    assert a == b and a != draw(2, "step_300rpm", 3, nominal) and a != draw(1, "step_300rpm", 4, nominal)
    for k, (lo, hi) in MISMATCH.items():
        f = a[k] / nominal[k.split(".")[1]]
        assert lo <= f <= hi
    assert a["controller.motor"] == nominal  # the firmware stays designed for the nominal motor


def test_no_heldout_draw_is_a_training_scenario():
    nominal = load_scenario("paper_dist").motor.model_dump()
    train = {signature(load_scenario(s)) for s in ("paper_nodist", "paper_dist")}
    held = {signature(load_scenario(h.base, {**h.overrides, **draw(1, h.name, r, nominal)}))
            for h in HELDOUT for r in range(2)}  # fmt: skip
    assert len(held) == 2 * len(HELDOUT) and not (train & held)
    # the signature sees content: the same scenario under another name is caught
    assert signature(load_scenario("paper_dist", {"name": "other"})) in train


def test_dominance_and_the_nearer_reading():
    from emulator.bench.experiments import closer
    from emulator.bench.tradeoff import dominated

    front = [{"tracking": 1.0, "chattering": 0.5}, {"tracking": 2.0, "chattering": 0.1}]
    assert dominated({"tracking": 2.0, "chattering": 0.6}, front)
    assert not dominated({"tracking": 1.0, "chattering": 0.5}, front)  # a front point does not dominate itself
    assert not dominated({"tracking": 0.5, "chattering": 0.6}, front)
    # nearer by a factor: 20 is 2× the printed 10, 4 is 2.5× below it
    assert closer(20.0, 4.0, 10.0) == "rad/s" and closer(40.0, 6.0, 10.0) == "r/min"
    assert closer(None, 4.0, 10.0) is None and closer(1.0, 0.0, 10.0) is None
