"""Run one scenario in closed loop: simulate, detect falls, log, and write the output folder.

The output folder holds `summary.json`, `log.npz` (format: analysis/log_format.py), PNG plots
and `recording.html` (a self-contained Meshcat replay). It is written whole: into a staging
folder renamed into place when the run ends (run_output.py), the summary last, so a folder
with a summary.json is complete and a failed run leaves an old folder as it was.
"""

import gc
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from pydrake.systems.analysis import Simulator

from mcc_drake import conventions
from mcc_drake.analysis.jsonio import write_json_atomic
from mcc_drake.analysis.metrics import (
    cop_from_wrench,
    fall_reason,
)
from mcc_drake.control.so3 import matrix_to_rpy
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.run_output import (
    LIVE_WALL_PERIOD,
    make_recording,
    progress_bar,
    staged_output,
)
from mcc_drake.run_summary import feet_quantities, run_margins, scenario_phases
from mcc_drake.scenario import Scenario
from mcc_drake.systems.sheet_health import STATUS_SIZE as HEALTH_SIZE


@dataclass
class RunResult:
    """What a run returns besides its files."""

    summary: dict
    log: dict = field(repr=False)
    out_dir: Path | None = None


def prepare_out_dir(out_dir: str | Path) -> Path:
    """Create the output folder, failing early (ConfigError) when it cannot be written."""
    path = Path(out_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write_test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"output folder {path} is not writable: {e}") from None
    return path


class _Recorder:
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
            "hardware_status", "debug_base_pose") if diagram.HasOutputPort(name)}
        estimator = diagram.controller.parts.estimator
        self._estimated_q = (estimator.GetOutputPort("estimated_configuration"),
                             estimator.GetMyContextFromRoot(context))
        self._measured = {
            limb: diagram.GetOutputPort(f"controller_measured_wrench_{limb}")
            for limb in limbs if diagram.HasOutputPort(f"controller_measured_wrench_{limb}")}
        self._cells = {s: diagram.GetOutputPort(f"controller_cell_forces_{s}")
                       for s in TACTILE_SHEETS}
        self._region_limbs = diagram.controller.parts.tactile_limbs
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
            planned = _planned_region_C(planned_by_limb.get(limb))
            self._add(f"region_planned_{limb}", planned)
            if limb in self._region_limbs:
                i = self._region_limbs.index(limb)
                used = regions[8 * i: 8 * i + 8].reshape(4, 2)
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
            self._add(f"region_confidence_{limb}", status[2 * i])
            self._add(f"region_replaced_{limb}", status[2 * i + 1])
            if health is not None and health.size >= HEALTH_SIZE * (i + 1):
                self._add(f"sheet_health_{limb}",
                          health[HEALTH_SIZE * i : HEALTH_SIZE * (i + 1)])

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: np.asarray(v) for k, v in self.rows.items()}
        for limb in self.limbs:
            out[f"active_{limb}"] = out[f"active_{limb}"].astype(bool)
        out["limbs"] = np.array(self.limbs)
        return out


def _planned_region_C(contact) -> np.ndarray:
    """(4, 2) planned polygon (x, y) in the limb contact frame; NaN when not 4 vertices."""
    if contact is None or contact.constraint.num_vertices != 4:
        return np.full((4, 2), np.nan)
    X = contact.X_WC
    V_C = (contact.constraint.vertices_W - X[:3, 3]) @ X[:3, :3]
    return V_C[:, :2]


