"""The comparison recording (viz.multi) and the `view` entry (viz.view)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import no_display_env, run_py

from viz.multi import write_comparison
from viz.rrd_read import blueprint_count, read_labels, read_scalars
from viz.view import view, viewer_command

CONTROLLERS = ("conventional", "adaptive", "super twisting")


def _runs(n: int = 2000) -> dict[str, dict[str, np.ndarray]]:
    t = np.arange(n) * 1e-4
    out = {}
    for i, c in enumerate(CONTROLLERS):
        w = 73.3 * (1 - np.exp(-t / (0.003 * (i + 1))))
        out[c] = {"t": t, "w_ref": np.full(n, 73.3), "w": w, "iq_ref": np.sin(t * (i + 1) * 100),
                  "i_q": np.cos(t * (i + 1)), "T_L": np.where(t > 0.1, 1.5, 0.0)}
    out["adaptive"]["T_L_hat"] = np.where(t > 0.11, 1.4, 0.0)
    return out


def test_comparison_holds_every_controller_under_its_own_path(tmp_path: Path) -> None:
    runs = _runs()
    p = write_comparison(tmp_path / "cmp" / "comparison.rrd", runs, title="synthetic")
    scal = read_scalars(p)
    n = 2000
    for c in CONTROLLERS:
        slug = c.replace(" ", "_")
        for leaf, col in (("speed", "w"), ("iq_ref", "iq_ref"), ("i_q", "i_q")):
            ticks, vals = scal[f"/compare/{slug}/{leaf}"]
            np.testing.assert_array_equal(ticks, np.arange(n))
            np.testing.assert_array_equal(vals, runs[c][col])
        # e is derived as w_ref - w when the run has no e column
        np.testing.assert_allclose(scal[f"/compare/{slug}/error"][1], 73.3 - runs[c]["w"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(scal["/compare/adaptive/T_L_hat"][1], runs["adaptive"]["T_L_hat"])
    assert "/compare/conventional/T_L_hat" not in scal
    np.testing.assert_array_equal(scal["/compare/reference/speed"][1], np.full(n, 73.3))
    np.testing.assert_array_equal(scal["/compare/reference/T_L"][1], runs["conventional"]["T_L"])
    assert read_labels(p)["/compare/super_twisting/speed"] == "super_twisting [rad/s]"
    assert blueprint_count(p) == 1


def test_comparison_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no runs"):
        write_comparison(tmp_path / "a.rrd", {})
    with pytest.raises(ValueError, match="has no 't' column"):
        write_comparison(tmp_path / "a.rrd", {"x": {"w": [1.0, 2.0]}})
    with pytest.raises(ValueError, match=r"columns \['w'\] differ in length"):
        write_comparison(tmp_path / "a.rrd", {"x": {"t": [0.0, 1e-4], "w": [1.0]}})


def test_view_without_display_prints_the_command_and_returns_2(tmp_path: Path, monkeypatch, capsys) -> None:
    run = tmp_path / "run"
    run.mkdir()
    rrd = write_comparison(run / "recording.rrd", _runs(10))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert view(run) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no display" in err[0] and str(rrd.resolve()) in err[0]
    assert Path(viewer_command(rrd)[0]).name == "rerun"
    assert view(tmp_path / "nothing-here") == 2  # bad input
    # The module entry point behaves the same in a real process.
    r = run_py("-m", "viz.view", str(run), env=no_display_env())
    assert r.returncode == 2 and str(rrd.resolve()) in r.stderr
