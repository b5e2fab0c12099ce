"""unixcan: real OS processes on one channel behave like nodes on a CAN bus."""

from __future__ import annotations

import os
import random
import select
import socket
import struct
import threading
import time
from pathlib import Path

import can
import pytest

from canbus.bus import open_bus
from canbus.unixcan import CAN_FRAME, CANFD_FRAME, UnixCanBus, channel_folder

ACK = 0x7F0


def _frames(n: int, seed: int = 1) -> list[can.Message]:
    """A mix of standard/extended data frames of every length, remote and error frames."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        kind = i % 10
        if kind == 8:
            out.append(can.Message(arbitration_id=rng.randrange(ACK), is_extended_id=False,
                                   is_remote_frame=True, dlc=rng.randrange(9)))
        elif kind == 9:
            out.append(can.Message(arbitration_id=0x004, is_extended_id=False, is_error_frame=True,
                                   data=bytes(8)))
        else:
            ext = kind % 3 == 0
            out.append(can.Message(
                arbitration_id=rng.randrange(1 << 29 if ext else ACK),  # 0x7F0-0x7FF: acks
                is_extended_id=ext,
                data=bytes(rng.randrange(256) for _ in range(rng.randrange(9))),
            ))
    return out


def _key(m: can.Message) -> list:
    return [m.arbitration_id, int(m.is_extended_id), int(m.is_remote_frame), int(m.is_error_frame),
            int(m.is_fd), m.dlc, bytes(m.data).hex(), 1]


def _wait_acks(bus: can.BusABC, want: dict[int, int], timeout: float = 10.0) -> None:
    """Receive ack frames until every ack id has reported at least its wanted count."""
    got = dict.fromkeys(want, 0)
    deadline = time.monotonic() + timeout
    while any(got[i] < want[i] for i in want):
        msg = bus.recv(max(0.0, deadline - time.monotonic()))
        assert msg is not None, f"acks missing: got {got}, want {want}"
        assert msg.arbitration_id in want, f"unexpected frame {msg}"
        got[msg.arbitration_id] = int.from_bytes(msg.data, "little")


def test_entry_point_opens_unixcan(channel: str) -> None:
    with can.Bus(interface="unixcan", channel=channel) as bus:
        assert isinstance(bus, UnixCanBus)
        assert os.path.exists(bus.path) and os.path.dirname(bus.path) == str(channel_folder(channel))
        path = bus.path
    assert not os.path.exists(path), "shutdown() must unlink the node's socket"
    assert not channel_folder(channel).exists(), "the last node removes the empty channel folder"


def test_frames_cross_processes_intact_and_in_order_to_two_receivers(channel: str, spawn) -> None:
    n, burst = 240, 8  # bursts of 8 < queue depth, acked: no loss is allowed
    frames = _frames(n)
    peers = [spawn("--channel", channel, "--role", "recv", "--count", str(n), "--ack-every", str(burst),
                   "--ack-id", hex(ACK + i)) for i in range(2)]
    with can.Bus(interface="unixcan", channel=channel) as bus:
        assert len(bus.peers) == 2
        for start in range(0, n, burst):
            for m in frames[start:start + burst]:
                bus.send(m)
            _wait_acks(bus, {ACK: start + burst, ACK + 1: start + burst})
        assert bus.tx_dropped == 0
        # no self-reception: nothing but the acks came back, and none is pending
        assert bus.recv(0.05) is None
    want = [_key(m) for m in frames]
    for p in peers:
        res = p.result()
        assert res["frames"] == want
        assert res["stats"]["rx_bad"] == 0


def test_receive_own_messages_like_socketcan(channel: str, spawn) -> None:
    peer = spawn("--channel", channel, "--role", "recv", "--count", "3")
    frames = _frames(3, seed=7)
    with can.Bus(interface="unixcan", channel=channel, receive_own_messages=True) as bus:
        for m in frames:
            bus.send(m)
        own = [bus.recv(2.0) for _ in frames]
    assert [_key(m)[:-1] for m in own] == [_key(m)[:-1] for m in frames]
    assert all(m.is_rx is False for m in own)  # own copies are TX, as socketcan marks them
    assert peer.result()["frames"] == [_key(m) for m in frames]  # the other node sees them as RX


def test_dead_peer_is_counted_never_raised_and_cleaned_up(channel: str, spawn) -> None:
    peer = spawn("--channel", channel, "--role", "recv", "--count", "1000")
    with can.Bus(interface="unixcan", channel=channel) as bus:
        (path,) = bus.peers
        peer.kill()  # SIGKILL: its socket file stays behind, nobody is bound to it
        assert os.path.exists(path)
        for m in _frames(20):
            bus.send(m)  # must not raise
        assert bus.tx_dropped == 1 and bus.tx_errors["ECONNREFUSED"] == 1
        assert bus.peers == [] and not os.path.exists(path)


def test_stale_socket_of_dead_process_removed_on_discovery(channel: str, spawn) -> None:
    peer = spawn("--channel", channel, "--role", "recv", "--count", "1000")
    peer.kill()
    folder = channel_folder(channel)
    (stale,) = os.listdir(folder)
    with can.Bus(interface="unixcan", channel=channel) as bus:
        assert bus.peers == [] and bus.stale_removed == 1
        assert os.listdir(folder) == [os.path.basename(bus.path)], stale
        bus.send(_frames(1)[0])
        assert bus.tx_dropped == 0


def test_stalled_reader_queue_full_is_counted_not_crashed(channel: str, spawn) -> None:
    n = 60
    peer = spawn("--channel", channel, "--role", "stall", "--stall", "0.6")
    frames = _frames(n, seed=3)
    with can.Bus(interface="unixcan", channel=channel) as bus:
        t0 = time.monotonic()
        for m in frames:
            bus.send(m)
        assert time.monotonic() - t0 < 0.5, "a stalled reader costs one send_wait (0.1 s), then none"
        dropped = bus.tx_dropped
        assert bus.tx_errors["EAGAIN"] == dropped
    got = peer.result()["frames"]
    # the kernel queue holds max_dgram_qlen (+1) datagrams; the rest was dropped and counted
    qlen = int(Path("/proc/sys/net/unix/max_dgram_qlen").read_text())
    assert len(got) + dropped == n
    assert qlen <= len(got) <= qlen + 2
    assert got == [_key(m) for m in frames[: len(got)]]  # the first ones, in order


def test_a_full_queue_is_waited_for_so_a_slow_reader_loses_nothing(channel: str) -> None:
    """A burst of 500 frames to a reader that takes them one by one, slower than they are sent:
    with send_wait the sender waits for room and every frame arrives, in order; a real-time
    node's bus (send_wait 0) loses the copies that found the queue full, each one counted."""
    n = 500
    frames = _frames(n, seed=5)
    for realtime in (False, True):
        with UnixCanBus(channel) as rx, open_bus("unixcan", channel, realtime=realtime) as tx:
            assert tx.send_wait == (0.0 if realtime else 0.1)
            got: list = []

            def read(got: list = got, rx: can.BusABC = rx, tx: can.BusABC = tx) -> None:
                while len(got) + tx.tx_dropped < n:
                    m = rx.recv(0.5)
                    if m is None:
                        return
                    got.append(tuple(_key(m)))
                    time.sleep(0.0002)  # slower than the sender

            t = threading.Thread(target=read)
            t.start()
            for m in frames:
                tx.send(m)
            t.join(30)
            assert len(got) + tx.tx_dropped == n  # every copy arrived or was counted
            sent = iter(tuple(_key(m)) for m in frames)
            assert all(g in sent for g in got)  # in the order sent
            if realtime:
                assert tx.tx_dropped > 0 and tx.tx_errors["EAGAIN"] == tx.tx_dropped
            else:
                assert tx.tx_dropped == 0 and len(got) == n