@staged_output
def run_scenario(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    record_html: bool = True,
    progress: bool = False,
    plots: bool = True,
    live_meshcat=None,
) -> RunResult:
    """Simulate `scenario` in closed loop and (if out_dir) write the output folder.
    live_meshcat: a Meshcat to draw the run into as it goes (robot, scene, contact forces,
    tactile cells; LIVE_PERIOD of sim time and LIVE_WALL_PERIOD of wall time apart at least)."""
    from mcc_drake.diagrams.simulation import MakeDrakeSimDiagram, MakeMujocoSimDiagram

    builders = {"mujoco": MakeMujocoSimDiagram, "drake": MakeDrakeSimDiagram}
    if scenario.sim.backend not in builders:
        raise ConfigError(f"sim.backend={scenario.sim.backend!r} is not available in this build"
                          f" (available: {', '.join(builders)})")
    path = prepare_out_dir(out_dir) if out_dir is not None else None
    wall0 = time.perf_counter()
    diagram = builders[scenario.sim.backend](scenario)
    build_s = time.perf_counter() - wall0
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    limbs = diagram.controller.parts.contact_limbs
    allowed_links = {jvrc1.LIMB_FRAMES[limb][0] for limb in limbs}
    recorder = _Recorder(diagram, context, limbs)
    recording = make_recording(scenario) if (record_html and path is not None) else None
    recording_next = [0.0]
    live = make_recording(scenario, live_meshcat) if live_meshcat is not None else None
    live_wall, live_cost = -np.inf, 0.0
    arrow_maker = _ContactArrows()
    period = scenario.controller.control_period
    steps = int(round(scenario.duration / period))
    pushes = scenario.push_times()

    def push_at(t: float) -> np.ndarray:
        push_W = np.zeros(3)
        for p, (t0, t1) in zip(scenario.pushes, pushes, strict=True):
            if t0 <= t < t1:
                push_W += np.asarray(p.force)
        return push_W

    # The recorder samples inside the controller's update at each t_k (SampleClock): it logs
    # what the controller saw and decided then, reusing the values the controller computes.
    diagram.sample_clock.set_hook(lambda t: recorder.sample(push_at(t)))
    fell, fall_time, reason = False, None, None
    bar = progress_bar(steps + 1, scenario.duration, progress)
    simulator.Initialize()
    wall1 = time.perf_counter()
    for k in range(steps + 1):
        t = k * period
        # AdvanceTo(t_{k+1}) handles the updates at t_k, sample k among them; the last call
        # stays at the end time and handles only its pending updates (the last sample).
        simulator.AdvanceTo(min(k + 1, steps) * period)
        pose = recorder.last["true_base_pose"]
        R_WB = conventions.quat_wxyz_to_matrix(pose[3:])
        touching = set(recorder.last["true_contact_bodies"])
        reason = fall_reason(scenario.fall, R_WB, pose[:3], touching, allowed_links)
        if recording is not None and t >= recording_next[0] - 1e-9:
            q_now = recorder.rows["q"][-1]
            arrows = arrow_maker(q_now, recorder.last["true_contact_wrenches"])
            if recording.maybe_add_frame(t, q_now, _tactile_of(recorder), arrows,
                                         regions=_regions_of(recorder)):
                recording_next[0] = t + recording.frame_period
        if live is not None and time.perf_counter() - live_wall >= LIVE_WALL_PERIOD:
            live_t0 = time.perf_counter()
            q_now = recorder.rows["q"][-1]
            if live.maybe_add_frame(t, q_now, _tactile_of(recorder),
                                    arrow_maker(q_now, recorder.last["true_contact_wrenches"]),
                                    regions=_regions_of(recorder)):
                live_wall = time.perf_counter()
            live_cost += time.perf_counter() - live_t0
        if bar is not None and (k % 20 == 0 or k == steps):
            bar.tick(k + 1, t, t / max(time.perf_counter() - wall1, 1e-9))
        if reason is not None:
            fell, fall_time = True, t
            break
    diagram.sample_clock.set_hook(None)
    sim_wall = time.perf_counter() - wall1
    if bar is not None:
        bar.close()
    log = recorder.arrays()
    feet_quantities(log)
    sim_time = float(log["t"][-1])
    phases = scenario_phases(scenario)
    zmp_at: dict = {}
    summary = {
        "scenario": scenario.name,
        "backend": scenario.sim.backend,
        "options": asdict(scenario.controller),
        "scene": scenario.scene,
        "scene_params": scenario.scene_parameters(),
        "pushes": [{"force_N": list(p.force), "start_s": t0, "end_s": t1, "body": p.body}
                   for p, (t0, t1) in zip(scenario.pushes, pushes, strict=True)],
        "fell": fell,
        "fall_time_s": fall_time,
        "fall_reason": reason,
        "completed": (not fell) and sim_time >= scenario.duration - 1e-9,
        "simulated_s": sim_time,
        "wall_s": sim_wall,
        "build_s": build_s,
        "real_time_factor": sim_time / max(sim_wall, 1e-9),
        "margins": run_margins(log, diagram.controller.parts.tactile_limbs, phases, zmp_at),
        "feet_zmp_min_margin_at": zmp_at or None,
        "phases": phases,
        "touch_downs": _touch_downs(diagram, context),
        "tactile": _tactile_summary(log, diagram.controller.parts.tactile_limbs,
                                    scenario.balance_phase_start),
    }
    for limb, entry in summary["tactile"].items():
        if entry.get("degraded"):
            logging.getLogger("mcc_drake").warning(
                "tactile sheet %s degraded at t = %.3f s: %s", limb, entry["degraded_at_s"],
                entry["degraded_reason"])
    if live is not None:  # wall time spent drawing the live view (run --meshcat)
        summary["live_view_s"] = live_cost
        summary["live_view_frames"] = live.num_frames
    if fell:
        from mcc_drake.analysis.phases import phase_at

        summary["fall_phase"] = phase_at(phases, fall_time)
        summary["fall_base_position_m"] = [float(v) for v in log["base_position"][-1]]
        summary["fall_contacts"] = sorted(recorder.last.get("true_contact_bodies", ()))
    if path is not None:
        _write_outputs(path, scenario, log, summary, recording, plots)
    return RunResult(summary, log, path)


