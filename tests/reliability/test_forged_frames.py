"""The bus protects its run: frames from a foreign sender on the run's channel are rejected and
counted, and the motor keeps tracking (canbus/e2e.py, canbus/auth.py)."""

from __future__ import annotations

import json
import math
import struct
import time

import can
import numpy as np
import pyarrow.parquet as pq

from canbus import frames
from canbus.e2e import SequenceWindow
from canbus.frames import NodeState
from tests.pair.test_pair import _start, _wait_running, channel

# CurrentFeedback.Iq counts → the firmware's Q16 A (the DBC's scale, read by cantools)
IQ_SHIFT = round(math.log2(frames.DATABASE.get_message_by_name("CurrentFeedback").get_signal_by_name("Iq").scale * (1 << 16)))


def assert_only_the_plants_samples_were_used(run_dir, foreign: tuple[set, set] | None = None) -> int:
    """Every sample the controller answered was computed from what the plant published for it:
    the speed it used for sample k is the plant's SpeedFeedback of tick k, and the current it
    used is the plant's CurrentFeedback of the tick it names (Iq counts << 5 in the firmware's
    Q16). A forged frame the controller took would break the equality at that sample, however
    noisy the machine (a loaded one trips the watchdog, and its motor leaves the reference under
    the load with its gates off; a steered one was steered by data). Returns the samples checked.

    ``foreign``: the raw speeds and Q16 currents of the well-formed sample frames a foreign
    process sent. Sample frames carry no MAC (their sequence window bounds what one can do): a
    random one whose sequence happens to fall in the window is taken, and then the value used is
    one of these; anything else is a value nobody sent."""
    speeds, currents = foreign if foreign is not None else (set(), set())
    cols = ["speed_raw", "w_raw", "iq_raw", "iq_raw_used", "iq_seq_used"]
    sig = pq.read_table(run_dir / "signals.parquet", columns=cols).to_pydict()
    speed_raw, w_raw, iq_raw, iq_used, iq_seq = (np.asarray(sig[c], dtype=float) for c in cols)
    answered = ~np.isnan(w_raw)
    other_speed = answered & (w_raw != speed_raw)
    assert all(v in speeds for v in w_raw[other_speed]), "a sample used a speed nobody sent"
    has_iq = answered & ~np.isnan(iq_seq)
    shift = IQ_SHIFT
    named = np.where(has_iq, iq_seq, -1).astype(int)
    in_run = has_iq & (named >= 0) & (named < len(iq_raw))
    published = np.full(len(iq_raw), np.nan)
    published[in_run] = iq_raw[named[in_run]] * (1 << shift)
    other_current = has_iq & ~(in_run & (iq_used == published))
    assert all(v in currents for v in iq_used[other_current]), "a sample used a current nobody sent"
    return int(answered.sum())

def test_a_sequence_window_rejects_jumps_and_follows_a_confirmed_stream():
    w = SequenceWindow(window=64, confirm=3)
    assert [w.accept(s) for s in (10, 11, 13)] == [10, 11, 13]  # gaps within the window: skipped periods
    assert w.accept(13) == -1 and w.accept(5) == -1 and w.stale == 2  # duplicate, old
    assert w.accept((13 + 30000) & 0xFFFF) == -1 and w.out_of_window == 1  # one forged jump
    assert w.accept(14) == 14  # the real stream goes on
    # a real stream after a 100-period stall: three frames in a row move the window
    assert [w.accept(s) for s in (114, 115, 116, 117)] == [-1, -1, 116, 117]
    assert w.resyncs == 1
    # wrap-around of the 16-bit counter is no jump
    w2 = SequenceWindow()
    assert [w2.accept(s) for s in (65534, 65535, 0, 1)] == [65534, 65535, 65536, 65537]


