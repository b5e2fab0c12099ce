"""`--gains` and `controller.gains` end to end: every law runs in lockstep with both sets, the run
folder holds the complete resolved gains (and replays from them), `check` prints them with their
units, and bad gains stop with one line and status 2 before anything is written."""

from __future__ import annotations

import math

import pytest
import yaml

from emulator.run.scenario import load_scenario
from firmware_model import CONTROLLER_NAMES, gain_set, law_params, write_gains_file
from tests.conftest import cli, run_cli


@pytest.mark.parametrize("gains", ["paper", "tuned"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_law_runs_in_lockstep_with_both_sets(tmp_path, name, gains):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--lockstep", "--viz", "off", "--controller", name,
                               "--gains", gains, "--duration", "0.05")  # fmt: skip
    assert rc == 0, out
    resolved = yaml.safe_load((run_dir / "scenario.yaml").read_text())["controller"]["gains"]
    assert resolved == {"base": gains, **gain_set(gains)[name]}
    # the run folder's scenario is self-contained: it loads to the same gains from anywhere
    again = load_scenario(run_dir / "scenario.yaml")
    assert again.controller.gains == resolved


def test_check_prints_the_resolved_gains_with_units():
    p = cli("check", "paper_dist", "--controller", "terminal", "--gains", "paper")
    assert p.returncode == 0, p.stderr
    data = yaml.safe_load(p.stdout)  # still YAML: the annotations are comments
    assert data["controller"]["gains"] == {"base": "paper", **gain_set("paper")["terminal"]}
    lines = {ln.split(":")[0].strip(): ln for ln in p.stdout.splitlines() if ln.startswith("    ")}
    for par in law_params("terminal").values():
        assert par.name in lines
        assert par.allowed() in lines[par.name]
        if par.unit and par.unit != "1":
            assert f"[{par.unit}]" in lines[par.name]
    assert "a gain of the paper's table" in lines["c"] and "a gain of the paper's table" not in lines["tau_d"]


def test_a_gains_file_and_overrides(tmp_path):
    f = tmp_path / "my.yaml"
    write_gains_file(f, {"super_twisting": {**gain_set("paper")["super_twisting"], "k1": 20.0}})
    p = cli("check", "paper_dist", "--gains", str(f), "--set", "controller.gains.k2=50")
    assert p.returncode == 0, p.stderr
    g = yaml.safe_load(p.stdout)["controller"]["gains"]
    assert g["k1"] == 20.0 and g["k2"] == 50.0 and g["c"] == 15.0 and g["base"] == str(f)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--set", "controller.gains.k1=1e7"], "gain 'k1' = 10000000.0 of controller 'super_twisting' is outside [0, 1e+06]"),
        (["--set", "controller.gains.speed=3"], "unknown gain 'speed' for controller 'super_twisting'; allowed: c, k1, k2"),
        (["--set", "controller.gains.edot=magic"], "gain 'edot' of controller 'super_twisting' must be one of difference, eso"),
        (["--gains", "fastest"], "--gains fastest: not a gain set (tuned, paper) nor a gains file"),
        (["--set", "controller.gains=fastest"], "no such gains file"),
    ],
)
def test_bad_gains_exit_2_with_one_line(tmp_path, args, needle):
    p = cli("run", "paper_dist", "--lockstep", "--out", str(tmp_path / "runs"), *args)
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
    assert not (tmp_path / "runs").exists()


def test_a_ramp_reference_feeds_its_slope_forward(tmp_path):
    """reference.rate ramps ω* at that slope, and the laws' ω̇* term carries it: the paper's CSMC
    asks ω̇*/χ = 5.33 A for a 20 000 rad/s² ramp on top of its (small) reaching terms."""
    import pyarrow.parquet as pq

    rc, out, run_dir = run_cli(tmp_path, "paper_nodist", "--lockstep", "--viz", "off", "--controller",
                               "conventional", "--gains", "paper", "--duration", "0.01",
                               "--set", "reference.rate=20000")  # fmt: skip
    assert rc == 0, out
    sig = pq.read_table(run_dir / "signals.parquet", columns=["w_ref", "iq_ref", "iq_ff", "e"]).to_pydict()
    ramp = [k for k in range(1, 30) if 0.0 < sig["w_ref"][k] < 73.0]
    slopes = {round((sig["w_ref"][k] - sig["w_ref"][k - 1]) / 1e-4) for k in ramp}
    assert slopes == {20000}
    chi = 3 * 4 * 0.175 / (2 * 2.8e-4)
    for k in ramp[5:]:
        e = sig["e"][k]
        reach = (15 * abs(e) ** 0.6 + 5 * abs(e) ** (1.8 if abs(e) >= 1 else 0.2)) / chi
        law = sig["iq_ref"][k] - sig["iq_ff"][k]  # the law's part, without the ESO's feed-forward
        assert law == pytest.approx(20000 / chi + math.copysign(reach, e), abs=1e-3)
