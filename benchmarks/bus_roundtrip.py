"""Round-trip latency and loss of a paced 10 kHz ping-pong between two real processes.

For each transport the "plant" (this process) sends a SpeedFeedback frame with Seq k at
T0 + k·Ts (Ts = 100 µs; late slots are skipped, not queued, as the plant does) and, between
slots, receives the "controller" process's CurrentCommand answers (same Seq).  Figures:
round-trip time p50 / p99 / max (send → answer back in this process, through python-can's
send() and recv()), pings left unanswered (loss), answers later than one period (they would
miss the tick deadline), skipped slots.

Cases: ``unixcan`` unpinned, ``unixcan`` with both processes pinned to one CPU. (python-can's
``udp_multicast`` is not a case: its frames go to a multicast group on the host's network, and a
benchmark here talks only to what it starts on this machine.)

    .venv/bin/python benchmarks/bus_roundtrip.py [--seconds 3] [--rate 10000] [--cases a,b,c]
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import subprocess
import sys
import time
import uuid

import can
import numpy as np

from canbus.bus import refresh_peers
from canbus.frames import CURRENT_COMMAND, SPEED_FEEDBACK, seq_unwrap
from canbus.unixcan import channel_folder

PING = SPEED_FEEDBACK.frame_id
PONG = CURRENT_COMMAND.frame_id
STOP = 0x7FF


def _tight_timer_slack() -> None:
    """Ask for 1 µs timer slack (default 50 µs) so select() timeouts wake on time."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(29, 1000, 0, 0, 0)  # PR_SET_TIMERSLACK


def _open(interface: str, channel: str) -> can.BusABC:
    return can.Bus(interface=interface, channel=channel)


def pong_main(interface: str, channel: str, cpu: int) -> int:
    """The 'controller': answer each ping with a pong of the same Seq until STOP."""
    if cpu >= 0:
        os.sched_setaffinity(0, {cpu})
    _tight_timer_slack()
    bus = _open(interface, channel)
    print("READY", flush=True)
    pack = CURRENT_COMMAND.struct.pack
    unpack = SPEED_FEEDBACK.struct.unpack_from
    try:
        while True:
            msg = bus.recv(30.0)
            if msg is None or msg.arbitration_id == STOP:
                break
            if msg.arbitration_id != PING:
                continue
            seq = unpack(msg.data)[0]
            bus.send(can.Message(arbitration_id=PONG, is_extended_id=False, data=pack(seq, 0, 0, 0, 0)))  # Seq; IqRef and Mac 0
    finally:
        bus.shutdown()
    return 0