def _touch_downs(diagram, context) -> list[dict]:
    sequence = diagram.controller.parts.sequence
    return sequence.touch_down_log(sequence.GetMyContextFromRoot(context))


def _tactile_summary(log: dict, tactile_limbs, balance_start: float) -> dict:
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


@staged_output
def run_hardware(
    scenario: Scenario,
    address: str,
    out_dir: str | Path | None = None,
    *,
    record_html: bool = True,
    progress: bool = False,
    plots: bool = True,
    interface_config=None,
) -> RunResult:
    """Run `scenario`'s controller against the robot at `address` (udp://HOST:PORT) in real
    time and (if out_dir) write the same output folder as `run_scenario`.

    There is no ground truth: fall detection uses the estimated base (tilt, height; the
    unplanned-contact check needs truth and is skipped); `base_position`, `base_rpy` are the
    robot's debug base pose when it reports one (the emulator does) and NaN otherwise,
    `com_true` is NaN. Extra log keys: `base_position_estimated`, `base_rpy_estimated`,
    `hardware_status` (hardware/interface.py STATUS_FIELDS). The summary adds `hardware`:
    link counters, rejected packets by reason, link events, round trip and loop timing. A
    latched safety stop of the interface (hardware/link.py: stale state beyond damp_timeout,
    a restarted robot, a robot damping on its own, implausible states, commands that cannot be
    sent) ends the run: `stopped_reason` says why. `hardware` also has the local address
    bound, whether the link is authenticated, and failed sends by errno with the newest
    failure's message (`send_errors_by_errno`, `last_send_error`).
    At the end HOLD (DAMP after a fall, the stop's mode after a safety stop) is sent.
    """
    from mcc_drake.diagrams.hardware import MakeHardwareDiagram
    from mcc_drake.hardware.interface import STATUS_INDEX
    from mcc_drake.hardware.protocol import Mode

    path = prepare_out_dir(out_dir) if out_dir is not None else None
    wall0 = time.perf_counter()
    diagram = MakeHardwareDiagram(scenario, address=address, interface_config=interface_config)
    build_s = time.perf_counter() - wall0
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(1.0)
    context = simulator.get_mutable_context()
    limbs = diagram.controller.parts.contact_limbs
    recorder = _Recorder(diagram, context, limbs)
    recording = make_recording(scenario) if (record_html and path is not None) else None
    period = scenario.controller.control_period
    steps = int(round(scenario.duration / period))
    fell, fall_time, reason, late, stopped = False, None, None, 0, None
    bar = progress_bar(steps + 1, scenario.duration, progress)
    interface = diagram.robot
    local = getattr(interface.transport, "local_address", None)
    # As in run_scenario, the recorder samples inside the controller's update at each t_k
    # (SampleClock), sharing the values the controller computes: sampling after AdvanceTo
    # would recompute them (the interface's send, an unrestricted update, invalidates them)
    # and cost about 1 ms of the 5 ms real-time budget.
    diagram.sample_clock.set_hook(lambda t: recorder.sample(np.zeros(3)))
    # No garbage-collector pauses in the real-time loop: a full collection walks every
    # object (the growing log among them) and stalled the controller for tens of
    # milliseconds, long enough for the robot to hold. The loop makes little cyclic garbage;
    # the collector runs again after the run.
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        simulator.Initialize()  # waits for the robot's first state (connect_timeout)
        wall1 = wall_prev = time.perf_counter()
        for k in range(steps + 1):
            t = k * period
            # AdvanceTo(t_{k+1}) handles the receive, the controller's update (sample k) and
            # the send of t_k; the last call only handles the end time's pending updates.
            simulator.AdvanceTo(min(k + 1, steps) * period)
            now = time.perf_counter()  # a tick that took over a period (+1 ms) missed it
            late += int(k > 0 and now - wall_prev > period + 1e-3)
            wall_prev = now
            q_est = recorder.rows["q"][-1]  # the estimated base [xyz, quat xyzw], joints
            R_WB = conventions.quat_xyzw_to_matrix(q_est[3:7])
            reason = fall_reason(scenario.fall, R_WB, q_est[:3], set(), set())
            if recording is not None:
                recording.maybe_add_frame(t, recorder.rows["q"][-1], _tactile_of(recorder), {},
                                          regions=_regions_of(recorder))
            if bar is not None and (k % 20 == 0 or k == steps):
                bar.tick(k + 1, t)
            if reason is not None:
                fell, fall_time = True, t
                break
            if recorder.rows["hardware_status"][-1][STATUS_INDEX["safety_stop"]]:
                stopped = interface.link_report(context)["safety_stop"]
                break
        sim_wall = time.perf_counter() - wall1
    finally:
        gc.enable()
        gc.unfreeze()
        diagram.sample_clock.set_hook(None)
        final_mode = Mode.DAMP if fell else Mode.HOLD
        if stopped is not None:
            final_mode = Mode[stopped["mode"]]
        interface.send_final(context, final_mode)
        link_report = interface.link_report(context)
        interface.close()
        if bar is not None:
            bar.close()
    log = recorder.arrays()
    feet_quantities(log)
    sim_time = float(log["t"][-1])
    status = log["hardware_status"]
    rtt = status[:, STATUS_INDEX["round_trip_s"]]
    rtt = rtt[np.isfinite(rtt)]
    final = {name: float(status[-1, i]) for name, i in STATUS_INDEX.items()}
    summary = {
        "scenario": scenario.name,
        "backend": "hardware",
        "hardware_address": address,
        "hardware_local_address": None if local is None else "{}:{}".format(*local),
        "hardware_authenticated": interface.key.keyed,
        "options": asdict(scenario.controller),
        "scene": scenario.scene,
        "scene_params": dict(scenario.scene_params),
        "pushes": [],
        "fell": fell,
        "fall_time_s": fall_time,
        "fall_reason": reason,
        "fall_detection": "estimated base (tilt, height); no ground truth",
        "completed": (not fell) and stopped is None and sim_time >= scenario.duration - 1e-9,
        "stopped_reason": None if stopped is None else f"safety stop: {stopped['reason']}",
        "simulated_s": sim_time,
        "wall_s": sim_wall,
        "build_s": build_s,
        "real_time_factor": sim_time / max(sim_wall, 1e-9),
        "margins": run_margins(log, diagram.controller.parts.tactile_limbs),
        "hardware": final | link_report | {
            "ticks": len(log["t"]),
            "missed_deadline_fraction": late / max(len(log["t"]), 1),
            "stale_ticks": int(np.sum(status[:, STATUS_INDEX["stale"]] > 0)),
            "max_state_age_ms": float(np.max(status[:, STATUS_INDEX["state_age_s"]]) * 1e3),
            "round_trip_median_ms": float(np.median(rtt) * 1e3) if rtt.size else None,
            "round_trip_p99_ms": float(np.percentile(rtt, 99) * 1e3) if rtt.size else None,
        },
    }
    if path is not None:
        _write_outputs(path, scenario, log, summary, recording, plots)
    return RunResult(summary, log, path)