def test_forged_feedback_frames_do_not_steer_the_motor(tmp_path):
    ch = channel()
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "3.0", "--viz", "off", "--channel", ch,
                        "--interface", "unixcan", "--fail-on-faults", "auto")  # fmt: skip
    run_dir = _wait_running(out_dir)
    # the spy listens to SpeedFeedback only (the senders apply its filter): a spy that took all
    # 30,000 frames a second would find its queue full of the others on a loaded machine
    speed_only = [{"can_id": frames.SPEED_FEEDBACK.frame_id, "can_mask": 0x7FF, "extended": False}]
    with can.Bus(interface="unixcan", channel=ch, can_filters=speed_only) as spy:
        time.sleep(0.3)  # the motor is at speed
        seq = None
        end = time.monotonic() + 2.0
        while seq is None and time.monotonic() < end:
            m = spy.recv(0.1)
            if m is not None and m.arbitration_id == frames.SPEED_FEEDBACK.frame_id:
                seq = struct.unpack_from("<H", m.data)[0]
        assert seq is not None, f"no SpeedFeedback seen on the run's channel: {spy.stats}, {(run_dir / 'plant.log').read_text()[-400:]}"
        forged = [
            # a speed sample 30,000 ahead: adopted, it would make the real ones look old for 3 s
            can.Message(arbitration_id=frames.SPEED_FEEDBACK.frame_id, is_extended_id=False,
                        data=struct.pack("<HiH", (seq + 30000) & 0xFFFF, 0, 0)),
            # -10 A of measured current 9,000 samples ahead: adopted, it would freeze i_q there
            can.Message(arbitration_id=frames.CURRENT_FEEDBACK.frame_id, is_extended_id=False,
                        data=struct.pack("<HhhBB", (seq + 9000) & 0xFFFF, 0, -10 * 2048, 2, 0)),
            # random bytes with the CurrentFeedback ID
            can.Message(arbitration_id=frames.CURRENT_FEEDBACK.frame_id, is_extended_id=False,
                        data=bytes(np.random.default_rng(1).integers(0, 256, 8, dtype=np.uint8))),
        ]  # fmt: skip
        # and a RunControl Stop, Disable: without the run key's MAC they are not the host's
        for command in (2, 4):
            forged.append(can.Message(arbitration_id=frames.RUN_CONTROL.frame_id, is_extended_id=False,
                                      data=struct.pack("<BBHI", command, 200, 0, 0)))  # fmt: skip
        assert len(spy.peers) >= 2, spy.peers  # the plant and the controller (the host filters these IDs out)
        sent = {m.arbitration_id: 0 for m in forged}
        for m in forged:  # a receiver's queue that is full at that instant drops a copy: send it again
            for _ in range(40):
                dropped = spy.tx_dropped
                spy.send(m)
                sent[m.arbitration_id] += 1
                if spy.tx_dropped == dropped:
                    break
                time.sleep(0.005)
            else:
                raise AssertionError(f"0x{m.arbitration_id:03x} never reached every node: {spy.stats}")
        # the run was still on after the forged frames (a starved test process may send them late)
        end = time.monotonic() + 1.0
        while (m := spy.recv(0.1)) is None and time.monotonic() < end:
            pass
        assert m is not None, "the run ended before the forged frames were sent"
    _out, err = p.communicate(timeout=60)
    # foreign frames on a run's bus are a fault beyond its threshold: exit 1, and the verdict says so
    assert p.returncode == 1, err
    faults = json.loads((run_dir / "faults.json").read_text())
    verdict = faults["status"]
    assert verdict["status"] == "completed-with-faults"
    assert any("frames rejected (foreign" in r for r in verdict["failing"]), verdict
    run_control_sent = sent[frames.RUN_CONTROL.frame_id]
    assert 2 <= faults["plant"]["rx_run_control_rejected"] <= run_control_sent
    assert 2 <= faults["controller"]["rx_run_control_rejected"] <= run_control_sent
    assert json.loads((run_dir / "timing.json").read_text())["ticks"] == 30000  # the Stop did not stop it
    checks = faults["controller"]["sequence_checks"]
    assert checks["SpeedFeedback"]["out_of_window"] >= 1
    assert checks["CurrentFeedback"]["out_of_window"] >= 1
    # the speed stays on its reference because the law only ever saw the plant's own samples (a
    # steered run ran to -247 rad/s); checked per sample, so a loaded machine cannot fake or hide it
    assert assert_only_the_plants_samples_were_used(run_dir) > 1000
    sig = pq.read_table(run_dir / "signals.parquet", columns=["t", "late"]).to_pydict()
    t, late = (np.asarray(sig[c], dtype=float) for c in ("t", "late"))
    after = t > 0.3
    # the controller kept answering the real samples: blinded by an adopted forged sequence it would
    # answer none (every tick late); a noisy machine makes a share late, forged frames or not
    assert late[after].mean() < 0.9


