"""What the run key's MAC costs per frame (canbus/auth.py), beside what sending that frame costs
anyway.

Cases, each the median over ``--repeats`` timings of ``--n`` calls, in ns per frame:

- ``pack``: packing one status frame (``struct.pack_into``), the work every heartbeat does;
- ``pack + sign``: the sender's side with the MAC (BLAKE2s of 6 bytes, keyed);
- ``accept``: the receiver's check of a valid frame (MAC and counter);
- ``accept forged``: the check of a frame whose MAC is wrong (what a flood costs a node);
- ``send``: one python-can ``send`` of that frame on a unixcan channel with one listener, the
  frame's own floor;
- the same for CurrentCommand: ``command pack`` (no key), ``command pack + sign`` (BLAKE2s, 3-byte
  digest, over ID, tick index and IqRef), ``command accept`` and ``command accept forged``.

The status frames are 10 per second per node (RunControl a handful per run): their share of a
second is ``pack + sign`` × 20 frames. A command goes out every 100 µs tick: the controller signs
it and the plant checks it inside their ticks, so its MAC is a share of each tick's budget.

    .venv/bin/python benchmarks/frame_auth.py [--n 20000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
import uuid

import can

from canbus import frames
from canbus.auth import CommandGuard, StatusGuard, new_run_key, pack_command, sign


def _median_ns(fn, n: int, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn(n)
        out.append((time.perf_counter_ns() - t0) / n)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    key_hex = new_run_key()
    key = bytes.fromhex(key_hex)
    spec = frames.PLANT_STATUS
    fid = spec.frame_id
    data = bytearray(8)

    def pack(n: int) -> None:
        for i in range(n):
            spec.struct.pack_into(data, 0, 2, 0, i & 0xFF, 0, 0)

    def pack_sign(n: int) -> None:
        for i in range(n):
            spec.struct.pack_into(data, 0, 2, 0, i & 0xFF, 0, 0)
            sign(data, key, fid)

    signed = []
    for i in range(256):
        d = bytearray(8)
        spec.struct.pack_into(d, 0, 2, 0, i, 0, 0)
        sign(d, key, fid)
        signed.append(bytes(d))
    forged = bytes(8)

    def accept(n: int) -> None:
        g = StatusGuard(fid, key_hex)
        for i in range(n):
            g.accept(signed[i & 0xFF], 8)

    def accept_forged(n: int) -> None:
        g = StatusGuard(fid, key_hex)
        for _ in range(n):
            g.accept(forged, 8)

    def command_pack(n: int) -> None:
        for i in range(n):
            pack_command(data, None, i, i & 0x7FFFFF)

    def command_pack_sign(n: int) -> None:
        for i in range(n):
            pack_command(data, key, i, i & 0x7FFFFF)

    commands = []
    for i in range(256):
        d = bytearray(8)
        pack_command(d, key, i, -i * 1000)
        commands.append(bytes(d))

    def command_accept(n: int) -> None:
        g = CommandGuard(key_hex)
        for i in range(n):
            g.accept(commands[i & 0xFF], i & 0xFF)

    def command_accept_forged(n: int) -> None:
        g = CommandGuard(key_hex)
        for i in range(n):
            g.accept(forged, i)

    ch = f"auth-bench-{uuid.uuid4().hex[:8]}"
    with can.Bus(interface="unixcan", channel=ch) as tx, can.Bus(interface="unixcan", channel=ch) as rx:
        msg = can.Message(arbitration_id=fid, is_extended_id=False, data=signed[0])

        def send(n: int) -> None:
            for i in range(n):
                tx.send(msg)
                if i % 256 == 255:
                    while rx.recv(0.0) is not None:
                        pass

        rows = [("pack", pack), ("pack + sign", pack_sign), ("accept", accept), ("accept forged", accept_forged),
                ("send (unixcan, one listener)", send), ("command pack", command_pack),
                ("command pack + sign", command_pack_sign), ("command accept", command_accept),
                ("command accept forged", command_accept_forged)]  # fmt: skip
        res = {name: _median_ns(fn, args.n, args.repeats) for name, fn in rows}
    print(f"{'case':32s} {'ns/frame':>10s}")
    for name, ns in res.items():
        print(f"{name:32s} {ns:10.0f}")
    mac_ns = res["pack + sign"] - res["pack"]
    print(f"\nthe MAC: {mac_ns:.0f} ns per signed frame, {res['accept']:.0f} ns per check; "
          f"{100 * mac_ns / res['send (unixcan, one listener)']:.0f} % of a send; at 20 status frames a second "
          f"{20 * (mac_ns + res['accept']) / 1e3:.1f} µs per second of run ({20 * (mac_ns + res['accept']) / 1e7:.5f} % of a CPU)")  # fmt: skip
    cmd_ns = res["command pack + sign"] - res["command pack"]
    print(f"a command's MAC: {cmd_ns:.0f} ns to sign (the controller), {res['command accept']:.0f} ns to check (the plant); "
          f"{cmd_ns / 1e3:.1f} and {res['command accept'] / 1e3:.1f} % of a 100 µs tick")  # fmt: skip


if __name__ == "__main__":
    main()
