"""RobotReadout: every robot-side output of DrakeRobot except `imu`, computed from the robot's
state and the plant's (sampled) contact results (docs/INTERFACES.md "Robot-side ports").

Cost: every output is a function of its inputs, evaluated when read, and the contact
read-outs (foot F/T, tactile, ground truth) share one cache entry: in a closed loop they are
computed once per control period, when the controller reads them at t_k, never at the plant's
1 ms steps in between. Body poses and the CoM come from one forward kinematics of the robot's
positions in a context of the plant kept here (the plant's body-pose output would hand every
body's pose to Python).

- `foot_wrenches`: from the contact results of the foot links' geometries (hydroelastic
  F_Ac_W at the surface centroid, and point contacts of the fallback), re-expressed about the
  F/T sensor frame origin and in that frame: the wrench of the environment on the foot, as
  MujocoRobot. (The ankle joint reaction would include the foot's own weight and inertia and
  Drake reports it without the actuation torque, so it is not the F/T reading.)
- `true_contact_wrenches`: limb (or body) -> [M; f] (6,) world frame, about the limb's
  contact-frame origin (a body's origin for bodies that are not a limb link).
- `tactile_<sheet>`: raw intensities of the pressure-field cell forces (sim/drake_tactile.py).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from mcc_drake import conventions
from mcc_drake.models import jvrc1
from mcc_drake.sim.drake_sensors import shift_wrench
from mcc_drake.sim.drake_tactile import DrakeTactile


class RobotReadout(LeafSystem):
    """Joint encoders, F/T sensors, tactile sheets and ground truth of the robot in a plant."""

    def __init__(self, plant, scene_graph, robot, tactile: DrakeTactile, *, period: float,
                 seed: int, joint_position_noise_std: float = 0.0,
                 joint_velocity_noise_std: float = 0.0):
        super().__init__()
        self._tactile, self._period, self._seed = tactile, period, seed
        self._q_std, self._v_std = joint_position_noise_std, joint_velocity_noise_std
        self._initial = None
        self._init_index(plant, scene_graph, robot)
        self.state_input = self.DeclareVectorInputPort(
            "robot_state", plant.num_multibody_states(robot))
        self.contact_results_input = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self._summary = self.DeclareCacheEntry(
            "contact_summary",
            ValueProducer(allocate=AbstractValue.Make({}).Clone, calc=self._calc_summary),
            prerequisites_of_calc={self.state_input.ticket(),
                                   self.contact_results_input.ticket()})
        state = {self.state_input.ticket()}
        summary = {self._summary.ticket()}
        vec = self.DeclareVectorOutputPort
        self.outputs = {
            "joint_positions": vec("joint_positions", 32, self._calc_q,
                                   prerequisites_of_calc=state),
            "joint_velocities": vec("joint_velocities", 32, self._calc_v,
                                    prerequisites_of_calc=state),
            "foot_wrenches": vec("foot_wrenches", 12, lambda c, o: o.SetFromVector(
                self._summary.Eval(c)["foot_wrenches"]), prerequisites_of_calc=summary),
            "true_base_pose": vec("true_base_pose", 7, self._calc_pose,
                                  prerequisites_of_calc=state),
            "true_base_velocity": vec("true_base_velocity", 6, lambda c, o: o.SetFromVector(
                self.state_input.Eval(c)[self._nq:self._nq + 6]), prerequisites_of_calc=state),
            "true_com": vec("true_com", 3, self._calc_com, prerequisites_of_calc=state),
        }
        for name in tactile.sheet_names:
            self.outputs[f"tactile_{name}"] = vec(
                f"tactile_{name}", tactile.num_cells[name],
                lambda c, o, name=name: o.SetFromVector(self._summary.Eval(c)["raw"][name]),
                prerequisites_of_calc=summary)
        for key in ("true_contact_wrenches", "true_contact_bodies", "true_tactile_forces"):
            default = () if key == "true_contact_bodies" else {}
            self.outputs[key] = self.DeclareAbstractOutputPort(
                key, lambda default=default: AbstractValue.Make(default),
                lambda c, o, key=key: o.set_value(self._summary.Eval(c)[key]),
                prerequisites_of_calc=summary)

    def _init_index(self, plant, scene_graph, robot) -> None:
        bodies = [plant.get_body(i) for i in plant.GetBodyIndices(robot)]
        self.robot_bodies = {b.index() for b in bodies}
        self._name = {b.index(): b.name() for b in bodies}
        self._body = {b.index(): b for b in bodies}
        self._nq = plant.num_positions(robot)
        # The robot's body poses and CoM follow from its own positions (state_input): they
        # are evaluated in a context of this plant holding them (set when they change), one
        # C++ forward kinematics instead of the plant's whole body-pose list in Python.
        self._plant, self._robot_instance = plant, robot
        self._kin = plant.CreateDefaultContext()
        self._kin_q = None
        inspector = scene_graph.model_inspector()
        self._body_of = {
            g.get_value(): plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()
            for g in inspector.GetAllGeometryIds()
            if plant.GetBodyFromFrameId(inspector.GetFrameId(g)) is not None}
        self._limb_of = {}
        for limb, (link, X_LC) in jvrc1.LIMB_FRAMES.items():
            self._limb_of[plant.GetBodyByName(link, robot).index()] = (
                limb, np.asarray(X_LC)[:3, 3].copy())
        self._feet = [
            (plant.GetBodyByName(jvrc1.FOOT_LINKS[f], robot).index(),
             plant.GetBodyByName(s, robot).index())
            for f, s in (("left_foot", jvrc1.LEFT_FT_FRAME), ("right_foot", jvrc1.RIGHT_FT_FRAME))]

    def body_of_geometry(self, geometry_id):
        return self._body_of.get(geometry_id.get_value())

    def _rng(self, context, stream: int) -> np.random.Generator:
        return np.random.default_rng([self._seed, round(context.get_time() / self._period), stream])

    def _calc_q(self, context, out) -> None:
        q = self.state_input.Eval(context)[7:self._nq]
        if self._q_std > 0.0:  # (a zero std draws exact zeros: the draw is skipped)
            q = q + self._rng(context, 1).normal(0.0, self._q_std, 32)
        out.SetFromVector(q)

    def _calc_v(self, context, out) -> None:
        v = self.state_input.Eval(context)[self._nq + 6:]
        if self._v_std > 0.0:
            v = v + self._rng(context, 4).normal(0.0, self._v_std, 32)
        out.SetFromVector(v)

    def _calc_pose(self, context, out) -> None:
        q_drake = self.state_input.Eval(context)[:7]
        out.SetFromVector(conventions.base_pose_wxyz(conventions.drake_to_pin_q(q_drake)))

    def _kinematics(self, context):
        """This plant's context holding the robot positions of `context`'s state input."""
        q = self.state_input.Eval(context)[:self._nq]
        if self._kin_q is None or not np.array_equal(q, self._kin_q):
            self._plant.SetPositions(self._kin, self._robot_instance, q)
            self._kin_q = q.copy()
        return self._kin

    def _pose_of(self, context):
        """BodyIndex -> X_WB (RigidTransform) of a robot body at `context`'s state."""
        kin, plant, body = self._kinematics(context), self._plant, self._body
        return lambda b: plant.EvalBodyPoseInWorld(kin, body[b])

    def _calc_com(self, context, out) -> None:
        out.SetFromVector(self._plant.CalcCenterOfMassPositionInWorld(
            self._kinematics(context), [self._robot_instance]))

    # ---------------------------------------------------------------------------------------
    def _wrenches_on_robot(self, results) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(robot body, [M about p; f] world (6,), p_W) of every robot-environment contact."""
        robot, out = self.robot_bodies, []
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            s = info.contact_surface()
            bM, bN = self.body_of_geometry(s.id_M()), self.body_of_geometry(s.id_N())
            F = info.F_Ac_W()
            F_A = np.concatenate([F.rotational(), F.translational()])
            if bM in robot and bN not in robot:
                out.append((bM, F_A, np.asarray(s.centroid())))
            elif bN in robot and bM not in robot:
                out.append((bN, -F_A, np.asarray(s.centroid())))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            bA, bB = info.bodyA_index(), info.bodyB_index()
            f_B = np.concatenate([np.zeros(3), info.contact_force()])
            if bB in robot and bA not in robot:
                out.append((bB, f_B, np.asarray(info.contact_point())))
            elif bA in robot and bB not in robot:
                out.append((bA, -f_B, np.asarray(info.contact_point())))
        return out

    def set_initial_contacts(self, summary: dict) -> None:
        """The contact read-outs at t = 0 (the plant's sampled contact results are empty
        before its first step): DrakeRobot stores those of the last settling step here."""
        self._initial = {k: v for k, v in summary.items() if k != "raw"}

    def _calc_summary(self, context, out) -> None:
        results = self.contact_results_input.Eval(context)
        if (self._initial is not None and context.get_time() == 0.0
                and results.num_hydroelastic_contacts() + results.num_point_pair_contacts() == 0):
            summary = dict(self._initial)
        else:
            summary = self._contact_summary(context, results)
        summary["raw"] = self._tactile.raw_intensities(summary["true_tactile_forces"],
                                                       self._rng(context, 3))
        out.set_value(summary)

    def summary(self, context) -> dict:
        """The contact read-outs of this system's `context` (foot_wrenches, true_*)."""
        return self._summary.Eval(context)

    def _contact_summary(self, context, results) -> dict:
        pose = self._pose_of(context)
        contacts = self._wrenches_on_robot(results)
        wrenches, bodies = {}, set()
        for body, F_W, p_W in contacts:
            X = pose(body)
            limb, p_LC = self._limb_of.get(body, (None, np.zeros(3)))
            key = limb or self._name[body]
            F_ref = shift_wrench(F_W, p_W, X.multiply(p_LC))
            wrenches[key] = wrenches.get(key, np.zeros(6)) + F_ref
            bodies.add(self._name[body])
        foot = np.zeros(12)
        for side, (link, sensor) in enumerate(self._feet):
            X_WS = pose(sensor)
            R, p = X_WS.rotation().matrix(), X_WS.translation()
            F = sum((shift_wrench(F_W, p_W, p) for b, F_W, p_W in contacts if b == link),
                    np.zeros(6))
            foot[6 * side:6 * side + 3] = R.T @ F[:3]
            foot[6 * side + 3:6 * side + 6] = R.T @ F[3:]
        forces = self._tactile.cell_forces(results, self.body_of_geometry, pose)
        return {
            "foot_wrenches": foot,
            "true_contact_wrenches": wrenches,
            "true_contact_bodies": tuple(sorted(bodies)),
            "true_tactile_forces": forces,
        }

