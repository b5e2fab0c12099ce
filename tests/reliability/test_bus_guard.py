"""A run keeps its bus to itself: its own channel by default, a refusal when another run holds the
one asked for, sockets only in this user's private folder."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys

import can
import pytest

from canbus.claim import ChannelBusyError, ChannelClaim
from canbus.unixcan import default_root
from tests.pair.test_pair import REPO, channel


def _run(out, *args):
    return subprocess.Popen([sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--viz", "off", "--out", str(out),
                             "--quiet", *args], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def test_two_runs_started_at_once_each_take_their_own_channel(tmp_path):
    """Four real-time processes on two CPUs: both runs are slow and trip their watchdogs (so
    their faults may not fail the exit code), but neither sees the other."""
    env_free = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}  # no python-can default
    procs = [subprocess.Popen([sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--viz", "off", "--duration",
                               "1", "--interface", "unixcan", "--out", str(tmp_path / f"r{i}"), "--quiet",
                               "--fail-on-faults", "never"], cwd=REPO, env=env_free,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (0, 1)]  # fmt: skip
    outs = [p.communicate(timeout=300) for p in procs]
    channels = []
    for i, (p, (_o, err)) in enumerate(zip(procs, outs, strict=True)):
        assert p.returncode == 0, err
        (run_dir,) = (tmp_path / f"r{i}").iterdir()
        faults = json.loads((run_dir / "faults.json").read_text())
        channels.append(faults["bus"]["choice"]["channel"])
        # no frame of the other run reached this one (the plant would count the other plant's
        # feedback as frames with its own IDs; the controller would see twice its plant's samples)
        assert faults["plant"]["rx_impostor"] == 0 and faults["plant"]["rx_unknown_id"] == 0
        assert faults["controller"]["rx_frames_by_id"]["0x110"] <= 10_000
    assert channels[0] != channels[1] and all(c.startswith("pmsm-") for c in channels)


def test_a_channel_held_by_a_run_is_refused_to_another(tmp_path):
    ch = channel()
    held = ChannelClaim("unixcan", ch)  # as a run holds it
    try:
        p = _run(tmp_path / "runs", "--duration", "0.3", "--interface", "unixcan", "--channel", ch)
        _out, err = p.communicate(timeout=120)
        assert p.returncode == 2
        assert err.strip() == (f"pmsm-hil: bus unixcan/{ch} is in use by another pmsm-hil run (pid {os.getpid()}): "
                               "give this run another --channel, or leave it to choose its own")  # fmt: skip
        assert not (tmp_path / "runs").exists()  # nothing written
        with pytest.raises(ChannelBusyError):
            ChannelClaim("unixcan", ch)
    finally:
        held.release()
    ChannelClaim("unixcan", ch).release()  # free again once released (and when its holder dies: flock)


def test_the_socket_folder_is_private_and_a_foreign_one_is_refused(tmp_path, monkeypatch):
    with can.Bus(interface="unixcan", channel=channel()) as bus:
        root = default_root()
        st = os.lstat(root)
        assert stat.S_IMODE(st.st_mode) == 0o700 and st.st_uid == os.geteuid()
        assert os.path.dirname(os.path.dirname(bus.path)) == str(root)
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # what a folder made under umask 000, or by someone else, looks like
    monkeypatch.setenv("PMSM_HIL_CAN_DIR", str(shared))
    with pytest.raises(can.CanInitializationError, match=r"must be yours .* and 0700"):
        can.Bus(interface="unixcan", channel="x")
    p = _run(tmp_path / "runs", "--duration", "0.3", "--interface", "unixcan", "--channel", "x")
    _out, err = p.communicate(timeout=120)
    assert p.returncode == 2 and len(err.strip().splitlines()) == 1 and "0700" in err, err
    assert not list(shared.iterdir())  # no socket was made in it


def test_a_socket_folder_made_by_another_user_is_refused(tmp_path, monkeypatch):
    """The pre-created-folder attack: another user makes the folder first (0700, so the mode
    alone would pass) and could read every frame sent into it."""
    if os.geteuid() != 0:
        pytest.skip("making a folder owned by another user needs root")
    theirs = tmp_path / "theirs"
    theirs.mkdir(mode=0o700)
    os.chown(theirs, 65534, 65534)
    monkeypatch.setenv("PMSM_HIL_CAN_DIR", str(theirs))
    with pytest.raises(can.CanInitializationError, match="is owned by uid 65534"):
        can.Bus(interface="unixcan", channel="x")
    assert not list(theirs.iterdir())
