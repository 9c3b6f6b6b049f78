"""A fault-injecting UDP relay between the controller and the robot, for tests and field drills.

    controller ──cmd──► [front socket]  FaultRelay  [back socket] ──cmd──► robot
    controller ◄─state─ [front socket]              [back socket] ◄─state─ robot
                        [intruder socket] ──valid-looking state──► controller

The controller is given the relay's front address as its robot address; the robot sees the
relay's back socket as its controller. Each direction has its own `FaultConfig` and its own
`FaultInjector`, a pure function of the packets' order and a seed: the same seed and the
same packet sequence give the same drops, damage, copies and delays (wall-clock scheduling
aside). Per packet, in order: loss; at most one kind of damage (a flipped bit, truncation,
a rewritten protocol version, which receivers check before the tag, so that the version is
what they report);
duplication; explicit reordering (held back and released after the next packet);
delay + uniform jitter (jitter larger than the packet period reorders packets by itself).

An optional intruder socket, bound to another port (and host, e.g. 127.0.0.2), sends copies
of the robot's newest valid state to the controller: a receiver must drop them by source.
The relay also decodes every command the controller sends (before any fault) and checks it
is finite and inside the joint limits, so a test can tell what the controller commanded
(with the link's key it verifies their tags too; without, it only reads them: the relay is
a passive part of the network, not an end of the link).

Addresses: the front socket binds `listen`; the back socket binds `bind` (default: the
address of the interface that routes to the robot, security.route_source).

`mcc-drake fault-relay` runs it as a process (JSON lines on stdout: `ready`, `stopped`).
"""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time
from dataclasses import asdict, dataclass, fields

import numpy as np

from mcc_drake.errors import ConfigError, ProtocolError
from mcc_drake.hardware import protocol, security
from mcc_drake.hardware.transport import describe_os_error

#: A packet held back for reordering is released after this long without a next packet [s].
REORDER_HOLD = 0.05
_RECV = 65536
_DIRECTIONS = ("to_robot", "to_controller")


@dataclass
class FaultConfig:
    """Faults of one direction. Fractions in [0, 1]; times in [0, 1] s."""

    # Fraction of packets dropped.
    loss: float = 0.0
    # Fixed delay of every packet [s].
    delay: float = 0.0
    # Extra delay drawn uniformly in [0, jitter] per packet [s].
    jitter: float = 0.0
    # Fraction of packets sent twice (the copy with its own delay).
    duplicate: float = 0.0
    # Fraction of packets held back and sent after the next one.
    reorder: float = 0.0
    # Fraction with one random bit flipped.
    corrupt: float = 0.0
    # Fraction cut to a random shorter length (0 .. n-1 bytes).
    truncate: float = 0.0
    # Fraction whose protocol version field is rewritten (CRC recomputed).
    wrong_version: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                unit = " s" if f.name in ("delay", "jitter") else ""
                raise ConfigError(f"FaultConfig.{f.name} = {value!r}: must be in [0, 1]{unit}")
        damage = self.corrupt + self.truncate + self.wrong_version
        if damage > 1.0:
            raise ConfigError(f"FaultConfig: corrupt + truncate + wrong_version = {damage}: "
                              "must be <= 1 (one kind of damage per packet)")

    @property
    def active(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))


