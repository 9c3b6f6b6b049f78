"""The hardware link between two hosts: network namespaces on one hub, an intruder on it.

Four network namespaces: `robot` (the emulator), `controller` (RobotHardwareInterface, in a
thread that entered the namespace), `intruder`, and `switch` holding a Linux bridge joined to
each host by a veth pair. The bridge forgets every address at once (ageing_time 0), so it
floods every frame to every port like a hub or a shared radio: the intruder sees all the
link's traffic, as anyone on a robot's network can. Each host has its own address on
10.77.0.0/24; the controller binds the address that routes to the robot by default.

The intruder (an AF_PACKET socket on its interface) captures the authenticated packets of
both directions and then sends, as Ethernet frames with the real hosts' MAC, IP and UDP
source addresses (spoofing is easy), replays of captured commands (the session start among
them) and states, and correctly framed commands and states under another key and without a
key; and, from its own address, copies of commands. Every one is counted, exactly, by reason
at its receiver (duplicate / out_of_order, bad_tag, wrong_source), and the robot is
unaffected: one controller session, no unsafe rejection, no DAMP, no fall.

The test creates and deletes its namespaces itself (unique names; deleted in the fixture's
finalizer, also on failure) and skips, with the kernel's message, only where namespaces or
bridges cannot be created.
"""

import ctypes
import json
import math
import os
import socket
import subprocess
import threading
import time
import uuid

import numpy as np
import pytest
from conftest import Process

from mcc_drake.hardware import protocol
from mcc_drake.hardware.protocol import JointCommand, Key, Mode, ProtocolLayout
from mcc_drake.models import jvrc1

LAYOUT = ProtocolLayout.default()
Q0 = jvrc1.initial_joint_vector()
SUBNET = "10.77.0"
ADDRESS = {"robot": f"{SUBNET}.1", "controller": f"{SUBNET}.2", "intruder": f"{SUBNET}.3"}
PORT = 15000
_CLONE_NEWNET = 0x40000000
_ETH_P_ALL, _PACKET_OUTGOING = 0x0003, 4


def _ip(*args: str) -> None:
    result = subprocess.run(["ip", *args], capture_output=True, text=True)
    if result.returncode:
        raise OSError(f"ip {' '.join(args)}: {result.stderr.strip()}")


class Lan:
    """The namespaces and the hub (see the module docstring)."""

    def __init__(self):
        tag = f"mcc{os.getpid() % 10000}{uuid.uuid4().hex[:4]}"
        self.ns = {role: f"{tag}{role[0]}" for role in ("robot", "controller", "intruder",
                                                        "switch")}
        self.created: list[str] = []

    def create(self) -> None:
        for name in self.ns.values():
            _ip("netns", "add", name)
            self.created.append(name)
        switch = self.ns["switch"]
        _ip("-n", switch, "link", "add", "hub", "type", "bridge", "ageing_time", "0")
        _ip("-n", switch, "link", "set", "hub", "up")
        for role in ("robot", "controller", "intruder"):
            ns, port = self.ns[role], f"p{role[0]}"
            _ip("-n", switch, "link", "add", port, "type", "veth", "peer", "name", "eth0",
                "netns", ns)
            _ip("-n", switch, "link", "set", port, "master", "hub", "up")
            _ip("-n", ns, "addr", "add", f"{ADDRESS[role]}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")

    def delete(self) -> None:
        for name in reversed(self.created):
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
        self.created.clear()

    def prefix(self, role: str) -> tuple[str, ...]:
        return ("ip", "netns", "exec", self.ns[role])

    def enter(self, role: str) -> None:
        """Move the calling thread into the role's network namespace."""
        libc = ctypes.CDLL(None, use_errno=True)
        fd = os.open(f"/run/netns/{self.ns[role]}", os.O_RDONLY)
        try:
            if libc.setns(fd, _CLONE_NEWNET):
                raise OSError(ctypes.get_errno(), "setns")
        finally:
            os.close(fd)

    def run_in(self, role: str, fn, *args, **kwargs):
        """fn(*args, **kwargs) in a thread inside the role's namespace; its result."""
        out = {}

        def target():
            try:
                self.enter(role)
                out["value"] = fn(*args, **kwargs)
            except BaseException as e:  # noqa: BLE001 - re-raised in the caller
                out["error"] = e

        thread = threading.Thread(target=target, name=f"netns-{role}")
        thread.start()
        thread.join()
        if "error" in out:
            raise out["error"]
        return out["value"]


