"""`mcc-drake run --meshcat`: headless Chromium opens the live view while the run goes and
sees the robot move, the scene, the tactile cells and the feet's contact force arrows; the
page loads nothing from outside the Meshcat server. The README's Python example's Meshcat
(MakeControllerDiagram's `meshcat`) draws the robot the controller estimates.

Chromium is driven as in test_browser_recording.py (DevTools protocol over a pipe)."""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import tests.test_browser_recording as browser_recording
from tests.test_browser_recording import DevToolsPipe, _evaluate, require_chromium

# As the recording test's browser, but the live view's server on 127.0.0.1 is reachable.
LIVE_FLAGS = [f if not f.startswith("--host-resolver-rules") else
              "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"
              for f in browser_recording.CHROMIUM_FLAGS]

# Page-side state of the live view: the world positions of every robot mesh (flattened),
# and whether the scene, the cells and the arrows exist.
_STATE_JS = """(() => {
  if (typeof viewer === 'undefined') return null;
  const find = p => { try { return viewer.scene_tree.find(p).object; } catch (e) { return null; } };
  const robot = find(["drake", "robot", "jvrc1"]);
  const positions = [];
  if (robot) robot.traverse(o => { if (o.isMesh) { o.updateMatrixWorld(true);
    const e = o.matrixWorld.elements; positions.push(e[12], e[13], e[14]); } });
  let cells = 0;
  const sheet = find(["drake", "tactile", "left_knee"]);
  if (sheet) sheet.traverse(o => { if (o.isMesh) cells += 1; });
  const arrow = find(["drake", "forces", "right_foot"]);
  const cell = find(["drake", "tactile", "left_knee", "c0", "<object>"]);
  let names = [];
  try { names = Object.keys(viewer.scene_tree.find(["drake", "robot"]).children); } catch (e) {}
  return {positions: positions, cells: cells, arrow: arrow ? arrow.visible : null,
          cell_color: cell && cell.material ? cell.material.color.toArray() : null,
          robot_children: names};
})()"""


def _samples(url: str, proc: subprocess.Popen, seconds: float) -> list[dict]:
    """Open `url` and sample the page state every 0.5 s while `proc` runs (at most
    `seconds`); returns the states and the network requests that left the server."""
    states = []
    with tempfile.TemporaryDirectory(prefix="mcc_chromium_") as profile:
        browser = DevToolsPipe(Path(profile))
        try:
            target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = browser.send("Target.attachToTarget",
                                   {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Network"):
                browser.send(f"{domain}.enable", session=session)
            browser.send("Page.navigate", {"url": url}, session=session)
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline and proc.poll() is None:
                browser.pump(0.5)
                state = _evaluate(browser, session, _STATE_JS)
                if state and state["positions"]:
                    states.append(state)
        finally:
            browser.close()
    host = re.match(r"(http://[^/]+)", url).group(1)
    outside = [e["params"]["request"]["url"] for e in browser.events
               if e.get("method") == "Network.requestWillBeSent"
               and not e["params"]["request"]["url"].startswith((host, "data:", "blob:"))]
    return states, outside


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mujoco", "drake"])
def test_live_view_shows_the_robot_moving_during_a_run(tmp_path, backend, monkeypatch):
    require_chromium()
    monkeypatch.setattr(browser_recording, "CHROMIUM_FLAGS", LIVE_FLAGS)
    duration = "2.0" if backend == "mujoco" else "1.2"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mcc_drake.cli", "run", "knee-contact", "--meshcat", "--no-html",
         "--quiet", "--sim", backend, "--set", f"duration={duration}",
         "--out", str(tmp_path / "run")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines, match = [], None
        while match is None and len(lines) < 5:  # the URL comes first, before the run
            lines.append(proc.stdout.readline())
            match = re.search(r"live view: (http://\S+)", lines[-1])
        assert match, lines
        url = match.group(1).replace("localhost", "127.0.0.1")  # no name resolution
        states, outside = _samples(url, proc, seconds=240)
        rest = proc.stdout.read()
    finally:
        proc.kill() if proc.poll() is None else None
        proc.wait()
    assert proc.returncode == 0, rest
    assert outside == [], outside
    # Samples once every robot mesh has loaded (the page fills in over the first second).
    n = max(len(s["positions"]) for s in states)
    loaded = [s for s in states if len(s["positions"]) == n]
    assert len(loaded) >= 2, f"only {len(loaded)} page samples during the run"
    first, last = (np.array(s["positions"]) for s in (loaded[0], loaded[-1]))
    assert n > 3 * 20  # the robot's link meshes
    moved = np.max(np.abs(last - first))
    assert moved > 0.005, f"robot meshes moved only {moved * 1e3:.1f} mm during the run"
    assert {"jvrc1", "knee_block_visual", "floor_visual"} <= set(states[-1]["robot_children"])
    # The run went on while the page was open: the summary came after the samples.
    assert "completed" in rest
    assert states[-1]["cells"] == 36  # every cell of the knee sheet drawn
    assert states[-1]["arrow"] is True  # the right foot's contact force
    assert states[-1]["cell_color"] is not None


def test_controller_diagram_meshcat_draws_the_estimated_robot():
    """MakeControllerDiagram(scenario, meshcat=...) adds a view of the estimated robot."""
    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator

    from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram
    from mcc_drake.scenario import load_scenario

    meshcat = Meshcat()
    diagram = MakeMujocoSimDiagram(load_scenario("knee-contact"), meshcat=meshcat)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.3)
    assert meshcat.HasPath("/drake/robot")
    assert meshcat.HasPath("/drake/tactile/left_knee/c0")

