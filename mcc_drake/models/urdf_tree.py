"""A minimal URDF kinematic tree: the one parsed description that feeds Pinocchio and MuJoCo.

Drake parses the generated URDF itself; Pinocchio's URDF parser orders sibling joints
alphabetically (so its q would not follow JOINT_NAMES) and MuJoCo needs MJCF, so both are built
from this tree instead. Only what JVRC1 uses is supported: revolute and fixed joints with
axis-aligned or unaligned axes, inertials, visual meshes with materials.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mcc_drake.errors import ModelError


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw [rad] -> R (3,3) = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def make_pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous transform (4,4) from R (3,3) and p (3,)."""
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


@dataclass
class Inertial:
    """Inertia of a link: mass [kg], X_LI pose of the inertia frame in the link, I_I (3,3) [kg m^2]
    about the CoM in the inertia frame."""

    mass: float
    X_LI: np.ndarray
    I_I: np.ndarray

    def inertia_about_com_in_link(self) -> np.ndarray:
        """Rotational inertia about the CoM expressed in the link frame, (3,3) [kg m^2]."""
        R = self.X_LI[:3, :3]
        return R @ self.I_I @ R.T


@dataclass
class Visual:
    """A mesh visual: file name (as written in the URDF), X_LV pose, rgba colour."""

    mesh: str
    X_LV: np.ndarray
    rgba: tuple[float, float, float, float]


@dataclass
class Link:
    name: str
    inertial: Inertial | None = None
    visuals: list[Visual] = field(default_factory=list)


@dataclass
class Joint:
    """A joint: X_PJ pose of the joint frame in the parent link (= child link frame at q = 0)."""

    name: str
    type: str
    parent: str
    child: str
    X_PJ: np.ndarray
    axis: np.ndarray
    lower: float = -np.inf
    upper: float = np.inf
    effort: float = np.inf
    velocity: float = np.inf


@dataclass
class UrdfTree:
    """Links and joints in file order, with the root link."""

    name: str
    links: dict[str, Link]
    joints: list[Joint]
    root: str

    def child_joints(self, link: str) -> list[Joint]:
        """Joints whose parent is `link`, in file order."""
        return [j for j in self.joints if j.parent == link]

    def depth_first_joints(self) -> list[Joint]:
        """All joints in depth-first order from the root, siblings in file order."""
        out: list[Joint] = []

        def visit(link: str) -> None:
            for j in self.child_joints(link):
                out.append(j)
                visit(j.child)

        visit(self.root)
        return out

    def parent_joint(self, link: str) -> Joint | None:
        for j in self.joints:
            if j.child == link:
                return j
        return None


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()])


def _origin(el: ET.Element | None) -> np.ndarray:
    if el is None:
        return np.eye(4)
    return make_pose(
        rpy_to_matrix(_floats(el.get("rpy"), "0 0 0")), _floats(el.get("xyz"), "0 0 0")
    )


def _parse_inertial(el: ET.Element | None) -> Inertial | None:
    if el is None:
        return None
    i = el.find("inertia")
    g = {k: float(i.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    I_I = np.array(
        [
            [g["ixx"], g["ixy"], g["ixz"]],
            [g["ixy"], g["iyy"], g["iyz"]],
            [g["ixz"], g["iyz"], g["izz"]],
        ]
    )
    return Inertial(float(el.find("mass").get("value")), _origin(el.find("origin")), I_I)


def _parse_visuals(link_el: ET.Element, materials: dict[str, tuple]) -> list[Visual]:
    visuals = []
    for v in link_el.findall("visual"):
        mesh = v.find("geometry/mesh")
        if mesh is None:
            continue
        mat = v.find("material")
        rgba = (
            materials.get(mat.get("name"), (0.7, 0.7, 0.7, 1.0))
            if mat is not None
            else (0.7,) * 3 + (1.0,)
        )
        visuals.append(Visual(mesh.get("filename"), _origin(v.find("origin")), tuple(rgba)))
    return visuals


def _parse_joint(el: ET.Element) -> Joint:
    limit = el.find("limit")
    j = Joint(
        name=el.get("name"),
        type=el.get("type"),
        parent=el.find("parent").get("link"),
        child=el.find("child").get("link"),
        X_PJ=_origin(el.find("origin")),
        axis=_floats(el.find("axis").get("xyz") if el.find("axis") is not None else None, "1 0 0"),
    )
    if limit is not None:
        j.lower = float(limit.get("lower", -np.inf))
        j.upper = float(limit.get("upper", np.inf))
        j.effort = float(limit.get("effort", np.inf))
        j.velocity = float(limit.get("velocity", np.inf))
    return j


def parse_urdf(path: Path) -> UrdfTree:
    """Parse a URDF file into a UrdfTree. Raises ModelError when the tree is malformed."""
    try:
        root_el = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"cannot read URDF {path}: {exc}") from exc
    materials = {
        m.get("name"): tuple(_floats(m.find("color").get("rgba"), "0.7 0.7 0.7 1"))
        for m in root_el.findall("material")
        if m.find("color") is not None
    }
    links = {
        el.get("name"): Link(
            el.get("name"), _parse_inertial(el.find("inertial")), _parse_visuals(el, materials)
        )
        for el in root_el.findall("link")
    }
    joints = [_parse_joint(el) for el in root_el.findall("joint")]
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1 or any(j.parent not in links or j.child not in links for j in joints):
        raise ModelError(f"URDF {path} is not a single tree (roots: {roots})")
    return UrdfTree(root_el.get("name"), links, joints, roots[0])
