"""UDP transport on loopback: delivery, latest-wins draining, source filtering, no blocking."""

import time

import pytest

from mcc_drake.errors import ConfigError
from mcc_drake.hardware.transport import UdpTransport, parse_udp_address


def _wait(transport, n=1, timeout=1.0):
    got, deadline = [], time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        got += transport.receive_all()
        time.sleep(0.001)
    return got


def test_parse_udp_address():
    assert parse_udp_address("udp://127.0.0.1:15000") == ("127.0.0.1", 15000)
    assert parse_udp_address("localhost:9") == ("localhost", 9)
    for bad in ("tcp://1.2.3.4:5", "udp://127.0.0.1", "udp://127.0.0.1:0", "udp://:80",
                "udp://h:99999"):
        with pytest.raises(ConfigError, match="hardware address"):
            parse_udp_address(bad)


def test_round_trip_and_drain_in_order():
    with UdpTransport() as a, UdpTransport() as b:
        a.set_peer(b.local_address)
        b.set_peer(a.local_address)
        assert a.local_address[0] == "127.0.0.1"  # loopback by default
        for i in range(5):
            assert a.send(bytes([i]) * 10)
        got = _wait(b, 5)
        assert got == [bytes([i]) * 10 for i in range(5)]
        assert b.stats.received == 5 and a.stats.sent == 5
        assert b.receive_all() == []  # never blocks when empty


def test_packets_from_another_source_are_ignored():
    with UdpTransport() as robot, UdpTransport() as intruder, UdpTransport(
            accept_from=("127.0.0.1", 1)) as probe:
        with UdpTransport(peer=robot.local_address, accept_from=robot.local_address) as ctrl:
            robot.set_peer(ctrl.local_address)
            intruder.set_peer(ctrl.local_address)
            intruder.send(b"evil")
            robot.send(b"good")
            intruder.send(b"evil2")
            time.sleep(0.05)
            assert ctrl.receive_all() == [b"good"]
            assert ctrl.stats.wrong_source == 2
        assert not probe.accepts(robot.local_address)
        assert UdpTransport.accepts(probe, ("127.0.0.1", 1))


def test_send_without_peer_or_listener_does_not_raise():
    with UdpTransport() as a:
        assert not a.send(b"x")  # no peer
        with UdpTransport() as gone:
            port = gone.local_address
        a.set_peer(port)
        for _ in range(3):
            a.send(b"x")  # port unreachable: counted, never raised
            time.sleep(0.01)
            a.receive_all()
        assert a.stats.sent + a.stats.send_errors >= 3
        if a.stats.icmp_errors:  # port unreachable, reported at a receive, with its errno
            assert "ECONNREFUSED" in a.stats.last_error


def test_a_failed_send_is_recorded_with_errno_and_addresses():
    """The issue's case: a socket bound to loopback cannot send to a LAN address (EINVAL)."""
    with UdpTransport(peer=("192.0.2.1", 15000)) as a:
        assert not a.send(b"x")
        assert a.stats.send_errors == 1 and a.stats.errors_by_errno == {"EINVAL": 1}
        port = a.local_address[1]
        assert a.stats.last_error == (f"send from 127.0.0.1:{port} to 192.0.2.1:15000 failed: "
                                      "[Errno 22 EINVAL] Invalid argument")


def test_bind_failure_is_a_config_error():
    with UdpTransport() as a:
        with pytest.raises(ConfigError, match="cannot bind"):
            UdpTransport(a.local_address)


def test_arrival_time_is_when_the_datagram_arrived_not_when_it_was_read():
    with UdpTransport() as a, UdpTransport() as b:
        a.set_peer(b.local_address)
        sent = time.monotonic()
        a.send(b"x")
        assert b.wait_readable(1.0)
        time.sleep(0.05)  # the datagram waits in the buffer, as for a receiver's next tick
        (d,) = b.receive_timed()
        read = time.monotonic()
        assert d.data == b"x" and d.source == a.local_address
        if b.kernel_timestamps:
            assert sent - 1e-3 <= d.arrival <= sent + 0.02
        else:  # no kernel timestamps on this platform: the read time
            assert read - 0.01 <= d.arrival <= read
        assert not b.wait_readable(0.01)


def test_a_receiver_away_for_a_moment_loses_no_datagram():
    """Datagrams of a state's size sent while the receiver does not read (a process starved
    of CPU for ~1 s at the link's rates) all wait in the socket (the default buffer held ~90)."""
    import socket

    with open("/proc/sys/net/core/rmem_max") as f:
        if int(f.read()) < 1 << 21:
            pytest.skip("net.core.rmem_max below 2 MiB: the kernel grants less")
    with UdpTransport() as receiver, UdpTransport(peer=receiver.local_address) as sender:
        for _ in range(500):
            assert sender.send(bytes(1460))
        received = 0
        while batch := receiver.receive_all():
            received += len(batch)
        assert received == 500
        assert receiver._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) >= 1 << 21

