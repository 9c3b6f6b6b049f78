"""What differs between a simulated and a hardware run, behind one interface for the run loop
(run.py `run_loop`): building the diagram, the external push, fall detection (ground truth or
the estimated base), the contact arrows of the recording, when to stop, what to do at the end,
and the backend's part of the summary.
"""

from __future__ import annotations

import contextlib
import gc
import logging

import numpy as np

from mcc_drake import conventions
from mcc_drake.analysis.metrics import fall_reason
from mcc_drake.analysis.run_log import ContactArrows, tactile_summary, touch_downs
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1
from mcc_drake.run_summary import run_margins, scenario_phases
from mcc_drake.scenario import Scenario


class SimulationBackend:
    """MuJoCo or Drake (scenario.sim.backend): pushes, ground-truth fall detection."""

    realtime = False

    def __init__(self, scenario: Scenario) -> None:
        from mcc_drake.diagrams.simulation import MakeDrakeSimDiagram, MakeMujocoSimDiagram

        builders = {"mujoco": MakeMujocoSimDiagram, "drake": MakeDrakeSimDiagram}
        if scenario.sim.backend not in builders:
            raise ConfigError(f"sim.backend={scenario.sim.backend!r} is not available in this "
                              f"build (available: {', '.join(builders)})")
        self.scenario = scenario
        self.name = scenario.sim.backend
        self._builder = builders[self.name]
        self._pushes = scenario.push_times()
        self._arrows = ContactArrows()
        self.diagram = None

    def build(self):
        self.diagram = self._builder(self.scenario)
        limbs = self.diagram.controller.parts.contact_limbs
        self._allowed_links = {jvrc1.LIMB_FRAMES[limb][0] for limb in limbs}
        return self.diagram

    def push_at(self, t: float) -> np.ndarray:
        """(3,) [N] the external push on the robot at time t, in W."""
        push_W = np.zeros(3)
        for p, (t0, t1) in zip(self.scenario.pushes, self._pushes, strict=True):
            if t0 <= t < t1:
                push_W += np.asarray(p.force)
        return push_W

    @contextlib.contextmanager
    def running(self, context):
        yield

    def ticked(self, k: int) -> None:
        pass

    def fall_reason(self, recorder) -> str | None:
        pose = recorder.last["true_base_pose"]
        R_WB = conventions.quat_wxyz_to_matrix(pose[3:])
        touching = set(recorder.last["true_contact_bodies"])
        return fall_reason(self.scenario.fall, R_WB, pose[:3], touching, self._allowed_links)

    def contact_arrows(self, recorder) -> dict:
        """Limb -> (p_W, f_W) of the true contact forces at the latest sample."""
        return self._arrows(recorder.rows["q"][-1], recorder.last["true_contact_wrenches"])

    def stopped(self, recorder, context) -> bool:
        return False

    def summary(self, log: dict, context, recorder, *, fell: bool, fall_time, completed: bool
                ) -> dict:
        s, parts = self.scenario, self.diagram.controller.parts
        phases = scenario_phases(s)
        zmp_at: dict = {}
        out = {
            "scene_params": s.scene_parameters(),
            "pushes": [{"force_N": list(p.force), "start_s": t0, "end_s": t1, "body": p.body}
                       for p, (t0, t1) in zip(s.pushes, self._pushes, strict=True)],
            "completed": completed,
            "margins": run_margins(log, parts.tactile_limbs, phases, zmp_at),
            "feet_zmp_min_margin_at": zmp_at or None,
            "phases": phases,
            "touch_downs": touch_downs(self.diagram, context),
            "tactile": tactile_summary(log, parts.tactile_limbs, s.balance_phase_start),
        }
        for limb, entry in out["tactile"].items():
            if entry.get("degraded"):
                logging.getLogger("mcc_drake").warning(
                    "tactile sheet %s degraded at t = %.3f s: %s", limb, entry["degraded_at_s"],
                    entry["degraded_reason"])
        if fell:
            from mcc_drake.analysis.phases import phase_at

            out["fall_phase"] = phase_at(phases, fall_time)
            out["fall_base_position_m"] = [float(v) for v in log["base_position"][-1]]
            out["fall_contacts"] = sorted(recorder.last.get("true_contact_bodies", ()))
        return out