@pytest.fixture(scope="module")
def lan():
    lan = Lan()
    try:
        lan.create()
    except (OSError, FileNotFoundError) as e:
        lan.delete()
        pytest.skip(f"network namespaces or bridges refused here: {e}")
    try:
        yield lan
    finally:
        lan.delete()


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "robot.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(os.urandom(32).hex() + "\n")
    return str(path)


def test_namespaces_are_separate_hosts(lan):
    """The robot's address is not local to the controller's host, and the route to it
    starts at the controller's own address (what it binds by default)."""
    from mcc_drake.hardware import security

    def probe():
        return security.route_source(ADDRESS["robot"], PORT), security.is_loopback(
            ADDRESS["robot"])

    assert lan.run_in("controller", probe) == (ADDRESS["controller"], False)
    names = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert all(name in names for name in lan.ns.values())


# ---- the intruder -----------------------------------------------------------------------
class Intruder(threading.Thread):
    """Captures the link's frames on the hub, then attacks (the module docstring)."""

    def __init__(self, lan: Lan, *, capture: int, rounds: int, period: float = 0.01):
        super().__init__(daemon=True, name="intruder")
        self.lan, self.capture, self.rounds, self.period = lan, capture, rounds, period
        self.commands: list[bytes] = []  # captured command frames
        self.states: list[bytes] = []
        self.sent = dict.fromkeys(("command_replays", "command_forgeries", "state_replays",
                                   "state_forgeries", "own_address"), 0)
        self.error: BaseException | None = None
        self.done = threading.Event()

    @staticmethod
    def _split(frame: bytes):
        """frame -> (UDP payload offset, payload) of an IPv4/UDP frame, else None."""
        if len(frame) < 42 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
            return None
        start = 14 + 4 * (frame[14] & 0x0F) + 8
        return start, frame[start:]

    @staticmethod
    def _with_payload(frame: bytes, start: int, payload: bytes) -> bytes:
        """The frame with a same-length payload and the UDP checksum off (0, allowed for
        IPv4: the captured one may be a partial offload sum)."""
        out = bytearray(frame[:start] + payload)
        out[start - 2: start] = b"\0\0"
        return bytes(out)

    def run(self):
        try:
            self.lan.enter("intruder")
            self._attack()
        except BaseException as e:  # noqa: BLE001 - reported by the test
            self.error = e
        finally:
            self.done.set()

    def _attack(self):
        sniff = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
        own = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        own.bind((ADDRESS["intruder"], 0))
        try:
            sniff.bind(("eth0", 0))
            sniff.settimeout(0.5)
            deadline = time.monotonic() + 120
            while (len(self.commands) < self.capture or len(self.states) < self.capture) \
                    and time.monotonic() < deadline:
                try:
                    frame, address = sniff.recvfrom(65535)
                except TimeoutError:
                    continue
                split = self._split(frame)
                if address[2] == _PACKET_OUTGOING or split is None:
                    continue
                magic = split[1][:4]
                if magic == protocol.COMMAND_MAGIC and len(self.commands) < self.capture:
                    self.commands.append(frame)  # from the first: the session handshake
                elif magic == protocol.STATE_MAGIC and len(self.states) < self.capture:
                    self.states.append(frame)
            stranger = Key(os.urandom(32))
            rng = np.random.default_rng(0)
            for k in range(self.rounds):
                command = self.commands[0 if k == 0 else int(rng.integers(len(self.commands)))]
                state = self.states[int(rng.integers(len(self.states)))]
                sniff.send(self._with_payload(command, *self._split(command)))
                self.sent["command_replays"] += 1
                sniff.send(self._with_payload(state, *self._split(state)))
                self.sent["state_replays"] += 1
                # Forgeries: a newer sequence number, the real sessions, DAMP / absurd values,
                # under a key of its own or none.
                start, payload = self._split(command)
                c = protocol.decode_command(LAYOUT, payload, None)
                forged = JointCommand(seq=c.seq + 10**6, state_seq=c.state_seq,
                                      t_controller=c.t_controller, mode=Mode.DAMP,
                                      q_target=Q0, session=c.session,
                                      peer_session=c.peer_session, session_start=k % 3 == 0)
                sniff.send(self._with_payload(command, start, protocol.encode_command(
                    LAYOUT, forged, stranger if k % 2 else protocol.NO_KEY)))
                self.sent["command_forgeries"] += 1
                start, payload = self._split(state)
                s = protocol.decode_state(LAYOUT, payload, None)
                s.seq += 10**6
                s.joint_positions = s.joint_positions + 0.3
                sniff.send(self._with_payload(state, start, protocol.encode_state(
                    LAYOUT, s, stranger if k % 2 else protocol.NO_KEY)))
                self.sent["state_forgeries"] += 1
                own.sendto(payload if k % 2 else self._split(command)[1],
                           (ADDRESS["robot"], PORT))
                self.sent["own_address"] += 1
                time.sleep(self.period)
        finally:
            sniff.close()
            own.close()


