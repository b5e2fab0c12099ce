"""The "Assumptions and readings" section: every item comes out of its inputs (change a scenario,
a gain or the protocol and the text follows), and the tuned set's protocol parses from the header
that ``pmsm-hil tune`` writes."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from emulator.bench.assumptions import assumptions, assumptions_markdown, tuned_protocol
from emulator.run.scenario import load_scenario
from firmware_model import CONTROLLER_NAMES, LAWS, PAPER_NAMES, gain_set
from firmware_model.gain_sets import GAINS_DIR

TRAINING = ["paper_nodist", "paper_dist"]


def scen(name: str = "paper_dist", **over) -> dict:
    return {
        name: load_scenario(name, {"controller.name": "super_twisting", "controller.gains": "paper", **over})
    }


@pytest.fixture(scope="module")
def sets():
    return {"paper": gain_set("paper"), "tuned": gain_set("tuned")}


@pytest.fixture(scope="module")
def protocol():
    return tuned_protocol(GAINS_DIR / "tuned.yaml")


def by_topic(items: list[dict], start: str) -> dict:
    found = [i for i in items if i["topic"].startswith(start)]
    assert len(found) == 1, [i["topic"] for i in items]
    return found[0]


def test_the_shipped_tuned_protocol(protocol):
    assert set(protocol["controllers"]) == set(CONTROLLER_NAMES)
    for name, p in protocol["controllers"].items():
        assert p["controller"] == name
        assert (p["trials"], p["seed"], p["sampler"], p["cost"]) == (400, 1, "cmaes", "paper")
        assert p["scenarios"] == TRAINING
        assert p["best_cost"] < p["start_cost"]
    assert (
        protocol["sampler"] == "cmaes" and protocol["cost"] == "paper" and protocol["scenarios"] == TRAINING
    )
    assert protocol["cost_formula"].startswith("Σ over scenarios of")


def test_a_protocol_written_by_tune_report_parses_back(tmp_path):
    from emulator.study.cost import BUILTIN_COSTS
    from emulator.study.tune_data import TuneOptions
    from emulator.study.tune_report import header_lines, tune_line

    cmd = ("pmsm-hil tune adaptive --trials 12 --seed 7 --sampler tpe --start tuned --cost smooth "
           "--scenarios paper_nodist,held --batch 4 --params c,eta1 --fix phi=0.1 --fix anti_windup=true")  # fmt: skip
    opts = TuneOptions(controller="adaptive", scenarios=("/x/paper_nodist.yaml", "/x/held.yaml"),
                       cost=BUILTIN_COSTS["smooth"], out=tmp_path, trials=12, seed=7, sampler="tpe", command=cmd)  # fmt: skip
    ref = SimpleNamespace(best=SimpleNamespace(cost=1.25), start=SimpleNamespace(cost=9.5),
                          paper=SimpleNamespace(cost=20.0))  # fmt: skip
    path = tmp_path / "gains.yaml"
    path.write_text(
        "".join(f"# {ln}\n" for ln in [*header_lines(opts), tune_line(ref, opts)]), encoding="utf-8"
    )
    p = tuned_protocol(path)
    a = p["controllers"]["adaptive"]
    assert (a["trials"], a["seed"], a["sampler"], a["start"], a["cost"], a["batch"]) == (
        12,
        7,
        "tpe",
        "tuned",
        "smooth",
        4,
    )
    assert a["scenarios"] == ["paper_nodist", "held"] and a["params"] == ["c", "eta1"]
    assert a["fix"] == {"phi": 0.1, "anti_windup": True}
    assert (a["best_cost"], a["start_cost"], a["paper_cost"]) == (1.25, 9.5, 20.0)
    assert p["sampler"] == "tpe" and p["cost"] == "smooth" and p["scenarios"] == ["paper_nodist", "held"]
    items = assumptions(
        scen(), {"paper": gain_set("paper")}, training=["paper_nodist", "held"], heldout=[], protocol=p
    )
    text = by_topic(items, "Tuning protocol")["reading"]
    assert "12 trials, seed 7" in text and "phi = 0.1" in text and "searched: ASMC c, eta1" in text


def test_the_eso_follows_the_scenario():
    for bw in (1000.0, 500.0):
        item = by_topic(assumptions(scen(**{"controller.eso.bandwidth": bw}), {"paper": gain_set("paper")},
                                    training=TRAINING, heldout=[], protocol=None), "Extended state observer")  # fmt: skip
        pole = math.exp(-bw * 1e-4)
        assert f"ω_o = {bw:.4g} rad/s" in item["reading"] and f"{pole:.4g}" in item["reading"]
        assert f"L1 = {2 * (1 - pole):.4g}" in item["reading"] and "measured i_q" in item["reading"]
        assert f"1/ω_o = {1e3 / bw:.3g} ms" in item["matters"]
    off = by_topic(assumptions(scen(**{"controller.eso.enabled": False}), {"paper": gain_set("paper")},
                               training=TRAINING, heldout=[], protocol=None), "Extended state observer")  # fmt: skip
    assert off["reading"].startswith("disabled")


def test_the_fractional_memory_follows_the_gains(sets):
    short = {**sets, "paper": {**sets["paper"], "fractional": {**sets["paper"]["fractional"], "memory": 256}}}
    item = by_topic(
        assumptions(scen(), short, training=TRAINING, heldout=[], protocol=None), "FOSMC Grünwald"
    )
    assert "paper: N = 256 samples = 25.6 ms, 2.56 % of the run" in item["reading"]
    n = sets["tuned"]["fractional"]["memory"]
    assert f"tuned: N = {n} samples" in item["reading"]


def test_every_reading_of_every_law_appears_with_its_alternatives(sets):
    items = assumptions(scen(), sets, training=TRAINING, heldout=[], protocol=None)
    for name, params in LAWS.items():
        for p in params:
            if p.kind != "reading":
                continue
            it = by_topic(items, f"{PAPER_NAMES[name]} reading `{p.name}`")
            used = sets["paper"][name][p.name]
            assert f"{used} (paper" in it["reading"]
            for other in p.choices:
                if other != used:
                    assert other in it["alternative"]
            assert p.doc in it["matters"]


def test_the_options_the_tuned_set_switches_on(sets):
    items = assumptions(scen(), sets, training=TRAINING, heldout=[], protocol=None)
    phi = by_topic(items, "Option `phi`")
    assert f"CSMC {sets['tuned']['conventional']['phi']:.4g} (tuned)" in phi["reading"]
    e_int = by_topic(items, "Option `e_int`")
    assert "ISMC" in e_int["reading"] and "off, as the paper prints" in e_int["alternative"]
    same = assumptions(scen(), {"paper": sets["paper"]}, training=TRAINING, heldout=[], protocol=None)
    assert "on: nowhere" in by_topic(same, "Option `anti_windup`")["reading"]


def test_the_reference_reading_is_computed_from_the_motor_and_drive():
    item = by_topic(assumptions(scen(), {"paper": gain_set("paper")}, training=TRAINING, heldout=[], protocol=None),
                    "Speed reference")  # fmt: skip
    assert "700 r/min (73.3 rad/s)" in item["reading"]
    assert "4·700·0.175 = 490 V" in item["alternative"] and "173.2 V" in item["alternative"]
    assert "247.4 rad/s" in item["alternative"]
    other = by_topic(assumptions(scen(**{"reference.steps": [{"t": 0.0, "rpm": 500.0}], "drive.Vdc": 400.0}),
                                 {"paper": gain_set("paper")}, training=TRAINING, heldout=[], protocol=None),
                     "Speed reference")  # fmt: skip
    assert (
        "4·500·0.175 = 350 V" in other["alternative"]
        and f"{400 / math.sqrt(3):.4g} V" in other["alternative"]
    )


def test_held_out_scenarios_and_their_disjointness():
    base = dict(training=TRAINING, protocol=None)
    none = by_topic(assumptions(scen(), {"paper": gain_set("paper")}, heldout=[], **base), "Held-out")
    assert "in-sample" in none["reading"]
    held = [{"name": "paper_dist_reversed", "description": "load reversed at 0.6 s"}]
    ok = by_topic(assumptions(scen(), {"paper": gain_set("paper")}, heldout=held, **base), "Held-out")
    assert (
        "disjoint from the training scenarios by name" in ok["reading"] and "load reversed" in ok["reading"]
    )
    bad = by_topic(assumptions(scen(), {"paper": gain_set("paper")}, heldout=[{"name": "paper_dist"}], **base),
                   "Held-out")  # fmt: skip
    assert "NOT disjoint: paper_dist" in bad["reading"]
    same = by_topic(assumptions(scen(), {"paper": gain_set("paper")}, heldout=held,
                                hashes={"paper_dist_reversed": "ab12", "paper_dist": "ab12", "paper_nodist": "cd34"},
                                **base), "Held-out")  # fmt: skip
    assert "identical to a training scenario: paper_dist_reversed = paper_dist" in same["reading"]


def test_protocol_and_markdown(sets, protocol):
    items = assumptions({**scen("paper_nodist"), **scen("paper_dist")}, sets, training=TRAINING, heldout=[],
                        protocol=protocol)  # fmt: skip
    proto = by_topic(items, "Tuning protocol")
    assert "all 6 laws: sampler cmaes, 400 trials, seed 1" in proto["reading"]
    assert "paper: all hold; tuned: all hold" in proto["matters"]
    assert "paper_nodist: no load torque" in by_topic(items, "Load profile")["reading"]
    md = assumptions_markdown(items)
    rows = [ln for ln in md.splitlines() if ln.startswith("| ") and not ln.startswith("| topic")]
    assert len(rows) == len(items)
    assert all(ln.count(" | ") == 3 for ln in rows)  # every | inside a cell is escaped
    assert "\\|e\\|" in md
    assert not any(str(Path("/work/shared")) in v for it in items for v in it.values())
