"""python-can's own back-to-back suite (test/back2back_test.py of its source distribution), run
against every bus this project opens: ``unixcan`` (and behind python-can's ThreadSafeBus),
``loopback``, and ``socketcan`` on vcan0 where it exists (the qemu guest of scripts/vcan-guest.sh).

The suite opens two buses on one channel and sends on one the moment the other's constructor has
returned, both ways: standard, extended, remote, FD and FD+BRS frames, every DLC, is_rx, distinct
message instances, fileno, absolute sub-second timestamps, send_periodic, and 100 threads
writing and reading concurrently. scripts/bootstrap.sh fetches the suite of the installed
python-can version from PyPI into .venv/python-can-suite/ (it is not in the wheel).
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
import unittest
import uuid
from pathlib import Path

import can
import pytest

SUITE = Path(sys.prefix) / "python-can-suite" / can.__version__
if not (SUITE / "pycan_suite" / "back2back_test.py").is_file():
    raise RuntimeError(f"python-can's back-to-back suite is not at {SUITE}: run `bash scripts/bootstrap.sh`")
sys.path.insert(0, str(SUITE))
b2b = importlib.import_module("pycan_suite.back2back_test")
sys.path.remove(str(SUITE))


def _channel() -> str:
    return f"b2b-{uuid.uuid4().hex[:8]}"


class TestUnixcan(b2b.Back2BackTestCase):
    """Every test of the suite passes on unixcan, with no settling time between the buses."""

    INTERFACE_1 = INTERFACE_2 = "unixcan"
    CHANNEL_1 = CHANNEL_2 = _channel()


class TestUnixcanThreadSafe(b2b.TestThreadSafeBus):
    """The same behind can.ThreadSafeBus, with its concurrent writers and readers."""

    INTERFACE_1 = INTERFACE_2 = "unixcan"
    CHANNEL_1 = CHANNEL_2 = _channel()


# loopback is the benchmark's lockstep channel: every node runs in one thread, a frame keeps its sender's timestamp (simulated time,
# not the wall clock) and there is no receive_own_messages. These tests of the suite check exactly
# that; strict: they must fail, so a change of loopback's contract shows here.
_LOOPBACK_BY_DESIGN = {
    "test_timestamp": "a frame keeps its sender's timestamp",
    "test_timestamp_is_absolute": "a frame keeps its sender's timestamp",
    "test_sub_second_timestamp_resolution": "a frame keeps its sender's timestamp",
    "test_unique_message_instances": "no receive_own_messages",
}


class TestLoopback(b2b.Back2BackTestCase):
    """The suite on loopback: all but the tests of what lockstep leaves out by design."""

    INTERFACE_1 = INTERFACE_2 = "loopback"
    CHANNEL_1 = CHANNEL_2 = _channel()


def _expected_failure(test):
    """unittest's expectedFailure on a copy: it marks the function itself, which the other
    backends' classes share."""

    @functools.wraps(test)
    def copy(self):
        return test(self)

    return unittest.expectedFailure(copy)  # strict: an unexpected success fails the run


for _name in _LOOPBACK_BY_DESIGN:
    setattr(TestLoopback, _name, _expected_failure(getattr(b2b.Back2BackTestCase, _name)))


_vcan = pytest.mark.skipif(not Path("/sys/class/net/vcan0").exists(), reason="needs SocketCAN vcan0")


@pytest.mark.vcan
@_vcan
class TestSocketcanVcan0(b2b.Back2BackTestCase):
    """The reference the other two are held to: SocketCAN's vcan0 (in the guest, emulated: a
    longer receive timeout)."""

    INTERFACE_1 = INTERFACE_2 = "socketcan"
    CHANNEL_1 = CHANNEL_2 = "vcan0"
    TIMEOUT = 1.0 if os.environ.get("CI") else 0.5


def test_the_suite_is_python_cans_own() -> None:
    """The suite loaded is the one shipped with the installed python-can, not a copy of ours."""
    assert Path(b2b.__file__).resolve().is_relative_to(SUITE.resolve())
    assert issubclass(TestUnixcan, unittest.TestCase)
    assert sum(1 for n in dir(b2b.Back2BackTestCase) if n.startswith("test_")) >= 15
