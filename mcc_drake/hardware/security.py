"""Addresses and keys of the hardware link: which local address to bind, the shared key from a
key file, and the rule for running without one.

- `route_source(host)`: the local address of the interface that routes to `host` (a UDP
  socket `connect`ed to it; no packet is sent), so a controller talking to a robot on the LAN
  binds its LAN address instead of loopback (from which every send to the LAN fails);
- `parse_bind("HOST[:PORT]")`: the `--bind` option of the controller, emulator and relay;
- `load_key(path)`: the link's shared key (hex, >= 16 bytes), refused when the file's
  permissions let group or others read or write it;
- `require_key_or_loopback(...)`: no key is allowed on loopback (simulation) with a warning,
  and refused for any other address unless `insecure` (`--insecure`).

Key file: one line of hex, e.g. `python3 -c "import secrets; print(secrets.token_hex(32))"`
written with umask 077 (README "Running on a robot").
"""

from __future__ import annotations

import ipaddress
import logging
import os
import socket
import stat
from pathlib import Path

from mcc_drake.errors import ConfigError
from mcc_drake.hardware.protocol import NO_KEY, Key

_log = logging.getLogger("mcc_drake.hardware.security")

#: Shortest accepted key [bytes] (128 bits; 32 recommended).
MIN_KEY_BYTES = 16


def resolve_host(host: str) -> str:
    try:
        return socket.gethostbyname(host)
    except OSError as e:
        raise ConfigError(f"cannot resolve host {host!r}: {e}") from None


def route_source(host: str, port: int = 9) -> str:
    """The local IPv4 address the kernel would send from to reach host:port."""
    address = resolve_host(host)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect((address, port))
        except OSError as e:
            raise ConfigError(f"no route to {host} ({address}:{port}): [Errno {e.errno}] "
                              f"{e.strerror}; check the network or give --bind HOST") from None
        return s.getsockname()[0]


def parse_bind(text: str, default_port: int = 0) -> tuple[str, int]:
    """'HOST[:PORT]' -> (host, port); ConfigError when malformed."""
    host, sep, port = text.rpartition(":") if ":" in text else (text, "", "")
    if not sep:
        host, port = text, ""
    if not host:
        raise ConfigError(f"--bind {text!r}: expected HOST[:PORT]")
    if port == "":
        return host, default_port
    try:
        value = int(port)
    except ValueError:
        raise ConfigError(f"--bind {text!r}: port {port!r} is not a number") from None
    if not 0 <= value < 65536:
        raise ConfigError(f"--bind {text!r}: port must be in 0..65535")
    return host, value


def is_loopback(host: str) -> bool:
    return ipaddress.ip_address(resolve_host(host)).is_loopback


def load_key(path: str | os.PathLike) -> Key:
    """The shared key of a key file (one line of hex). ConfigError when the file is missing,
    readable or writable by group or others, not hex, or shorter than MIN_KEY_BYTES."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = path.read_text().strip()
    except OSError as e:
        raise ConfigError(f"key file {path}: {e.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"key file {path}: permissions {stat.filemode(mode)} let group or "
                          f"others read or change the key; run `chmod 600 {path}`")
    try:
        secret = bytes.fromhex(text)
    except ValueError:
        raise ConfigError(f"key file {path}: expected one line of hex digits") from None
    if len(secret) < MIN_KEY_BYTES:
        raise ConfigError(f"key file {path}: key of {len(secret)} bytes, at least "
                          f"{MIN_KEY_BYTES} needed (32 recommended)")
    return Key(secret)


def link_key(who: str, hosts: list[str], key_file: str | None, insecure: bool) -> Key:
    """The key of one end of the link: from key_file, or none, which is allowed for loopback
    addresses (with a warning) and for others only when `insecure`."""
    if key_file:
        return load_key(key_file)
    outside = [h for h in hosts if not is_loopback(h)]
    if outside and not insecure:
        raise ConfigError(f"{who}: {', '.join(outside)} is not a loopback address: an "
                          "unauthenticated link would let anyone on that network command the "
                          "robot; give --key-file (README 'Running on a robot') or --insecure")
    if (who, tuple(hosts)) not in _warned:
        _warned.add((who, tuple(hosts)))
        _log.warning("%s: no --key-file: packets are not authenticated (%s)", who,
                     "--insecure" if outside else "loopback simulation only")
    return NO_KEY


_warned: set = set()
