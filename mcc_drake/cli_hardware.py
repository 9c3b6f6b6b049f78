"""`mcc-drake robot-emulator` and `mcc-drake fault-relay`, and the link options shared with
`mcc-drake run --hardware` (cli.py)."""

from __future__ import annotations

import argparse
import json

from mcc_drake.cli_args import port
from mcc_drake.scenario import load_scenario


def hardware_config(args: argparse.Namespace):
    """HardwareInterfaceConfig of `run --hardware` (address, --bind, --key-file, --insecure)."""
    from mcc_drake.hardware import security
    from mcc_drake.hardware.interface import HardwareInterfaceConfig
    from mcc_drake.hardware.transport import parse_udp_address

    host, port = parse_udp_address(args.hardware)
    local = security.parse_bind(args.bind) if args.bind else (None, 0)
    security.link_key("controller", [host], args.key_file, args.insecure)
    return HardwareInterfaceConfig(robot_address=args.hardware, local_host=local[0],
                                   local_port=local[1], key_file=args.key_file,
                                   insecure=args.insecure)


def add_link_options(parser: argparse.ArgumentParser, bind_help: str) -> None:
    parser.add_argument("--bind", default=None, metavar="HOST[:PORT]", help=bind_help)
    parser.add_argument("--key-file", default=None, metavar="FILE",
                        help="shared key of the link (one line of hex, mode 600); packets "
                        "are authenticated with HMAC-SHA256 under it")


