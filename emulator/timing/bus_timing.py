"""Round trips on a python-can channel between two real processes (the bus stage of ``pmsm-hil
timing``): this process sends a SpeedFeedback frame with Seq k, the peer answers with a
CurrentCommand of the same Seq, and the round trip is measured send → answer in this process,
through python-can's send() and recv().

Two modes: ``paced`` sends at T0 + k·period (late slots are skipped, not queued, as the plant
does): the loop's rate; ``flood`` sends the next ping as soon as the answer arrives (or after a
timeout): the most the channel and the two processes carry. Figures: sent, answered, lost (never
answered), late (answered after one period: a late command), the round-trip histogram (1 µs
bins) and percentiles, and the bus load the traffic would put on a classical CAN bus.

Both ends are pinned (where CPUs are given) and poll the bus without blocking (SCHED_OTHER: a
SCHED_FIFO poll would be RT-throttled), so the round trip is the transport's and python-can's,
not a wake-up's. Run the peer as ``python -m emulator.timing.bus_timing --pong --interface I
--channel C``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from typing import Any

import can
import numpy as np

from canbus.bus import refresh_peers
from canbus.busload import classical_frame_bits
from canbus.frames import CURRENT_COMMAND, SPEED_FEEDBACK, seq_unwrap
from emulator.analysis.timing_stats import histogram, summary
from emulator.runtime.lifeline import die_with_parent
from emulator.runtime.realtime import configure_process

PING = SPEED_FEEDBACK.frame_id
PONG = CURRENT_COMMAND.frame_id
STOP = 0x7FF
READY = "READY"
FLOOD_TIMEOUT_S = 0.01  # a ping unanswered this long counts as lost and the next one goes


class BusTimingError(RuntimeError):
    """The channel or the peer could not be used; ``str()`` is one line."""


IDLE_S = 30.0  # the peer gives up after this long without a frame


def pong_main(interface: str, channel: str, cpu: int | None) -> int:
    """The peer: answer each ping with a pong of the same Seq until STOP (or 30 s of silence),
    polling the bus without blocking, so that its wake-up is not part of the round trip."""
    configure_process(cpu=cpu, fifo_priority=None, freeze_gc=False, lock_memory=False)
    bus = can.Bus(interface=interface, channel=channel)
    print(READY, flush=True)
    pack = CURRENT_COMMAND.struct.pack
    unpack = SPEED_FEEDBACK.struct.unpack_from
    answer = can.Message(arbitration_id=PONG, is_extended_id=False, data=bytes(CURRENT_COMMAND.dlc))
    recv, mono = bus.recv, time.monotonic
    try:
        last = mono()
        while True:
            msg = recv(0.0)
            if msg is None:
                if mono() - last > IDLE_S:
                    break
                continue
            last = mono()
            if msg.arbitration_id == STOP:
                break
            if msg.arbitration_id != PING:
                continue
            answer.data = bytearray(pack(unpack(msg.data)[0], 0, 0, 0, 0))  # Seq; IqRef and Mac 0
            try:
                bus.send(answer)
            except can.CanError:
                pass  # counted as lost by the pinger
    finally:
        bus.shutdown()
    return 0


def _start_peer(interface: str, channel: str, cpu: int | None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "emulator.timing.bus_timing", "--pong", "--interface", interface,
           "--channel", channel] + (["--cpu", str(cpu)] if cpu is not None else [])  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=die_with_parent())  # a killed caller takes it along  # fmt: skip
    line = proc.stdout.readline().strip() if proc.stdout else ""
    if line != READY:
        proc.kill()
        err = (proc.stderr.read() if proc.stderr else "").strip().splitlines()
        raise BusTimingError(f"--interface {interface} --channel {channel}: the peer could not open the bus "
                             f"({(err[-1] if err else line) or 'no answer'})")  # fmt: skip
    return proc


def ping_pong(interface: str, channel: str, seconds: float, period_us: float, mode: str = "paced",
              cpu: int | None = None, peer_cpu: int | None = None) -> dict[str, Any]:  # fmt: skip
    """One ping-pong run; its figures (see the module doc). Raises BusTimingError."""
    proc = _start_peer(interface, channel, peer_cpu)
    old_aff = os.sched_getaffinity(0)
    try:
        if cpu is not None:
            os.sched_setaffinity(0, {cpu})
        try:
            bus = can.Bus(interface=interface, channel=channel)
        except (can.CanError, OSError, ValueError) as exc:
            raise BusTimingError(f"--interface {interface} --channel {channel}: cannot open the bus ({exc})") from None
        try:
            refresh_peers(bus)
            _warm_up(bus)
            res = _paced(bus, seconds, period_us) if mode == "paced" else _flood(bus, seconds)
            bus.send(can.Message(arbitration_id=STOP, is_extended_id=False, data=b""))
            res["tx_dropped"] = int(getattr(bus, "tx_dropped", 0) or 0)
        finally:
            bus.shutdown()
    finally:
        os.sched_setaffinity(0, old_aff)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    bits = classical_frame_bits(SPEED_FEEDBACK.dlc) + classical_frame_bits(CURRENT_COMMAND.dlc)
    # the load at the loop's rate (paced) or at the rate reached (flood)
    rate = 1e6 / period_us if mode == "paced" else (res["sent"] / res["elapsed_s"] if res["elapsed_s"] else 0.0)
    res.update(mode=mode, interface=interface, channel=channel, period_us=period_us, seconds=seconds,
               frames_per_s=2.0 * rate, bus_load_1mbit_pct=100.0 * rate * bits / 1e6)  # fmt: skip
    return res


def _ping(k: int) -> can.Message:
    return can.Message(arbitration_id=PING, is_extended_id=False, data=SPEED_FEEDBACK.struct.pack(k & 0xFFFF, k, 0))


def _warm_up(bus: can.BusABC) -> None:
    """Until one answer comes back (peer discovery, caches), then drain."""
    t_end = time.monotonic() + 5.0
    while time.monotonic() < t_end:
        bus.send(_ping(0xFFFF))
        m = bus.recv(0.01)
        if m is not None and m.arbitration_id == PONG:
            break
    else:
        raise BusTimingError("the peer never answered (is the channel shared by both processes?)")
    while bus.recv(0.02) is not None:
        pass


def _figures(t_sent: np.ndarray, rtt: np.ndarray, period_us: float, skipped: int, elapsed_s: float) -> dict[str, Any]:
    sent_mask = t_sent >= 0
    ok = rtt[rtt >= 0] / 1e3
    return {
        "sent": int(sent_mask.sum()),
        "answered": int(len(ok)),
        "lost": int(sent_mask.sum() - len(ok)),
        "late": int((ok > period_us).sum()),
        "skipped": int(skipped),
        "elapsed_s": elapsed_s,
        "rtt_us": {**summary(ok), "histogram": histogram(ok, np.arange(len(ok)))},
    }


def _paced(bus: can.BusABC, seconds: float, period_us: float) -> dict[str, Any]:
    unpack = CURRENT_COMMAND.struct.unpack_from
    ns = time.perf_counter_ns
    n = int(seconds * 1e6 / period_us)
    period = round(period_us * 1000)
    t_sent = np.full(n, -1, dtype=np.int64)
    rtt = np.full(n, -1, dtype=np.int64)
    skipped, last_k, k = 0, -1, 0
    t0 = ns() + 2_000_000

    def take(m: can.Message | None, now: int) -> None:
        if m is not None and m.arbitration_id == PONG:
            j = seq_unwrap(last_k, unpack(m.data)[0])
            if 0 <= j < n and rtt[j] < 0 and t_sent[j] >= 0:
                rtt[j] = now - t_sent[j]

    while k < n:
        slot = t0 + k * period
        now = ns()
        while now < slot:  # poll for answers until this slot starts
            m = bus.recv(0.0)
            now = ns()
            take(m, now)
        late = (now - slot) // period
        if late > 0:  # whole periods missed: skipped, as the plant does
            skipped += int(late)
            k += int(late)
            if k >= n:
                break
        t_sent[k] = ns()
        try:
            bus.send(_ping(k))
        except can.CanError:
            pass
        last_k = k
        k += 1
    t_end = time.monotonic() + 0.1
    while time.monotonic() < t_end:
        take(bus.recv(0.02), ns())
    return _figures(t_sent, rtt, period_us, skipped, (ns() - t0) / 1e9)


def _flood(bus: can.BusABC, seconds: float) -> dict[str, Any]:
    unpack = CURRENT_COMMAND.struct.unpack_from
    ns = time.perf_counter_ns
    cap = int(seconds * 200_000) + 16
    t_sent = np.full(cap, -1, dtype=np.int64)
    rtt = np.full(cap, -1, dtype=np.int64)
    t0 = ns()
    stop = t0 + int(seconds * 1e9)
    k = 0
    while k < cap and ns() < stop:
        t_sent[k] = ns()
        try:
            bus.send(_ping(k))
        except can.CanError:
            k += 1
            continue
        deadline = t_sent[k] + int(FLOOD_TIMEOUT_S * 1e9)
        while ns() < deadline:
            m = bus.recv(0.0)
            if m is not None and m.arbitration_id == PONG and seq_unwrap(k, unpack(m.data)[0]) == k:
                rtt[k] = ns() - t_sent[k]
                break
        k += 1
    return _figures(t_sent[:k], rtt[:k], FLOOD_TIMEOUT_S * 1e6, 0, (ns() - t0) / 1e9)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m emulator.timing.bus_timing", description=__doc__.splitlines()[0])
    ap.add_argument("--pong", action="store_true")
    ap.add_argument("--interface", required=True)
    ap.add_argument("--channel", required=True)
    ap.add_argument("--cpu", type=int, default=None)
    a = ap.parse_args(argv)
    if a.pong:
        return pong_main(a.interface, a.channel, a.cpu)
    return 2


if __name__ == "__main__":
    sys.exit(main())
