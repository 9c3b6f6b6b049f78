"""End-to-end faults with the balance controller (slow: real time, real processes on
loopback): the knee-contact motion through 10 % loss and up to 20 ms of jitter without a fall;
the emulator killed and restarted; the controller killed and restarted.

Behaviour under test (docs/hardware_protocol.md "Safety behaviour"): the controller holds when
state goes stale, and a restarted robot or state missing beyond damp_timeout is a latched
safety stop that ends the run (summary.json `stopped_reason`, `hardware.safety_stop`); the
restarted robot is never commanded to move. The robot holds, then damps, when its controller
dies, and accepts the next controller's session cleanly (HOLD re-arms it, then RUN)."""

import json
import math
import threading
import time

import numpy as np
import pytest
from conftest import Emulator, Process, free_port
from pydrake.systems.analysis import Simulator

from mcc_drake.analysis.log_format import load_log
from mcc_drake.hardware.interface import HardwareInterfaceConfig, RobotHardwareInterface
from mcc_drake.run import run_hardware
from mcc_drake.scenario import load_scenario

UNSAFE_REASONS = {"joint limit", "step", "damping", "gains", "foreign session", "wrong_session",
                  "replay", "session start"}
pytestmark = pytest.mark.slow
# The loss-and-jitter run: the knee-contact motion's first 7 s at the paper's 5 ms period:
# the CoM shifted onto the right foot, the left foot lifted, the knee's swing and touch-down
# (6.0 s) and the CoM moving over foot and knee. Before the stabilizer's angular feedback
# took the IK's commanded base as its reference (README "Tuning"), the swing had no balance
# margin (stance CoP at 47-50 mm of the sole's 50 mm half-width in plain simulation) and the
# link's faults decided the outcome (falls in 17-30 % of runs at 5 and 8 ms); with it the
# whole motion over the relay passed 20 of 20 runs (benchmarks/relay_knee_runs.py, max tilt
# <= 5.3 deg).
RELAY_DURATION = "duration=7.0"
RELAY_PERIOD = "controller.control_period=0.005"


def _modes(process: Process, since: int = 0) -> list[tuple[str, str]]:
    return [(e["mode"], e["reason"]) for e in process.events[since:] if e["event"] == "mode"]


def test_knee_motion_through_loss_and_jitter_without_falling(tmp_path):
    """10 % of the packets lost and 0..20 ms of jitter in both directions (reordering them),
    through the left foot's lift-off (4.3 s), the knee's swing and touch-down (6.0 s) and the
    CoM shift onto the knee."""
    port, relay_port = free_port(), free_port()
    emulator = Emulator(port)
    relay = Process("fault-relay", "--robot", f"udp://127.0.0.1:{port}", "--listen",
                    f"udp://127.0.0.1:{relay_port}", "--loss", "0.1", "--jitter", "0.02",
                    "--seed", "1")
    try:
        emulator.wait_for("ready", 60)
        relay.wait_for("ready", 30)
        run_hardware(load_scenario("knee-contact", [RELAY_DURATION, RELAY_PERIOD]),
                     f"udp://127.0.0.1:{relay_port}", tmp_path / "hw",
                     record_html=False, plots=False)
        time.sleep(0.1)
    finally:
        relay_stats = relay.stop()
        robot = emulator.stop()
    summary = json.loads((tmp_path / "hw" / "summary.json").read_text())
    hw = summary["hardware"]
    # A controller starved of CPU (a loaded machine) runs slower than the robot; say so.
    assert not summary["fell"] and summary["completed"], (
        f"fell at {summary['fall_time_s']} s ({summary['fall_reason']}), stopped: "
        f"{summary['stopped_reason']}; the controller ran at {summary['real_time_factor']:.2f}"
        f" x real time with {hw['missed_deadline_fraction']:.0%} of its ticks late; link "
        f"events {hw['events']}; robot modes {_modes(emulator)}")
    assert hw["safety_stop"] is None
    # The faults happened and were handled: losses show as fewer states, the jitter as
    # out-of-order packets, counted by reason.
    assert hw["states_received"] > 0.5 * hw["ticks"]
    assert hw["rejected_by_reason"].get("out_of_order", 0) > 0.1 * hw["states_received"]
    assert set(hw["rejected_by_reason"]) <= {"out_of_order", "duplicate"}
    for direction in ("to_robot", "to_controller"):
        counts = relay_stats[direction]
        assert 0.08 < counts["dropped"] / counts["received"] < 0.12, relay_stats
    # Nothing unsafe reached the robot, and the robot stayed up (its true base pose).
    assert relay_stats["commands"]["undecodable"] == relay_stats["commands"]["outside_limits"] == 0
    assert not UNSAFE_REASONS & set(robot["reject_reasons"]), robot["reject_reasons"]
    log = load_log(tmp_path / "hw" / "log.npz")
    tilts = np.abs(log["base_rpy"][:, :2]).max(axis=1)
    tilt, worst = tilts.max(), int(np.argmax(tilts))
    assert tilt < math.radians(10) and log["base_position"][:, 2].min() > 0.7, (
        f"true base tilt {math.degrees(tilt):.1f} deg at t = {log['t'][worst]:.3f} s (rpy "
        f"{log['base_rpy'][worst].round(3)}, height {log['base_position'][worst, 2]:.3f} m; "
        f"estimated rpy {log['base_rpy_estimated'][worst].round(3)})")
    # Through the contact changes: the left foot lifted, the knee on its block carrying load
    # (its sheet's reading; a median: over this link the knee's normal-force loop chatters,
    # 0-500 N within 0.1 s in some runs, README "Status", which this test does not hide: it
    # checks the balance, not the force tracking).
    end = log["t"] >= 6.5
    assert end.sum() > 80
    fz = log["foot_wrenches"][end].reshape(-1, 2, 6)[:, :, 5]
    knee = -log["wrench_measured_left_knee"][end, 5]
    assert np.abs(fz[:, 0]).max() < 20.0 and np.median(knee) > 100.0, (fz, knee)
    print(f"loss+jitter: max tilt {math.degrees(tilt):.2f} deg, min height "
          f"{log['base_position'][:, 2].min():.3f} m, max state age {hw['max_state_age_ms']:.1f}"
          f" ms, stale events {hw['stale_events']}, rejected {hw['rejected_by_reason']}, "
          f"missed deadlines {hw['missed_deadline_fraction']:.4f}, robot modes "
          f"{[m for m, _ in _modes(emulator)]}")