def test_a_status_frame_is_believed_only_with_the_run_key_and_a_fresh_counter():
    """canbus/auth.py against its own statement: BLAKE2s over the ID and the first four bytes,
    computed here with hashlib directly."""
    import hashlib

    from canbus.auth import StatusGuard, new_run_key, sign

    key_hex = new_run_key()
    key = bytes.fromhex(key_hex)
    fid = frames.PLANT_STATUS.frame_id

    def status(state: int, counter: int) -> bytearray:
        data = bytearray(8)
        frames.PLANT_STATUS.struct.pack_into(data, 0, state, 0, counter, 0, 0)
        sign(data, key, fid)
        return data

    d = status(NodeState.RUNNING, 7)
    want = hashlib.blake2s(fid.to_bytes(2, "little") + bytes(d[:4]), key=key, digest_size=4).digest()
    assert bytes(d[4:8]) == want
    g = StatusGuard(fid, key_hex)
    assert g.accept(d, 8)
    assert not g.accept(d, 8)  # the same frame again: a replay
    assert g.accept(status(NodeState.RUNNING, 8), 8)
    forged = status(NodeState.STOPPED, 9)
    forged[0] = NodeState.SAFE  # a changed byte: the MAC no longer matches
    assert not g.accept(forged, 8)
    other = StatusGuard(frames.CONTROLLER_STATUS.frame_id, key_hex)
    assert not other.accept(status(NodeState.RUNNING, 10), 8)  # the plant's frame under the controller's ID
    assert not g.accept(bytes(8), 8) and not g.accept(status(2, 11)[:4], 4)  # unsigned, short
    assert g.rejected == 4 and other.rejected == 1
    assert StatusGuard(fid).accept(bytes(8), 8)  # without a key (lockstep) every frame is taken


def test_forged_status_frames_neither_stop_the_run_nor_are_believed(tmp_path):
    """A PlantStatus that says stopped, one that says safe, and a ControllerStatus, sent by a
    foreign process: the host ends the run at its last tick (it judges the plant from its
    telemetry ring and process, not from the bus), sends no Enable for a trip that did not happen,
    and the verdict names the frames it refused; the nodes refuse their peer's forged status."""
    ch = channel()
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "4.0", "--viz", "off", "--channel", ch,
                        "--interface", "unixcan", "--fail-on-faults", "auto")  # fmt: skip
    try:
        run_dir = _wait_running(out_dir)
        status_ids = (frames.PLANT_STATUS.frame_id, frames.CONTROLLER_STATUS.frame_id)
        only = [{"can_id": fid, "can_mask": 0x7FF, "extended": False} for fid in status_ids]
        with can.Bus(interface="unixcan", channel=ch, can_filters=only) as spy:
            time.sleep(0.2)
            forged = [
                can.Message(arbitration_id=frames.PLANT_STATUS.frame_id, is_extended_id=False,
                            data=frames.PLANT_STATUS.struct.pack(NodeState.STOPPED, 0, 200, 0, 0)),
                can.Message(arbitration_id=frames.PLANT_STATUS.frame_id, is_extended_id=False,
                            data=frames.PLANT_STATUS.struct.pack(NodeState.SAFE, 0, 201, 0, 0)),
                can.Message(arbitration_id=frames.CONTROLLER_STATUS.frame_id, is_extended_id=False,
                            data=frames.CONTROLLER_STATUS.struct.pack(NodeState.RUNNING, 0, 202, 0, 0xDEADBEEF)),
            ]  # fmt: skip
            while spy.recv(0.0) is not None:  # the heartbeats queued so far
                pass
            for m in forged:
                for _ in range(40):  # a receiver's full queue drops a copy: send it again
                    dropped = spy.tx_dropped
                    spy.send(m)
                    if spy.tx_dropped == dropped:
                        break
                    time.sleep(0.005)
            # the run was still on after them (a heartbeat came): a starved test process may send late
            end = time.monotonic() + 1.0
            while (beat := spy.recv(0.1)) is None and time.monotonic() < end:
                pass
            assert beat is not None, "the run ended before the forged frames were sent"
    except BaseException:
        p.kill()  # no run left behind by a failed test
        raise
    _out, err = p.communicate(timeout=120)
    assert p.returncode == 1, err  # foreign frames are a fault beyond the threshold
    timing = json.loads((run_dir / "timing.json").read_text())
    assert timing["ticks"] == 40000  # the forged "stopped" did not end the run
    faults = json.loads((run_dir / "faults.json").read_text())
    beats = faults["host"]["heartbeats"]
    assert beats["plant"]["rejected"] >= 2 and beats["controller"]["rejected"] >= 1, beats
    assert faults["controller"]["rx_status_rejected"] >= 2  # the plant's forged status, refused
    assert faults["plant"]["rx_status_rejected"] >= 1  # the controller's, refused
    sent = [c["command"] for c in faults["host"]["run_control_sent"]]
    state = pq.read_table(run_dir / "signals.parquet", columns=["drive_state"]).to_pydict()["drive_state"]
    if all(s != NodeState.SAFE and s != NodeState.FAULT for s in state):
        assert "enable" not in sent, sent  # no trip happened, so the forged "safe" made no Enable
    verdict = faults["status"]
    assert any("foreign frames seen by the host" in r for r in verdict["failing"]), verdict


