"""The controller against the robot emulator over UDP on loopback, in real time.

`hardware_round_trip`: command -> the robot state acknowledging it, minus the robot's hold
time (median / p99 over the run, from the interface's link statistics).
`hardware_missed_deadline_fraction`: fraction of 5 ms control ticks that missed real time.
One 6 s knee-contact run: `mcc-drake robot-emulator` in a subprocess, `run_hardware` here.
"""

import socket
import subprocess
import sys
import time

from mcc_drake.run import run_hardware
from mcc_drake.scenario import load_scenario

DURATION = 6.0  # [s] of the knee motion (CoM shift and lift-off)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run() -> dict[str, dict]:
    port = _free_port()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "mcc_drake.cli", "robot-emulator", "--scenario", "knee-contact",
         "--port", str(port), "--duration", str(DURATION + 15.0)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(3.0)  # the emulator builds its model and settles
        scenario = load_scenario("knee-contact", [f"duration={DURATION}"])
        result = run_hardware(scenario, f"udp://127.0.0.1:{port}", None, record_html=False,
                              plots=False)
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    link = result.summary["hardware"]
    return {
        "hardware_round_trip": {"median_ms": float(link["round_trip_median_ms"]),
                                "p99_ms": float(link["round_trip_p99_ms"]),
                                "n": int(link["ticks"])},
        "hardware_missed_deadline_fraction": {"value": float(link["missed_deadline_fraction"])},
    }