def run_case(name: str, interface: str, channel: str, cpu: int, seconds: float, rate: float) -> dict:
    """Run one ping-pong case; returns its figures (or {'error': ...})."""
    proc = subprocess.Popen(
        [sys.executable, __file__, "--pong", "--interface", interface, "--channel", channel,
         "--cpu", str(cpu)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    line = proc.stdout.readline().strip() if proc.stdout else ""
    if line != "READY":
        proc.kill()
        err = (proc.stderr.read() if proc.stderr else "").strip().splitlines()
        return {"case": name, "error": (err[-1] if err else line) or "peer did not start"}
    old_aff = os.sched_getaffinity(0)
    if cpu >= 0:
        os.sched_setaffinity(0, {cpu})
    try:
        bus = _open(interface, channel)
    except Exception as exc:
        proc.kill()
        os.sched_setaffinity(0, old_aff)
        return {"case": name, "error": f"{type(exc).__name__}: {exc}"}
    pack = SPEED_FEEDBACK.struct.pack
    unpack = CURRENT_COMMAND.struct.unpack_from
    ns = time.perf_counter_ns
    try:
        refresh_peers(bus)
        # warm-up: until one answer comes back (peer discovery, caches)
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end:
            bus.send(can.Message(arbitration_id=PING, is_extended_id=False, data=pack(0xFFFF, 0, 0)))
            m = bus.recv(0.01)
            if m is not None and m.arbitration_id == PONG:
                break
        while bus.recv(0.02) is not None:
            pass
        n_slots = int(seconds * rate)
        period = round(1e9 / rate)
        t_sent = np.full(n_slots, -1, dtype=np.int64)
        rtt = np.full(n_slots, -1, dtype=np.int64)
        skipped = 0
        last_k = -1
        t0 = ns() + 2_000_000
        k = 0
        while k < n_slots:
            slot = t0 + k * period
            now = ns()
            while now < slot:  # receive answers until this slot starts
                m = bus.recv((slot - now) * 1e-9)
                now = ns()
                if m is not None and m.arbitration_id == PONG:
                    j = seq_unwrap(last_k, unpack(m.data)[0])
                    if 0 <= j < n_slots and rtt[j] < 0 and t_sent[j] >= 0:
                        rtt[j] = now - t_sent[j]
            late = (now - slot) // period
            if late > 0:  # missed whole periods: skip them, as the plant does
                skipped += int(late)
                k += int(late)
                if k >= n_slots:
                    break
            t_sent[k] = ns()
            bus.send(can.Message(arbitration_id=PING, is_extended_id=False, data=pack(k & 0xFFFF, k, 0)))
            last_k = k
            k += 1
        t_drain = time.monotonic() + 0.1
        while time.monotonic() < t_drain:
            m = bus.recv(0.02)
            if m is not None and m.arbitration_id == PONG:
                j = seq_unwrap(last_k, unpack(m.data)[0])
                if 0 <= j < n_slots and rtt[j] < 0 and t_sent[j] >= 0:
                    rtt[j] = ns() - t_sent[j]
        bus.send(can.Message(arbitration_id=STOP, is_extended_id=False, data=b""))
        dropped = getattr(bus, "tx_dropped", 0)
    finally:
        bus.shutdown()
        os.sched_setaffinity(0, old_aff)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
    sent = int((t_sent >= 0).sum())
    ok = rtt[rtt >= 0] / 1e3  # µs
    return {
        "case": name,
        "sent": sent,
        "answered": len(ok),
        "lost": sent - len(ok),
        "late": int((ok > 1e6 / rate).sum()),
        "skipped": skipped,
        "p50": float(np.percentile(ok, 50)) if len(ok) else float("nan"),
        "p99": float(np.percentile(ok, 99)) if len(ok) else float("nan"),
        "max": float(ok.max()) if len(ok) else float("nan"),
        "tx_dropped": dropped,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each case (s)")
    ap.add_argument("--rate", type=float, default=10_000.0, help="ping rate (Hz)")
    ap.add_argument("--cases", default="unixcan,unixcan_pinned")
    ap.add_argument("--pin-cpu", type=int, default=None, help="CPU of the pinned case (default: lowest allowed)")
    ap.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--interface", help=argparse.SUPPRESS)
    ap.add_argument("--channel", help=argparse.SUPPRESS)
    ap.add_argument("--cpu", type=int, default=-1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.pong:
        return pong_main(args.interface, args.channel, args.cpu)
    _tight_timer_slack()
    cpu = min(os.sched_getaffinity(0)) if args.pin_cpu is None else args.pin_cpu
    chan = f"bench-{uuid.uuid4().hex[:8]}"
    table = {
        "unixcan": ("unixcan", chan, -1),
        "unixcan_pinned": ("unixcan", chan + "p", cpu),
    }
    rows = []
    for case in args.cases.split(","):
        interface, channel, pin = table[case]
        label = case + (f" (both on CPU {pin})" if pin >= 0 else "")
        rows.append(run_case(label, interface, channel, pin, args.seconds, args.rate))
        if interface == "unixcan":
            with contextlib.suppress(OSError):
                os.rmdir(channel_folder(channel))
    period_us = 1e6 / args.rate
    print(f"\nping-pong at {args.rate:.0f} Hz for {args.seconds:g} s per case, round trip through "
          f"python-can send()/recv() between two processes ({os.cpu_count()} CPUs)\n")
    hdr = (f"{'case':34s} {'sent':>7s} {'lost':>6s} {'loss%':>6s} {'>' + f'{period_us:.0f}us%':>7s} "
           f"{'skip':>6s} {'p50 us':>8s} {'p99 us':>8s} {'max us':>9s}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        if "error" in r:
            print(f"{r['case']:34s} unavailable: {r['error']}")
            continue
        s = max(r["sent"], 1)
        print(f"{r['case']:34s} {r['sent']:7d} {r['lost']:6d} {100 * r['lost'] / s:6.2f} "
              f"{100 * r['late'] / s:7.2f} {r['skipped']:6d} {r['p50']:8.1f} {r['p99']:8.1f} {r['max']:9.1f}")
    print("\nlost: pings never answered (incl. unixcan sends refused with EAGAIN); "
          f">{period_us:.0f}us: answered after one period (a late command); skip: slots the pinger missed.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
