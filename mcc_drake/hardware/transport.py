"""Datagram transports for the hardware link: a small `Transport` interface and UDP.

The protocol (protocol.py) is transport-agnostic: a transport moves opaque datagrams. Another
one (LCM, a vendor SDK) implements the same four methods. UDP is the default: a real-time link
must not block on a lost packet (no head-of-line blocking as with TCP), and each receive
drains the socket so that the newest packet wins.

`UdpTransport.receive_timed` also returns when each datagram arrived. On Linux that is the
kernel's receive timestamp (SO_TIMESTAMPNS), so the time a datagram waited in the socket
buffer for the receiver's next tick is known; elsewhere it is the time of the read.
"""

from __future__ import annotations

import abc
import errno
import select
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from typing import NamedTuple
from urllib.parse import urlparse

from mcc_drake.errors import ConfigError

# Datagrams drained per receive call at most (bounds the time one call can take).
_MAX_DRAIN = 256
_RECV_BUFFER = 65536
# Socket receive buffer asked of the kernel [bytes] (it grants up to net.core.rmem_max). The
# default (208 KiB) holds only ~90 datagrams of a state's or a command's size: a receiver
# descheduled for 0.2-0.5 s on a loaded machine lost datagrams in the kernel, uncounted
# (the likely cause of replays missing at the robot in one two-host run); 2 MiB holds
# ~900 (where rmem_max allows), a few seconds of the link's traffic.
_SOCKET_RECEIVE_BUFFER = 1 << 21
# SO_TIMESTAMPNS: Python does not export it; 35 on the Linux architectures that use the
# generic socket constants (x86, arm, arm64, riscv).
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform == "linux" else None)
_TIMESPEC = struct.Struct("@qq")


class Datagram(NamedTuple):
    """One received datagram."""

    data: bytes
    source: tuple[str, int]
    # time.monotonic() when it arrived (kernel timestamp where available) [s].
    arrival: float


@dataclass
class TransportStats:
    """Counters of one transport endpoint."""

    # Datagrams sent.
    sent: int = 0
    # Datagrams received from the accepted peer.
    received: int = 0
    # Datagrams dropped because they came from another address.
    wrong_source: int = 0
    # Send calls that failed (e.g. EINVAL: a loopback socket sending to the LAN; ENETUNREACH;
    # ENOBUFS), and ICMP errors of earlier sends reported at a receive (ECONNREFUSED: no
    # listener on the peer's port).
    send_errors: int = 0
    icmp_errors: int = 0
    # Failures by errno name, e.g. {"EINVAL": 3}, and the newest failure's message (errno,
    # local and peer address).
    errors_by_errno: dict = field(default_factory=dict)
    last_error: str = ""


def describe_os_error(what: str, e: OSError) -> str:
    """'<what>: [Errno 22 EINVAL] Invalid argument' (the errno's number and name)."""
    name = errno.errorcode.get(e.errno, "?") if e.errno is not None else "?"
    return f"{what}: [Errno {e.errno} {name}] {e.strerror or e}"


