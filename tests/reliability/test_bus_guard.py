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
    """Two real-time runs started at once with --wait: one waits for the other's CPUs, and each
    takes its own channel, so neither sees the other."""
    env_free = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}  # no python-can default
    procs = [subprocess.Popen([sys.executable, "-m", "emulator.cli", "run", "paper_dist", "--viz", "off", "--duration",
                               "1", "--interface", "unixcan", "--out", str(tmp_path / f"r{i}"), "--quiet",
                               "--fail-on-faults", "never", "--wait"], cwd=REPO, env=env_free,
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


def test_a_claim_leaves_no_lock_file_and_any_name_makes_one(tmp_path):
    """Released, a claim's lock file is gone; a 300-character name of any alphabet claims (the file
    name is shortened with a hash, so two long names differing at the end stay apart)."""
    a = ChannelClaim("unixcan", "x" * 299 + "a", folder=tmp_path / "locks")
    b = ChannelClaim("unixcan", "x" * 299 + "b", folder=tmp_path / "locks")
    assert a.path != b.path and all(len(c.path.name) <= 100 for c in (a, b))
    with pytest.raises(ChannelBusyError):
        ChannelClaim("unixcan", "x" * 299 + "a", folder=tmp_path / "locks")
    a.release()
    b.release()
    assert list((tmp_path / "locks").iterdir()) == []


def test_a_claimer_that_locked_a_removed_file_claims_the_new_one(tmp_path, monkeypatch):
    """The race of removing lock files: B opens the lock file, its holder A releases (removes it)
    and C claims a new one before B locks. B's lock then succeeds on a file that is gone; B must
    see that, try again on the file there now, and be refused because C holds it."""
    import canbus.claim as claim_mod

    locks = tmp_path / "locks"
    c = ChannelClaim("unixcan", "race", folder=locks)  # C, holding the file there now
    real_open = os.open
    calls = []

    def open_then_lose_the_race(path, flags, *args):
        calls.append(path)
        if len(calls) == 1:  # B's first open: the file A held, removed by A's release since
            gone = tmp_path / "gone.lock"
            fd = real_open(gone, flags | os.O_CREAT, 0o600)
            os.unlink(gone)
            return fd
        return real_open(path, flags, *args)

    monkeypatch.setattr(claim_mod.os, "open", open_then_lose_the_race)
    with pytest.raises(ChannelBusyError):
        ChannelClaim("unixcan", "race", folder=locks)
    assert len(calls) == 2  # it tried again, on the file C holds
    monkeypatch.undo()
    c.release()


def test_the_doctor_removes_lock_files_no_run_holds(tmp_path):
    from canbus.claim import remove_stale_locks

    locks = tmp_path / "locks"
    held = ChannelClaim("unixcan", "live", folder=locks)
    (locks / "unixcan-dead.lock").write_text("12345\n")  # a killed run's: nobody holds its lock
    assert remove_stale_locks(locks) == 1
    assert sorted(p.name for p in locks.iterdir()) == [held.path.name]
    held.release()
