"""A bus node in its own OS process, driven by the canbus tests (not a test module itself).

    python peer.py --interface unixcan --channel C --role recv|echo|stall|controller [options]

Prints ``READY`` once its bus is open, then one JSON line with what it saw at the end:
``{"frames": [[id, ext, rtr, err, fd, dlc, data_hex, is_rx], ...], "stats": {...}}``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import can

from canbus.auth import pack_command
from canbus.frames import CURRENT_COMMAND, SPEED_FEEDBACK

ACK_IDS = 0x7F0
PEER_KEY = bytes(range(16))  # the controller role's run key: tests check its commands' MACs with it


def _frame(msg: can.Message) -> list:
    return [
        msg.arbitration_id,
        int(msg.is_extended_id),
        int(msg.is_remote_frame),
        int(msg.is_error_frame),
        int(msg.is_fd),
        msg.dlc,
        bytes(msg.data).hex(),
        int(msg.is_rx),
    ]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--interface", default="unixcan")
    ap.add_argument("--channel", required=True)
    ap.add_argument("--role", choices=("recv", "echo", "stall", "controller"), required=True)
    ap.add_argument("--count", type=int, default=1, help="frames to receive before finishing")
    ap.add_argument("--timeout", type=float, default=10.0, help="give up after this many seconds")
    ap.add_argument("--ack-every", type=int, default=0, help="recv: send an ack frame every N frames")
    ap.add_argument("--ack-id", type=lambda s: int(s, 0), default=0x7F0)
    ap.add_argument("--stall", type=float, default=0.5, help="stall: seconds without reading")
    ap.add_argument("--fd", action="store_true")
    ap.add_argument("--cpu", type=int, default=-1, help="pin to this CPU")
    args = ap.parse_args()
    if args.cpu >= 0:
        os.sched_setaffinity(0, {args.cpu})

    bus = can.Bus(interface=args.interface, channel=args.channel, fd=args.fd)
    print("READY", flush=True)
    frames: list[list] = []
    deadline = time.monotonic() + args.timeout
    if args.role == "stall":
        time.sleep(args.stall)
        while (msg := bus.recv(0.2)) is not None:
            frames.append(_frame(msg))
    else:
        while len(frames) < args.count and (left := deadline - time.monotonic()) > 0:
            msg = bus.recv(left)
            if msg is None:
                break
            if not msg.is_extended_id and msg.arbitration_id >= ACK_IDS:
                continue  # another receiver's ack (ids 0x7F0-0x7FF are reserved for acks)
            frames.append(_frame(msg))
            if args.role == "controller":
                # answer SpeedFeedback(k) with CurrentCommand(k, iq* = -speed / 2), signed with PEER_KEY
                if msg.arbitration_id == SPEED_FEEDBACK.frame_id:
                    seq, w_q16, _theta = SPEED_FEEDBACK.struct.unpack_from(msg.data)
                    data = bytearray(CURRENT_COMMAND.dlc)
                    pack_command(data, PEER_KEY, seq, -(w_q16 // 2))
                    bus.send(can.Message(arbitration_id=CURRENT_COMMAND.frame_id, is_extended_id=False, data=data))
            elif args.role == "echo":
                bus.send(
                    can.Message(
                        arbitration_id=msg.arbitration_id + 1,
                        is_extended_id=msg.is_extended_id,
                        data=msg.data,
                    )
                )
            elif args.ack_every and len(frames) % args.ack_every == 0:
                bus.send(
                    can.Message(
                        arbitration_id=args.ack_id,
                        is_extended_id=False,
                        data=len(frames).to_bytes(4, "little"),
                    )
                )
    stats = dict(getattr(bus, "stats", {}))
    bus.shutdown()
    print(json.dumps({"frames": frames, "stats": stats}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