class HardwareBackend:
    """The robot at `address` (udp://HOST:PORT) in real time: no ground truth (fall detection
    on the estimated base: tilt, height), the interface's latched safety stop ends the run, and
    at the end HOLD is sent (DAMP after a fall, the stop's mode after a safety stop)."""

    realtime = True
    name = "hardware"

    def __init__(self, scenario: Scenario, address: str, interface_config=None) -> None:
        from mcc_drake.hardware.interface import STATUS_INDEX

        self.scenario = scenario
        self.address = address
        self._interface_config = interface_config
        self._status_index = STATUS_INDEX
        self._period = scenario.controller.control_period
        self._late = 0
        self._wall_prev = 0.0
        self.stop = None
        self.link_report: dict = {}
        self.diagram = None

    def build(self):
        from mcc_drake.diagrams.hardware import MakeHardwareDiagram

        self.diagram = MakeHardwareDiagram(self.scenario, address=self.address,
                                           interface_config=self._interface_config)
        self.interface = self.diagram.robot
        self._local = getattr(self.interface.transport, "local_address", None)
        return self.diagram

    def push_at(self, t: float) -> np.ndarray:
        return np.zeros(3)

    @contextlib.contextmanager
    def running(self, context):
        """No garbage-collector pauses in the real-time loop: a full collection walks every
        object (the growing log among them) and stalled the controller for tens of
        milliseconds, long enough for the robot to hold. The loop makes little cyclic
        garbage; the collector runs again after the run. At the end the final mode is sent
        and the link closed, also when the loop raised."""
        from mcc_drake.hardware.protocol import Mode

        gc.collect()
        gc.freeze()
        gc.disable()
        self.fell = False
        try:
            yield
        finally:
            gc.enable()
            gc.unfreeze()
            final_mode = Mode.DAMP if self.fell else Mode.HOLD
            if self.stop is not None:
                final_mode = Mode[self.stop["mode"]]
            self.interface.send_final(context, final_mode)
            self.link_report = self.interface.link_report(context)
            self.interface.close()

    def state_arrival(self, context) -> float:
        """time.monotonic() of the newest robot state's arrival (NaN before the first)."""
        return self.interface.state_arrival(self.interface.GetMyContextFromRoot(context))

    def ticked(self, k: int) -> None:
        import time

        now = time.perf_counter()  # a tick that took over a period (+1 ms) missed it
        self._late += int(k > 0 and now - self._wall_prev > self._period + 1e-3)
        self._wall_prev = now

    def fall_reason(self, recorder) -> str | None:
        q_est = recorder.rows["q"][-1]  # the estimated base [xyz, quat xyzw], joints
        R_WB = conventions.quat_xyzw_to_matrix(q_est[3:7])
        reason = fall_reason(self.scenario.fall, R_WB, q_est[:3], set(), set())
        self.fell = reason is not None
        return reason

    def contact_arrows(self, recorder) -> dict:
        return {}

    def stopped(self, recorder, context) -> bool:
        if recorder.rows["hardware_status"][-1][self._status_index["safety_stop"]]:
            self.stop = self.interface.link_report(context)["safety_stop"]
            return True
        return False

    def summary(self, log: dict, context, recorder, *, fell: bool, fall_time, completed: bool
                ) -> dict:
        index = self._status_index
        status = log["hardware_status"]
        rtt = status[:, index["round_trip_s"]]
        rtt = rtt[np.isfinite(rtt)]
        final = {name: float(status[-1, i]) for name, i in index.items()}
        ticks = len(log["t"])
        return {
            "hardware_address": self.address,
            "hardware_local_address": (None if self._local is None
                                       else "{}:{}".format(*self._local)),
            "hardware_authenticated": self.interface.key.keyed,
            "scene_params": dict(self.scenario.scene_params),
            "pushes": [],
            "fall_detection": "estimated base (tilt, height); no ground truth",
            "completed": completed and self.stop is None,
            "stopped_reason": (None if self.stop is None
                               else f"safety stop: {self.stop['reason']}"),
            "margins": run_margins(log, self.diagram.controller.parts.tactile_limbs),
            "hardware": final | self.link_report | {
                "ticks": ticks,
                "missed_deadline_fraction": self._late / max(ticks, 1),
                "stale_ticks": int(np.sum(status[:, index["stale"]] > 0)),
                "max_state_age_ms": float(np.max(status[:, index["state_age_s"]]) * 1e3),
                "round_trip_median_ms": float(np.median(rtt) * 1e3) if rtt.size else None,
                "round_trip_p99_ms": float(np.percentile(rtt, 99) * 1e3) if rtt.size else None,
            },
        }
