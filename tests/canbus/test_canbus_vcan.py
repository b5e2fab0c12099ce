"""A real round trip over python-can's socketcan on vcan0 between two processes, decoded with the DBC.

Runs only where vcan0 exists: ``bash scripts/vcan-guest.sh run .venv/bin/python -m pytest -m vcan
tests/canbus -q`` (a qemu guest; this host's kernel has no CAN).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import can
import pytest

from canbus.bus import open_bus
from canbus.frames import CURRENT_COMMAND, SPEED_FEEDBACK, decode_message
from tests.canbus.peer import PEER_KEY

pytestmark = [
    pytest.mark.vcan,
    pytest.mark.skipif(not Path("/sys/class/net/vcan0").exists(), reason="needs SocketCAN vcan0"),
]


def test_socketcan_vcan0_round_trip_between_processes_decoded_with_dbc(spawn) -> None:
    n = 40
    peer = spawn("--interface", "socketcan", "--channel", "vcan0", "--role", "controller",
                 "--count", str(n), "--timeout", "120", ready_timeout=180.0)
    bus = open_bus()  # default: socketcan/vcan0 because vcan0 is up
    try:
        assert bus.channel_info.startswith("socketcan") or "vcan0" in bus.channel_info
        for k in range(n):
            speed = (k - 20) * 3.25  # rad/s
            theta = (0.1 * k) % (2 * math.pi)
            theta_u16 = round(theta * 65536 / (2 * math.pi)) & 0xFFFF
            data = SPEED_FEEDBACK.struct.pack(k, round(speed * 65536), theta_u16)
            bus.send(can.Message(arbitration_id=SPEED_FEEDBACK.frame_id, is_extended_id=False, data=data))
            while True:
                reply = bus.recv(60.0)
                assert reply is not None, f"no answer to frame {k}"
                if reply.arbitration_id == CURRENT_COMMAND.frame_id:
                    break
            si = decode_message(reply.arbitration_id, reply.data)
            assert si["Seq"] == k
            assert si["IqRef"] == pytest.approx(-speed / 2, abs=2**-16)
            # the Mac, recomputed with hashlib from the DBC's description: ID, the full k, IqRef's bytes
            body = CURRENT_COMMAND.frame_id.to_bytes(2, "little") + k.to_bytes(4, "little") + bytes(reply.data[2:5])
            assert si["Mac"] == int.from_bytes(hashlib.blake2s(body, key=PEER_KEY, digest_size=3).digest(), "little")
    finally:
        bus.shutdown()
    got = peer.result(timeout=120)["frames"]
    assert len(got) == n
    for k, f in enumerate(got):
        assert f[0] == SPEED_FEEDBACK.frame_id and decode_message(f[0], bytes.fromhex(f[6]))["Seq"] == k
