"""The "why our numbers differ" section: its closed forms against independent integrations and
against the laws' float twins on the ideal loop, and a report that follows its inputs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from emulator.bench.paper import PAPER_LAWS
from emulator.bench.why import (
    conventional_manifold,
    ideal_loop,
    integral_manifold,
    linear_manifold,
    printed_text,
    printed_value,
    reaching_rate,
    terminal_manifold,
    why,
    why_markdown,
)
from emulator.run.scenario import load_scenario
from firmware_model import PAPER_NAMES, gain_set

U = 60.0 / (2.0 * math.pi)
TS = 1e-4


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper_nodist", {"controller.name": "adaptive", "controller.gains": "paper"})


@pytest.fixture(scope="module")
def motor(scenario):
    return scenario.design_motor.model_dump()


@pytest.fixture(scope="module")
def w0(scenario):
    return scenario.reference.steps[0].w


@pytest.fixture(scope="module")
def paper():
    return gain_set("paper")


def crossings(t: np.ndarray, e: np.ndarray, e0: float) -> tuple[float, float]:
    """(rise from 0.9·e0 to 0.1·e0, settling into 2 % for good) of a monotone decay, interpolated."""

    def first_below(level: float) -> float:
        i = int(np.flatnonzero(e <= level)[0])
        return float(t[i - 1] + (t[i] - t[i - 1]) * (e[i - 1] - level) / (e[i - 1] - e[i]))

    return first_below(0.1 * e0) - first_below(0.9 * e0), first_below(0.02 * e0)


@pytest.mark.parametrize("name", ["adaptive", "super_twisting"])
@pytest.mark.parametrize("c", [15.0, 40.0])
def test_linear_closed_form_is_what_the_float_twin_does_on_the_ideal_loop(name, c, paper, motor, w0):
    closed = linear_manifold(c)
    assert closed["rise_s"] == pytest.approx(math.log(9.0) / c)
    assert closed["settling_s"] == pytest.approx(math.log(50.0) / c)
    run = ideal_loop(name, {**paper[name], "c": c}, motor, TS, 8.0 / c, w0)
    assert abs(run["rise_s"] - closed["rise_s"]) <= 3 * TS  # within a few samples
    # settling counts from the step, so it also holds the reaching phase before s = 0 (STSMC's k1|s|^½)
    assert run["settling_s"] == pytest.approx(closed["settling_s"], rel=0.02)
    assert run["ceiling_share"] == 0.0


def integrate_terminal(c: float, alpha: float, delta_e: float, printed: bool, x0: float, h: float):
    """An independent RK4 of ė = −c|e|^α sat(e) (law units) down to below 2 % of x0."""

    def f(e: float) -> float:
        sat = (e if e <= delta_e else 1.0) if printed else min(1.0, e / delta_e)
        return -c * e**alpha * sat

    t, e = [0.0], [x0]
    x = x0
    while x > 0.015 * x0:
        k1 = f(x)
        k2 = f(max(x + 0.5 * h * k1, 0.0))
        k3 = f(max(x + 0.5 * h * k2, 0.0))
        k4 = f(max(x + h * k3, 0.0))
        x += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        t.append(t[-1] + h)
        e.append(x)
    return np.asarray(t), np.asarray(e)


@pytest.mark.parametrize("units", ["si", "rpm"])
@pytest.mark.parametrize("sat", ["continuous", "printed"])
@pytest.mark.parametrize("delta_e", [0.02, 3.0])  # 3 rad/s: the 2 % level lies inside the layer
def test_terminal_closed_form_against_integrating_its_manifold(units, sat, delta_e, paper, w0):
    g = {**paper["terminal"], "sat": sat, "delta_e": delta_e, "units": units}
    closed = terminal_manifold(g, w0, units)
    x0 = w0 * (U if units == "rpm" else 1.0)
    h = closed["settling_s"] / 20000
    t, e = integrate_terminal(g["c"], g["alpha"], delta_e, sat == "printed", x0, h)
    rise, settle = crossings(t, e, x0)
    assert rise == pytest.approx(closed["rise_s"], rel=1e-4)
    assert settle == pytest.approx(closed["settling_s"], rel=1e-4)


def test_terminal_units_change_the_number(paper, w0):
    si = terminal_manifold(paper["terminal"], w0, "si")
    rpm = terminal_manifold(paper["terminal"], w0, "rpm")
    assert rpm["rise_s"] > 1.5 * si["rise_s"]  # α < 1: the same c moves a larger e0 more slowly


@pytest.mark.parametrize("units", ["si", "rpm"])
@pytest.mark.parametrize("label", ["paper", "tuned"])
def test_conventional_quadrature_against_a_fine_euler_integration(units, label, w0):
    g = {**gain_set(label)["conventional"], "units": units}
    closed = conventional_manifold(g, w0, units)
    f = reaching_rate(g)
    x0 = w0 * (U if units == "rpm" else 1.0)
    h = closed["settling_s"] / 200000
    t, e = [0.0], [x0]
    x = x0
    while x > 0.015 * x0:
        x -= h * f(x)
        t.append(t[-1] + h)
        e.append(x)
    rise, settle = crossings(np.asarray(t), np.asarray(e), x0)
    assert rise == pytest.approx(closed["rise_s"], rel=2e-3)
    assert settle == pytest.approx(closed["settling_s"], rel=2e-3)


@pytest.mark.parametrize("units", ["si", "rpm"])
def test_conventional_and_integral_manifolds_are_what_their_twins_do(units, paper, motor, w0):
    for name, closed in (
        ("conventional", conventional_manifold({**paper["conventional"], "units": units}, w0, units)),
        ("integral", integral_manifold({**paper["integral"], "units": units}, w0, units, 1.0, motor)),
    ):
        run = ideal_loop(name, {**paper[name], "units": units}, motor, TS, 0.4, w0)
        assert run["rise_s"] == pytest.approx(closed["rise_s"], rel=0.05, abs=3 * TS), name
        assert run["settling_s"] == pytest.approx(closed["settling_s"], rel=0.05, abs=3 * TS), name


def test_printed_values_take_floats_strings_and_objects():
    assert printed_value(0.00133) == 0.00133
    assert printed_value(SimpleNamespace(value=0.00239)) == 0.00239
    assert printed_value("0.0058") == 0.0058
    assert printed_value("never") is None and printed_text("never") == "never"
    assert printed_value(SimpleNamespace(value="never")) is None
    assert printed_value(None) is None and printed_text(0.1) is None


@pytest.fixture(scope="module")
def short(scenario):
    # a shorter run keeps the ideal loops quick; the paper's slowest law here settles within it
    return load_scenario(
        "paper_nodist", {"controller.name": "adaptive", "controller.gains": "paper", "duration": 0.45}
    )


def fake_rows(sc, sets) -> list[dict]:
    rows = []
    for label, s in sets.items():
        for c in s:
            rows.append({"scenario": sc.name, "gains": label, "controller": c, "rise_time_s": 0.0017,
                         "settling_time_s": 0.0026, "overshoot_pct": 1.0, "full_run.ISE_rpm": 500.0,
                         "rise_time_s.bound": 0.001565, "settling_time_s.bound": 0.00192,
                         "full_run.ISE_rpm.bound": 319.4})  # fmt: skip
    return rows


def test_the_report_lists_every_law_of_every_set_and_follows_the_gains(short):
    sets = {"paper": gain_set("paper"), "tuned": gain_set("tuned")}
    sets["paper"]["adaptive"] = {**sets["paper"]["adaptive"], "c": 30.0}  # the text must follow c
    printed = {short.name: {"adaptive": {"rise": SimpleNamespace(value=0.00133), "settling": "never"}}}
    items = why(sets, short, fake_rows(short, sets), printed)
    in_bench = {(g, c) for g, s in sets.items() for c in s if c in PAPER_LAWS}
    assert {(i["gains"], i["controller"]) for i in items} == in_bench
    md = why_markdown(items)
    for label, s in sets.items():
        part = md.split(f"### {label} gains")[1].split("### ")[0]
        for c in (c for c in s if c in PAPER_LAWS):
            assert f"| {PAPER_NAMES[c]} | (d) ours |" in part
            assert f"- **{PAPER_NAMES[c]}**" in part
    asmc = next(i for i in items if i["gains"] == "paper" and i["controller"] == "adaptive")
    assert asmc["manifold"]["readings"]["si"]["rise_s"] == pytest.approx(math.log(9.0) / 30.0)
    assert f"{math.log(9.0) / 30.0 * 1e3:.3g} ms" in md
    rise_line = asmc["attribution"][0]
    assert "below the bound" in rise_line and "no plant and no unit choice" in rise_line
    assert "never" in asmc["attribution"][1]
    assert asmc["manifold"]["units"] == "unit-free"
    csmc = next(i for i in items if i["gains"] == "paper" and i["controller"] == "conventional")
    assert csmc["manifold"]["units"] == "unit-dependent" and set(csmc["ideal"]["readings"]) == {"si", "rpm"}


def test_bounds_are_computed_when_the_rows_lack_them(short, paper):
    items = why({"paper": {"adaptive": paper["adaptive"]}}, short, [], {})
    b = items[0]["bound"]
    assert b["rise_s"] == pytest.approx(0.001565, rel=2e-3)  # 10–90 % of 73.3 rad/s at 37 500 rad/s²
    assert b["ISE_rpm"] == pytest.approx(319.4, rel=2e-3)
