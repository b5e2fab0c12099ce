"""What one unixcan ``send`` costs a real-time node: one 8-byte frame to one peer that drains,
with ``send_wait=0`` (the pair's setting), against another version of canbus/unixcan/bus.py
loaded beside it in the same process, blocks alternated so both see the same machine.

    git show <rev>:canbus/unixcan/bus.py > /tmp/bus_before.py
    .venv/bin/python benchmarks/unixcan_send.py --before /tmp/bus_before.py [--n 20000] [--blocks 6]

Prints the median over blocks of each block's median send time, in ns.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import statistics
import time
import uuid

import can

from canbus.unixcan import bus as this_tree

MSG = can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(8))


def block(cls: type, n: int) -> float:
    """Median ns of ``n`` sends from a real-time bus of ``cls`` to a peer that drains each one."""
    ch = f"send-cost-{uuid.uuid4().hex[:6]}"
    kw = {"send_wait": 0.0} if "send_wait" in inspect.signature(cls.__init__).parameters else {}
    with cls(ch, **kw) as tx, cls(ch) as rx:
        ts = []
        for _ in range(n):
            t0 = time.perf_counter_ns()
            tx.send(MSG)
            ts.append(time.perf_counter_ns() - t0)
            rx.recv(0.0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="another version of canbus/unixcan/bus.py")
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--blocks", type=int, default=6)
    a = ap.parse_args()
    spec = importlib.util.spec_from_file_location("canbus.unixcan.bus_before", a.before)
    before = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(before)
    res: dict[str, list[float]] = {"before": [], "this tree": []}
    for _ in range(a.blocks):
        res["before"].append(block(before.UnixCanBus, a.n))
        res["this tree"].append(block(this_tree.UnixCanBus, a.n))
    for k, v in res.items():
        print(f"{k:>9}: {statistics.median(v):7.0f} ns median ({', '.join(f'{x:.0f}' for x in v)})")


if __name__ == "__main__":
    main()
