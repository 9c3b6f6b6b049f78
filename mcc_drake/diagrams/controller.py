"""MakeControllerDiagram: every stage of the controller wired into one Diagram.

The diagram's ports are the robot-side ports of docs/INTERFACES.md, so the same controller
connects to MujocoRobot, DrakeRobot or the hardware interface:
- inputs `joint_positions`, `joint_velocities`, `imu`, `foot_wrenches`, `tactile_<sheet>`;
- output `joint_position_command`, plus, for logging and plots, `contact_plan`,
  `desired_centroidal_state`, `estimated_centroidal_state`, `desired_contact_wrenches`,
  `measured_wrench_<limb>`, `cell_forces_<sheet>`, `regions_used`, `compliance_poses`,
  `mpc_info`, `ik_info`, `estimator_status`, `planned_contact_plan` (before the region update),
  `region_status` (ContactRegionUpdate), `sheet_health` (SheetHealth, per tactile limb),
  and with the disturbance observer `external_force_estimate`, `external_force`.
"""

import dataclasses
from dataclasses import dataclass

from pydrake.systems.framework import Diagram, DiagramBuilder

from mcc_drake.control.motion import Motion, load_motion
from mcc_drake.models import jvrc1
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.scenario import Scenario
from mcc_drake.systems.centroidal_mpc import CentroidalMpcSystem
from mcc_drake.systems.centroidal_stabilizer import CentroidalStabilizerSystem
from mcc_drake.systems.contact_estimator import ContactEstimator
from mcc_drake.systems.contact_region_update import ContactRegionUpdate
from mcc_drake.systems.contact_sequence import ContactSequence
from mcc_drake.systems.contact_wrench_collector import ContactWrenchCollector
from mcc_drake.systems.damping_controller import DampingController
from mcc_drake.systems.disturbance_observer import DisturbanceObserver
from mcc_drake.systems.foot_wrench_converter import FOOT_SENSORS, FootWrenchConverter
from mcc_drake.systems.sheet_health import SheetHealth
from mcc_drake.systems.state_estimator import StateEstimator
from mcc_drake.systems.tactile_array import TactileArray
from mcc_drake.systems.tactile_calibrator import TactileCalibrator
from mcc_drake.systems.whole_body_ik import WholeBodyIK
from mcc_drake.systems.wrench_distributor import WrenchDistributorSystem


@dataclass
class ControllerParts:
    """Handles on the stages of a built controller (for tests and tools)."""

    sequence: ContactSequence
    region_update: ContactRegionUpdate
    estimator: StateEstimator
    mpc: CentroidalMpcSystem
    stabilizer: CentroidalStabilizerSystem
    distributor: WrenchDistributorSystem
    damping: DampingController
    ik: WholeBodyIK
    contact_limbs: tuple[str, ...]
    tactile_limbs: tuple[str, ...]


class ControllerDiagram(Diagram):
    """The built controller; `parts` gives the stages (see ControllerParts)."""

    parts: ControllerParts


def _load_motion(scenario: Scenario) -> Motion:
    return load_motion(scenario.motion_path())


def _prefetch(options, robot_clock: bool) -> bool:
    """controller.mpc_prefetch: auto is on for a real robot's link (robot_clock)."""
    return options.mpc_prefetch == "on" or (options.mpc_prefetch == "auto" and robot_clock)


