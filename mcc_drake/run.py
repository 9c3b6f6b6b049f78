"""Run one scenario in closed loop: simulate (or drive the robot), detect falls, log, and write
the output folder.

One loop (`run_loop`) for every backend (run_backends.py: simulation or hardware); the run
log is analysis/run_log.py. The output folder holds `summary.json`, `log.npz` (format:
analysis/log_format.py), PNG plots and `recording.html` (a self-contained Meshcat replay).
It is written whole: into a staging folder renamed into place when the run ends
(run_output.py), the summary last, so a folder with a summary.json is complete and a failed
run leaves an old folder as it was.
"""

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from mcc_drake.analysis.jsonio import write_json_atomic
from mcc_drake.analysis.run_log import RunRecorder, regions_of, tactile_of
from mcc_drake.errors import ConfigError
from mcc_drake.run_backends import HardwareBackend, SimulationBackend
from mcc_drake.run_output import (
    LIVE_WALL_PERIOD,
    make_recording,
    progress_bar,
    staged_output,
)
from mcc_drake.run_summary import feet_quantities
from mcc_drake.scenario import Scenario
from mcc_drake.tick_pacer import TickPacer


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


def run_loop(
    scenario: Scenario,
    backend,
    out_dir: str | Path | None = None,
    *,
    record_html: bool = True,
    progress: bool = False,
    plots: bool = True,
    live_meshcat=None,
) -> RunResult:
    """The closed loop of `scenario` on `backend` (run_backends.py), one control period per
    step, until the end, a fall or the backend's stop; then the output folder (if out_dir)."""
    path = prepare_out_dir(out_dir) if out_dir is not None else None
    wall0 = time.perf_counter()
    diagram = backend.build()
    build_s = time.perf_counter() - wall0
    simulator = Simulator(diagram)
    # Real time: paced here, not by Simulator.set_target_realtime_rate, whose catch-up after
    # a stall runs the missed ticks back to back on one robot state (tick_pacer.py).
    # The hardware backend's states arrive on the robot's clock: the pacer phase-locks the
    # ticks to them (observe_arrival; time.monotonic is the clock of their arrival stamps).
    pacer = (TickPacer(scenario.controller.control_period, clock=time.monotonic)
             if backend.realtime else None)
    context = simulator.get_mutable_context()
    recorder = RunRecorder(diagram, context, diagram.controller.parts.contact_limbs)
    recording = make_recording(scenario) if (record_html and path is not None) else None
    live = make_recording(scenario, live_meshcat) if live_meshcat is not None else None
    live_wall, live_cost = -np.inf, 0.0
    period = scenario.controller.control_period
    # Whole periods covering the duration (a period that does not divide it, e.g. 6 ms over
    # 11 s, runs one tick past it rather than stopping short of it).
    steps = math.ceil(scenario.duration / period - 1e-9)
    # The recorder samples inside the controller's update at each t_k (SampleClock): it logs
    # what the controller saw and decided then, reusing the values the controller computes
    # (sampling after AdvanceTo would recompute them: on hardware ~1 ms of the 5 ms budget).
    diagram.sample_clock.set_hook(lambda t: recorder.sample(backend.push_at(t)))
    fell, fall_time, reason = False, None, None
    # controller.mpc_prefetch: the next tick's DDP starts as soon as this tick's updates are
    # done (a no-op when off; systems/centroidal_mpc.py).
    mpc = diagram.controller.parts.mpc
    mpc_context = mpc.GetMyContextFromRoot(context)
    bar = progress_bar(steps + 1, scenario.duration, progress)
    try:
        with backend.running(context):
            simulator.Initialize()  # hardware: waits for the robot's first state
            wall1 = time.perf_counter()
            for k in range(steps + 1):
                t = k * period
                if pacer is not None:
                    pacer.wait(k)
                # AdvanceTo(t_{k+1}) handles the updates at t_k, sample k among them; the last
                # call stays at the end time and handles only its pending updates.
                simulator.AdvanceTo(min(k + 1, steps) * period)
                mpc.prefetch(mpc_context)
                if pacer is not None:
                    pacer.observe_arrival(k, backend.state_arrival(context))
                backend.ticked(k)
                reason = backend.fall_reason(recorder)
                if recording is not None and recording.due(t):
                    recording.add_frame(t, recorder.rows["q"][-1], tactile_of(recorder),
                                        backend.contact_arrows(recorder),
                                        regions=regions_of(recorder))
                if live is not None and time.perf_counter() - live_wall >= LIVE_WALL_PERIOD:
                    live_t0 = time.perf_counter()
                    if live.maybe_add_frame(t, recorder.rows["q"][-1], tactile_of(recorder),
                                            backend.contact_arrows(recorder),
                                            regions=regions_of(recorder)):
                        live_wall = time.perf_counter()
                    live_cost += time.perf_counter() - live_t0
                if bar is not None and (k % 20 == 0 or k == steps):
                    rtf = None if backend.realtime else t / max(time.perf_counter() - wall1, 1e-9)
                    bar.tick(k + 1, t, rtf)
                if reason is not None:
                    fell, fall_time = True, t
                    break
                if backend.stopped(recorder, context):
                    break
            sim_wall = time.perf_counter() - wall1
    finally:
        mpc.close_prefetch()
        diagram.sample_clock.set_hook(None)
        if bar is not None:
            bar.close()
    log = recorder.arrays()
    feet_quantities(log)
    sim_time = float(log["t"][-1])
    summary = {
        "scenario": scenario.name,
        "backend": backend.name,
        "options": asdict(scenario.controller),
        "scene": scenario.scene,
        "fell": fell,
        "fall_time_s": fall_time,
        "fall_reason": reason,
        "simulated_s": sim_time,
        "wall_s": sim_wall,
        "build_s": build_s,
        "real_time_factor": sim_time / max(sim_wall, 1e-9),
    }
    summary |= backend.summary(
        log, context, recorder, fell=fell, fall_time=fall_time,
        completed=(not fell) and sim_time >= scenario.duration - 1e-9)
    if mpc.prefetch_counts is not None:  # ticks that took the prefetched plan / solved in line
        summary["mpc_prefetch"] = mpc.prefetch_counts
    if pacer is not None:  # the real-time schedule: slips after stalls (tick_pacer.py)
        summary["pacing"] = pacer.report()
    if live is not None:  # wall time spent drawing the live view (run --meshcat)
        summary["live_view_s"] = live_cost
        summary["live_view_frames"] = live.num_frames
    if path is not None:
        _write_outputs(path, scenario, log, summary, recording, plots)
    return RunResult(summary, log, path)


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
    return run_loop(scenario, SimulationBackend(scenario), out_dir, record_html=record_html,
                    progress=progress, plots=plots, live_meshcat=live_meshcat)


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
    backend = HardwareBackend(scenario, address, interface_config)
    return run_loop(scenario, backend, out_dir, record_html=record_html, progress=progress,
                    plots=plots)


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
