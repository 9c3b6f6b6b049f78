"""The controller against the robot emulator over UDP on loopback, in real time.

`hardware_round_trip`: the link's round trip measured by the robot (emulator/RobotEmulator):
state k leaves the robot at t1; the command answering it (state_seq = k) is taken in by the
robot at t4; the controller's hold of state k (from its kernel arrival to the command's send,
the command's `state_age`) is subtracted: t4 - t1 - state_age. That is both network legs and
both ends' socket servicing, not the controller's wait for its tick nor its compute.
`hardware_round_trip_controller_side`: the same from the controller (command sent -> kernel
arrival of the first state acknowledging it, minus the robot's hold `command_age`).
`hardware_state_to_command`: the whole loop t4 - t1 (includes the controller's tick wait
and compute; for reference).
`hardware_missed_deadline_fraction`: fraction of 5 ms control ticks that ended more than
1 ms after their period (run_hardware).
One 6 s knee-contact run: `mcc-drake robot-emulator` in a subprocess, `run_hardware` here.
"""

import json
import signal
import socket
import subprocess
import sys
import threading

from mcc_drake.run import run_hardware
from mcc_drake.scenario import load_scenario

DURATION = 6.0  # [s] of the knee motion (CoM shift and lift-off)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _figure(stats: dict) -> dict:
    return {"median_ms": float(stats["median_ms"]), "p99_ms": float(stats["p99_ms"]),
            "n": int(stats["n"])}


def run() -> dict[str, dict]:
    port = _free_port()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "mcc_drake.cli", "robot-emulator", "--scenario", "knee-contact",
         "--port", str(port), "--duration", str(DURATION + 60.0)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    events: list[dict] = []
    ready = threading.Event()

    def read() -> None:
        for line in emulator.stdout:
            events.append(json.loads(line))
            ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        if not ready.wait(60):
            raise RuntimeError("the robot emulator did not start")
        scenario = load_scenario("knee-contact", [f"duration={DURATION}"])
        result = run_hardware(scenario, f"udp://127.0.0.1:{port}", None, record_html=False,
                              plots=False)
    finally:
        emulator.send_signal(signal.SIGINT)  # it prints its `stopped` event with the stats
        emulator.wait(timeout=10)
        reader.join(5)
    stopped = next(e for e in events if e["event"] == "stopped")
    link = result.summary["hardware"]
    return {
        "hardware_round_trip": _figure(stopped["round_trip"]),
        "hardware_round_trip_controller_side": {
            "median_ms": float(link["round_trip_median_ms"]),
            "p99_ms": float(link["round_trip_p99_ms"]), "n": int(link["ticks"])},
        "hardware_state_to_command": _figure(stopped["state_to_command"]),
        "hardware_missed_deadline_fraction": {"value": float(link["missed_deadline_fraction"])},
    }