def MakeControllerDiagram(
    scenario: Scenario, *, meshcat=None, motion: Motion | None = None,
    robot_clock: bool = False,
) -> ControllerDiagram:
    """The controller of METHOD.md for `scenario`: every stage is configured from its section
    of `scenario.controller` and runs at `controller.control_period`; use_tactile = false turns
    off every use of the sheets (tactile feedback, region update, sheet touch-down detection);
    the measured contact wrenches of the feet and, with tactile data on, of the tactile limbs
    drive the contact sequence's touch-down detection. `meshcat`: draw the
    robot as the controller estimates it and its tactile cells into that Meshcat while it runs
    (systems/meshcat_view.py).
    robot_clock: add the input `robot_time` (1,) [s], the robot's timestamp of the sensor
    sample, over which the state estimator and the damping control integrate (a real robot's
    link; the simulated robots step exactly one period per tick; systems/robot_clock.py), the
    input `loop_delay` (1,) [s] over which it predicts its estimate (StateEstimator) and by
    which the damping control scales its force feedback down on a slow link, and the
    input `schedule_lag` (1,) [s], the tick's lag behind real time, on which the MPC sheds every
    other DDP iteration (CentroidalMpcSystem)."""
    options = scenario.controller
    period = options.control_period
    motion = motion or _load_motion(scenario)
    contact_limbs = tuple(motion.limbs)
    tactile_limbs = tuple(limb for limb in contact_limbs if limb in TACTILE_SHEETS)
    # use_tactile = false (the paper's "without tactile feedback"): no stage reads a sheet.
    tactile_feedback = options.tactile_feedback and options.use_tactile
    region_config = (options.region if options.use_tactile
                     else dataclasses.replace(options.region, mode="off"))
    builder = DiagramBuilder()

    # The MPC's horizon (knots, knot period) is the contact sequence's too.
    sequence = builder.AddNamedSystem("contact_sequence", ContactSequence(
        motion, horizon=options.mpc.horizon_steps, horizon_dt=options.mpc.dt, period=period,
        start_time=scenario.controller_start))
    region = builder.AddNamedSystem("contact_region_update", ContactRegionUpdate(
        tactile_limbs, region_config, period=period))
    builder.Connect(sequence.contact_plan_output, region.contact_plan_input)
    plan = region.contact_plan_output

    # The motion's start configuration (None: standing); the simulated robot starts there too.
    q_initial = motion.initial_configuration()
    estimator = builder.AddNamedSystem("state_estimator", StateEstimator(
        options.estimator, period=period, q_initial=q_initial,
        measurement_time_input=robot_clock, prediction_input=robot_clock))
    mpc = builder.AddNamedSystem("centroidal_mpc",
                                 CentroidalMpcSystem(options.mpc, period=period,
                                                     schedule_input=robot_clock,
                                                     prefetch=_prefetch(options, robot_clock)))
    stabilizer = builder.AddNamedSystem("centroidal_stabilizer", CentroidalStabilizerSystem(
        options.stabilizer, period=period))
    distributor = builder.AddNamedSystem("wrench_distributor", WrenchDistributorSystem(
        options.distribution, period=period))
    damping = builder.AddNamedSystem("damping_controller", DampingController(
        contact_limbs, options.damping, period=period,
        tactile_feedback=tactile_feedback, measurement_time_input=robot_clock,
        loop_delay_input=robot_clock))
    ik = builder.AddNamedSystem("whole_body_ik", WholeBodyIK(
        options.ik, period=period, q_initial=q_initial))
    feet = builder.AddNamedSystem("foot_wrench_converter", FootWrenchConverter())
    # Balance check, tare and trust of the tactile sheets (issue 14).
    health = builder.AddNamedSystem("sheet_health", SheetHealth(
        {limb: TACTILE_SHEETS[limb].num_cells for limb in tactile_limbs},
        [limb for limb, _ in FOOT_SENSORS], mass=options.mpc.mass, config=options.tactile.health,
        period=period, saturation_force=options.tactile.array.calibration.saturation_force,
        start_time=scenario.controller_start))
    builder.Connect(plan, health.contact_plan_input)
    builder.Connect(distributor.GetOutputPort("desired_contact_wrenches"),
                    health.desired_wrenches_input)
    builder.Connect(estimator.GetOutputPort("estimated_centroidal_state"),
                    health.centroidal_state_input)
    for limb, _ in FOOT_SENSORS:
        builder.Connect(feet.measured_wrench_outputs[limb], health.measured_inputs[limb])

    for port in (estimator.contact_plan_input, mpc.contact_plan_input,
                 distributor.contact_plan_input, damping.contact_plan_input,
                 ik.contact_plan_input):
        builder.Connect(plan, port)
    builder.Connect(estimator.GetOutputPort("estimated_centroidal_state"),
                    mpc.GetInputPort("estimated_centroidal_state"))
    builder.Connect(estimator.GetOutputPort("estimated_centroidal_state"),
                    stabilizer.GetInputPort("estimated_centroidal_state"))
    desired_state = mpc.GetOutputPort("desired_centroidal_state")
    for system in (stabilizer, distributor, ik):
        builder.Connect(desired_state, system.GetInputPort("desired_centroidal_state"))
    builder.Connect(mpc.GetOutputPort("mpc_wrench"), stabilizer.GetInputPort("mpc_wrench"))
    if stabilizer.commanded_base_state_input is not None:
        # The IK's output reads its state (no feed-through): no algebraic loop.
        builder.Connect(ik.commanded_base_state_output, stabilizer.commanded_base_state_input)
    # The external force the stabilizer asks the contacts to carry: estimated only where
    # every contact's load is measured (feet F/T, and the sheets when tactile data is used);
    # a contact no sensor sees would be taken for a push.
    feet_limbs = tuple(limb for limb, _ in FOOT_SENSORS if limb in contact_limbs)
    observed = set(feet_limbs) | (set(tactile_limbs) if options.use_tactile else set())
    observer = None
    if options.disturbance.enabled and set(contact_limbs) <= observed:
        observer = builder.AddNamedSystem("disturbance_observer", DisturbanceObserver(
            feet_limbs, tactile_limbs, mass=options.mpc.mass, period=period,
            config=options.disturbance))
        builder.Connect(plan, observer.contact_plan_input)
        builder.Connect(estimator.GetOutputPort("estimated_centroidal_state"),
                        observer.centroidal_state_input)
        builder.Connect(observer.external_force_output,
                        stabilizer.GetInputPort("external_force"))
    builder.Connect(stabilizer.GetOutputPort("desired_wrench"),
                    distributor.GetInputPort("desired_wrench"))
    builder.Connect(distributor.GetOutputPort("desired_contact_wrenches"),
                    damping.desired_wrenches_input)
    builder.Connect(damping.compliance_poses_output, ik.GetInputPort("compliance_poses"))
    builder.Connect(estimator.GetOutputPort("estimated_configuration"),
                    ik.GetInputPort("estimated_configuration"))

    # Robot-side inputs.
    builder.ExportInput(estimator.GetInputPort("joint_positions"), "joint_positions")
    builder.ExportInput(estimator.GetInputPort("joint_velocities"), "joint_velocities")
    builder.ExportInput(estimator.GetInputPort("imu"), "imu")
    if robot_clock:
        builder.ExportInput(estimator.measurement_time_input, "robot_time")
        builder.ConnectInput("robot_time", damping.measurement_time_input)
        builder.ExportInput(estimator.prediction_horizon_input, "loop_delay")
        builder.ConnectInput("loop_delay", damping.loop_delay_input)
        builder.ExportInput(mpc.schedule_lag_input, "schedule_lag")
    builder.ExportInput(feet.foot_wrenches_input, "foot_wrenches")
    # Touch-down detection (METHOD.md §9) reads the feet's F/T sensors and, with tactile data
    # on, the sheets of the motion's tactile limbs.
    measured = tuple(limb for limb in contact_limbs
                     if limb in dict(FOOT_SENSORS) or (options.use_tactile
                                                       and limb in tactile_limbs))
    collector = builder.AddNamedSystem("contact_wrench_collector",
                                       ContactWrenchCollector(measured))
    builder.Connect(collector.measured_contact_wrenches_output,
                    sequence.measured_contact_wrenches_input)
    for limb, _ in FOOT_SENSORS:
        if limb in damping.measured_wrench_inputs:
            builder.Connect(feet.measured_wrench_outputs[limb],
                            damping.measured_wrench_inputs[limb])
        if limb in collector.measured_wrench_inputs:
            builder.Connect(feet.measured_wrench_outputs[limb],
                            collector.measured_wrench_inputs[limb])
        if observer is not None and limb in observer.measured_wrench_inputs:
            builder.Connect(feet.measured_wrench_outputs[limb],
                            observer.measured_wrench_inputs[limb])
        builder.ExportOutput(feet.measured_wrench_outputs[limb], f"measured_wrench_{limb}")
    arrays = {}
    for name, sheet in TACTILE_SHEETS.items():
        # Sheets no contact of the motion uses are only calibrated on demand (for the log).
        stage = (TactileArray(sheet, options.tactile.array, period=period)
                 if name in tactile_limbs
                 else TactileCalibrator(sheet, options.tactile.array.calibration))
        array = arrays[name] = builder.AddNamedSystem(f"tactile_array_{name}", stage)
        builder.ExportInput(array.GetInputPort("raw"), f"tactile_{name}")
        if name not in tactile_limbs:
            builder.ExportOutput(array.GetOutputPort("cell_forces"), f"cell_forces_{name}")
            continue
        builder.Connect(plan, array.contact_plan_input)  # noise learned out of contact only
        builder.Connect(array.GetOutputPort("cell_forces"), health.raw_inputs[name])
        builder.Connect(array.GetOutputPort("cell_health"), health.health_inputs[name])
        builder.ExportOutput(health.cell_forces_outputs[name], f"cell_forces_{name}")
        builder.Connect(health.trust_outputs[name], region.trust_inputs[name])
        if name in damping.trust_inputs:
            builder.Connect(health.trust_outputs[name], damping.trust_inputs[name])
        _, X_LC = jvrc1.LIMB_FRAMES[name]
        estimator_i = builder.AddNamedSystem(f"contact_estimator_{name}", ContactEstimator(
            sheet, X_LC, options.tactile.contact, period=period))
        builder.Connect(health.cell_forces_outputs[name], estimator_i.cell_forces_input)
        builder.Connect(estimator_i.contact_region_output, region.region_inputs[name])
        # The sheet's measured wrench gives its CoP to the balance check (read by the update
        # only: no algebraic loop through the tared cell forces).
        builder.Connect(estimator_i.measured_wrench_output, health.wrench_inputs[name])
        builder.Connect(estimator_i.measured_wrench_output,
                        damping.measured_wrench_inputs[name])
        # Saturated cells: the damping control treats the reading as a lower bound there.
        builder.Connect(health.saturated_outputs[name], estimator_i.saturated_cells_input)
        if name in damping.saturation_inputs:
            builder.Connect(estimator_i.saturation_wrench_output,
                            damping.saturation_inputs[name])
        if name in collector.measured_wrench_inputs:
            builder.Connect(estimator_i.measured_wrench_output,
                            collector.measured_wrench_inputs[name])
        if observer is not None:
            builder.Connect(estimator_i.measured_wrench_output,
                            observer.measured_wrench_inputs[name])
            builder.Connect(health.trust_outputs[name], observer.trust_inputs[name])
            builder.Connect(estimator_i.saturation_wrench_output,
                            observer.saturation_inputs[name])
        builder.ExportOutput(estimator_i.measured_wrench_output, f"measured_wrench_{name}")

    if meshcat is not None:
        from mcc_drake.systems.meshcat_view import MeshcatRobotView

        view = builder.AddNamedSystem("meshcat_view", MeshcatRobotView(
            meshcat, scenario.scene, scenario.scene_parameters()))
        builder.Connect(estimator.GetOutputPort("estimated_configuration"),
                        view.configuration_input)
        for name, port in view.cell_force_inputs.items():
            builder.Connect(arrays[name].GetOutputPort("cell_forces"), port)

    # Robot-side output and the signals a run logs.
    builder.ExportOutput(ik.GetOutputPort("joint_position_command"), "joint_position_command")
    builder.ExportOutput(plan, "contact_plan")
    builder.ExportOutput(sequence.contact_plan_output, "planned_contact_plan")
    builder.ExportOutput(desired_state, "desired_centroidal_state")
    builder.ExportOutput(estimator.GetOutputPort("estimated_centroidal_state"),
                         "estimated_centroidal_state")
    builder.ExportOutput(distributor.GetOutputPort("desired_contact_wrenches"),
                         "desired_contact_wrenches")
    builder.ExportOutput(region.regions_used_output, "regions_used")
    builder.ExportOutput(region.region_status_output, "region_status")
    builder.ExportOutput(health.status_output, "sheet_health")
    if observer is not None:
        builder.ExportOutput(observer.estimate_output, "external_force_estimate")
        builder.ExportOutput(observer.external_force_output, "external_force")
    builder.ExportOutput(damping.compliance_poses_output, "compliance_poses")
    builder.ExportOutput(mpc.GetOutputPort("mpc_info"), "mpc_info")
    builder.ExportOutput(ik.GetOutputPort("ik_info"), "ik_info")
    builder.ExportOutput(estimator.GetOutputPort("estimator_status"), "estimator_status")

    diagram = ControllerDiagram()
    builder.BuildInto(diagram)
    diagram.set_name("mcc_controller")
    diagram.parts = ControllerParts(sequence, region, estimator, mpc, stabilizer, distributor,
                                    damping, ik, contact_limbs, tactile_limbs)
    return diagram