def test_bad_datagrams_ignored_and_counted(channel: str, spawn) -> None:
    peer = spawn("--channel", channel, "--role", "recv", "--count", "1")
    with can.Bus(interface="unixcan", channel=channel) as bus:
        (path,) = bus.peers
    raw = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    for junk in (b"", b"x" * 15, b"x" * 17, b"x" * 73,
                 struct.pack("<IB3x8s", 0x123, 9, bytes(8)),  # len 9 in a classical frame
                 CANFD_FRAME.pack(0x123, 8, 0x04, bytes(64))):  # FD frame to a non-FD node
        raw.sendto(junk, path)
    good = can.Message(arbitration_id=0x321, is_extended_id=False, data=b"\x01\x02")
    raw.sendto(CAN_FRAME.pack(0x321, 2, b"\x01\x02"), path)
    raw.close()
    res = peer.result()
    assert res["frames"] == [_key(good)]
    assert res["stats"]["rx_bad"] == 5 and res["stats"]["rx_fd_ignored"] == 1


def test_late_joiner_is_discovered_by_rescan(channel: str, spawn) -> None:
    """A send-only node (it never reads the newcomer's hello) finds it by its periodic rescan."""
    with can.Bus(interface="unixcan", channel=channel, rescan_interval=0.05) as bus:
        assert bus.peers == []
        peer = spawn("--channel", channel, "--role", "recv", "--count", "1")
        scans0 = bus.rescans
        msg = can.Message(arbitration_id=0x10, is_extended_id=False, data=b"hi")
        t0 = time.monotonic()
        while peer.proc.poll() is None:  # keep sending until the newcomer got one and exited
            bus.send(msg)
            time.sleep(0.005)
            assert time.monotonic() - t0 < 5.0, "newcomer never discovered"
        assert bus.hellos == 0 and bus.rescans > scans0
    assert peer.result()["frames"] == [_key(msg)]


