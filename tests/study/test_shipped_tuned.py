"""The shipped ``tuned`` set is what ``pmsm-hil tune`` found with the default cost: its header names
each controller's command, and the cost it quotes is what those gains cost, measured here."""

from __future__ import annotations

import re

import pytest

from emulator.run.scenario import resolve_scenario_path
from emulator.study.cost import BUILTIN_COSTS, DEFAULT_COST
from emulator.study.jobs import RunJob, run_job
from firmware_model import CONTROLLER_NAMES, gain_set
from firmware_model.gain_sets import builtin_path
from firmware_model.laws import reaching_problems

LINE = re.compile(r"^# tune (\w+): (pmsm-hil tune .*?) -> cost ([0-9.e+-]+) \(start ([0-9.e+-]+), paper ([0-9.e+-]+)\)$")


def _header() -> dict[str, tuple[str, float, float]]:
    out = {}
    for ln in builtin_path("tuned").read_text(encoding="utf-8").splitlines():
        m = LINE.match(ln)
        if m:
            out[m.group(1)] = (m.group(2), float(m.group(3)), float(m.group(5)))
    return out


def test_every_controller_names_the_tune_that_made_it():
    head = _header()
    assert set(head) == set(CONTROLLER_NAMES)
    for name, (command, _, _) in head.items():
        assert command.startswith(f"pmsm-hil tune {name} ") and "--cost paper" in command
        assert "--scenarios paper_nodist,paper_dist" in command


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_the_tuned_gains_keep_the_paper_design_conditions(name):
    assert reaching_problems(name, gain_set("tuned")[name]) == []


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_the_quoted_cost_is_what_the_gains_cost(name):
    _, quoted, paper_quoted = _header()[name]
    cost = BUILTIN_COSTS[DEFAULT_COST]
    scen = [str(resolve_scenario_path(s).resolve()) for s in ("paper_nodist", "paper_dist")]

    def cost_of(gains: dict) -> float:
        rows = [run_job(RunJob(s, {"controller.name": name, "controller.gains": dict(gains)}))["metrics"] for s in scen]
        return cost.of_runs(rows)[0]

    # the header prints 4 significant digits; lockstep is deterministic up to the CPU's float rounding
    assert cost_of(gain_set("tuned")[name]) == pytest.approx(quoted, rel=6e-4)
    assert cost_of(gain_set("paper")[name]) == pytest.approx(paper_quoted, rel=6e-4)
    assert quoted < paper_quoted
