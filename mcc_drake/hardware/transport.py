"""Datagram transports for the hardware link: a small `Transport` interface and UDP.

The protocol (protocol.py) is transport-agnostic: a transport moves opaque datagrams. Another
one (LCM, a vendor SDK) implements the same four methods. UDP is the default: a real-time link
must not block on a lost packet (no head-of-line blocking as with TCP), and each receive
drains the socket so that the newest packet wins.
"""

from __future__ import annotations

import abc
import socket
from dataclasses import dataclass
from urllib.parse import urlparse

from mcc_drake.errors import ConfigError

# Datagrams drained per receive call at most (bounds the time one call can take).
_MAX_DRAIN = 256
_RECV_BUFFER = 65536


@dataclass
class TransportStats:
    """Counters of one transport endpoint."""

    # Datagrams sent.
    sent: int = 0
    # Datagrams received from the accepted peer.
    received: int = 0
    # Datagrams dropped because they came from another address.
    wrong_source: int = 0
    # Send calls that failed (e.g. no listener: ICMP port unreachable, buffer full).
    send_errors: int = 0


class Transport(abc.ABC):
    """Moves datagrams to and from one peer. Never blocks; never raises on network errors
    (they are counted in `stats`)."""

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
    """A non-blocking UDP endpoint bound to `local` (default 127.0.0.1, any free port).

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
        self.peer = _resolve(peer) if peer is not None else None
        self._accept = _resolve(accept_from) if accept_from is not None else None

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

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
        except OSError:
            self.stats.send_errors += 1
            return False
        self.stats.sent += 1
        return True

    def receive_from(self) -> list[tuple[bytes, tuple[str, int]]]:
        """Every accepted datagram waiting now with its source, oldest first."""
        out = []
        for _ in range(_MAX_DRAIN):
            try:
                data, source = self._sock.recvfrom(_RECV_BUFFER)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP errors of earlier sends surface here on Linux
                self.stats.send_errors += 1
                continue
            if not self.accepts(source):
                self.stats.wrong_source += 1
                continue
            self.stats.received += 1
            out.append((data, source))
        return out

    def receive_all(self) -> list[bytes]:
        return [data for data, _ in self.receive_from()]

    def close(self) -> None:
        self._sock.close()