def udp_receive_drops(lan: Lan, role: str) -> int:
    """Datagrams the kernel of a host dropped for a full socket buffer (RcvbufErrors)."""
    text = subprocess.run([*lan.prefix(role), "cat", "/proc/net/snmp"], capture_output=True,
                          text=True).stdout
    names, values = [line.split()[1:] for line in text.splitlines() if line.startswith("Udp:")]
    return int(values[names.index("RcvbufErrors")])


def _emulator(lan: Lan, key_file: str, *extra: str) -> Process:
    return Process("robot-emulator", "--scenario", "knee-contact", "--bind",
                   f"{ADDRESS['robot']}:{PORT}", "--allow-from", ADDRESS["controller"],
                   "--key-file", key_file, "--duration", "300", *extra,
                   prefix=lan.prefix("robot"))


def _assert_intrusion_rejected(intruder: Intruder, robot: dict, report: dict,
                               lan: Lan) -> None:
    """Every intruding packet counted by reason at its receiver, nothing else rejected."""
    assert intruder.error is None, intruder.error
    # Exact counts need every datagram delivered: none dropped by a host's kernel for a full
    # socket buffer (a receiver starved of CPU for a moment).
    assert {r: udp_receive_drops(lan, r) for r in ("robot", "controller")} == {
        "robot": 0, "controller": 0}
    sent = intruder.sent
    assert sent["command_replays"] == intruder.rounds > 0
    reasons = dict(robot["reject_reasons"])
    assert reasons.pop("duplicate", 0) + reasons.pop("out_of_order", 0) == sent["command_replays"]
    assert reasons == {"malformed_bad_tag": sent["command_forgeries"]}, robot["reject_reasons"]
    assert robot["wrong_source"] == sent["own_address"]
    assert robot["sessions"] == 1 and robot["authenticated"]
    by_reason = dict(report["rejected_by_reason"])
    assert by_reason.pop("duplicate", 0) + by_reason.pop("out_of_order", 0) == (
        sent["state_replays"])
    # No genuine state is rejected: nothing implausible (robot_time, ...), nothing else. (A
    # robot_time rejection was the emulator answering two session requests of the connect
    # within one lockstep tick, both at its stamp: tests/test_emulator.py
    # test_each_controller_session_gets_one_state_per_tick_with_a_new_robot_time.)
    assert by_reason == {"bad_tag": sent["state_forgeries"]}, report["rejected_by_reason"]
    assert report["safety_stop"] is None


def test_an_intruder_on_the_robots_network_cannot_command_it(lan, key_file):
    """The link layer between the hosts (fast): the controller holds the standing posture
    over the authenticated link while the intruder attacks."""
    from pydrake.systems.analysis import Simulator

    from mcc_drake.hardware.interface import HardwareInterfaceConfig, RobotHardwareInterface

    emulator = _emulator(lan, key_file)
    intruder = Intruder(lan, capture=30, rounds=60, period=0.01)
    try:
        emulator.wait_for("ready", 60)

        def control():
            interface = RobotHardwareInterface(HardwareInterfaceConfig(
                robot_address=f"udp://{ADDRESS['robot']}:{PORT}", key_file=key_file), period=0.005)
            try:
                context = interface.CreateDefaultContext()
                interface.joint_position_command_port.FixValue(context, Q0)
                simulator = Simulator(interface, context)
                simulator.set_target_realtime_rate(1.0)
                simulator.Initialize()
                intruder.start()
                t = 0.0
                while not intruder.done.is_set() and t < 60:
                    t += 0.1
                    simulator.AdvanceTo(t)
                simulator.AdvanceTo(t + 0.2)  # every intruding state has arrived and is counted
                return (interface.transport.local_address, interface.session,
                        interface.link_report(context))
            finally:
                interface.close()

        local, session, report = lan.run_in("controller", control)
        time.sleep(0.1)
    finally:
        robot = emulator.stop()
    assert local[0] == ADDRESS["controller"]  # bound the address that routes to the robot
    assert [e["session"] for e in emulator.events if e["event"] == "session"] == [session]
    _assert_intrusion_rejected(intruder, robot, report, lan)
    modes = [e["mode"] for e in emulator.events if e["event"] == "mode"]
    assert "DAMP" not in modes
    assert robot["base_pose"][2] > 0.8  # still standing
    print(f"intruder {intruder.sent}; robot rejected {robot['reject_reasons']}, wrong source "
          f"{robot['wrong_source']}; controller rejected {report['rejected_by_reason']}")


