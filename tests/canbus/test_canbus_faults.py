"""faults.py: injected faults are deterministic, at the configured rates, and seen by the validator."""

from __future__ import annotations

import math

import can
import cantools
import pytest

from canbus.auth import pack_command
from canbus.faults import FAULT_KEYS, FaultInjector, FrameValidator, validate_faults
from canbus.frames import CURRENT_COMMAND, DATABASE, FRAMES_BY_ID, PLANT_STATUS


def _cmd(k: int) -> can.Message:
    data = bytearray(8)
    pack_command(data, None, k, (1000 * k) % (1 << 23))  # IqRef: a distinct value per k within ±128 A
    return can.Message(timestamp=1.0, arbitration_id=CURRENT_COMMAND.frame_id, is_extended_id=False,
                       data=data)


def _status(k: int) -> can.Message:
    data = PLANT_STATUS.struct.pack(2, 0, k & 0xFF, 0, 0)
    return can.Message(timestamp=2.0, arbitration_id=PLANT_STATUS.frame_id, is_extended_id=False, data=data)


def _run(inj: FaultInjector, n: int, interleave: bool = False) -> list[tuple[int, int, bytes]]:
    out = []
    for k in range(n):
        sent = inj.on_send(_status(k), k) if interleave and k % 7 == 0 else []
        for m in sent + inj.on_send(_cmd(k), k):
            if m.timestamp == 1.0:  # a command (corrupted copies keep the timestamp)
                out.append((k, m.arbitration_id, bytes(m.data)))
    return out


CFG = {"drop_probability": 0.1, "corrupt_probability": 0.1, "extra_delay_ticks": 2, "delay_probability": 0.1}


def test_deterministic_and_order_independent() -> None:
    a = _run(FaultInjector(CFG, seed=42), 3000)
    b = _run(FaultInjector(CFG, seed=42), 3000, interleave=True)  # other frames offered in between
    c = _run(FaultInjector(CFG, seed=43), 3000)
    assert a == b
    assert a != c


@pytest.mark.parametrize("p", [0.05, 0.3])
def test_drop_rate_matches_probability(p: float) -> None:
    n = 20000
    inj = FaultInjector({"drop_probability": p}, seed=1)
    sent = _run(inj, n)
    dropped = n - len(sent)
    assert inj.counters["dropped"] == dropped and inj.counters["offered"] == n
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(dropped - n * p) < 5 * sigma  # binomial, 5 sigma


def test_delay_every_frame_by_n_ticks_keeps_order() -> None:
    inj = FaultInjector({"extra_delay_ticks": 3}, seed=0)  # delay_probability defaults to 1.0
    out = [(k, [CURRENT_COMMAND.struct.unpack_from(m.data)[0] for m in inj.on_send(_cmd(k), k)])
           for k in range(50)]
    for k, seqs in out:
        assert seqs == ([k - 3] if k >= 3 else [])
    assert inj.pending == 3 and [m.data[0] for m in inj.flush()] == [47, 48, 49]
    assert inj.counters["delayed"] == 50 and inj.counters["sent"] == 50


def test_corruptions_are_what_the_validator_and_cantools_see() -> None:
    n = 4000
    inj = FaultInjector({"corrupt_probability": 0.2}, seed=5)
    val = FrameValidator()
    cantools_rejects = 0
    for k in range(n):
        for m in inj.on_send(_cmd(k), k):
            val.check(m)
            try:
                DATABASE.decode_message(m.arbitration_id, bytes(m.data))
            except (KeyError, cantools.database.DecodeError):
                cantools_rejects += 1
    c = inj.counters
    assert c["corrupt_unknown_id"] > 0 and c["corrupt_wrong_dlc"] > 0 and c["corrupt_bad_counter"] > 0
    n_corrupt = sum(c[f"corrupt_{x}"] for x in ("unknown_id", "wrong_dlc", "bad_counter"))
    assert abs(n_corrupt - 0.2 * n) < 5 * math.sqrt(n * 0.2 * 0.8)  # binomial, 5 sigma
    assert val.counts["unknown_id"] == c["corrupt_unknown_id"]
    assert val.counts["wrong_dlc"] == c["corrupt_wrong_dlc"]
    # unknown IDs and short payloads are also what cantools refuses to decode
    assert cantools_rejects == c["corrupt_unknown_id"] + c["corrupt_wrong_dlc"]
    # each bad counter breaks the sequence; removed frames (unknown id/dlc) show as jumps too
    assert val.counts["counter_jump"] + val.counts["counter_repeat"] >= c["corrupt_bad_counter"]
    assert all(fid not in FRAMES_BY_ID for fid in val.by_id if val.by_id[fid]["unknown_id"])