def test_a_flood_of_random_frames_neither_stops_nor_steers_the_run(tmp_path):
    """1.5 s of random frames on a run's channel from a foreign process — the run's own IDs among
    others, random lengths and bytes, as fast as the test process gets the CPU beside the pair (a
few hundred to thousands a second): the run completes every tick, the
    verdict names the foreign frames, and the law used only the plant's own samples."""
    ch = channel()
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "3.0", "--viz", "off", "--channel", ch,
                        "--interface", "unixcan", "--fail-on-faults", "auto")  # fmt: skip
    try:
        run_dir = _wait_running(out_dir)
        rng = np.random.default_rng(7)
        ids = [f.frame_id for f in frames.FRAMES.values()] + [0x001, 0x123, 0x700, 0x7FF]
        sent = 0
        speeds: set[float] = set()  # what its well-formed sample frames carried (see the check)
        currents: set[float] = set()
        # the spy listens to nothing (a filter no frame matches): it only sends
        with can.Bus(interface="unixcan", channel=ch, can_filters=[{"can_id": 0x7FF, "can_mask": 0x7FF,
                                                                     "extended": True}]) as spy:  # fmt: skip
            time.sleep(0.3)
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                n = int(rng.integers(0, 9))
                fid, data = int(rng.choice(ids)), bytes(rng.integers(0, 256, n, dtype=np.uint8))
                spy.send(can.Message(arbitration_id=fid, is_extended_id=False, data=data))
                if fid == frames.SPEED_FEEDBACK.frame_id and n == frames.SPEED_FEEDBACK.dlc:
                    speeds.add(float(frames.SPEED_FEEDBACK.struct.unpack_from(data)[1]))
                elif fid == frames.CURRENT_FEEDBACK.frame_id and n == frames.CURRENT_FEEDBACK.dlc:
                    currents.add(float(frames.CURRENT_FEEDBACK.struct.unpack_from(data)[2] << IQ_SHIFT))
                sent += 1
                if sent % 20 == 0:
                    time.sleep(0.001)
    except BaseException:
        p.kill()
        raise
    _out, err = p.communicate(timeout=120)
    assert p.returncode in (0, 1), err
    assert sent >= 100  # as many as this process got sent beside two SCHED_FIFO nodes
    assert json.loads((run_dir / "timing.json").read_text())["ticks"] == 30000  # every tick ran
    faults = json.loads((run_dir / "faults.json").read_text())
    verdict = faults["status"]
    assert verdict["status"] == "completed-with-faults"
    assert any("frames rejected (foreign" in r or "foreign frames seen by the host" in r for r in verdict["failing"]), verdict
    # nothing reached the law but the plant's samples and, through the unauthenticated sample
    # frames' window, values this process sent
    assert assert_only_the_plants_samples_were_used(run_dir, (speeds, currents)) > 1000


def test_a_current_command_is_applied_only_with_the_run_key_for_the_sample_it_answers():
    """canbus/auth.py against the DBC's statement of CurrentCommand's Mac, computed here with
    hashlib: BLAKE2s (3-byte digest) over the ID, the full tick index and IqRef's bytes."""
    import hashlib

    from canbus.auth import CommandGuard, new_run_key, pack_command

    key_hex = new_run_key()
    key = bytes.fromhex(key_hex)
    fid = frames.CURRENT_COMMAND.frame_id

    def command(k: int, iq: int, with_key: bytes | None = key) -> bytearray:
        data = bytearray(8)
        pack_command(data, with_key, k, iq)
        return data

    d = command(70_000, -5 * 65536 - 3)
    raw = frames.decode_message(fid, d, scaling=False)
    assert raw["Seq"] == 70_000 & 0xFFFF and raw["IqRef"] == -5 * 65536 - 3  # the DBC's 24-bit field, by cantools
    body = fid.to_bytes(2, "little") + (70_000).to_bytes(4, "little") + bytes(d[2:5])
    assert raw["Mac"] == int.from_bytes(hashlib.blake2s(body, key=key, digest_size=3).digest(), "little")
    g = CommandGuard(key_hex)
    assert g.accept(d, 70_000)
    assert not g.accept(d, 70_000 + 65_536)  # the same bytes a Seq wrap later: a replay
    flipped = bytearray(d)
    flipped[3] ^= 0x04  # one bit of IqRef changed
    assert not g.accept(flipped, 70_000)
    assert not g.accept(command(70_001, 10 * 65536, with_key=None), 70_001)  # unsigned
    assert not g.accept(command(70_002, 0, with_key=bytes(16)), 70_002)  # another run's key
    assert g.rejected == 4
    assert CommandGuard().accept(command(5, 1, with_key=None), 5)  # without a key (lockstep): taken
    for iq in (100 * 65536, -100 * 65536):  # ±i_max at its largest, carried exactly
        assert frames.decode_message(fid, command(1, iq))["IqRef"] == iq / 65536


