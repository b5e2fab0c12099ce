"""``pmsm-hil timing`` on real SocketCAN vcan0, in the qemu guest that has it (.ci/run:
``scripts/vcan-guest.sh run … pytest -m vcan``). The guest is emulated and 15–40× slower, so the period is
one it can hold and only the report's completeness is asserted, not its figures."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import cli
from tests.timing.test_timing_cli import check_report

pytestmark = [
    pytest.mark.vcan,
    pytest.mark.skipif(not Path("/sys/class/net/vcan0").exists(), reason="needs SocketCAN vcan0"),
]


def test_timing_on_vcan0_writes_a_complete_report(tmp_path):
    out = tmp_path / "t"
    p = cli("timing", "--interface", "socketcan", "--channel", "vcan0", "--seconds", "0.5", "--period-us", "5000", "--cpus", "0",
            "--out", str(out), "--quiet", timeout=900)  # fmt: skip
    assert p.returncode in (0, 1), p.stderr
    data = check_report(out, ("machine", "floor", "bus"))
    bus = data["stages"]["bus"]
    assert (bus["interface"], bus["channel"]) == ("socketcan", "vcan0")
    assert all(r["sent"] > 0 and r["answered"] > 0 for r in bus["runs"])