def test_controller_stall_silences_controller_frames_only() -> None:
    inj = FaultInjector({"controller_stall": {"at_s": 0.01, "duration_ms": 5.0}}, seed=0, Ts=1e-4)
    assert inj.stall_ticks == (100, 150)
    sent_cmd = [k for k in range(300) if inj.on_send(_cmd(k), k)]
    assert sent_cmd == [k for k in range(300) if not 100 <= k < 150]
    assert all(inj.on_send(_status(k), k) for k in range(100, 150))  # the plant's frames go on
    assert inj.counters["stalled"] == 50 and inj.is_stalled(120) and not inj.is_stalled(150)


def test_no_faults_is_a_pass_through() -> None:
    inj = FaultInjector({}, seed=0)
    m = _cmd(3)
    assert inj.on_send(m, 3) == [m] and not inj.active


@pytest.mark.parametrize(
    ("cfg", "msg"),
    [
        ({"drop_probabilty": 0.1}, "faults.drop_probabilty: unknown key"),
        ({"drop_probability": 1.5}, r"faults.drop_probability: must be \[0.0, 1.0\]"),
        ({"drop_probability": "x"}, "faults.drop_probability: must be a number"),
        ({"extra_delay_ticks": 1.5}, "faults.extra_delay_ticks: must be an integer"),
        ({"extra_delay_ticks": -1}, "faults.extra_delay_ticks: must be"),
        ({"corrupt_kinds": ["flip"]}, "faults.corrupt_kinds: 'flip' not one of"),
        ({"controller_stall": {"at_s": 1.0}}, "faults.controller_stall.duration_ms: required"),
        ({"controller_stall": {"at_s": -1, "duration_ms": 1}}, "faults.controller_stall.at_s: must be >= 0"),
    ],
)
def test_schema_refuses_bad_config_with_the_key_path(cfg: dict, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        FaultInjector(cfg, seed=0)


def test_schema_defaults() -> None:
    full = validate_faults(None)
    assert set(full) == set(FAULT_KEYS)
    assert full["drop_probability"] == 0.0 and full["delay_probability"] == 1.0
    assert full["controller_stall"] is None


def _cc(seq: int, n: int = 8) -> bytes:
    data = bytearray(8)
    pack_command(data, None, seq, 0)
    return bytes(data[:n])


def test_validator_classes_on_a_known_sequence() -> None:
    v = FrameValidator()
    cid, sid = CURRENT_COMMAND.frame_id, PLANT_STATUS.frame_id
    seqs = [65533, 65534, 65535, 0, 1, 4, 4, 3, 5]
    got = [v.classify(cid, _cc(s)) for s in seqs]
    assert got == ["ok", "ok", "ok", "ok", "ok", "counter_jump", "counter_repeat", "counter_repeat",
                   "counter_jump"]
    assert v.lost == 2 + 1
    # 8-bit Counter of a status frame wraps at 256
    st = [v.classify(sid, PLANT_STATUS.struct.pack(2, 0, c, 0, 0)) for c in (254, 255, 0, 2)]
    assert st == ["ok", "ok", "ok", "counter_jump"]
    assert v.classify(cid, _cc(6, 7)) == "wrong_dlc"
    assert v.classify(0x123, bytes(8)) == "unknown_id"
    assert v.classify(cid, _cc(6), is_extended=True) == "unknown_id"
    assert v.classify(cid, None) == "wrong_dlc"  # hostile input: counted, never raised
    rtr = can.Message(arbitration_id=cid, is_extended_id=False, is_remote_frame=True)
    assert v.check(rtr) == "unknown_id"
    assert sum(v.counts.values()) == len(seqs) + 4 + 5


def test_a_delayed_frame_keeps_the_payload_it_was_sent_with():
    """Nodes pack every sample into one reused can.Message; a frame held back by the injector
    must carry the sample it was sent with, not the one packed into the object since."""
    from canbus import frames

    inj = FaultInjector({"delay_probability": 1.0, "extra_delay_ticks": 2}, seed=1)
    msg = frames.SPEED_FEEDBACK.new_message()
    released = []
    for k in range(6):
        frames.SPEED_FEEDBACK.struct.pack_into(msg.data, 0, k, 1000 * k, 0)
        released += [(k, frames.SPEED_FEEDBACK.struct.unpack_from(m.data)[:2]) for m in inj.on_send(msg, k)]
    assert released == [(k, (k - 2, 1000 * (k - 2))) for k in range(2, 6)]