class _ContactArrows:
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


def _regions_of(recorder: _Recorder) -> dict[str, tuple[np.ndarray, np.ndarray, bool]]:
    """Tactile limb -> (planned polygon, used polygon, in contact) of the latest sample."""
    rows = recorder.rows
    return {limb: (rows[f"region_planned_{limb}"][-1], rows[f"region_{limb}"][-1],
                   bool(rows[f"active_{limb}"][-1]))
            for limb in recorder.limbs if limb in TACTILE_SHEETS}


def _tactile_of(recorder: _Recorder) -> dict[str, np.ndarray]:
    return {s: recorder.rows[f"tactile_{s}"][-1] for s in TACTILE_SHEETS}


def _write_outputs(path: Path, scenario: Scenario, log: dict, summary: dict, recording,
                   plots: bool) -> None:
    from mcc_drake.analysis.log_format import save_log

    save_log(path / "log.npz", log)
    files = ["log.npz"]
    if plots:
        from mcc_drake.analysis.plots import plot_all

        files += [Path(p).name for p in plot_all(log, path, scenario.push_times(),
                                                 summary.get("phases"))]
    if recording is not None:
        recording.save_html(path / "recording.html")
        files.append("recording.html")
    summary["files"] = files + ["summary.json"]
    write_json_atomic(path / "summary.json", summary)