def test_newcomer_hello_makes_existing_nodes_rescan_at_once(channel: str) -> None:
    with UnixCanBus(channel, rescan_interval=3600.0) as a, UnixCanBus(channel) as b:
        assert a.peers == []
        assert a.recv(0.5) is None  # the hello is consumed, not returned, not counted as bad
        assert a.hellos == 1 and a.rx_bad == 0 and a.peers == [b.path]


def test_fd_frames_timestamps_fileno(channel: str) -> None:
    with UnixCanBus(channel, fd=True) as a, UnixCanBus(channel, fd=True) as b:
        a.refresh_peers()
        m = can.Message(arbitration_id=0x1ABCDE, is_fd=True, bitrate_switch=True, data=bytes(range(18)))
        r, _, _ = select.select([b.fileno()], [], [], 0)
        assert not r
        t_wall, t_mono = time.time(), time.monotonic()
        a.send(m)
        r, _, _ = select.select([b.fileno()], [], [], 1.0)
        assert r == [b.fileno()]
        got = b.recv(1.0)
        assert got.is_fd and got.bitrate_switch and got.dlc == 20  # rounded up to a valid FD length
        assert bytes(got.data) == bytes(range(18)) + bytes(2)
        assert got.arbitration_id == 0x1ABCDE and got.is_extended_id
        assert 0 <= got.timestamp - t_wall < 0.5 and 0 <= got.timestamp_monotonic - t_mono < 0.5
        assert b.last_rx_monotonic == got.timestamp_monotonic
    with UnixCanBus(channel) as classical, pytest.raises(can.CanOperationError):
        classical.send(m)  # FD frame on a classical bus


def test_message_built_like_python_can(channel: str) -> None:
    """The fast Message construction equals python-can's own constructor, slot by slot."""
    with UnixCanBus(channel) as a, UnixCanBus(channel) as b:
        a.refresh_peers()
        for m in _frames(30, seed=11):
            a.send(m)
            got = b.recv(1.0)
            ref = can.Message(timestamp=got.timestamp, arbitration_id=m.arbitration_id,
                              is_extended_id=m.is_extended_id, is_remote_frame=m.is_remote_frame,
                              is_error_frame=m.is_error_frame, channel=channel, dlc=m.dlc,
                              data=m.data, is_rx=True)
            for slot in can.Message.__slots__[1:]:
                assert getattr(got, slot) == getattr(ref, slot), slot


def test_bad_channel_name_is_one_clear_error() -> None:
    with pytest.raises(can.CanInitializationError, match="channel"):
        UnixCanBus("../etc")


@pytest.mark.parametrize("filters", [None, [{"can_id": 0x123, "can_mask": 0x7FF}]])
def test_shutdown_wakes_a_thread_blocked_in_recv(channel: str, filters) -> None:
    bus = UnixCanBus(channel, can_filters=filters)
    got: list = []
    t = threading.Thread(target=lambda: got.append(bus.recv()))  # timeout None: blocks
    t.start()
    time.sleep(0.1)
    bus.shutdown()
    t.join(2.0)
    assert not t.is_alive() and got == [None]


def test_filters_like_python_can(channel: str) -> None:
    filters = [{"can_id": 0x110, "can_mask": 0x7F0}]
    with UnixCanBus(channel, can_filters=filters) as rx, UnixCanBus(channel) as tx:
        tx.refresh_peers()
        for fid in (0x100, 0x111, 0x120, 0x11F):
            tx.send(can.Message(arbitration_id=fid, is_extended_id=False, data=b"x"))
        assert [rx.recv(1.0).arbitration_id for _ in range(2)] == [0x111, 0x11F]
        assert rx.recv(0.05) is None


