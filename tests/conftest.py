"""Helpers shared by several test files (import the helpers with
`from conftest import ...`; pytest puts tests/ on the path).

- mcc-drake subprocesses whose JSON event lines are collected (`Process`, `Emulator`,
  `free_port`): test_emulator, test_fault_link, test_fault_closed_loop;
- stand-ins of the ContactPlan fields the estimator and the IK read (`StandInConstraint`,
  `StandInContact`, `StandInPlan`, `feet_contacts`): test_system_state_estimator,
  test_system_whole_body_ik;
- the MPC tests' contacts (`mpc_feet`, `mpc_elbow`): test_centroidal_mpc,
  test_system_centroidal_mpc.
"""

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from mcc_drake.models import jvrc1


# ---- processes ---------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Process:
    """An `mcc-drake` subprocess whose JSON lines on stdout are collected as events."""

    def __init__(self, *args: str, prefix: tuple[str, ...] = ()):
        """prefix: a command to run it under, e.g. ("ip", "netns", "exec", NAME)."""
        self.proc = subprocess.Popen([*prefix, sys.executable, "-m", "mcc_drake.cli", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.events: list[dict] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            if line.startswith("{"):
                self.events.append(json.loads(line))

    def wait_for(self, event: str, timeout: float, since: int = 0, **match) -> dict:
        """The first `event` with these fields among events[since:]."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for e in self.events[since:]:
                if e["event"] == event and all(e.get(k) == v for k, v in match.items()):
                    return e
            if self.proc.poll() is not None:
                break
            time.sleep(0.01)
        raise AssertionError(f"no {event} {match}: {self.events} "
                             f"{self.proc.stderr.read() if self.proc.poll() is not None else ''}")

    def stop(self) -> dict:
        """SIGINT, wait; the `stopped` event ({} if it never came)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self._reader.join(2)
        return next((e for e in self.events if e["event"] == "stopped"), {})

    def kill(self) -> None:
        """SIGKILL: no goodbye packet, no stopped event (a crash, a power cut)."""
        self.proc.kill()
        self.proc.wait(5)


def Emulator(port: int, *extra: str) -> Process:
    return Process("robot-emulator", "--scenario", "knee-contact", "--port", str(port),
                   "--duration", "120", *extra)


# ---- contact-plan stand-ins ------------------------------------------------------------
@dataclass
class StandInConstraint:
    """The ContactConstraint field the estimator reads."""

    vertices_W: np.ndarray


@dataclass
class StandInContact:
    """The PlannedContact fields the estimator reads."""

    limb: str
    constraint: StandInConstraint
    weight: float
    X_WC: np.ndarray


@dataclass
class StandInPlan:
    """The ContactPlan fields the estimator and the IK read."""

    contacts: list = field(default_factory=list)
    anchor_W: np.ndarray | None = None
    limb_targets: dict = field(default_factory=dict)


def feet_contacts(poses: dict[str, np.ndarray]) -> list[StandInContact]:
    """Both feet in full contact at their contact-frame poses X_WC (4, 4), each with the
    sole's rectangle (jvrc1.SOLE_HALF_SIZE) as its polygon."""
    hx, hy = jvrc1.SOLE_HALF_SIZE
    corners = np.array([[hx, hy, 0], [-hx, hy, 0], [-hx, -hy, 0], [hx, -hy, 0]])
    return [StandInContact(foot, StandInConstraint(corners @ X[:3, :3].T + X[:3, 3]), 1.0, X)
            for foot, X in poses.items()]


# ---- MPC contacts ------------------------------------------------------------------------
@dataclass
class MpcStandInPlan:
    """The fields of motion.ContactPlan that the MPC reads."""

    horizon_contacts: list
    x_ref: np.ndarray
    t: float = 0.0
    contacts: list = field(default_factory=list)


def mpc_feet() -> list:
    """Two 0.2 x 0.08 m soles at y = +-0.1 m on the floor (ContactConstraint, mu 0.5)."""
    from mcc_drake.control.contact import ContactConstraint

    feet = []
    for name, y in (("left_foot", 0.1), ("right_foot", -0.1)):
        X = np.eye(4)
        X[:3, 3] = [0.0, y, 0.0]
        feet.append(ContactConstraint.rectangle(name, X, 0.1, 0.04, 0.5))
    return feet


def mpc_elbow():
    """A 0.1 x 0.06 m elbow contact on a wall to the right, tilted by 45 deg (mu 0.5)."""
    from mcc_drake.control.contact import ContactConstraint
    from mcc_drake.control.so3 import rpy_to_matrix

    X = np.eye(4)
    X[:3, :3] = rpy_to_matrix([-np.pi / 4, 0.0, 0.0])
    X[:3, 3] = [0.1, -0.65, 1.0]
    return ContactConstraint.rectangle("right_elbow", X, 0.05, 0.03, 0.5)