def _cmd_robot_emulator(args: argparse.Namespace) -> int:
    import dataclasses
    import signal

    from mcc_drake.diagrams.simulation import mujoco_robot_config
    from mcc_drake.hardware import security
    from mcc_drake.hardware.emulator import EmulatorConfig, RobotEmulator
    from mcc_drake.sim.mujoco_robot import MujocoRobot

    scenario = load_scenario(args.scenario, list(args.set or []))
    host, port = security.parse_bind(args.bind, args.port) if args.bind else (args.host,
                                                                            args.port)
    config = EmulatorConfig(host=host, port=port, allow_from=args.allow_from,
                            state_rate=args.state_rate, hold_timeout=args.hold_timeout,
                            damp_timeout=args.damp_timeout, max_step=args.max_step,
                            duration=args.duration if args.duration else float("inf"),
                            lockstep=args.lockstep, key_file=args.key_file,
                            insecure=args.insecure, max_gain_ratio=args.max_gain_ratio)
    security.link_key("robot-emulator", [host, args.allow_from], args.key_file,
                      args.insecure)  # a bad key fails before the model loads
    robot_config = dataclasses.replace(mujoco_robot_config(scenario),
                                       control_period=1.0 / config.state_rate)
    robot = MujocoRobot(scenario.scene, scene_params=dict(scenario.scene_params),
                        config=robot_config)
    emulator = RobotEmulator(robot, config)
    # Stop after the tick and print the stats; the caller's handlers come back afterwards
    # (main() is also called in-process, by scripts and tests).
    previous = {sig: signal.signal(sig, lambda *_: emulator.request_stop())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        emulator.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _cmd_fault_relay(args: argparse.Namespace) -> int:
    import signal

    from mcc_drake.hardware import security
    from mcc_drake.hardware.relay import FaultConfig, FaultRelay
    from mcc_drake.hardware.transport import parse_udp_address

    faults = FaultConfig(loss=args.loss, delay=args.delay, jitter=args.jitter,
                         duplicate=args.duplicate, reorder=args.reorder, corrupt=args.corrupt,
                         truncate=args.truncate, wrong_version=args.wrong_version)
    none = FaultConfig()
    relay = FaultRelay(
        parse_udp_address(args.robot), listen=parse_udp_address(args.listen),
        to_robot=faults if args.direction in ("both", "to-robot") else none,
        to_controller=faults if args.direction in ("both", "to-controller") else none,
        seed=args.seed, intruder_rate=args.intruder_rate, intruder_host=args.intruder_host,
        bind=security.parse_bind(args.bind) if args.bind else None,
        key=security.load_key(args.key_file) if args.key_file else None)
    previous = {sig: signal.signal(sig, lambda *_: relay.stop())  # stop, print the counters
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(json.dumps({"event": "ready", "listen": list(relay.address), "robot": args.robot,
                          "intruder": relay.intruder_address}), flush=True)
        stats = relay.run(args.duration if args.duration else float("inf"))
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(json.dumps({"event": "stopped", **stats}), flush=True)
    return 0


def add_parsers(sub) -> None:
    """The robot-emulator and fault-relay subcommands."""
    emu = sub.add_parser("robot-emulator",
                         help="emulate the robot (MuJoCo in real time) on a UDP port")
    emu.add_argument("--scenario", default="knee-contact", help="scene and sensor options")
    emu.add_argument("--host", default="127.0.0.1", help="address to listen on")
    emu.add_argument("--port", type=port, default=15000,
                     help="UDP port, 1-65535 (default 15000)")
    emu.add_argument("--allow-from", default="127.0.0.1",
                     help="accept commands only from this host")
    add_link_options(emu, "address to listen on (overrides --host and --port)")
    emu.add_argument("--insecure", action="store_true", help="allow a non-loopback "
                     "address without --key-file (unauthenticated)")
    emu.add_argument("--max-gain-ratio", type=float, default=2.0,
                     help="refuse commanded servo gains beyond this times the robot's own")
    emu.add_argument("--state-rate", type=float, default=200.0, help="state rate [Hz]")
    emu.add_argument("--hold-timeout", type=float, default=0.05,
                     help="no command for this long: hold [s]")
    emu.add_argument("--damp-timeout", type=float, default=1.0,
                     help="no command for this long: damp [s]")
    emu.add_argument("--max-step", type=float, default=0.1,
                     help="largest accepted target change per state period [rad]")
    emu.add_argument("--duration", type=float, default=None, help="stop after [s] wall time")
    emu.add_argument("--lockstep", action="store_true",
                     help="test mode: one tick per command while commanded (not real time)")
    emu.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value (sim.* noise, scene_params, pushes)")
    emu.set_defaults(func=_cmd_robot_emulator)

    rly = sub.add_parser("fault-relay", help="a UDP relay between controller and robot that "
                         "injects loss, delay, duplicates, reordering and damaged packets")
    rly.add_argument("--robot", required=True, metavar="udp://HOST:PORT",
                     help="the robot (or robot-emulator) address")
    rly.add_argument("--listen", default="udp://127.0.0.1:15001", metavar="udp://HOST:PORT",
                     help="where the controller sends (its --hardware address)")
    add_link_options(rly, "local address toward the robot (default: the address of the "
                      "interface that routes to it); --key-file lets the relay verify the "
                      "commands it checks")
    for name, what in (("loss", "fraction of packets dropped"),
                       ("delay", "fixed delay of every packet [s]"),
                       ("jitter", "extra uniform delay in [0, JITTER] [s]"),
                       ("duplicate", "fraction of packets sent twice"),
                       ("reorder", "fraction held back and sent after the next packet"),
                       ("corrupt", "fraction with one bit flipped"),
                       ("truncate", "fraction cut short"),
                       ("wrong-version", "fraction with a rewritten protocol version")):
        rly.add_argument(f"--{name}", type=float, default=0.0, help=what)
    rly.add_argument("--direction", choices=("both", "to-robot", "to-controller"),
                     default="both", help="which direction the faults apply to")
    rly.add_argument("--seed", type=int, default=0, help="seed of every fault decision")
    rly.add_argument("--intruder-rate", type=float, default=0.0,
                     help="also send copies of the robot's state to the controller from "
                     "another port at this rate [Hz] (it must reject them)")
    rly.add_argument("--intruder-host", default="127.0.0.1",
                     help="address the intruder sends from (e.g. 127.0.0.2)")
    rly.add_argument("--duration", type=float, default=None, help="stop after [s]")
    rly.set_defaults(func=_cmd_fault_relay)