def test_a_filtered_node_is_never_sent_what_it_would_drop(channel: str) -> None:
    """Filters work at the sender, as CAN_RAW_FILTER does in the kernel: 100 frames a filtered node
    does not accept never fill its 10-datagram queue, and what it accepts still gets through;
    a node that changes its filters is sent the new selection after the senders' next rescan."""
    only = [{"can_id": 0x701, "can_mask": 0x7FF, "extended": False}]
    with UnixCanBus(channel, can_filters=only) as host, UnixCanBus(channel) as tx:
        tx.refresh_peers()
        for i in range(100):
            tx.send(can.Message(arbitration_id=0x110, is_extended_id=False, data=bytes([i])))
        tx.send(can.Message(arbitration_id=0x701, is_extended_id=False, data=b"hb"))
        tx.send(can.Message(arbitration_id=0x701, is_extended_id=True, data=b"ext"))  # another kind
        assert tx.tx_dropped == 0  # nothing was queued to be refused
        got = host.recv(1.0)
        assert (got.arbitration_id, bytes(got.data)) == (0x701, b"hb") and host.recv(0.05) is None
        host.set_filters([{"can_id": 0x110, "can_mask": 0x7FF}])
        tx.refresh_peers()
        tx.send(can.Message(arbitration_id=0x110, is_extended_id=False, data=b"now"))
        assert bytes(host.recv(1.0).data) == b"now"
    assert not list(channel_folder(channel).glob("*.filters"))  # withdrawn at shutdown


def test_a_bus_receives_what_is_sent_as_soon_as_its_constructor_returns(channel: str) -> None:
    """As on SocketCAN: a frame sent after another bus's constructor returned reaches it, whether
    the sender is receiving (it answers the hello with a welcome) or never reads (the constructor
    then waits out the sender's rescan interval). Thirty newcomers, one after another, also
    overflow a passive sender's datagram queue with hellos (net.unix.max_dgram_qlen is 10)."""
    with UnixCanBus(channel) as passive:
        for i in range(30):
            with UnixCanBus(channel) as rx:
                passive.send(can.Message(arbitration_id=0x120, is_extended_id=False, data=bytes([i]) * 8))
                msg = rx.recv(0.5)
                assert msg is not None and msg.data[0] == i, f"newcomer {i} missed the frame"
    with UnixCanBus(channel) as active:
        stop = threading.Event()
        seen: list[can.Message] = []

        def receive() -> None:
            while not stop.is_set():
                m = active.recv(0.001)
                if m is not None:
                    seen.append(m)

        t = threading.Thread(target=receive, daemon=True)
        t.start()
        try:
            t0 = time.monotonic()
            with UnixCanBus(channel) as rx:
                took = time.monotonic() - t0
                assert rx.welcomes == 1  # the receiving peer answered; no need to wait out its rescan
                active.send(can.Message(arbitration_id=0x121, is_extended_id=False, data=b"now"))
                assert (m := rx.recv(0.5)) is not None and m.data == b"now"
            assert took < 5.0  # loose: a welcome, not a timeout, ended the wait
        finally:
            stop.set()
            t.join(5)


def test_python_can_logger_records_a_channel_it_joins_while_traffic_flows(channel: str, tmp_path) -> None:
    """python-can's own logger (``python -m can.logger``) attached to a channel that is busy: it
    records the frames sent after it joined, read back with python-can's ASC reader."""
    import signal
    import subprocess
    import sys

    log = tmp_path / "joined.asc"
    with UnixCanBus(channel) as sender:
        stop = threading.Event()

        def send() -> None:
            k = 0
            while not stop.is_set():
                sender.send(can.Message(arbitration_id=0x110, is_extended_id=False, data=k.to_bytes(8, "little")))
                k += 1
                while sender.recv(0.0) is not None:
                    pass
                time.sleep(0.001)

        t = threading.Thread(target=send, daemon=True)
        t.start()
        try:
            time.sleep(0.3)  # traffic flows before the logger joins
            p = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "unixcan", "-c", channel, "-f", str(log)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
            time.sleep(3.0)
            p.send_signal(signal.SIGINT)
            _out, err = p.communicate(timeout=30)
        finally:
            stop.set()
            t.join(5)
    frames = [m for m in can.ASCReader(str(log)) if m.arbitration_id == 0x110]
    assert len(frames) > 100, err  # ~1 kHz for the seconds it listened
    ks = [int.from_bytes(m.data, "little") for m in frames]
    assert ks == sorted(ks)  # in order
