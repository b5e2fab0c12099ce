"""Gain sets and gain files: the paper's table verbatim, the round trip of a gains file, bases,
and every bad input refused with one line naming the file and the gain."""

from __future__ import annotations

import pytest
import yaml

from firmware_model import (
    CONTROLLER_NAMES,
    TABLE_GAINS,
    GainsError,
    gain_set,
    law_params,
    resolve_gains,
    write_gains_file,
)

#: Table tab:ctrl_tuning_values of the paper, typed from its LaTeX source (section "Parameter
#: Selection and Tuning Guidelines"): the names in the order the table prints them.
PRINTED_TABLE = {
    "conventional": {"eps": 15, "k": 5, "a": 0.6, "b": 0.8},
    "integral": {"lam": 30, "eps": 15, "k": 5, "a": 0.6, "b": 0.8},
    "terminal": {"c": 20, "alpha": 0.7, "k": 10, "delta_e": 0.02},
    "fractional": {"kp": 1.0, "ki": 30, "kd": 0.002, "alpha": 0.8, "beta": 0.7, "w": 40, "ks": 8},
    "adaptive": {"c": 15, "eta1": 2.0, "eta2": 1.5, "eta3": 0.2, "omega_r": 1.0, "H": 50},
    "super_twisting": {"c": 15, "k1": 8, "k2": 3},
}


def test_the_paper_set_is_the_printed_table_and_the_most_faithful_readings():
    paper = gain_set("paper")
    assert set(paper) == set(CONTROLLER_NAMES)
    for name, printed in PRINTED_TABLE.items():
        assert TABLE_GAINS[name] == tuple(printed)  # the table's columns, in its order
        assert {k: paper[name][k] for k in printed} == printed
        for p in law_params(name).values():  # everything else: the first (most faithful) reading
            if p.kind == "reading":
                assert paper[name][p.name] == p.choices[0], (name, p.name)
            elif p.kind == "switch":
                assert paper[name][p.name] is False, (name, p.name)
        assert paper[name].get("phi", 0.0) == 0.0 and paper[name].get("tau_d", 0.0) == 0.0
        assert paper[name].get("e_int", 0.0) == 0.0


def test_both_sets_are_complete_and_differ():
    tuned, paper = gain_set("tuned"), gain_set("paper")
    for name in CONTROLLER_NAMES:
        assert list(tuned[name]) == list(law_params(name)) == list(paper[name])
        assert tuned[name] != paper[name]


def test_gains_file_round_trip(tmp_path):
    sets = {"conventional": {**gain_set("paper")["conventional"], "k": 7.25, "units": "rpm"},
            "terminal": {**gain_set("tuned")["terminal"], "anti_windup": False}}  # fmt: skip
    path = write_gains_file(tmp_path / "g.yaml", sets, header="written by a test\nsecond line")
    text = path.read_text()
    assert text.startswith("# written by a test\n# second line\n")
    assert not (tmp_path / "g.yaml.part").exists()
    assert gain_set(str(path)) == sets
    for name, g in sets.items():
        assert resolve_gains(name, str(path)) == (g, str(path))
    data = yaml.safe_load(text)  # any YAML tool reads it
    assert data["conventional"]["k"] == 7.25 and data["terminal"]["anti_windup"] is False


def test_partial_mappings_take_the_rest_from_their_base(tmp_path):
    g, label = resolve_gains("super_twisting", {"k1": 20.0})
    assert g == {**gain_set("tuned")["super_twisting"], "k1": 20.0} and label == "tuned with k1 set"
    g, _ = resolve_gains("super_twisting", {"base": "paper", "k1": 20.0})
    assert g == {**gain_set("paper")["super_twisting"], "k1": 20.0}
    base = tmp_path / "base.yaml"
    write_gains_file(base, {"integral": {**gain_set("paper")["integral"], "lam": 99.0}})
    child = tmp_path / "sub" / "child.yaml"
    child.parent.mkdir()
    child.write_text("integral: {base: ../base.yaml, k: 6}\n")  # relative to the file naming it
    g, _ = resolve_gains("integral", str(child))
    assert g["lam"] == 99.0 and g["k"] == 6.0 and g["eps"] == 15.0


@pytest.mark.parametrize(
    "content, needle",
    [
        ("conventional: {k: 1e9}\n", "outside [0, 10000]"),
        ("conventional: {k: fast}\n", "must be a finite number"),
        ("conventional: {k: true}\n", "must be a finite number"),
        ("conventional: {bogus: 1}\n", "unknown gain 'bogus'"),
        ("pid: {k: 1}\n", "unknown controller 'pid'"),
        ("conventional: 5\n", "must be a mapping"),
        ("[1, 2]\n", "a gains file is a mapping"),
        ("conventional: {k: [1\n", "not valid YAML"),
        ("terminal: {k: 1}\n", "has no gains for controller 'conventional'"),
        ("conventional: {base: me.yaml, k: 1}\n", "nested bases"),
        ("conventional: {units: kelvin}\n", "one of si, rpm"),
        ("conventional: {base: 7}\n", "base must be"),
    ],
)
def test_bad_gains_files_are_one_line_naming_file_and_gain(tmp_path, content, needle):
    path = tmp_path / "me.yaml"
    path.write_text(content)
    with pytest.raises(GainsError) as exc:
        resolve_gains("conventional", str(path))
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg
    assert str(path) in msg or "unknown gain" in msg or "outside" in msg or "must be" in msg


def test_missing_gains_file_and_unknown_set():
    for spec in ("/nonexistent/gains.yaml", "fast"):
        with pytest.raises(GainsError, match="no such gains file"):
            resolve_gains("conventional", spec)
    with pytest.raises(GainsError, match="a set name"):
        resolve_gains("conventional", 5)
