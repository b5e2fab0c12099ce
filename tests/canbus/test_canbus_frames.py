"""frames.py: structs derived from the DBC agree with cantools' own codec and with the docs."""

from __future__ import annotations

import math
from pathlib import Path

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from canbus import frames
from canbus.frames import (
    DATABASE,
    FRAMES,
    DbcLayoutError,
    decode_message,
    encode_message,
    load_frames,
    seq_unwrap,
)

# docs/interfaces.md, frame table: the independent expectation for the derived layouts
DOC_TABLE = {
    "RunControl": (0x050, "<BBHI", ("Command", "Counter", "Arg", "Mac"), "HOST", None),
    "CurrentCommand": (0x100, "<HHbHB", ("Seq", "IqRef", "Mac"), "CONTROLLER", 1e-4),  # 24-bit: two slots each
    "SpeedFeedback": (0x110, "<HiH", ("Seq", "Speed", "Angle"), "PLANT", 1e-4),
    "CurrentFeedback": (0x120, "<HhhBB", ("Seq", "Id", "Iq", "DriveState", "DriveFlags"), "PLANT", 1e-4),
    "PlantStatus": (0x701, "<BBBBI", ("State", "Faults", "Counter", "MissCount", "Mac"), "PLANT", 0.1),
    "ControllerStatus": (0x702, "<BBBBI", ("State", "Faults", "Counter", "MissCount", "Mac"), "CONTROLLER", 0.1),
}


def test_layouts_match_docs_table() -> None:
    assert set(FRAMES) == set(DOC_TABLE)
    for name, (fid, fmt, sigs, sender, period) in DOC_TABLE.items():
        spec = FRAMES[name]
        assert (spec.frame_id, spec.struct.format, spec.signal_names, spec.dlc) == (fid, fmt, sigs, 8)
        assert spec.sender == sender and spec.period_s == period
    assert frames.CURRENT_COMMAND is FRAMES["CurrentCommand"]
    assert frames.RUN_CONTROL.frame_id == 0x050 and frames.CONTROLLER_STATUS.frame_id == 0x702


def test_factors_units_equal_q_formats() -> None:
    sf, cf, cc = frames.SPEED_FEEDBACK, frames.CURRENT_FEEDBACK, frames.CURRENT_COMMAND
    assert sf.scales[sf.index("Speed")] == 2.0**-16 and sf.units[sf.index("Speed")] == "rad/s"
    assert sf.scales[sf.index("Angle")] == 2 * math.pi / 65536 and sf.units[sf.index("Angle")] == "rad"
    assert cf.scales[cf.index("Iq")] == 2.0**-11 and cf.units[cf.index("Iq")] == "A"
    assert cc.scales[cc.index("IqRef")] == 2.0**-16 and cc.units[cc.index("IqRef")] == "A"
    assert [n.name for n in DATABASE.nodes] == ["PLANT", "CONTROLLER", "HOST"]


@st.composite
def raw_values(draw, name: str) -> tuple[int, ...]:
    spec = FRAMES[name]
    return tuple(draw(st.integers(lo, hi)) for lo, hi in zip(spec.raw_min, spec.raw_max, strict=True))


@pytest.mark.parametrize("name", sorted(DOC_TABLE))
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_struct_equals_cantools_codec(name: str, data) -> None:
    spec = FRAMES[name]
    values = data.draw(raw_values(name))
    msg = DATABASE.get_message_by_name(name)
    buf = bytearray(spec.dlc)
    spec.struct.pack_into(buf, 0, *spec.to_slots(values))
    ref = msg.encode(dict(zip(spec.signal_names, values, strict=True)), scaling=False)
    assert bytes(buf) == bytes(ref)
    assert spec.from_slots(spec.struct.unpack_from(ref)) == values
    raw = msg.decode(bytes(buf), scaling=False, decode_choices=False)
    assert tuple(raw[n] for n in spec.signal_names) == values
    si = decode_message(spec.frame_id, buf)
    for n, v, scale in zip(spec.signal_names, values, spec.scales, strict=True):
        assert si[n] == pytest.approx(v * scale, rel=1e-12, abs=0)


