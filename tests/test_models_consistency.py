"""The three engines load the same JVRC1: mass, joint order, FK of every link and tactile cell."""

import numpy as np
import pytest

from mcc_drake.models import check, jvrc1, tactile_layout


@pytest.fixture(scope="module")
def comparison():
    return check.compare_engines(num_configs=10, seed=0)


def test_masses_and_sizes(comparison):
    for e in comparison.engines:
        assert e.mass == pytest.approx(62.4, abs=1e-9), e.name
        assert (e.nq, e.nv) == (39, 38), e.name
        assert e.collision_geometries == len(jvrc1.COLLISION_PRIMITIVES), e.name
        assert e.tactile_cells == 168, e.name
    assert jvrc1.TOTAL_MASS == pytest.approx(62.4, abs=1e-9)


def test_forward_kinematics_and_com_agree(comparison):
    assert comparison.ok(), comparison
    for name in ("drake", "mujoco"):
        assert comparison.link_position[name] < 1e-9
        assert comparison.cell_position[name] < 1e-9
        assert comparison.com[name] < 1e-9


def test_joint_order_in_every_engine():
    from mcc_drake.models import drake_model, mujoco_model

    model, _ = jvrc1.load_pinocchio()
    assert tuple(model.names[2:]) == jvrc1.JOINT_NAMES
    assert jvrc1.NUM_JOINTS == 32 and len(set(jvrc1.JOINT_NAMES)) == 32
    index = mujoco_model.robot_index(mujoco_model.build_model("flat"))
    np.testing.assert_array_equal(index.joint_qpos, 7 + np.arange(32))
    np.testing.assert_array_equal(index.joint_dof, 6 + np.arange(32))
    m = drake_model.build_plant("sitting")  # a scene joint must not disturb the robot's order
    drake_model.check_joint_order(m.plant, m.robot)


def test_run_check_exit_code(capsys):
    assert check.run_check(num_configs=2) == 0
    out = capsys.readouterr().out
    assert "pinocchio" in out and "drake" in out and "mujoco" in out and "OK" in out


def test_initial_configuration_soles_on_floor():
    import pinocchio as pin

    model, data = jvrc1.load_pinocchio()
    q = jvrc1.initial_configuration()
    pin.framesForwardKinematics(model, data, q)
    for limb in ("left_foot", "right_foot"):
        X = data.oMf[model.getFrameId(limb)]
        assert abs(X.translation[2]) < 1e-12
        np.testing.assert_allclose(X.rotation[:, 2], [0, 0, -1], atol=1e-12)  # outward = down
    assert 0.3 <= jvrc1.INITIAL_JOINT_POSITIONS["L_KNEE"] <= 0.5
    lo, hi = np.array([jvrc1.joint_limits()[n] for n in jvrc1.JOINT_NAMES]).T
    assert np.all(lo <= q[7:]) and np.all(q[7:] <= hi)


def test_tactile_cells_lie_on_the_pads():
    for sheet in tactile_layout.TACTILE_SHEETS.values():
        pad = next(
            p
            for p in jvrc1.COLLISION_PRIMITIVES
            if p.link == sheet.link and p.name.endswith("_pad")
        )
        X_LG = pad.X_LG()  # the pad box may be turned (the elbow pad is, 45 deg about z)
        p_G = (sheet.cell_positions_L() - X_LG[:3, 3]) @ X_LG[:3, :3]
        d = np.abs(p_G) - np.array(pad.size)
        assert np.all(d <= 1e-12), sheet.name  # inside the box ...
        assert np.all(np.isclose(d, 0.0, atol=1e-12).any(axis=1)), sheet.name  # ... on a face
        link, X_LC = jvrc1.LIMB_FRAMES[sheet.name]
        assert link == sheet.link
        np.testing.assert_allclose(
            sheet.cell_normals_L(), np.tile(X_LC[:3, 2], (sheet.num_cells, 1))
        )


def test_tactile_grid_is_hexagonal():
    sheet = tactile_layout.TACTILE_SHEETS["left_knee"]
    assert (sheet.rows, sheet.cols, sheet.num_cells) == (6, 6, 36)
    xy = sheet.grid_S()
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy))
    np.testing.assert_allclose(d.min(axis=1), sheet.pitch, rtol=1e-12)
    np.testing.assert_allclose(xy.mean(axis=0), 0.0, atol=1e-12)
    cyl = tactile_layout.TactileSheet("c", sheet.link, sheet.X_LS, 3, 4, 0.02, "cylinder", 0.05)
    p, n = cyl.cell_positions_S(), cyl.cell_normals_S()
    np.testing.assert_allclose(np.linalg.norm(p[:, 1:] - [0, -0.05], axis=1), 0.05)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


def test_generation_is_deterministic(tmp_path, monkeypatch):
    original = jvrc1.urdf_path()
    monkeypatch.setenv("MCC_DRAKE_CACHE", str(tmp_path))
    jvrc1.urdf_path.cache_clear()
    try:
        regenerated = jvrc1.urdf_path()
        assert str(regenerated).startswith(str(tmp_path))
        assert regenerated.read_text() == original.read_text()
        for mesh in ("PELVIS_S.obj", "R_KNEE_S.obj"):
            new, old = regenerated.parent / "meshes" / mesh, original.parent / "meshes" / mesh
            assert new.read_bytes() == old.read_bytes()
    finally:
        jvrc1.urdf_path.cache_clear()