@pytest.mark.slow
def test_knee_motion_between_two_hosts_with_an_intruder(lan, key_file, tmp_path):
    """The knee-contact motion (11 s) from the controller's host to the robot's over the
    authenticated link, while the intruder attacks: no fall, every intruding packet rejected.

    The emulator runs in lockstep (one tick per command while commanded; the controller waits
    up to 50 ms for each acknowledgement): on a loaded 2-core CI machine a controller slower
    than real time would otherwise fail for want of CPU, not of the link (the real-time runs
    are tests/test_fault_closed_loop.py). The network, the addresses, the keys, the protocol
    and the processes are the real ones. This run replaces the loopback one of
    tests/test_emulator.py, and checks what it checked: the summary, the emulator's true
    base pose upright throughout, and the robot damping once commands stop."""
    from mcc_drake.analysis.log_format import load_log
    from mcc_drake.hardware.interface import HardwareInterfaceConfig
    from mcc_drake.run import run_hardware
    from mcc_drake.scenario import load_scenario

    emulator = _emulator(lan, key_file, "--lockstep")
    intruder = Intruder(lan, capture=200, rounds=150, period=0.01)
    try:
        ready = emulator.wait_for("ready", 60)
        assert ready["state_bytes"] == 1460 and ready["command_bytes"] == 836
        intruder.start()  # it captures the first 200 packets each way, then attacks
        lan.run_in(
            "controller", run_hardware, load_scenario("knee-contact"),
            f"udp://{ADDRESS['robot']}:{PORT}", tmp_path / "hw", record_html=False,
            plots=False, interface_config=HardwareInterfaceConfig(
                key_file=key_file, sync_timeout=0.05))
        intruder.done.wait(5)
        t_end = time.monotonic()
        emulator.wait_for("mode", 3, mode="DAMP")  # commands stopped: hold, then damp
        assert time.monotonic() - t_end < 2.5
    finally:
        robot = emulator.stop()
    summary = json.loads((tmp_path / "hw" / "summary.json").read_text())
    hw = summary["hardware"]
    assert not summary["fell"] and summary["completed"], (
        summary["fall_reason"], summary["stopped_reason"], summary["real_time_factor"],
        hw["events"][:10], [e for e in emulator.events if e["event"] == "mode"][:10])
    assert summary["hardware_authenticated"] and summary["hardware_local_address"].startswith(
        ADDRESS["controller"] + ":")
    assert intruder.done.is_set() and intruder.sent["command_replays"] == 150
    _assert_intrusion_rejected(intruder, robot, hw, lan)
    log = load_log(tmp_path / "hw" / "log.npz")
    assert log["t"][-1] >= 11.0 - 1e-9 and np.all(np.isfinite(log["base_position"]))
    tilt = np.abs(log["base_rpy"][:, :2]).max()
    assert tilt < math.radians(10) and log["base_position"][:, 2].min() > 0.7, tilt
    assert np.all(np.isnan(log["com_true"]))
    modes = [(e["mode"], e["reason"]) for e in emulator.events if e["event"] == "mode"]
    assert [m for m, _ in modes][-2:] == ["HOLD", "DAMP"] and modes[-1][1].startswith(
        "no command for")
    assert "DAMP" not in [m for m, _ in modes[:-1]]
    print(f"two hosts + intruder: {summary['real_time_factor']:.2f} x real time, max tilt "
          f"{math.degrees(tilt):.2f} deg, intruder {intruder.sent}, robot rejected "
          f"{robot['reject_reasons']}, answers {robot['answers']}, controller rejected "
          f"{hw['rejected_by_reason']}")