@pytest.mark.parametrize("name", sorted(DOC_TABLE))
@settings(max_examples=60, deadline=None)
@given(payload=st.binary(min_size=8, max_size=8))
def test_any_payload_decodes_with_cantools(name: str, payload: bytes) -> None:
    spec = FRAMES[name]
    si = decode_message(spec.frame_id, payload)
    raw = spec.from_slots(spec.struct.unpack_from(payload))
    for n, v, scale in zip(spec.signal_names, raw, spec.scales, strict=True):
        assert si[n] == pytest.approx(v * scale, rel=1e-12, abs=0)


def test_encode_message_si_round_trip() -> None:
    data = encode_message("SpeedFeedback", {"Seq": 7, "Speed": 73.3, "Angle": math.pi})
    seq, w_q16, th = frames.SPEED_FEEDBACK.struct.unpack_from(data)
    assert seq == 7 and w_q16 == round(73.3 * 65536) and th == 32768


@pytest.mark.parametrize(
    ("old", "new", "why"),
    [
        (" SG_ Mac : 32|32@1+", " SG_ Mac : 36|24@1+", "byte boundary"),
        (" SG_ Speed : 16|32@1-", " SG_ Speed : 23|32@0-", "big-endian"),
        (" SG_ Angle : 48|16@1+", " SG_ Angle : 48|12@1+", "8/16/24/32/64"),
        (" SG_ Angle : 48|16@1+", " SG_ Angle : 40|16@1+", "overlap"),
    ],
)
def test_non_byte_aligned_dbc_fails_loudly(tmp_path: Path, old: str, new: str, why: str) -> None:
    text = frames.DBC_PATH.read_text()
    assert old in text
    bad = tmp_path / "bad.dbc"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(DbcLayoutError, match=why):
        load_frames(bad)


@settings(max_examples=500, deadline=None)
@given(k=st.integers(-(2**40), 2**40), back=st.integers(-32768, 32767))
def test_seq_unwrap_recovers_k(k: int, back: int) -> None:
    assert seq_unwrap(k - back, k & 0xFFFF) == k
    assert frames.seq16(k) == k & 0xFFFF


def test_states_commands_faults_and_flags_mean_what_the_dbc_says() -> None:
    """Every enumeration equals its signals' value tables, read here by cantools itself."""
    db = cantools.database.load_file(str(frames.DBC_PATH))
    assert frames.ENUM_SIGNALS  # every enumeration is tied to the signals it describes
    for kind, signals in frames.ENUM_SIGNALS.items():
        for frame, signal in signals:
            choices = db.get_message_by_name(frame).get_signal_by_name(signal).choices
            assert {int(v): str(n) for v, n in choices.items()} == {m.value: m.name.lower() for m in kind}
    # and the same words reach the people: the viz legend and the event texts, the docs
    from telemetry.signals import signal as declared
    from viz.derived import DRIVE_STATES

    assert {m.value: m.name.lower() for m in frames.NodeState} == DRIVE_STATES
    assert declared("plant", "drive_state").note == " ".join(f"{m.value} {m.name.lower()}" for m in frames.NodeState)
    doc = (frames.DBC_PATH.parents[1] / "docs" / "interfaces.md").read_text()
    assert "Node states: " + ", ".join(f"{m.value} {m.name.lower()}" for m in frames.NodeState) in doc


def test_a_dbc_whose_value_table_drifts_from_the_code_is_refused(tmp_path: Path) -> None:
    text = frames.DBC_PATH.read_text()
    old = 'VAL_ 1793 State 0 "init" 1 "ready" 2 "running" 3 "safe" 4 "fault" 5 "stopped" ;'
    assert old in text
    bad = tmp_path / "drift.dbc"
    bad.write_text(text.replace(old, old.replace('4 "fault"', '4 "disabled"'), 1))
    db, _ = load_frames(bad)
    with pytest.raises(DbcLayoutError, match=r"PlantStatus\.State"):
        frames.check_enums(db)
