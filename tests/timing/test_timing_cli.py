"""``pmsm-hil timing`` as a real command: every stage's figures, verdict and histograms are written
and read back whole; bad input is one line, exit 2, nothing written. Figures are not asserted (the
machine is shared and noisy): the command's own bookkeeping is."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from emulator.timing.machine_check import Finding, verdict
from tests.conftest import assert_refused, cli


def _hist_total(h: dict) -> int:
    return sum(c for _, c in h["bins"]) + h["underflow"] + h["overflow"]


def check_report(out: Path, stages: tuple[str, ...]) -> dict:
    """The report folder of a timing run is complete and consistent; returns timing.json."""
    data = json.loads((out / "timing.json").read_text())
    assert data["schema"] == "pmsm-hil/timing-check/1"
    assert tuple(data["stages"]) == stages
    md = (out / "timing-report.md").read_text()
    for name in stages:
        st = data["stages"][name]
        assert isinstance(st["ok"], bool) and st["verdict"] and f"**{name}**: {st['verdict']}" in md
    assert data["ok"] == all(data["stages"][s]["ok"] for s in stages)
    names = [f["name"] for f in data["stages"]["machine"]["findings"]]
    assert {"preemption model", "RT throttling", "SCHED_FIFO", "hypervisor", "swap"} <= set(names)
    for r in data["stages"]["floor"]["runs"]:
        lat = r["lateness_us"]
        assert _hist_total(lat["histogram"]) == lat["n"] == r["ticks"]  # every tick in one bin
        assert r["ticks"] + r["missed_periods"] == r["periods"]
    for r in data["stages"]["bus"]["runs"]:
        assert r["answered"] + r["lost"] == r["sent"] and _hist_total(r["rtt_us"]["histogram"]) == r["answered"]
    for png in ("floor-histogram.png", "bus-histogram.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({png})" in md
    return data


def test_every_stage_is_written_and_consistent(tmp_path):
    from emulator.runtime import knobs

    knob_files = {k.path: k.path.read_text() for k in knobs.KNOBS if k.path.exists()}
    out = tmp_path / "t"
    p = cli("timing", "--seconds", "0.3", "--period-us", "1000", "--pair", "paper_dist", "--out", str(out), "--quiet",
            timeout=300)  # fmt: skip
    assert p.returncode in (0, 1), p.stderr
    data = check_report(out, ("machine", "floor", "bus", "pair"))
    assert p.returncode == (0 if data["ok"] else 1)
    pair = data["stages"]["pair"]
    assert Path(pair["run_dir"], "timing.json").exists() and pair["ticks"] == 300
    cpus = data["cpus"]
    assert len(data["stages"]["floor"]["runs"]) == len(cpus) * 2 * (2 if len(cpus) > 1 else 1)
    # each CPU: the bare spin and the loop of the node the pair puts there (the plant on the last)
    loops = {(r["cpu"], r["shape"]) for r in data["stages"]["floor"]["runs"]}
    if len(cpus) > 1:
        assert loops == {(c, "spin") for c in cpus} | {(cpus[-1], "plant")} | {(c, "controller") for c in cpus[:-1]}
        assert set(data["kernel_knobs"]) <= {"halt-poll", "rt-runtime"} and "rt-runtime" in data["kernel_knobs"]
    assert {k: k.read_text() for k in knob_files} == knob_files  # every knob put back
    for line in p.stdout.splitlines()[:4]:
        assert line.split(":")[0] in ("machine", "floor", "bus", "pair")


@pytest.mark.parametrize("args, word", [
    (("--seconds", "0"), "--seconds"),
    (("--period-us", "5"), "--period-us"),
    (("--cpus", "99"), "not available"),
    (("--cpus", "a"), "CPU numbers"),
    (("--interface", "socketcan"), "go together"),
    (("--pair", "no-such-scenario"), "no such scenario"),
    (("--interface", "nosuchbus", "--channel", "x"), "could not open the bus"),
])  # fmt: skip
def test_bad_input_is_one_line(tmp_path, args, word):
    out = tmp_path / "t"
    p = cli("timing", "--seconds", "0.2", *args, "--out", str(out), "--quiet", timeout=120)
    assert_refused(p, word, out)


def test_the_machine_verdict():
    ok, warn, bad = Finding("a", "x", "ok"), Finding("b", "y", "warn", "fix b"), Finding("c", "z", "bad", "fix c")
    assert verdict([ok]) == (True, "fit")
    assert verdict([ok, warn]) == (True, "fit, with 1 warning: b")
    assert verdict([ok, warn, bad])[0] is False and "c" in verdict([bad])[1]


def test_rt_throttling_reads_the_kernel():
    from emulator.timing.machine_check import rt_throttling

    value = Path("/proc/sys/kernel/sched_rt_runtime_us").read_text().strip()
    f = rt_throttling()
    assert (value == "-1") == (f.status == "ok") and (value in f.value or value == "-1")