@pytest.mark.parametrize("damp_timeout, stop_reason", [
    (1.0, "no fresh state"),  # the new robot comes up after the controller stopped
    (8.0, "robot restarted"),  # it comes up while the controller holds
])
def test_emulator_killed_and_restarted(tmp_path, damp_timeout, stop_reason):
    port = free_port()
    emulator = Emulator(port)
    emulator.wait_for("ready", 60)
    restarted: list[Process] = []

    def kill_and_restart():
        emulator.wait_for("mode", 60, mode="RUN")
        time.sleep(1.5)
        emulator.kill()
        restarted.append(Emulator(port))

    chaos = threading.Thread(target=kill_and_restart, daemon=True)
    chaos.start()
    try:
        result = run_hardware(
            load_scenario("knee-contact", ["duration=20"]), f"udp://127.0.0.1:{port}",
            tmp_path / "hw", record_html=False, plots=False,
            interface_config=HardwareInterfaceConfig(damp_timeout=damp_timeout))
        chaos.join(5)
        restarted[0].wait_for("ready", 60)
        time.sleep(0.5)  # what the controller does after its run ends reaches the robot
    finally:
        for p in [emulator, *restarted]:
            p.stop()
    summary = json.loads((tmp_path / "hw" / "summary.json").read_text())
    hw = summary["hardware"]
    assert not summary["completed"] and stop_reason in summary["stopped_reason"]
    assert stop_reason in hw["safety_stop"]["reason"]
    assert hw["stale_events"] == 1 and [e[1] for e in hw["events"]][:1] == ["stale"]
    # It stopped at the kill: the run lasted from RUN to the kill plus the stop's timeout.
    assert summary["simulated_s"] < 1.0 + 1.5 + damp_timeout + 1.0
    # The restarted robot was never commanded to move: the old controller's commands are
    # addressed to its previous life and refused (answered with states naming its session).
    new = restarted[0]
    assert "RUN" not in [m for m, _ in _modes(new)]
    stats = new.stop()
    assert set(stats["reject_reasons"]) <= {"wrong_session"} and stats["sessions"] == 0
    assert result.summary["hardware"]["robot_restarts"] == (1 if damp_timeout > 5 else 0)


def test_controller_killed_and_restarted(tmp_path):
    port = free_port()
    emulator = Emulator(port)
    controller = None
    interface = None
    try:
        emulator.wait_for("ready", 60)
        controller = Process("run", "knee-contact", "--hardware", f"udp://127.0.0.1:{port}",
                             "--set", "duration=30", "--no-html", "--quiet", "--out",
                             str(tmp_path / "first"))
        emulator.wait_for("mode", 90, mode="RUN")
        time.sleep(1.0)
        since = len(emulator.events)
        controller.kill()
        damp = emulator.wait_for("mode", 5, since, mode="DAMP")
        modes = _modes(emulator, since)
        assert [m for m, _ in modes] == ["HOLD", "DAMP"]
        assert all(r.startswith("no command for") for _, r in modes)
        hold = next(e for e in emulator.events[since:] if e.get("mode") == "HOLD")
        assert 0.9 < damp["t"] - hold["t"] < 1.1

        # A new controller (a new session from a new port): it re-arms the damping robot with
        # HOLD at its measured posture, then commands it.
        since = len(emulator.events)
        interface = RobotHardwareInterface(HardwareInterfaceConfig(
            robot_address=f"udp://127.0.0.1:{port}"), period=0.005)
        context = interface.CreateDefaultContext()
        command = interface.joint_position_command_port.FixValue(context, np.zeros(32))
        simulator = Simulator(interface, context)
        simulator.set_target_realtime_rate(1.0)
        simulator.Initialize()
        command.GetMutableData().set_value(
            interface.GetOutputPort("joint_positions").Eval(context))
        simulator.AdvanceTo(0.5)
        session = emulator.wait_for("session", 2, since, session=interface.session)
        assert session["t"] > damp["t"]
        assert [m for m, _ in _modes(emulator, since)] == ["HOLD", "RUN"]
        assert _modes(emulator, since)[0][1] == "HOLD commanded"
        st = interface.link_report(context)
        assert st["safety_stop"] is None and st["rejected_total"] == 0
    finally:
        if interface is not None:
            interface.close()
        if controller is not None and controller.proc.poll() is None:
            controller.kill()
        stats = emulator.stop()
    assert stats["rejected"] == 0 and stats["sessions"] == 2
