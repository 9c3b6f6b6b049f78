"""MeshcatRecorder: a 1 s synthetic motion recorded and saved as a self-contained HTML file
that holds the animation, the meshes and the tactile colours."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest

from mcc_drake.analysis.recording import MeshcatRecorder, demo_recording, force_color
from mcc_drake.errors import ConfigError, SensorError
from mcc_drake.models import jvrc1


def _embedded_commands(html: str) -> list[bytes]:
    """The msgpack commands that StaticHtml inlines as base64 data: URLs."""
    return [
        base64.b64decode(b)
        for b in re.findall(r"data:application/octet-binary;base64,([^\"']+)", html)
    ]


@pytest.fixture(scope="module")
def recorder() -> MeshcatRecorder:
    return demo_recording(duration=1.0)


@pytest.fixture(scope="module")
def html(recorder, tmp_path_factory) -> str:
    path = recorder.save_html(tmp_path_factory.mktemp("rec") / "recording.html")
    return path.read_text(encoding="utf-8")


def test_frames_follow_the_frame_period(recorder):
    assert recorder.num_frames == 30  # 1 s at 30 Hz from 200 calls at 5 ms


def test_html_is_self_contained_with_animation_and_meshes(html):
    assert len(html) > 1_000_000  # three.js + the robot's meshes
    commands = _embedded_commands(html)
    animation = [c for c in commands if b"set_animation" in c]
    assert len(animation) == 1
    for track in (b".position", b".quaternion", b".material.color", b".scale", b".visible"):
        assert track in animation[0], track
    meshes = [c for c in commands if b"_meshfile_geometry" in c and b"\xa6format\xa3obj" in c]
    assert len(meshes) >= 30  # the robot's OBJ visual meshes, inlined as text
    assert any(b"tactile/left_knee/c35" in c for c in commands)
    assert any(b"forces/left_knee" in c for c in commands)
    # Nothing is loaded from the network: no script, stylesheet or module URL outside the file.
    assert not re.search(r"<(script|link)[^>]+(src|href)=[\"']https?://", html)
    assert not re.search(r"import[^;]*from\s*[\"']https?://", html)


def test_colors_go_green_to_red():
    green, red = force_color(0.0, 10.0), force_color(10.0, 10.0)
    assert green[1] > green[0] and red[0] > red[1]
    np.testing.assert_array_equal(force_color(50.0, 10.0), red)


def test_bad_inputs_raise():
    with pytest.raises(ConfigError, match="frame_period"):
        MeshcatRecorder("flat", frame_period=0.0)
    rec = MeshcatRecorder("flat", sheets={})
    with pytest.raises(SensorError, match="q_pin"):
        rec.add_frame(0.0, np.zeros(32))
    rec = MeshcatRecorder("flat")
    with pytest.raises(SensorError, match="left_knee"):
        rec.add_frame(0.0, jvrc1.initial_configuration(), {"left_knee": np.zeros(3)})


def test_maybe_add_frame_skips_within_period():
    rec = MeshcatRecorder("flat", sheets={}, frame_period=0.1)
    q = jvrc1.initial_configuration()
    added = [rec.maybe_add_frame(k * 0.005, q) for k in range(100)]
    assert sum(added) == 5 and rec.num_frames == 5


def test_contact_regions_are_drawn_while_in_contact_and_redrawn_when_they_change(tmp_path):
    from mcc_drake.models.tactile_layout import TACTILE_SHEETS

    sheets = {"left_knee": TACTILE_SHEETS["left_knee"]}
    rec = MeshcatRecorder("knee-contact", sheets=sheets, frame_period=0.1)
    q = jvrc1.initial_configuration()
    full = np.array([[0.05, 0.05], [-0.05, 0.05], [-0.05, -0.05], [0.05, -0.05]])
    shrunk = 0.5 * full
    for k in range(10):
        active = k >= 2  # touches down at 0.2 s, region updated at 0.5 s
        used = shrunk if k >= 5 else full
        rec.add_frame(0.1 * k, q, regions={"left_knee": (full, used, active)})
    # the planned loop once, the used loop twice (full, then shrunk); nothing before contact
    assert rec._region_count == {("left_knee", "planned"): 1, ("left_knee", "used"): 2}
    assert rec._region_shown[("left_knee", "used")][1] == "tactile/left_knee/region_used/1"
    html = rec.save_html(tmp_path / "r.html").read_text(encoding="utf-8")
    commands = _embedded_commands(html)
    for path in (b"tactile/left_knee/region_planned/0", b"tactile/left_knee/region_used/1"):
        assert any(path in c for c in commands), path
    with pytest.raises(SensorError, match="region"):
        rec.add_frame(2.0, q, regions={"left_knee": (np.zeros((2, 2)), full, True)})


def test_recording_has_a_legend_and_frames_the_contact_limb(html):
    from mcc_drake.analysis.recording import camera_pose

    assert 'id="mcc-legend"' in html and "tactile cell force" in html
    assert "10 cm = 67 N" in html  # the arrow scale of the default 1.5 mm/N
    knee = np.array([0.25, 0.096, 0.35])
    position, target = camera_pose(knee)
    np.testing.assert_allclose(target, knee)
    assert position[1] > knee[1] and position[0] > knee[0]  # in front, on the knee's side
    assert np.linalg.norm(position - knee) < 2.0  # close enough to see the cells
    _, default_target = camera_pose(None)
    assert default_target[2] > 0.5  # the pelvis without a focus


def test_live_mode_draws_immediately_and_records_nothing():
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    live = MeshcatRecorder("knee-contact", {}, meshcat=meshcat, live=True)
    q = jvrc1.initial_configuration()
    sheet = live.sheets["left_knee"]
    forces = {"left_knee": np.full(sheet.num_cells, 10.0)}
    live.add_frame(0.1, q, forces, {"left_knee": (np.array([0.25, 0.1, 0.35]),
                                                  np.array([0.0, 0.0, 150.0]))})
    assert meshcat.HasPath("/drake/forces/left_knee/shaft")
    with pytest.raises(ConfigError, match="live"):
        live.save_html("never.html")
