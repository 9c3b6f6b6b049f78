"""The whole knee-contact motion over the fault relay, N runs one after the other (issue 15:
"without a fall in 20 of 20 runs"; the CI test runs its first 7 s once,
tests/test_fault_closed_loop.py).

    python -m benchmarks.relay_knee_runs OUT_DIR [--runs 20] [--period 0.005]
        [--duration 11] [--loss 0.1] [--jitter 0.02]

Each run: a robot emulator and a fault relay (its own seed per run) as subprocesses, the
controller in this process (`run_hardware`), its output under OUT_DIR/run_KK. Prints one line
per run and writes OUT_DIR/summary.json: per run fell / fall time / reason / the true base's
largest tilt, the real-time factor and the late-tick fraction; and the count of falls. Run it
with nothing else on the machine: a controller that gets a fraction of a core falls for that
reason alone (README "Performance").
"""

import argparse
import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mcc_drake.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


def _wait_ready(proc: subprocess.Popen, timeout: float) -> None:
    """Read the process's JSON lines until its `ready` event; then keep draining its stdout
    in a thread (a full pipe would block the emulator or the relay mid-run)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith("{") and json.loads(line).get("event") == "ready":
            threading.Thread(target=proc.stdout.read, daemon=True).start()
            return
    raise RuntimeError(f"{proc.args[3]} did not become ready within {timeout} s")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def one_run(out: Path, seed: int, args) -> dict:
    from mcc_drake.analysis.log_format import load_log
    from mcc_drake.run import run_hardware
    from mcc_drake.scenario import load_scenario

    port, relay_port = _free_port(), _free_port()
    emulator = _start("robot-emulator", "--scenario", "knee-contact", "--port", str(port),
                      "--duration", str(args.duration + 60))
    relay = _start("fault-relay", "--robot", f"udp://127.0.0.1:{port}", "--listen",
                   f"udp://127.0.0.1:{relay_port}", "--loss", str(args.loss), "--jitter",
                   str(args.jitter), "--seed", str(seed))
    try:
        _wait_ready(emulator, 60)
        _wait_ready(relay, 30)
        scenario = load_scenario("knee-contact", [f"duration={args.duration}",
                                                  f"controller.control_period={args.period}"])
        run_hardware(scenario, f"udp://127.0.0.1:{relay_port}", out, record_html=False,
                     plots=False)
    finally:
        _stop(relay)
        _stop(emulator)
    summary = json.loads((out / "summary.json").read_text())
    log = load_log(out / "log.npz")
    tilt = float(np.degrees(np.abs(log["base_rpy"][:, :2]).max()))
    return {"seed": seed, "fell": bool(summary["fell"]) or tilt > 30.0,
            "fall_time_s": summary["fall_time_s"], "fall_reason": summary["fall_reason"],
            "stopped_reason": summary["stopped_reason"], "completed": summary["completed"],
            "max_true_tilt_deg": tilt, "real_time_factor": summary["real_time_factor"],
            "late_fraction": summary["hardware"]["missed_deadline_fraction"]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--period", type=float, default=0.005)
    parser.add_argument("--duration", type=float, default=11.0)
    parser.add_argument("--loss", type=float, default=0.1)
    parser.add_argument("--jitter", type=float, default=0.02)
    args = parser.parse_args(argv)
    if args.runs < 1 or not (math.isfinite(args.period) and args.period > 0):
        parser.error("--runs must be >= 1 and --period > 0")
    args.out.mkdir(parents=True, exist_ok=True)
    runs = []
    for k in range(args.runs):
        r = one_run(args.out / f"run_{k:02d}", seed=k + 1, args=args)
        runs.append(r)
        outcome = f"FELL at {r['fall_time_s']} s" if r["fell"] else "ok"
        why = r["fall_reason"] or r["stopped_reason"] or ""
        print(f"run {k:2d} seed {r['seed']}: {outcome} (max tilt {r['max_true_tilt_deg']:.1f}"
              f" deg, {r['real_time_factor']:.2f}x real time, {r['late_fraction']:.1%} late)"
              f" {why}", flush=True)
    falls = sum(r["fell"] or not r["completed"] for r in runs)
    report = {"runs": runs, "falls_or_incomplete": falls, "period": args.period,
              "duration": args.duration, "loss": args.loss, "jitter": args.jitter}
    (args.out / "summary.json").write_text(json.dumps(report, indent=1))
    print(f"{len(runs) - falls} of {len(runs)} runs completed without a fall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