class Transport(abc.ABC):
    """Moves datagrams to and from one peer. Never blocks; never raises on network errors
    (they are counted in `stats`, with the errno and the addresses of the newest)."""

    stats: TransportStats

    @abc.abstractmethod
    def send(self, data: bytes) -> bool:
        """Send one datagram to the peer; False (and a counted error) when it failed."""

    @abc.abstractmethod
    def receive_all(self) -> list[bytes]:
        """Every datagram from the peer waiting now, oldest first (possibly empty)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the endpoint."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def parse_udp_address(text: str) -> tuple[str, int]:
    """'udp://HOST:PORT' (or 'HOST:PORT') -> (host, port); ConfigError when malformed."""
    url = urlparse(text if "://" in text else f"udp://{text}")
    if url.scheme != "udp":
        raise ConfigError(f"hardware address {text!r}: only udp://HOST:PORT is supported")
    try:
        port = url.port
    except ValueError:
        port = None
    if not url.hostname or port is None or not 0 < port < 65536:
        raise ConfigError(f"hardware address {text!r}: expected udp://HOST:PORT with a port "
                          "in 1..65535")
    return url.hostname, port


def _resolve(address: tuple[str, int]) -> tuple[str, int]:
    host, port = address
    try:
        return socket.gethostbyname(host), int(port)
    except OSError as e:
        raise ConfigError(f"cannot resolve host {host!r}: {e}") from None


class UdpTransport(Transport):
    """A non-blocking UDP endpoint bound to `local` (default 127.0.0.1, any free port;
    security.route_source gives the address that routes to a remote peer).

    peer: where `send` goes (None: nowhere until `set_peer`). accept_from: the only source
    (host, port) whose datagrams are received; a port of 0 accepts any port of that host;
    None accepts any source (a robot that answers whichever controller commands it).
    """

    def __init__(self, local: tuple[str, int] = ("127.0.0.1", 0), *,
                 peer: tuple[str, int] | None = None,
                 accept_from: tuple[str, int] | None = None):
        self.stats = TransportStats()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(_resolve(local))
        except OSError as e:
            self._sock.close()
            raise ConfigError(f"cannot bind UDP {local[0]}:{local[1]}: {e}") from None
        self._sock.setblocking(False)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _SOCKET_RECEIVE_BUFFER)
        except OSError:
            pass  # the system default then
        self.kernel_timestamps = False
        if _SO_TIMESTAMPNS is not None:
            try:
                self._sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel_timestamps = True
            except OSError:
                pass
        self.peer = _resolve(peer) if peer is not None else None
        self._accept = _resolve(accept_from) if accept_from is not None else None

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def _name(self) -> str:
        try:
            host, port = self._sock.getsockname()
        except OSError:
            return "a closed socket"
        return f"{host}:{port}"

    def _record(self, e: OSError, what: str) -> None:
        name = errno.errorcode.get(e.errno, "unknown") if e.errno is not None else "unknown"
        self.stats.errors_by_errno[name] = self.stats.errors_by_errno.get(name, 0) + 1
        self.stats.last_error = describe_os_error(what, e)

    def set_peer(self, peer: tuple[str, int] | None) -> None:
        self.peer = peer

    def accepts(self, source: tuple[str, int]) -> bool:
        if self._accept is None:
            return True
        host, port = self._accept
        return source[0] == host and (port == 0 or source[1] == port)

    def send(self, data: bytes) -> bool:
        if self.peer is None:
            return False
        try:
            self._sock.sendto(data, self.peer)
        except OSError as e:
            self.stats.send_errors += 1
            self._record(e, f"send from {self._name()} to {self.peer[0]}:{self.peer[1]} "
                         "failed")
            return False
        self.stats.sent += 1
        return True

    def _arrival(self, ancillary) -> float:
        """time.monotonic() of a datagram's arrival from its SO_TIMESTAMPNS record."""
        now = time.monotonic()
        for level, kind, raw in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(raw) >= 16:
                sec, nsec = _TIMESPEC.unpack_from(raw)
                waited = time.time() - (sec + 1e-9 * nsec)
                return now - max(waited, 0.0)  # a stepped wall clock never dates it ahead
        return now

    def receive_timed(self) -> list[Datagram]:
        """Every accepted datagram waiting now with its source and arrival, oldest first."""
        out = []
        for _ in range(_MAX_DRAIN):
            try:
                data, ancillary, _, source = self._sock.recvmsg(_RECV_BUFFER, 64)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:  # ICMP errors of earlier sends surface here on Linux
                self.stats.icmp_errors += 1
                peer = f"{self.peer[0]}:{self.peer[1]}" if self.peer else "the peer"
                self._record(e, f"an earlier send from {self._name()} to {peer} failed")
                continue
            if not self.accepts(source):
                self.stats.wrong_source += 1
                continue
            self.stats.received += 1
            out.append(Datagram(data, source, self._arrival(ancillary)))
        return out

    def receive_from(self) -> list[tuple[bytes, tuple[str, int]]]:
        """Every accepted datagram waiting now with its source, oldest first."""
        return [(d.data, d.source) for d in self.receive_timed()]

    def receive_all(self) -> list[bytes]:
        return [d.data for d in self.receive_timed()]

    def wait_readable(self, timeout: float) -> bool:
        """Block up to `timeout` [s] until a datagram is waiting; True if one is."""
        readable, _, _ = select.select([self._sock], [], [], max(timeout, 0.0))
        return bool(readable)

    def close(self) -> None:
        self._sock.close()
