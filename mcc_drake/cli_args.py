"""Argument helpers of the command line (cli.py): value types and checks that run before any
command starts, the help examples' formatting, and the live view's Meshcat server."""

from __future__ import annotations

import argparse
import json

from mcc_drake.errors import ConfigError


def check_writable_file(path: str, option: str) -> None:
    """A file the command will write: refuse an empty name, a folder, or a parent folder that
    does not exist or cannot be written (ConfigError, before anything runs)."""
    import os
    from pathlib import Path

    if not path.strip():
        raise ConfigError(f"{option} '': an empty file name")
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{option} {path}: is a folder, expected a file name")
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ConfigError(f"{option} {path}: cannot write there (permission denied)")


def port(text: str) -> int:
    """argparse type of a UDP port: an integer in 1..65535."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is outside 1..65535")
    return port

def parse_push(text: str) -> list[str]:
    """--push FX,FY,FZ[@T:DURATION] -> scenario overrides for one push on the base."""
    force_text, _, when = text.partition("@")
    try:
        force = [float(v) for v in force_text.split(",")]
    except ValueError:
        raise ConfigError(
            f"--push {text!r}: forces must be numbers (FX,FY,FZ[@T:DURATION])") from None
    if len(force) != 3:
        raise ConfigError(f"--push {text!r}: expected 3 force components FX,FY,FZ [N]")
    push = {"body": "PELVIS_S", "force": force}
    if when:
        try:
            start, duration = (float(v) for v in when.split(":"))
        except ValueError:
            raise ConfigError(f"--push {text!r}: expected @T:DURATION with numbers [s]") from None
        push.update(start=start, duration=duration)
    return [f"pushes=[{json.dumps(push)}]"]

def live_meshcat():
    """Drake's Meshcat server for `run --meshcat`; prints where to open it."""
    import logging

    from pydrake.geometry import Meshcat

    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # our own line below says what the server is for
    try:
        meshcat = Meshcat()
    finally:
        drake_log.setLevel(level)
    print(f"live view: {meshcat.web_url()} (open it in a browser; it follows the run)",
          flush=True)
    return meshcat

class Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the examples' line breaks."""


def examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def join_negative_values(argv: list[str]) -> list[str]:
    """`--push -40,0,0@8.5:0.5` -> `--push=-40,0,0@8.5:0.5`: argparse takes a value that
    starts with '-' (and is not a plain number) for an option and refuses it."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        value = argv[i + 1] if i + 1 < len(argv) else ""
        if argv[i] == "--push" and value[:1] == "-" and value[1:2] in set("0123456789."):
            out.append(f"--push={value}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out
