"""A sweep's keys, ranges and points."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.run.scenario import load_scenario
from emulator.study.sweep_plan import SWEEP_KEYS, SweepError, parse_vary, plant_overrides, points


def test_a_grid_is_the_product_of_linspaces():
    a, b = parse_vary("motor.J=1e-4:5e-4:3", False), parse_vary("load.scale=0:2:2", False)
    pts = points([a, b])
    assert [p["motor.J"] for p in pts] == pytest.approx(np.repeat(np.linspace(1e-4, 5e-4, 3), 2))
    assert [p["load.scale"] for p in pts] == [0.0, 2.0] * 3


def test_integer_keys_take_distinct_integers():
    v = parse_vary("faults.extra_delay_ticks=0:2:5", False)
    assert v.grid() == [0, 1, 2]
    assert all(isinstance(x, int) for x in v.grid())


def test_monte_carlo_is_seeded_and_inside_the_ranges():
    vs = [parse_vary("motor.R=0.5:1.5", True), parse_vary("sensors.encoder_bits=10:12", True)]
    a, b, c = points(vs, 50, seed=3), points(vs, 50, seed=3), points(vs, 50, seed=4)
    assert a == b and a != c
    assert all(0.5 <= p["motor.R"] <= 1.5 and p["sensors.encoder_bits"] in (10, 11, 12) for p in a)


@pytest.mark.parametrize("text, word", [
    ("motor.p=1:4:4", "not a plant key"), ("controller.eso.bandwidth=1:2:2", "not a plant key"),
    ("motor.J=5e-4:1e-4:3", "empty"), ("motor.J=1e-4:1e-4:3", "empty range"), ("motor.J=1:2:0", "N must be"),
    ("motor.J", "expected KEY"), ("motor.J=1:2", "LO:HI:N"), ("motor.J=a:2:3", "numbers"),
])  # fmt: skip
def test_bad_vary_is_one_line(text, word):
    with pytest.raises(SweepError, match=word) as exc:
        parse_vary(text, False)
    assert "\n" not in str(exc.value)
    if "plant key" in word:
        assert all(k in str(exc.value) for k in SWEEP_KEYS)


def test_the_firmware_keeps_the_nominal_motor():
    sc = load_scenario("paper_dist")
    ov = plant_overrides(sc, {"motor.J": 6e-4, "faults.extra_delay_ticks": 2})
    assert ov["controller.motor"] == sc.motor.model_dump()
    assert ov["faults.delay_probability"] == 1.0  # a transport delay on every frame
    varied = load_scenario("paper_dist", ov)
    assert varied.motor.J == 6e-4 and varied.design_motor.J == sc.motor.J