def assert_only_the_controllers_commands_were_applied(run_dir) -> int:
    """Every tick the drive ran, the current it was given is what the controller computed for the
    sample that command answers (the controller's iqref_raw of that sample, in the DBC's Q16 A).
    A forged command the plant took breaks the equality at that tick, at any noise level.
    Returns the ticks checked."""
    cols = ["cmd_seq", "iq_cmd", "drive_state", "iqref_raw", "ctrl_processed"]
    sig = pq.read_table(run_dir / "signals.parquet", columns=cols).to_pydict()
    seq, iq_cmd, state, iqref_raw, processed = (np.asarray(sig[c], dtype=float) for c in cols)
    scale = frames.DATABASE.get_message_by_name("CurrentCommand").get_signal_by_name("IqRef").scale
    ran = (state == NodeState.RUNNING) & (seq >= 0)
    answered = seq[ran].astype(int)
    assert np.all(processed[answered] > 0), "the drive applied a command for a sample the controller never answered"
    assert np.array_equal(iq_cmd[ran], iqref_raw[answered] * scale), "the drive applied a current the controller never sent"
    return int(ran.sum())


def test_forged_current_commands_racing_the_controller_are_never_applied(tmp_path):
    """A foreign process answers every SpeedFeedback it sees with a CurrentCommand of the same
    Seq and +10 A, racing the controller (it answers without computing, so it often wins): the
    plant applies none of them, counts them, the verdict names them, and every tick's current is
    the controller's."""
    ch = channel()
    p, out_dir = _start(tmp_path, "paper_dist", "--duration", "3.0", "--viz", "off", "--channel", ch,
                        "--interface", "unixcan", "--fail-on-faults", "auto")  # fmt: skip
    try:
        run_dir = _wait_running(out_dir)
        speed_only = [{"can_id": frames.SPEED_FEEDBACK.frame_id, "can_mask": 0x7FF, "extended": False}]
        forged = 0
        # an attacker does not wait for a full queue (send_wait=0): it stays as fresh as it can
        with can.Bus(interface="unixcan", channel=ch, can_filters=speed_only, send_wait=0.0) as spy:
            time.sleep(0.3)
            end = time.monotonic() + 1.5
            data = bytearray(8)
            while time.monotonic() < end:
                m = spy.recv(0.05)
                if m is None or m.arbitration_id != frames.SPEED_FEEDBACK.frame_id:
                    continue
                seq = struct.unpack_from("<H", m.data)[0]
                frames.CURRENT_COMMAND.struct.pack_into(data, 0, seq, *frames.split24(10 * 65536), 0xBEEF, 0x5A)
                spy.send(can.Message(arbitration_id=frames.CURRENT_COMMAND.frame_id, is_extended_id=False, data=data))
                forged += 1
    except BaseException:
        p.kill()
        raise
    _out, err = p.communicate(timeout=120)
    assert p.returncode in (0, 1), err
    assert forged >= 50, forged  # as many as this process answered beside two SCHED_FIFO nodes
    assert json.loads((run_dir / "timing.json").read_text())["ticks"] == 30000
    faults = json.loads((run_dir / "faults.json").read_text())
    plant = faults["plant"]
    verdict = faults["status"]
    # each forged command that reached the plant was refused and counted: by its MAC when the spy
    # kept up, as out of the sequence window when a loaded machine left the spy more than 32 ticks
    # behind (it then answers samples older than any command the plant keeps)
    assert plant["rx_cmd_forged"] + plant["rx_cmd_ancient"] >= 1, plant
    if plant["rx_cmd_forged"]:
        assert any("foreign frames seen by the plant" in r for r in verdict["failing"]), verdict
    else:
        assert any("out of the sequence window" in r for r in verdict["failing"]), verdict
    assert assert_only_the_controllers_commands_were_applied(run_dir) > 1000
