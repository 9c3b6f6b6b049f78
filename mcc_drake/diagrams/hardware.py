"""MakeHardwareDiagram: the controller diagram connected to a robot over the network.

The interface (mcc_drake/hardware/interface.py) has the robot-side ports of MujocoRobot (no
ground truth), so the closed loop is built by the same `BuildClosedLoop`. Run it
paced at real time, one control period per step (what `mcc_drake.run.run_hardware` does,
with the log and the safety handling):

    diagram = MakeHardwareDiagram(scenario, address="udp://127.0.0.1:15000")
    simulator, pacer = Simulator(diagram), TickPacer(period, clock=time.monotonic)
    robot_context = diagram.robot.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.Initialize()
    for k in range(round(scenario.duration / period)):
        pacer.wait(k)  # no catch-up burst after a stall (mcc_drake/tick_pacer.py)
        simulator.AdvanceTo((k + 1) * period)
        # ticks start just after the robot's states arrive (the phase lock of tick_pacer.py)
        pacer.observe_arrival(k, diagram.robot.state_arrival(robot_context))

(`Simulator.set_target_realtime_rate(1.0)` also paces it, but after a stall it runs the
missed ticks back to back on one robot state.)
"""

import dataclasses

from pydrake.systems.framework import DiagramBuilder

from mcc_drake.diagrams.controller import ControllerDiagram, MakeControllerDiagram
from mcc_drake.diagrams.simulation import BuildClosedLoop, ClosedLoopDiagram
from mcc_drake.hardware.interface import HardwareInterfaceConfig, RobotHardwareInterface
from mcc_drake.scenario import Scenario


def MakeHardwareDiagram(
    scenario: Scenario,
    *,
    address: str,
    local_port: int = 0,
    interface_config: HardwareInterfaceConfig | None = None,
    controller: ControllerDiagram | None = None,
    meshcat=None,
) -> ClosedLoopDiagram:
    """Controller + RobotHardwareInterface talking to the robot at `address`
    (udp://HOST:PORT); the interface binds the address that routes to the robot, port
    local_port (0: any free port), unless interface_config says otherwise (its local_host,
    key_file, insecure: hardware/security.py). Exports the interface's `hardware_status` and
    `debug_base_pose` besides the usual ports. `diagram.robot` is the interface (close it
    with `diagram.robot.close()` when done)."""
    config = interface_config or HardwareInterfaceConfig(local_port=local_port)
    config = dataclasses.replace(config, robot_address=address)
    builder = DiagramBuilder()
    interface = builder.AddNamedSystem("robot_hardware_interface", RobotHardwareInterface(
        config, period=scenario.controller.control_period))
    controller = builder.AddNamedSystem(
        "controller", controller or MakeControllerDiagram(scenario, meshcat=meshcat,
                                                          robot_clock=True))
    return BuildClosedLoop(builder, interface, controller, f"hardware_{scenario.name}",
                           period=scenario.controller.control_period)
