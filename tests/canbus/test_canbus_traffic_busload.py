"""traffic_log.py and busload.py against python-can's readers, cantools and hand-computed figures."""

from __future__ import annotations

import math
from pathlib import Path

import can
import numpy as np
import pytest

from canbus.busload import bus_load, classical_frame_bits, fd_frame_bits, frame_time_s
from canbus.frames import CURRENT_COMMAND, DATABASE, SPEED_FEEDBACK, decode_message
from canbus.traffic_log import FRAME_DTYPE, read_traffic, write_traffic

T0_WALL = 1_765_600_000.0


def _traffic(n: int = 300) -> np.ndarray:
    """A plant's view of a short run: speed feedback sent, current commands received."""
    fr = np.zeros(2 * n + 1, dtype=FRAME_DTYPE)
    for k in range(n):
        t = k * 1e-4
        fr[2 * k] = (t, SPEED_FEEDBACK.frame_id, 8,
                     tuple(SPEED_FEEDBACK.struct.pack(k, 65536 * k - 70000, (1000 * k) & 0xFFFF)), 0)
        fr[2 * k + 1] = (t + 3.7e-5, CURRENT_COMMAND.frame_id, 8,
                         tuple(CURRENT_COMMAND.struct.pack(*CURRENT_COMMAND.to_slots((k, -3000 * k, k & 0xFF)))), 1)
    fr[-1] = (n * 1e-4, 0x101, 3, (1, 2, 3, 0, 0, 0, 0, 0), 1)  # an unknown-ID, short frame
    return fr


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_write_read_back_with_python_can_and_decode_with_cantools(tmp_path: Path, suffix: str) -> None:
    frames = _traffic()
    path = tmp_path / f"bus{suffix}"
    assert write_traffic(path, frames, t0_wall=T0_WALL, channel=0) == len(frames)
    msgs = list(can.LogReader(str(path)))
    assert len(msgs) == len(frames)
    t_back = np.array([m.timestamp for m in msgs])
    if suffix == ".asc":  # ASC stores times relative to the start of the measurement
        t_back = t_back - t_back[0] + T0_WALL + frames["t"][0]
    assert np.allclose(t_back - T0_WALL, frames["t"], atol=2e-6, rtol=0)
    for m, f in zip(msgs, frames, strict=True):
        assert m.arbitration_id == f["id"] and not m.is_extended_id
        assert m.dlc == f["dlc"] and bytes(m.data) == bytes(f["data"][: f["dlc"]])
        assert m.is_rx == bool(f["rx"])
        if suffix != ".log":
            assert m.channel in (0, 1)  # BLF/ASC store channel 1; python-can may give 0-based back
        if m.arbitration_id in (SPEED_FEEDBACK.frame_id, CURRENT_COMMAND.frame_id):
            si = DATABASE.decode_message(m.arbitration_id, bytes(m.data), decode_choices=False)
            assert si == decode_message(int(f["id"]), bytes(f["data"]))
    k = 123
    si = DATABASE.decode_message(msgs[2 * k].arbitration_id, bytes(msgs[2 * k].data))
    assert si["Seq"] == k and si["Speed"] == pytest.approx(k - 70000 / 65536, abs=0)


def test_read_traffic_round_trip(tmp_path: Path) -> None:
    frames = _traffic(50)
    write_traffic(tmp_path / "x.blf", frames, t0_wall=T0_WALL)
    back = read_traffic(tmp_path / "x.blf", t0_wall=T0_WALL)
    for name in ("id", "dlc", "data", "rx"):
        assert np.array_equal(back[name], frames[name])


def test_bad_suffix_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"suffix must be one of \.blf, \.asc, \.log"):
        write_traffic(tmp_path / "x.csv", _traffic(2))


def test_classical_frame_bits_hand_computed() -> None:
    assert classical_frame_bits(8) == 135 and classical_frame_bits(8, stuffing=False) == 111
    assert classical_frame_bits(0) == 47 + (34 - 1) // 4 == 55
    assert classical_frame_bits(8, extended=True) == 67 + 64 + (54 + 64 - 1) // 4 == 160
    assert frame_time_s(8) == pytest.approx(135e-6)


def test_fd_frame_bits_hand_computed() -> None:
    # 8 bytes: arbitration 17 + 4 stuff + 13 = 34; data 5 + 64 + (21 - 4) + 4 + 17 + 6 = 113
    assert fd_frame_bits(8) == (34, 113)
    # 64 bytes: data 5 + 512 + (floor(533/4) - 4) + 4 + 21 + 7 = 678
    assert fd_frame_bits(64) == (34, 678)
    assert fd_frame_bits(9) == fd_frame_bits(12)  # rounded up to a valid FD length
    assert frame_time_s(8, fd=True, bitrate=1e6, data_bitrate=5e6) == pytest.approx(34e-6 + 113 / 5e6)


def test_bus_load_of_the_10khz_exchange() -> None:
    d = 2.0
    counts = {0x100: 20000, 0x110: 20000, 0x120: 20000, 0x701: 20, 0x702: 20}
    dlcs = dict.fromkeys(counts, 8)
    r = bus_load(counts, dlcs, d)
    want = (60000 * 135 + 40 * 135) / d  # bits/s, all 8-byte standard frames
    assert r["bits_per_s"] == pytest.approx(want) and r["load"] == pytest.approx(want / 1e6)
    assert r["overloaded"] and r["load_percent"] == pytest.approx(405.27)
    assert r["per_id"][0x110]["frames_per_s"] == 10000 and r["per_id"][0x110]["bits_per_frame"] == 135
    fd = bus_load(counts, dlcs, d, bitrate=1e6, fd=True, data_bitrate=8e6)
    # arbitration at 1 Mbit/s alone is 34 us per frame: three frames per 100 us tick do not fit FD either
    assert fd["load"] == pytest.approx(30020 * (34e-6 + 113 / 8e6)) and fd["overloaded"]
    r2 = bus_load({0x110: 1000}, {0x110: 8}, 1.0, stuffing=False)
    assert r2["load"] == pytest.approx(0.111) and not r2["overloaded"]
    assert math.isclose(r2["per_id"][0x110]["frame_time_s"], 111e-6)
