"""The run log of one closed-loop run: what the run loop samples from the diagram's ports once
per control period (format: analysis/log_format.py), the contact arrows and tactile data of
the recording's frames, and the per-limb tactile summary.

`RunRecorder` reads ports by name (simulation adds the `true_*` ground truth; hardware has
the estimated base and `hardware_status`); it is called inside the controller's update at
each t_k (diagrams' SampleClock), so it logs what the controller saw and decided then.
"""

import numpy as np
import pinocchio as pin

from mcc_drake import conventions
from mcc_drake.analysis.metrics import cop_from_wrench
from mcc_drake.control.region_layout import region_status_layout, regions_used_layout
from mcc_drake.control.so3 import matrix_to_rpy
from mcc_drake.models import jvrc1
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.systems.sheet_health import STATUS_SIZE as HEALTH_SIZE


class RunRecorder:
    """Samples the closed loop's ports once per control period into growing lists."""

    def __init__(self, diagram, context, limbs: tuple[str, ...]) -> None:
        self.diagram = diagram
        self.context = context
        self.limbs = limbs
        self.rows: dict[str, list] = {}
        # Hardware has no true_* ports: the base comes from the estimator (hardware=True).
        self.hardware = not diagram.HasOutputPort("true_base_pose")
        self._ports = {name: diagram.GetOutputPort(name) for name in (
            "true_base_pose", "true_com", "joint_positions", "foot_wrenches",
            "true_contact_wrenches",
            "joint_position_command", "controller_desired_centroidal_state",
            "controller_estimated_centroidal_state", "controller_desired_contact_wrenches",
            "controller_regions_used", "controller_contact_plan",
            "controller_planned_contact_plan", "true_contact_bodies",
            "controller_region_status", "controller_sheet_health",
            "hardware_status", "debug_base_pose", "controller_external_force_estimate",
            "controller_external_force") if diagram.HasOutputPort(name)}
        estimator = diagram.controller.parts.estimator
        self._estimated_q = (estimator.GetOutputPort("estimated_configuration"),
                             estimator.GetMyContextFromRoot(context))
        self._measured = {
            limb: diagram.GetOutputPort(f"controller_measured_wrench_{limb}")
            for limb in limbs if diagram.HasOutputPort(f"controller_measured_wrench_{limb}")}
        self._cells = {s: diagram.GetOutputPort(f"controller_cell_forces_{s}")
                       for s in TACTILE_SHEETS}
        self._region_limbs = diagram.controller.parts.tactile_limbs
        self._regions_used = regions_used_layout(self._region_limbs)
        self._region_status = region_status_layout(self._region_limbs)
        # Ground truth of the latest sample that is not logged row by row (simulation only).
        self.last: dict = {}

    def _add(self, key: str, value) -> None:
        self.rows.setdefault(key, []).append(np.array(value, dtype=float, copy=True))

    def eval(self, name: str):
        return self._ports[name].Eval(self.context)

    def estimated_base(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_WB (3,), R_WB (3, 3)) of the state estimator."""
        port, ctx = self._estimated_q
        q = port.Eval(ctx)
        return q[:3], conventions.quat_xyzw_to_matrix(q[3:7])

    def _sample_base(self) -> None:
        """q, base pose and CoM: ground truth in simulation; on hardware the estimated base
        for q, and truth only where the robot reports a debug base pose (NaN otherwise)."""
        if not self.hardware:
            pose = self.eval("true_base_pose")
            q_base = np.concatenate([pose[:3], conventions.wxyz_to_xyzw(pose[3:])])
            com = self.eval("true_com")
            self.last = {"true_base_pose": np.array(pose),
                         "true_contact_bodies": tuple(self.eval("true_contact_bodies")),
                         "true_contact_wrenches": dict(self.eval("true_contact_wrenches"))}
        else:
            q_base = self._estimated_q[0].Eval(self._estimated_q[1])[:7]
            pose = self.eval("debug_base_pose")
            com = np.full(3, np.nan)
            p_est, R_est = self.estimated_base()
            self._add("base_position_estimated", p_est)
            self._add("base_rpy_estimated", matrix_to_rpy(R_est))
            self._add("hardware_status", self.eval("hardware_status"))
        self._add("q", np.concatenate([q_base, self.eval("joint_positions")]))
        self._add("base_position", pose[:3])
        rpy = (matrix_to_rpy(conventions.quat_wxyz_to_matrix(pose[3:]))
               if np.all(np.isfinite(pose)) else np.full(3, np.nan))
        self._add("base_rpy", rpy)
        self._add("com_true", com)

    def sample(self, push_W: np.ndarray) -> None:
        ctx = self.context
        self._add("t", ctx.get_time())
        self._sample_base()
        self._add("com_desired", self.eval("controller_desired_centroidal_state")[:3])
        self._add("com_estimated", self.eval("controller_estimated_centroidal_state")[:3])
        self._add("joint_command", self.eval("joint_position_command"))
        self._add("foot_wrenches", self.eval("foot_wrenches"))
        self._add("push_force_W", push_W)
        if "controller_external_force" in self._ports:  # the disturbance observer's
            self._add("external_force_estimate", self.eval("controller_external_force_estimate"))
            self._add("external_force_compensated", self.eval("controller_external_force"))
        plan = self.eval("controller_contact_plan")
        desired = self.eval("controller_desired_contact_wrenches")
        weights = {c.limb: c for c in plan.contacts}
        regions = self.eval("controller_regions_used")
        # The motion's own polygons, before the tactile region update rewrote the plan.
        planned_by_limb = {c.limb: c for c in self.eval("controller_planned_contact_plan").contacts}
        for limb in self.limbs:
            contact = weights.get(limb)
            active = contact is not None and contact.weight > 0.0
            w_meas = (self._measured[limb].Eval(ctx) if limb in self._measured
                      else np.full(6, np.nan))
            self._add(f"active_{limb}", active)
            self._add(f"wrench_measured_{limb}", w_meas)
            self._add(f"wrench_desired_{limb}", desired.get(limb, np.zeros(6)))
            cop = cop_from_wrench(np.asarray(w_meas)) if active else None
            self._add(f"cop_{limb}", cop if cop is not None else [np.nan, np.nan])
            planned = planned_region_C(planned_by_limb.get(limb))
            self._add(f"region_planned_{limb}", planned)
            if limb in self._region_limbs:
                used = self._regions_used.get(regions, limb)
                self._add(f"region_{limb}", used if active else planned)
            else:
                self._add(f"region_{limb}", planned)
        for sheet, port in self._cells.items():
            self._add(f"tactile_{sheet}", port.Eval(ctx))
        self._sample_tactile_health()

    def _sample_tactile_health(self) -> None:
        """Region confidence / replaced and sheet trust / health per tactile limb (issue 14)."""
        if "controller_region_status" not in self._ports:
            return
        status = self.eval("controller_region_status")
        health = (self.eval("controller_sheet_health")
                  if "controller_sheet_health" in self._ports else None)
        for i, limb in enumerate(self._region_limbs):
            for field_ in ("confidence", "replaced"):
                value = self._region_status.get(status, f"{field_}_{limb}")
                self._add(f"region_{field_}_{limb}", value)
            if health is not None and health.size >= HEALTH_SIZE * (i + 1):
                self._add(f"sheet_health_{limb}",
                          health[HEALTH_SIZE * i : HEALTH_SIZE * (i + 1)])

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: np.asarray(v) for k, v in self.rows.items()}
        for limb in self.limbs:
            out[f"active_{limb}"] = out[f"active_{limb}"].astype(bool)
        out["limbs"] = np.array(self.limbs)
        return out


def planned_region_C(contact) -> np.ndarray:
    """(4, 2) planned polygon (x, y) in the limb contact frame; NaN when not 4 vertices."""
    if contact is None or contact.constraint.num_vertices != 4:
        return np.full((4, 2), np.nan)
    X = contact.X_WC
    V_C = (contact.constraint.vertices_W - X[:3, 3]) @ X[:3, :3]
    return V_C[:, :2]


class ContactArrows:
    """Contact forces for the recording: limb -> (p_W at the limb's contact frame, f_W)."""

    def __init__(self) -> None:
        self._model, self._data = jvrc1.load_pinocchio()
        self._frames = {limb: (self._model.getFrameId(link), pin.SE3(np.asarray(X_LC)))
                        for limb, (link, X_LC) in jvrc1.LIMB_FRAMES.items()}

    def __call__(self, q_pin: np.ndarray, wrenches_W: dict) -> dict:
        pin.framesForwardKinematics(self._model, self._data, q_pin)
        out = {}
        for limb, w in wrenches_W.items():
            if limb in self._frames:
                fid, X_LC = self._frames[limb]
                out[limb] = ((self._data.oMf[fid] * X_LC).translation.copy(), np.asarray(w)[3:])
        return out


def regions_of(recorder: RunRecorder) -> dict[str, tuple[np.ndarray, np.ndarray, bool]]:
    """Tactile limb -> (planned polygon, used polygon, in contact) of the latest sample."""
    rows = recorder.rows
    return {limb: (rows[f"region_planned_{limb}"][-1], rows[f"region_{limb}"][-1],
                   bool(rows[f"active_{limb}"][-1]))
            for limb in recorder.limbs if limb in TACTILE_SHEETS}


def tactile_of(recorder: RunRecorder) -> dict[str, np.ndarray]:
    return {s: recorder.rows[f"tactile_{s}"][-1] for s in TACTILE_SHEETS}


def touch_downs(diagram, context) -> list[dict]:
    sequence = diagram.controller.parts.sequence
    return sequence.touch_down_log(sequence.GetMyContextFromRoot(context))


def tactile_summary(log: dict, tactile_limbs, balance_start: float) -> dict:
    """Per tactile limb: the contact region chosen (confidence, replaced, corners), whether its
    sheet was degraded (when, why) and the normal-force tracking over the balancing phase
    (mean |f_meas - f_des| / mean f_des while in contact from balance_phase_start on)."""
    from mcc_drake.control.sheet_health import REASONS

    out = {}
    t = log["t"]
    for limb in tactile_limbs:
        key = f"region_confidence_{limb}"
        if key not in log:
            continue
        active = log[f"active_{limb}"]
        conf, replaced = log[key], log[f"region_replaced_{limb}"]
        k_last = int(np.flatnonzero(active)[-1]) if active.any() else len(t) - 1
        entry = {
            "region_confidence": float(conf[k_last]),
            "region_replaced": bool(replaced[k_last] > 0.5),
            "region_used_C": np.round(log[f"region_{limb}"][k_last], 4).tolist(),
            "degraded": False, "degraded_at_s": None, "degraded_reason": None,
        }
        health = log.get(f"sheet_health_{limb}")
        if health is not None and len(health):
            hit = np.flatnonzero(health[:, 1] > 0.5)
            if hit.size:
                k = int(hit[0])
                entry.update(degraded=True, degraded_at_s=float(health[k, 2]),
                             degraded_reason=(f"{REASONS.get(int(health[k, 3]), '?')}: sheet "
                                              f"{health[k, 4]:.0f} N, balance {health[k, 5]:.0f}"
                                              " N"))
            entry["min_trust"] = float(health[:, 0].min())
            if health.shape[1] >= 8:
                cop = health[:, 6]
                checked = np.isfinite(cop)
                entry["cop_check_fraction"] = float(checked.mean())
                entry["cop_disagreement_max_m"] = (float(cop[checked].max()) if checked.any()
                                                   else None)
                entry["cop_min_margin_m"] = (float((health[checked, 7] - cop[checked]).min())
                                             if checked.any() else None)
        phase = active & (t >= balance_start)
        f_meas = -log[f"wrench_measured_{limb}"][phase, 5]
        f_des = -log[f"wrench_desired_{limb}"][phase, 5]
        ok = np.isfinite(f_meas) & np.isfinite(f_des)
        entry["normal_force_tracking_error"] = (
            float(np.mean(np.abs(f_meas[ok] - f_des[ok])) / max(np.mean(f_des[ok]), 1e-9))
            if ok.any() else None)
        out[limb] = entry
    return out
