"""Scenario loading: the shipped cases, and bad input refused with one line and status 2."""

from __future__ import annotations

import math

import pytest

from emulator.run.scenario import ScenarioError, load_scenario, parse_scenario, voltage_limited_top_speed
from tests.conftest import cli


def test_shipped_paper_cases():
    nd = load_scenario("paper_nodist")
    d = load_scenario("paper_dist")
    for sc in (nd, d):
        assert sc.motor.R == 0.9 and sc.motor.L == 8.5e-3 and sc.motor.p == 4
        assert sc.reference.steps[0].w == pytest.approx(700 * 2 * math.pi / 60)
        assert sc.n_ticks == 10000 and sc.substeps == 10
    assert nd.load.steps == []
    assert [(s.t, s.torque) for s in d.load.steps] == [(0.2, 1.2), (0.6, 0.0)]


def test_top_speed_is_about_247():
    sc = parse_scenario({})
    assert voltage_limited_top_speed(sc.motor, sc.drive) == pytest.approx(247.4, abs=0.1)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"motr": {}}, "motr: unknown key; allowed: allow_unreachable, bus, control_period, controller"),
        ({"motor": {"Rs": 1}}, "motor.Rs: unknown key; allowed: B, J, L, R, p, psi_f"),
        ({"motor": {"R": "big"}}, "motor.R: Input should be a valid number"),
        ({"motor": {"R": -1}}, "motor.R: Input should be greater than or equal to 0.0001 (got -1)"),
        ({"drive": {"i_max": 0}}, "drive.i_max: Input should be greater than or equal to 0.01"),
        ({"control_period": 1.5e-5}, "control_period: Input should be greater than or equal to 0.0001"),
        ({"control_period": 1.05e-4}, "control_period: must be a multiple of the 10 µs RK4 substep"),
        ({"reference": {"steps": [{"t": 0, "rpm": 700, "rad_s": 3}]}}, "give exactly one of rpm or rad_s"),
        (
            {"reference": {"steps": [{"t": 0, "rad_s": 700}]}},
            "above the voltage-limited top speed 247.4 rad/s",
        ),
        ({"load": {"steps": [{"t": 0.1, "torque": 11}]}}, "exceeds what ±10 A can hold (10.500 N·m"),
        ({"load": {"steps": [{"t": 0.5, "torque": 1}, {"t": 0.1, "torque": 0}]}}, "increasing time order"),
        ({"controller": {"name": "pid"}}, "controller.name: Input should be 'conventional'"),
    ],
)
def test_bad_scenarios_are_refused_with_the_field(data, needle):
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(data, "x.yaml")
    msg = str(ei.value)
    assert msg.startswith("x.yaml: ")
    assert needle in msg
    assert "\n" not in msg


def test_allow_unreachable():
    sc = parse_scenario({"reference": {"steps": [{"t": 0, "rad_s": 700}]}, "allow_unreachable": True})
    assert sc.reference.steps[0].w == 700


def test_cli_bad_input_exit_2_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("motor:\n  R: -3\n")
    p = cli("run", str(bad), "--viz", "off")
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
    assert f"{bad}: motor.R: Input should be greater than or equal to 0.0001 (got -3)" in p.stderr
    assert not (tmp_path / "runs").exists()
    p = cli("run", str(tmp_path / "missing.yaml"))
    assert p.returncode == 2 and "no such scenario file" in p.stderr and "Traceback" not in p.stderr
    (tmp_path / "broken.yaml").write_text("motor: [1, 2\n")
    p = cli("run", str(tmp_path / "broken.yaml"))
    assert p.returncode == 2 and "not valid YAML" in p.stderr and "line " in p.stderr
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe\x00motor")
    p = cli("run", str(tmp_path / "binary.yaml"))
    assert p.returncode == 2 and "not UTF-8 text" in p.stderr and "Traceback" not in p.stderr
    p = cli("run", str(tmp_path))  # a folder, not a file
    assert p.returncode == 2 and "Traceback" not in p.stderr
    p = cli("run", "paper_dist", "--interface", "nosuch", "--out", str(tmp_path / "runs2"))
    assert p.returncode == 2 and "cannot open CAN bus nosuch" in p.stderr and "Traceback" not in p.stderr
    assert p.stderr.strip().count("\n") == 0 and not (tmp_path / "runs2").exists()  # nothing half-written
    p = cli("run", "paper_dist", "--set", "drive.Vdc=-5")
    assert p.returncode == 2 and "drive.Vdc: Input should be greater than 0" in p.stderr
    for text in ("", "# only a comment\n", "---\n"):  # an empty file is not the defaults
        (tmp_path / "empty.yaml").write_text(text)
        p = cli("run", str(tmp_path / "empty.yaml"), "--out", str(tmp_path / "runs3"))
        assert p.returncode == 2 and p.stderr.strip() == f"pmsm-hil: {tmp_path / 'empty.yaml'}: the file is empty; a scenario is a mapping of keys (see scenarios/paper_dist.yaml)"
        assert not (tmp_path / "runs3").exists()


def test_cli_help_explains():
    p = cli("run", "--help")
    assert p.returncode == 0
    for word in ("--lockstep", "--interface", "--viz", "--controller", "--duration"):
        assert word in p.stdout