class FaultInjector:
    """The fate of each packet of one direction (pure: no sockets, no clock of its own)."""

    #: reorder: packets held back; reorder_late: of those, released just after a newer one
    #: (each arrives out of order); the others went out alone after REORDER_HOLD without a
    #: next packet (in order), or were still held when the relay stopped.
    COUNTS = ("received", "dropped", "delivered", "corrupt", "truncate", "wrong_version",
              "duplicate", "reorder", "reorder_late")

    def __init__(self, config: FaultConfig, *, seed: int = 0, stream: int = 0):
        self.config = config
        self._rng = np.random.default_rng([seed, stream])
        self.counts = dict.fromkeys(self.COUNTS, 0)
        self._held: tuple[float, bytes] | None = None  # (held since, datagram)

    def _damage(self, data: bytes, u_kind: float, u_pos: float, u_bit: float
                ) -> tuple[bytes, str | None]:
        c = self.config
        if u_kind < c.corrupt and data:
            i = int(u_pos * len(data))
            out = bytearray(data)
            out[i] ^= 1 << int(u_bit * 8)
            return bytes(out), "corrupt"
        if u_kind < c.corrupt + c.truncate:
            return data[: int(u_pos * len(data))], "truncate"
        if (u_kind < c.corrupt + c.truncate + c.wrong_version
                and len(data) >= protocol.VERSION_OFFSET + 2 + 4):
            version = protocol.VERSION + (1 if u_bit < 0.5 else -1)
            out = bytearray(data)
            out[protocol.VERSION_OFFSET: protocol.VERSION_OFFSET + 2] = version.to_bytes(2,
                                                                                       "little")
            return bytes(out), "wrong_version"
        return data, None

    def process(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        """One packet in at `now` -> the datagrams to send and when, [(release time, bytes)]."""
        c = self.config
        # A fixed number of draws per packet keeps the decisions a function of packet order.
        u_loss, u_kind, u_pos, u_bit, u_dup, u_reorder, u_d1, u_d2 = self._rng.random(8)
        self.counts["received"] += 1
        if u_loss < c.loss:
            self.counts["dropped"] += 1
            return self.flush(now)
        data, damage = self._damage(data, u_kind, u_pos, u_bit)
        copies = 2 if u_dup < c.duplicate else 1
        if damage:
            self.counts[damage] += copies
        self.counts["duplicate"] += copies - 1
        out = [(now + c.delay + c.jitter * u, data) for u in (u_d1, u_d2)[:copies]]
        held, self._held = self._held, None
        if u_reorder < c.reorder and held is None:
            self._held = (now, data)
            self.counts["reorder"] += 1
            out = out[1:]  # the original waits for the next packet; a duplicate goes now
        if held is not None:  # released just after this packet
            out.append((max(t for t, _ in out) + 1e-6 if out else now + c.delay, held[1]))
            self.counts["reorder_late"] += 1
        self.counts["delivered"] += len(out)
        return out

    def flush(self, now: float) -> list[tuple[float, bytes]]:
        """Release a held packet whose next packet did not come within REORDER_HOLD."""
        if self._held is not None and now - self._held[0] >= REORDER_HOLD:
            data, self._held = self._held[1], None
            self.counts["delivered"] += 1
            return [(now + self.config.delay, data)]
        return []


class CommandChecker:
    """Decodes the controller's commands and checks them: finite, inside the joint limits."""

    def __init__(self, *, record: bool = False, key: protocol.Key | None = None):
        """key: the link's key, to verify the commands' tags (None: read them unverified)."""
        from mcc_drake.models import jvrc1

        self.key = key
        self.layout = protocol.ProtocolLayout.default()
        limits = jvrc1.joint_limits()
        self.lower = np.array([limits[n][0] for n in self.layout.joint_names])
        self.upper = np.array([limits[n][1] for n in self.layout.joint_names])
        self.counts = {"checked": 0, "undecodable": 0, "outside_limits": 0}
        self.record = record
        self.commands: list[protocol.JointCommand] = []

    def __call__(self, data: bytes) -> None:
        try:
            command = protocol.decode_command(self.layout, data, self.key)  # NaN targets fail
        except ProtocolError:
            self.counts["undecodable"] += 1
            return
        self.counts["checked"] += 1
        q = command.q_target
        self.counts["outside_limits"] += int(np.any((q < self.lower) | (q > self.upper)))
        if self.record:
            self.commands.append(command)


class FaultRelay:
    """The relay's sockets and scheduling (see the module docstring). Run it with `start()` (a
    thread) or `run()` (blocking, for the CLI); `stop()` ends either."""

    def __init__(self, robot: tuple[str, int], *, listen: tuple[str, int] = ("127.0.0.1", 0),
                 to_robot: FaultConfig | None = None, to_controller: FaultConfig | None = None,
                 seed: int = 0, intruder_rate: float = 0.0, intruder_host: str = "127.0.0.1",
                 record_commands: bool = False, bind: tuple[str, int] | None = None,
                 key: protocol.Key | None = None):
        """bind: the back socket's address (default: the one routing to the robot, any
        port). key: the link's key for the command check (None: unverified)."""
        if not 0.0 <= intruder_rate <= 1000.0:
            raise ConfigError(f"intruder_rate = {intruder_rate}: must be in [0, 1000] Hz")
        self.robot = (security.resolve_host(robot[0]), int(robot[1]))
        self._front = self._bind(listen)
        self._back = self._bind(bind or (security.route_source(*self.robot), 0))
        self._intruder = self._bind((intruder_host, 0)) if intruder_rate > 0 else None
        self.intruder_period = 1.0 / intruder_rate if intruder_rate > 0 else float("inf")
        self.injectors = {
            "to_robot": FaultInjector(to_robot or FaultConfig(), seed=seed, stream=0),
            "to_controller": FaultInjector(to_controller or FaultConfig(), seed=seed, stream=1)}
        self.checker = CommandChecker(record=record_commands, key=key)
        self.controller: tuple[str, int] | None = None
        self.counts = {"wrong_source": 0, "no_controller": 0, "send_errors": 0,
                       "intruder_sent": 0}
        self.last_send_error = ""
        self._queue: list = []
        self._order = itertools.count()
        self._latest_state: bytes | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @staticmethod
    def _bind(address: tuple[str, int]) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(address)
        except OSError as e:
            sock.close()
            raise ConfigError(f"fault relay: cannot bind UDP {address[0]}:{address[1]}: "
                              f"{e}") from None
        sock.setblocking(False)
        return sock

    @property
    def address(self) -> tuple[str, int]:
        """Where the controller sends its commands (its robot address)."""
        return self._front.getsockname()

    @property
    def intruder_address(self) -> tuple[str, int] | None:
        return None if self._intruder is None else self._intruder.getsockname()

    def set_faults(self, direction: str, config: FaultConfig) -> None:
        """Change one direction's faults while running ("to_robot" / "to_controller")."""
        if direction not in _DIRECTIONS:
            raise ConfigError(f"direction {direction!r}: expected one of {_DIRECTIONS}")
        with self._lock:
            self.injectors[direction].config = config

    # ---- the loop ---------------------------------------------------------------------
    def _drain(self, sock: socket.socket) -> list[tuple[bytes, tuple[str, int]]]:
        out = []
        while True:
            try:
                out.append(sock.recvfrom(_RECV))
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # ICMP port unreachable of an earlier send
                self.counts["send_errors"] += 1

    def _schedule(self, direction: str, data: bytes, now: float) -> None:
        for release, datagram in self.injectors[direction].process(data, now):
            heapq.heappush(self._queue, (release, next(self._order), direction, datagram))

    def _receive(self, now: float) -> None:
        for data, source in self._drain(self._front):
            self.controller = source
            self.checker(data)
            self._schedule("to_robot", data, now)
        for data, source in self._drain(self._back):
            if source != self.robot:
                self.counts["wrong_source"] += 1
                continue
            self._latest_state = data
            if self.controller is None:  # nobody to deliver to: not a packet of the link yet
                self.counts["no_controller"] += 1
                continue
            self._schedule("to_controller", data, now)

    def _send(self, sock: socket.socket, data: bytes, dest) -> None:
        try:
            sock.sendto(data, dest)
        except OSError as e:
            self.counts["send_errors"] += 1
            self.last_send_error = describe_os_error(
                f"send from {sock.getsockname()[0]}:{sock.getsockname()[1]} to "
                f"{dest[0]}:{dest[1]} failed", e)

    def _release(self, now: float) -> None:
        for direction, injector in self.injectors.items():
            for release, data in injector.flush(now):
                heapq.heappush(self._queue, (release, next(self._order), direction, data))
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            if direction == "to_robot":
                self._send(self._back, data, self.robot)
            else:
                self._send(self._front, data, self.controller)

    def _intrude(self) -> None:
        if self._latest_state is not None and self.controller is not None:
            self._send(self._intruder, self._latest_state, self.controller)
            self.counts["intruder_sent"] += 1

    def run(self, duration: float = float("inf")) -> dict:
        """Relay until stop() or `duration` [s]; returns stats()."""
        end = time.monotonic() + duration
        next_intrusion = time.monotonic() + self.intruder_period
        try:
            while not self._stop.is_set() and time.monotonic() < end:
                now = time.monotonic()
                wake = min(self._queue[0][0] if self._queue else now + 0.01,
                           next_intrusion, now + 0.01)
                select.select([self._front, self._back], [], [], max(wake - now, 0.0))
                now = time.monotonic()
                with self._lock:
                    self._receive(now)
                    self._release(now)
                if now >= next_intrusion:
                    self._intrude()
                    next_intrusion += self.intruder_period
        finally:
            for sock in (self._front, self._back, self._intruder):
                if sock is not None:
                    sock.close()
        return self.stats()

    def start(self) -> FaultRelay:
        self._thread = threading.Thread(target=self.run, name="fault-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> dict:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        return self.stats()

    def __enter__(self) -> FaultRelay:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def stats(self) -> dict:
        """Counters per direction, of the relay itself and of the command check."""
        return {**{d: dict(i.counts) for d, i in self.injectors.items()},
                **self.counts, "last_send_error": self.last_send_error or None,
                "commands": dict(self.checker.counts),
                "faults": {d: asdict(i.config) for d, i in self.injectors.items()}}
