"""What `pmsm-hil run` prints: the verdict first, the indices and timing beside their bounds, only
the faults the verdict names, where the run folder is and how to view it — in at most 15 lines;
`--verbose` adds every counter the run folder's faults.json holds."""

from __future__ import annotations

import json

from tests.conftest import run_cli


def _counter_names(faults: dict) -> set[str]:
    """Every leaf counter of a node's report in faults.json (nested tables flattened, as printed)."""
    out = set()
    for node in ("plant", "controller"):
        for key, value in faults[node].items():
            if isinstance(value, int | float) and not isinstance(value, bool):
                out.add(key)
    return out


def test_a_clean_run_prints_its_verdict_first_in_at_most_fifteen_lines(tmp_path):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--lockstep", "--duration", "0.7")
    assert rc == 0, out
    lines = out.strip().splitlines()
    assert len(lines) <= 15, out
    assert lines[0] == "status: completed"
    assert "  faults: none" in lines
    assert f"run folder: {run_dir}" in lines and f"view: pmsm-hil view {run_dir}" in lines
    metrics = json.loads((run_dir / "metrics.json").read_text())
    ise = metrics["tracking"]["ISE_rpm"]
    assert f"ISE {ise['value']:.3g} ({ise['ratio']:.3g}× bound)" in out  # the index beside its bound, from the file
    faults = json.loads((run_dir / "faults.json").read_text())
    assert not any(f"{name} " in out for name in _counter_names(faults))  # no counter line on a clean run


def test_verbose_prints_every_counter_of_the_run(tmp_path):
    rc, out, run_dir = run_cli(tmp_path, "paper_dist", "--lockstep", "--duration", "0.3", "--verbose")
    assert rc == 0, out
    faults = json.loads((run_dir / "faults.json").read_text())
    names = _counter_names(faults)
    assert {"rx_cmd_forged", "late_commands", "samples"} <= names
    missing = sorted(n for n in names if f"{n} " not in out)
    assert missing == [], missing
